"""The fast paths of postproc.cg (separable grid contraction, dense particle blocks, Gauss-Legendre
contact nodes) against the reference pair engine (engine="pairs", closed-form line integral) and
against physics (mass / Love-Weber integrals, lattice solid fraction)."""
import math

import numpy as np
import pytest

from postproc.testing import grid, lattice, random_frame
from postproc.cg import CoarseGrainer, DepthProfile, Grid3D, PlaneXZ
from postproc.cg.separable import rectilinear

IRR = np.array([math.sqrt(2), math.sqrt(3), math.sqrt(5)]) * 1e-5
NAMES = ("density", "volume_fraction", "momentum", "kinetic_stress", "contact_stress",
         "boundary_force", "density_gradient", "momentum_gradient")


def rel(a, b):
    return np.abs(np.asarray(a) - np.asarray(b)).max() / max(np.abs(b).max(), 1e-300)


def assert_same(fast, ref, tol, names=NAMES, contact_tol=None):
    for name in names:
        t = contact_tol if (name == "contact_stress" and contact_tol is not None) else tol
        assert rel(getattr(fast, name), getattr(ref, name)) <= t, name


@pytest.fixture(scope="module")
def frame():
    return random_frame(250, box=(0.03, 0.02, 0.025), seed=3)


def test_rectilinear_detection_any_order_and_repeats():
    x, y = np.array([0.0, 1.0, 3.0]), np.array([2.0, 5.0])
    X, Y = np.meshgrid(x, y, indexing="ij")
    pts = np.column_stack([X.ravel(), Y.ravel()])
    perm = np.random.default_rng(0).permutation(len(pts))
    coords, lin = rectilinear(np.concatenate([pts[perm], pts[:2]]))
    assert np.array_equal(coords[0], x) and np.array_equal(coords[1], y)
    assert np.array_equal(lin[:len(pts)], perm) and np.array_equal(lin[len(pts):], [0, 1])
    assert rectilinear(np.random.default_rng(1).uniform(size=(50, 3))) is None


def test_depth_profile_fast_equals_reference(frame):
    """Profile: particle fields and gradients to rounding; contacts with line_rule 'split'
    (exact cut, Gauss-Legendre on the smooth pieces) to 1e-6 of the reference closed form."""
    P, C = frame
    z = np.linspace(-0.004, 0.03, 57)
    kw = dict(x_window=(0.004, 0.022), y_window=(-0.01, 0.015), width=3e-3)
    ref = DepthProfile(z, engine="pairs", **kw).compute((P, C)).fields
    fast = DepthProfile(z, **kw).compute((P, C)).fields
    assert_same(fast, ref, 1e-10, contact_tol=1e-6)
    g4 = DepthProfile(z, line_rule="gauss4", **kw).compute((P, C)).fields
    assert rel(g4.contact_stress, ref.contact_stress) < 2e-3


def test_periodic_profile_fast_equals_reference(frame):
    P, C = frame
    z = np.linspace(0.0, 0.025, 31)
    cell = (0.03, 0.02, 0)
    ref = DepthProfile(z, engine="pairs", width=2.5e-3).compute((P, C, cell))
    fast = DepthProfile(z, width=2.5e-3).compute((P, C, cell))
    assert_same(fast.fields, ref.fields, 1e-10, contact_tol=1e-6)
    for s in (0, 1):
        assert_same(fast.partial[s], ref.partial[s], 1e-10, contact_tol=1e-6)


@pytest.mark.parametrize("kinetic_reference", ["view", "local3d", "point"])
def test_whole_period_window_without_images_equals_reference(frame, kinetic_reference):
    """A coordinate averaged over one whole period (a strip's width) takes no periodic images on
    the fast path (their window fractions sum to 1): the same fields as the pair engine, which
    keeps the images, for a profile and an x-z plane, open along x; the 3D velocity of
    "local3d" still sees every image."""
    P, C = frame
    cell = (0.0, 0.02, 0.0)
    kw = dict(width=2.5e-3, kinetic_reference=kinetic_reference)
    z = np.linspace(0.0, 0.025, 31)
    ref = DepthProfile(z, engine="pairs", **kw).compute((P, C, cell))
    fast = DepthProfile(z, **kw).compute((P, C, cell))
    assert_same(fast.fields, ref.fields, 1e-10, contact_tol=1e-6)
    assert_same(fast.partial[1], ref.partial[1], 1e-10, contact_tol=1e-6)
    x = np.linspace(0.002, 0.028, 9)
    ref = PlaneXZ(x, z[::3], engine="pairs", line_rule="exact", **kw).compute((P, C, cell))
    fast = PlaneXZ(x, z[::3], line_rule="split", **kw).compute((P, C, cell))
    assert_same(fast.fields, ref.fields, 1e-10, contact_tol=1e-6)


@pytest.mark.parametrize("rule,tol", [("exact", 1e-12), ("split", 1e-6), ("gauss4", 1e-3), ("gauss2", 2e-3)])
def test_grid_fast_equals_reference(frame, rule, tol):
    """3D grid: particle fields, gradients, kinetic stress (the CG velocity at the particles
    from dense blocks) to rounding; the contact stress exact with 'exact' and 'split' (exact cut,
    quadrature on the smooth Gaussian only), within the documented
    ~1e-4 (bounded here by 1e-3 / 2e-3) with Gauss-Legendre nodes."""
    P, C = frame
    pts, _ = grid((-0.003, -0.002, -0.002), (0.033, 0.022, 0.027), 1.5e-3)
    ref = CoarseGrainer(3e-3, 3.0, engine="pairs").compute(P, C, pts)
    fast = CoarseGrainer(3e-3, 3.0, line_rule=rule).compute(P, C, pts)
    assert_same(fast.fields, ref.fields, 1e-10, contact_tol=tol)
    for s in (0, 1):
        assert_same(fast.partial[s], ref.partial[s], 1e-10, contact_tol=tol)


def test_plane_and_grid_views_fast_equal_reference(frame):
    P, C = frame
    x = np.linspace(0.0, 0.03, 13); y = np.linspace(0.0, 0.02, 5); z = np.linspace(0.0, 0.025, 11)
    for cls, args in ((PlaneXZ, (x, z)), (Grid3D, (x, y, z))):
        ref = cls(*args, engine="pairs", width=3e-3).compute((P, C)).fields
        fast = cls(*args, width=3e-3, line_rule="exact").compute((P, C)).fields
        assert_same(fast, ref, 1e-10)


def test_stress_divergence_on_grid_matches_reference(frame):
    P, C = frame
    pts, _ = grid((0.0, 0.0, 0.0), (0.03, 0.02, 0.025), 2.5e-3)
    ref = CoarseGrainer(3e-3, 3.0, engine="pairs", stress_divergence=True).compute(P, C, pts + IRR).fields
    fast = CoarseGrainer(3e-3, 3.0, stress_divergence=True).compute(P, C, pts + IRR).fields
    assert rel(fast.stress_divergence, ref.stress_divergence) < 1e-10


def test_fast_grid_mass_and_love_weber_integrals():
    """Physics on the fast path with the default Gauss-Legendre nodes: integral of rho = mass,
    of phi = particle volume, of sigma_c = sum f (x) (r_1 - r_2) (each node integrates to its
    weight, so Love-Weber holds exactly whatever the rule)."""
    P, C = random_frame(150, seed=5)
    h = 2.5e-3
    pts, _ = grid((-0.032,) * 3, (0.062,) * 3, h)
    f = CoarseGrainer(5e-3, 6.0).compute(P, C, pts + IRR).fields
    dV = h ** 3
    assert f.density.sum() * dV == pytest.approx(P["mass"].sum(), rel=1e-6)
    assert f.volume_fraction.sum() * dV == pytest.approx((4 / 3 * np.pi * P["radius"] ** 3).sum(), rel=1e-6)
    wall = C["id2"] < 0
    fc, b1, b2 = C["force"], C["branch1"], C["branch2"]
    expect = np.einsum("ci,cj->ij", fc[~wall], b2[~wall] - b1[~wall]) - np.einsum("ci,cj->ij", fc[wall], b1[wall])
    assert np.allclose(f.contact_stress.sum(0) * dV, expect, rtol=1e-6, atol=1e-6 * np.abs(expect).max())


def test_fast_lattice_solid_fraction_periodic_grid():
    a, n = 2e-3, 12
    P = lattice(n=(n, n, n), a=a, r=a / 2, vel=(0.3, -0.1, 0.05))
    u = np.linspace(0, n * a, 9, endpoint=False) + 1e-4
    g = Grid3D(u, u, u, width=a).compute((P, None, (n * a,) * 3))
    assert np.allclose(g.fields.volume_fraction, np.pi / 6, rtol=5e-3)
    assert np.allclose(g.fields.velocity, [0.3, -0.1, 0.05], rtol=1e-12)
    assert np.allclose(g.fields.temperature, 0, atol=1e-20)


def test_bad_engine_and_rule_name_the_argument():
    with pytest.raises(ValueError, match="engine"):
        CoarseGrainer(engine="gpu")
    with pytest.raises(ValueError, match="line_rule"):
        CoarseGrainer(line_rule="gauss5")


@pytest.mark.parametrize("cell", [None, (0.0, 0.02, 0.0)])
def test_plane_split_rule_is_exact_in_the_cut(frame, cell):
    """x-z plane averaged over y: 'split' against the closed form to 1e-6 when the y window holds
    every kernel (periodic y); with the particles' own extent as window the window factor's
    kink at its edge -+ c is integrated by quadrature in both, which bounds them at 1e-5."""
    P, C = frame
    x = np.linspace(0.0, 0.03, 13); z = np.linspace(0.0, 0.025, 11)
    fr = (P, C) if cell is None else (P, C, cell)
    ref = PlaneXZ(x, z, engine="pairs", width=3e-3).compute(fr).fields.contact_stress
    split = PlaneXZ(x, z, width=3e-3, line_rule="split").compute(fr).fields.contact_stress
    g2 = PlaneXZ(x, z, width=3e-3, line_rule="gauss2").compute(fr).fields.contact_stress
    assert rel(split, ref) <= (1e-6 if cell is not None else 1e-5)
    assert rel(split, ref) < 0.1 * rel(g2, ref)


def test_workers_from_environment_and_threads_agree(frame, monkeypatch):
    """SCREENFLOW_CG_WORKERS sets the default thread count (a bad value is named); one and two
    threads give the same fields to rounding (profile: contacts on their own thread; grid:
    the band split)."""
    from postproc.cg.engine import default_workers
    monkeypatch.setenv("SCREENFLOW_CG_WORKERS", "2")
    assert default_workers() == 2
    monkeypatch.setenv("SCREENFLOW_CG_WORKERS", "two")
    with pytest.raises(ValueError, match="SCREENFLOW_CG_WORKERS"):
        default_workers()
    monkeypatch.delenv("SCREENFLOW_CG_WORKERS")
    assert default_workers() == 1
    P, C = frame
    z = np.linspace(0.0, 0.025, 21)
    a = DepthProfile(z, width=3e-3, workers=1).compute((P, C)).fields
    b = DepthProfile(z, width=3e-3, workers=2).compute((P, C)).fields
    assert_same(b, a, 1e-12)
    pts, _ = grid((0.0, 0.0, 0.0), (0.03, 0.02, 0.025), 2.5e-3)
    a = CoarseGrainer(3e-3, 3.0, workers=1).compute(P, C, pts).fields
    b = CoarseGrainer(3e-3, 3.0, workers=2).compute(P, C, pts).fields
    assert_same(b, a, 1e-12)


@pytest.mark.parametrize("D", [2, 3])
def test_tap_sums_equal_the_banded_contraction(D, monkeypatch):
    """grid_sum's two paths give the same sums to rounding, forced each way (TAPS_LIMIT): sources
    reaching few grid points summed tap by tap, and the banded BLAS contraction; with gradient
    columns, two groups, shared weights (widx / wscale), sources acting on single grid lines
    (support of zero width, the split rule's) and sources whose support misses the grid."""
    from postproc.cg import GaussianKernel, separable
    rng = np.random.default_rng(7 + D)
    k = GaussianKernel(2e-3, 3.0)
    L = np.array([0.05, 0.02, 0.03])[:D]
    coords = [np.arange(0.0, l, 3.1e-3) + 1e-4 * (j + 1) for j, l in enumerate(L)]
    K = 800
    x = rng.uniform(-0.3, 1.3, (K, D)) * L
    lo, hi = x - k.reach, x + k.reach
    line = rng.random(K) < 0.2                       # on one grid line of axis 0
    j0 = rng.integers(0, coords[0].size, K)
    lo[line, 0] = hi[line, 0] = coords[0][j0[line]]
    W = rng.normal(size=(50, 5))
    widx, wscale = rng.integers(0, 50, K), rng.uniform(0.5, 2.0, K)
    g = rng.integers(0, 2, K)
    args = (k, coords, x, lo, hi, W, g, 2, [0, 3])
    monkeypatch.setitem(separable.TAPS_LIMIT, D, float("inf"))
    taps = separable.grid_sum(*args, widx=widx, wscale=wscale)
    monkeypatch.setitem(separable.TAPS_LIMIT, D, -1.0)
    blas = separable.grid_sum(*args, widx=widx, wscale=wscale)
    assert taps.shape == blas.shape == (int(np.prod([u.size for u in coords])), 2, 5 + 2 * D)
    assert np.abs(blas).max() > 0
    assert rel(taps, blas) < 1e-12


@pytest.mark.parametrize("D", [2, 3])
def test_pair_by_pair_equals_dense_blocks(D):
    """block_sum's two paths (pair by pair where the sources are sparse, dense kernel blocks
    else; forced by pairs_max) give the same kernel sums at the particles, with the particles'
    periodic images as extra sources (self_sources) and without them; both against a direct
    sum of the cube-cut kernel."""
    from postproc.cg import GaussianKernel
    from postproc.cg.separable import block_sum
    rng = np.random.default_rng(11 + D)
    k = GaussianKernel(2e-3, 3.0)
    M = 300
    t = rng.uniform(0, 1, (M, D)) * np.array([0.04, 0.01, 0.02])[:D]
    img = t[t[:, 1] < k.reach] + np.eye(D)[1] * 0.01       # images across a periodic y = 0.01
    x = np.concatenate([t, img])
    W = rng.normal(size=(x.shape[0], 4))
    g = rng.integers(0, 2, x.shape[0])
    d = t[:, None, :] - x[None, :, :]
    psi = k.norm1d ** D * np.exp(-0.5 * (d * d).sum(-1) / k.width ** 2) * (np.abs(d) <= k.reach).all(-1)
    direct = np.stack([psi @ (W * (g == s)[:, None]) for s in (0, 1)], 1)
    for ns in (0, M):
        pairs = block_sum(k, t, x, W, g, 2, self_sources=ns, pairs_max=float("inf"))
        dense = block_sum(k, t, x, W, g, 2, self_sources=ns, pairs_max=-1)
        assert rel(pairs, direct) < 1e-12 and rel(dense, direct) < 1e-12
    with pytest.raises(ValueError, match="self_sources"):
        block_sum(k, t, x, W, g, 2, self_sources=5)


@pytest.mark.parametrize("D", [2, 3])
def test_pair_sum_in_many_chunks_equals_one(D, monkeypatch):
    """pair_sum's candidate pairs come in chunks (separable._pairs, max_pairs): chunks of 64
    candidates give the sums of one chunk, with and without each pair used both ways."""
    from postproc.cg import GaussianKernel
    from postproc.cg import separable
    rng = np.random.default_rng(5 + D)
    k = GaussianKernel(2e-3, 3.0)
    t = rng.uniform(0, 1, (400, D)) * np.array([0.04, 0.01, 0.02])[:D]
    W = rng.normal(size=(t.shape[0], 4))
    g = rng.integers(0, 2, t.shape[0])
    one = {ns: separable.block_sum(k, t, t, W, g, 2, self_sources=ns, pairs_max=float("inf")) for ns in (0, 400)}
    pairs = separable._pairs
    seen = []

    def small(*a, **kw):
        seen.append(1)
        return pairs(*a, **{**kw, "max_pairs": 64})
    monkeypatch.setattr(separable, "_pairs", small)
    for ns in (0, 400):
        many = separable.block_sum(k, t, t, W, g, 2, self_sources=ns, pairs_max=float("inf"))
        assert rel(many, one[ns]) < 1e-13
    assert seen
