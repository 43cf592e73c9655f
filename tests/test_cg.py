"""Coarse-graining: exactness against physics (mass, lattice solid fraction, Love-Weber, static
balance), invariances (hypothesis), and the documented breakdown cases."""
import math
import warnings

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st, HealthCheck

from postproc.testing import column, grid, lattice, random_frame
from postproc.cg import CoarseGrainer, DepthProfile, GaussianKernel, Grid3D, PlaneXZ, coarse_grain, time_average

G = np.array([0.0, 0.0, -9.81])
IRR = np.array([math.sqrt(2), math.sqrt(3), math.sqrt(5)]) * 1e-5   # keeps points off the cut-off surface


# -- kernel --------------------------------------------------------------------------------
def test_kernel_integrates_to_one_and_line_integral_matches_definition():
    k = GaussianKernel(5e-3, 3.0)
    assert k.window(-1, 1, np.array([0.0, 0.01]))[0] == pytest.approx(1.0, rel=1e-12)
    # 1D: exact fraction against a fine trapezoid of the cut Gaussian
    x = np.linspace(-0.02, 0.02, 400001)
    assert np.trapezoid(k.g(x), x) == pytest.approx(1.0, abs=1e-6)
    # the line integral is the mean of psi along the segment
    rng = np.random.default_rng(3)
    d = rng.uniform(-0.016, 0.016, (50, 3)); B = rng.normal(0, 3e-3, (50, 3))
    s = (np.arange(4000) + 0.5) / 4000
    ref = np.mean([k.psi(d - si * B) for si in s], axis=0)
    assert np.allclose(k.line(d, B), ref, rtol=1e-5, atol=5e-6 * ref.max())  # midpoint error at the cut
    # fundamental theorem along the branch: B . grad L = psi(start) - psi(end)
    L, gL = k.line(d, B, grad=True)
    assert np.allclose(np.einsum("ij,ij->i", B, gL), k.psi(d) - k.psi(d - B), atol=1e-12 * ref.max())


def test_bad_input_names_the_argument():
    P, C = random_frame(30)
    pts = np.zeros((4, 3))
    with pytest.raises(ValueError, match="width"):
        coarse_grain(P, C, pts, width=-1.0)
    with pytest.raises(ValueError, match="points"):
        coarse_grain(P, C, np.zeros((4, 2)))
    with pytest.raises(ValueError, match="id1"):
        bad = dict(C); bad["id1"] = C["id1"] + 10_000
        coarse_grain(P, bad, pts)
    with pytest.raises(ValueError, match="pos"):
        q = dict(P); q["pos"] = P["pos"][:, :2]
        coarse_grain(q, C, pts)
    with pytest.raises(ValueError, match="windows"):
        CoarseGrainer(axes=(2,))
    with pytest.raises(ValueError, match="cell"):
        coarse_grain(P, C, pts, cell=(-0.01, 0, 0))    # a negative periodic length


# -- exactness -------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def random_cg():
    """Random bidisperse frame on a grid covering every kernel (cut at 6w: smooth enough that
    the Riemann sum is the integral to ~1e-9)."""
    P, C = random_frame(200, seed=1)
    h = 2.5e-3
    pts, _ = grid((-0.032,) * 3, (0.062,) * 3, h)
    cg = CoarseGrainer(5e-3, 6.0).compute(P, C, pts + IRR)
    return P, C, cg, h ** 3


def test_mass_integral_total_and_constituents(random_cg):
    P, C, cg, dV = random_cg
    f = cg.fields
    assert f.density.sum() * dV == pytest.approx(P["mass"].sum(), rel=1e-6)
    for s in (0, 1):
        ms = P["mass"][P["species"] == s].sum()
        assert cg.partial[s].density.sum() * dV == pytest.approx(ms, rel=1e-6)
    assert np.allclose(cg.partial[0].density + cg.partial[1].density, f.density, rtol=1e-12, atol=0)
    vol = (4 / 3 * np.pi * P["radius"] ** 3).sum()
    assert f.volume_fraction.sum() * dV == pytest.approx(vol, rel=1e-6)
    mom = (P["mass"][:, None] * P["vel"]).sum(0)
    assert np.allclose(f.momentum.sum(0) * dV, mom, rtol=1e-6, atol=1e-6 * np.abs(mom).max())


def test_love_weber_sum_and_partial_stresses(random_cg):
    """int sigma_c dV = sum over contacts of f (x) (r_1 - r_2) (compression-positive), walls with
    their branch; each constituent integrates to the halves its particles carry."""
    P, C, cg, dV = random_cg
    wall = C["id2"] < 0
    f, b1, b2 = C["force"], C["branch1"], C["branch2"]
    expect = np.einsum("ci,cj->ij", f[~wall], b2[~wall] - b1[~wall]) - np.einsum("ci,cj->ij", f[wall], b1[wall])
    got = cg.fields.contact_stress.sum(0) * dV
    assert np.allclose(got, expect, rtol=1e-6, atol=1e-6 * np.abs(expect).max())
    assert np.trace(expect) > 0                     # repulsive contacts: compression
    sp = dict(zip(P["id"], P["species"]))
    s1 = np.array([sp[i] for i in C["id1"]])
    s2 = np.array([sp.get(i, -1) for i in C["id2"]])
    for s in (0, 1):
        e = -np.einsum("ci,cj->ij", f[s1 == s], b1[s1 == s]) + np.einsum("ci,cj->ij", f[s2 == s], b2[s2 == s])
        assert np.allclose(cg.partial[s].contact_stress.sum(0) * dV, e, rtol=1e-6, atol=1e-6 * np.abs(expect).max())
    # boundary force density integrates to the screen's force on the bed
    assert np.allclose(cg.fields.boundary_force.sum(0) * dV, f[wall].sum(0), rtol=1e-6)


def test_lattice_solid_fraction_uniform_velocity_and_seam():
    """Simple cubic lattice of touching spheres, periodic: phi = pi/6 everywhere (also across the
    periodic seam), a uniform velocity comes back exactly, temperature 0."""
    a = 2e-3
    n = 12
    P = lattice(n=(n, n, n), a=a, r=a / 2, vel=(0.3, -0.1, 0.05))
    rng = np.random.default_rng(0)
    pts = rng.uniform(0, n * a, (150, 3))
    pts[:20, 0] = rng.uniform(0, 1e-3, 20)           # right at the seam
    f = coarse_grain(P, None, pts, width=a, cell=(n * a,) * 3)
    assert np.allclose(f.volume_fraction, np.pi / 6, rtol=5e-3)
    assert np.allclose(f.density, 2500 * np.pi / 6, rtol=5e-3)
    assert np.allclose(f.velocity, [0.3, -0.1, 0.05], rtol=1e-12)
    assert np.allclose(f.temperature, 0, atol=1e-20)


def test_linear_shear_gives_shear_rate():
    """v_x = gamma z on a lattice: the CG velocity is gamma z and du_x/dz = gamma from the kernel's
    analytic derivative.  The cut-off biases the gradient (the kernel's jump at c): 4 % at 3w,
    0.2 % at 4w, 4e-5 at 5w (docs/coarse-graining.md)."""
    a, gam = 2e-3, 10.0
    P = lattice(n=(10, 10, 30), a=a, r=a / 2)
    P["vel"][:, 0] = gam * P["pos"][:, 2]
    rng = np.random.default_rng(1)
    pts = np.column_stack([rng.uniform(0, 0.02, 40), rng.uniform(0, 0.02, 40), rng.uniform(0.025, 0.035, 40)])
    f5 = coarse_grain(P, None, pts, width=a, cutoff=5.0, cell=(0.02, 0.02, 0))
    assert np.allclose(f5.velocity[:, 0], gam * pts[:, 2], rtol=1e-5)
    assert np.allclose(f5.shear_rate, gam, rtol=2e-4)
    assert np.allclose(f5.velocity_gradient[:, 1:, :], 0, atol=1e-9)
    f3 = coarse_grain(P, None, pts, width=a, cutoff=3.0, cell=(0.02, 0.02, 0))
    assert np.allclose(f3.shear_rate, gam, rtol=0.06)


@pytest.mark.parametrize("cutoff", [3.0, 5.0])
def test_static_column_balance(cutoff):
    """Static chain on the screen: div sigma = rho g + t at every point (Weinhart et al. 2012,
    eq. 30; MercuryDPM's static-balance self-test), sigma_zz = weight above per area."""
    P, C = column(n=12)
    pts, _ = grid((-6e-3, -6e-3, -3e-3), (6e-3, 6e-3, 30e-3), 1e-3)
    cg = CoarseGrainer(3e-3, cutoff, stress_divergence=True).compute(P, C, pts + IRR)
    f = cg.fields
    rhs = f.density[:, None] * G + f.boundary_force
    assert np.abs(f.stress_divergence - rhs).max() <= 1e-9 * np.abs(rhs).max()
    assert np.abs(rhs).max() > 0


def test_static_bed_pressure_profile():
    """A periodic lattice of columns: the depth profile of sigma_zz in the bulk is the weight of
    the bed above per unit area (P = rho g (h - z), thesis eq. 3.15), tau = 0."""
    a, nz = 2e-3, 20
    parts, conts = [], []
    for i in range(6):
        for j in range(6):
            p, c = column(n=nz, r=a / 2, x=(i + 0.5) * a, y=(j + 0.5) * a, id0=(i * 6 + j) * 100)
            parts.append(p); conts.append(c)
    P = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    C = {k: np.concatenate([c[k] for c in conts]) for k in conts[0]}
    z = np.linspace(0.008, 0.032, 13)
    prof = DepthProfile(z, config=None, width=a, cutoff=4.0).compute((P, C, (6 * a, 6 * a, 0)))
    m = P["mass"][0]
    h = nz * a
    expect = nz * 36 * m * 9.81 * (1 - z / h) / (6 * a) ** 2        # weight above z per area
    assert np.allclose(prof.fields.stress[:, 2, 2], expect, rtol=0.02)
    assert np.allclose(prof.fields.stress[:, 0, 2], 0, atol=1e-9 * expect.max())


# -- views -------------------------------------------------------------------------------------
def test_profile_and_plane_equal_window_average_of_3d_field():
    P, C = random_frame(120, box=(0.02, 0.02, 0.02), seed=4)
    w, cut = 3e-3, 6.0
    h = 1e-3
    x0, x1, y0, y1 = 0.004, 0.016, -0.02, 0.04
    z = np.array([0.005, 0.01, 0.015])
    xs = np.arange(x0 + h / 2, x1, h); ys = np.arange(y0 + h / 2, y1, h)
    X, Y, Z = np.meshgrid(xs, ys, z, indexing="ij")
    f3 = coarse_grain(P, C, np.column_stack([X.ravel(), Y.ravel(), Z.ravel()]), width=w, cutoff=cut)
    prof = DepthProfile(z, x_window=(x0, x1), y_window=(y0, y1), width=w, cutoff=cut).compute((P, C))
    for name in ("density", "volume_fraction", "momentum", "contact_stress"):
        a3 = getattr(f3, name).reshape((xs.size, ys.size, z.size) + getattr(f3, name).shape[1:]).mean((0, 1))
        ap = getattr(prof.fields, name)
        assert np.allclose(ap, a3, rtol=2e-3, atol=2e-3 * np.abs(a3).max()), name
    plane = PlaneXZ(np.array([0.01]), z, y_window=(y0, y1), width=w, cutoff=cut).compute((P, C))
    X, Y, Z = np.meshgrid([0.01], ys, z, indexing="ij")
    f3 = coarse_grain(P, C, np.column_stack([X.ravel(), Y.ravel(), Z.ravel()]), width=w, cutoff=cut)
    ref = f3.contact_stress.reshape(1, ys.size, z.size, 3, 3).mean(1).reshape(-1, 3, 3)
    assert np.allclose(plane.fields.contact_stress, ref, rtol=2e-3, atol=2e-3 * np.abs(ref).max())


def test_time_average_and_series():
    a = 2e-3
    frames = [(lattice(n=(8, 8, 8), a=a, r=a / 2, vel=(v, 0, 0)), None, (8 * a,) * 3) for v in (0.1, 0.3)]
    g = Grid3D([0.004, 0.008], [0.008], [0.008], width=a).compute_series(frames)
    assert len(g.series) == 2
    assert np.allclose(g.fields.velocity[:, 0], 0.2, rtol=1e-12)
    assert g.grid("volume_fraction").shape == (2, 1, 1)
    with pytest.raises(ValueError, match="fields_list"):
        time_average([])


# -- invariances (hypothesis) -------------------------------------------------------------------
_P, _C = random_frame(60, box=(0.015, 0.015, 0.015), seed=7)
_PTS = np.random.default_rng(2).uniform(-0.005, 0.02, (40, 3))


def _all(f):
    return np.concatenate([f.density, f.momentum.ravel(), f.kinetic_stress.ravel(),
                           f.contact_stress.ravel(), f.boundary_force.ravel()])


_REF = _all(coarse_grain(_P, _C, _PTS, width=3e-3))


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.randoms(use_true_random=False))
def test_permuting_particles_and_contacts_changes_nothing(rnd):
    n, m = _P["pos"].shape[0], _C["id1"].size
    pi = np.array(rnd.sample(range(n), n)); ci = np.array(rnd.sample(range(m), m))
    P = {k: v[pi] for k, v in _P.items()}
    C = {k: v[ci] for k, v in _C.items()}
    got = _all(coarse_grain(P, C, _PTS, width=3e-3))
    assert np.allclose(got, _REF, rtol=1e-9, atol=1e-12 * np.abs(_REF).max())


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.tuples(*[st.floats(-0.05, 0.05, allow_nan=False)] * 3))
def test_translating_everything_translates_the_fields(shift):
    s = np.asarray(shift)
    P = dict(_P); P["pos"] = _P["pos"] + s
    C = dict(_C); C["point"] = _C["point"] + s
    got = _all(coarse_grain(P, C, _PTS + s, width=3e-3))
    assert np.allclose(got, _REF, rtol=1e-7, atol=1e-9 * np.abs(_REF).max())


# -- where CG breaks (documented in docs/coarse-graining.md) -----------------------------------
def test_breakdown_width_below_spacing_is_noise():
    a = 2e-3
    P = lattice(n=(12, 12, 12), a=a, r=a / 2)
    pts = np.random.default_rng(5).uniform(0, 12 * a, (200, 3))
    good = coarse_grain(P, None, pts, width=a, cell=(12 * a,) * 3).volume_fraction
    bad = coarse_grain(P, None, pts, width=a / 4, cell=(12 * a,) * 3).volume_fraction
    assert good.std() / good.mean() < 5e-3
    assert bad.std() / bad.mean() > 0.3         # the kernel resolves single particles
    assert bad.mean() == pytest.approx(np.pi / 6, rel=0.15)     # still right on average


def test_breakdown_half_empty_kernels_at_free_surface_and_screen():
    """Lattice bed from z = 0 to h = 24 mm: within ~w of the screen and of the free surface the
    kernel is half empty and phi drops towards half the bulk value."""
    a = 2e-3
    P = lattice(n=(10, 10, 12), a=a, r=a / 2)
    prof = DepthProfile(np.array([0.0, 0.012, 0.024]), width=a).compute((P, None, (0.02, 0.02, 0)))
    phi = prof.fields.volume_fraction
    assert phi[1] == pytest.approx(np.pi / 6, rel=5e-3)
    assert 0.35 < phi[0] / phi[1] < 0.65 and 0.35 < phi[2] / phi[1] < 0.65


def test_breakdown_empty_window_gives_nan_velocity_without_warnings():
    P, C = random_frame(50, box=(0.01, 0.01, 0.01))
    far = np.array([[1.0, 1.0, 1.0], [0.005, 0.005, 0.005]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        f = coarse_grain(P, C, far)
        e = coarse_grain({k: v[:0] for k, v in P.items()}, None, far)
    assert f.density[0] == 0 and np.all(np.isnan(f.velocity[0])) and np.isnan(f.temperature[0])
    assert f.density[1] > 0 and np.all(np.isfinite(f.velocity[1]))
    assert np.all(e.density == 0) and np.all(np.isnan(e.velocity))
    assert np.all(np.isnan(f.velocity_gradient[0]))
