"""The kinetic stress of the views (postproc.cg.fields, kinetic_reference) and the exact 1D
Gaussian sum behind the fast depth profile (separable.gauss_sum_1d), against brute-force
numpy written from the definitions (Weinhart et al. 2012 eq. 3.4, 3.10; fluctuations about the
CG velocity at each particle's own position)."""

import numpy as np
import pytest
from scipy.special import erf
from hypothesis import given, settings, strategies as st, HealthCheck

from postproc.testing import random_frame
from postproc.cg import DepthProfile, GaussianKernel, Grid3D, PlaneXZ
from postproc.cg.separable import gauss_sum_1d


def g1(k, d):
    """The cut, renormalised 1D Gaussian factor (kernel.py)."""
    return k.norm1d * np.exp(-0.5 * d * d / k.width ** 2) * (np.abs(d) <= k.reach)


def window_fraction(k, lo, hi, x):
    """Fraction of a particle's cut 1D kernel inside [lo, hi]: the Gaussian integral over
    [max(lo, x - c), min(hi, x + c)], renormalised like the kernel."""
    a = np.maximum(lo, x - k.reach)
    b = np.minimum(hi, x + k.reach)
    s = np.sqrt(2.0) * k.width
    frac = k.norm1d * k.width * np.sqrt(np.pi / 2) * (erf((b - x) / s) - erf((a - x) / s))
    return np.where(b > a, frac, 0.0)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(1, 400), st.integers(1, 300), st.floats(0.3, 6.0), st.floats(0.05, 1.0),
       st.integers(0, 2 ** 31), st.sampled_from([0, 30_000, 10 ** 12]))
def test_gauss_sum_1d_equals_dense_sum(K, M, cutoff, block_frac, seed, edge_pairs):
    # edge_pairs 0: every block's edges by prefix sums; 10**12: all by masked products
    rng = np.random.default_rng(seed)
    k = GaussianKernel(2e-3, cutoff)
    x = rng.uniform(0, 0.03, K)
    t = rng.uniform(-0.01, 0.04, M)
    if seed % 3 == 0:
        t[: M // 2] = x[: M // 2] if M // 2 <= K else t[: M // 2]   # targets on sources
    W = rng.normal(size=(K, 3))
    ref = g1(k, t[:, None] - x[None]) @ W
    out = gauss_sum_1d(k, t, x, W, block_frac=block_frac, edge_pairs=edge_pairs)
    scale = max(np.abs(W).sum(0).max() * k.norm1d, 1e-300)
    assert np.abs(out - ref).max() <= 1e-12 * scale


@pytest.mark.parametrize("edge_pairs", [0, 30_000, 10 ** 12])
@pytest.mark.parametrize("cutoff, block_frac", [(3.0, 0.5), (0.2, 1.0)])
def test_gauss_sum_1d_dense_blocks_both_edge_paths(edge_pairs, cutoff, block_frac):
    """Blocks of hundreds of targets (the series path, not the dilute-layer pairs): the edges by
    prefix sums (edge_pairs 0), by masked products (10**12) and the default switch all give the
    dense sum; cutoff 0.2 w with blocks of w: reaches that do not overlap within a block."""
    rng = np.random.default_rng(7)
    k = GaussianKernel(2e-3, cutoff)
    x = rng.uniform(0, 0.02, 3000)
    t = np.concatenate([rng.uniform(0.002, 0.018, 1500), x[:500]])
    W = rng.normal(size=(x.size, 4))
    ref = g1(k, t[:, None] - x[None]) @ W
    out = gauss_sum_1d(k, t, x, W, block_frac=block_frac, edge_pairs=edge_pairs)
    assert np.abs(out - ref).max() <= 1e-12 * np.abs(W).sum(0).max() * k.norm1d


def test_gauss_sum_1d_empty_inputs():
    k = GaussianKernel(1e-3, 3.0)
    assert gauss_sum_1d(k, np.zeros(0), np.zeros(5), np.ones((5, 2))).shape == (0, 2)
    assert np.all(gauss_sum_1d(k, np.zeros(4), np.zeros(0), np.ones((0, 2))) == 0)


@pytest.fixture(scope="module")
def frame():
    return random_frame(220, box=(0.03, 0.02, 0.025), seed=11)


def test_profile_kinetic_stress_is_about_the_profile_velocity(frame):
    """Depth profile, kinetic_reference 'view': sigma_k(z) = sum_i m_i A_i v'_i v'_i g(z - z_i),
    v'_i = v_i - u(z_i), u(z) = sum m v A g / sum m A g (brute force, all pairs)."""
    P, C = frame
    w = 3e-3
    k = GaussianKernel(w, 3.0)
    xw, yw = (0.004, 0.022), (-0.01, 0.015)
    z = np.linspace(-0.002, 0.027, 23)
    prof = DepthProfile(z, x_window=xw, y_window=yw, width=w).compute((P, C))
    pos, v, m = P["pos"], P["vel"], P["mass"]
    A = (window_fraction(k, *xw, pos[:, 0]) / (xw[1] - xw[0])
         * window_fraction(k, *yw, pos[:, 1]) / (yw[1] - yw[0]))
    G = g1(k, pos[:, 2][:, None] - pos[:, 2][None])              # (i, j)
    u = (G @ ((m * A)[:, None] * v)) / (G @ (m * A))[:, None]
    vp = v - u
    Gz = g1(k, z[:, None] - pos[:, 2][None])
    expect = np.einsum("pi,i,ia,ib->pab", Gz, m * A, vp, vp)
    got = prof.fields.kinetic_stress
    assert np.abs(got - expect).max() <= 1e-9 * np.abs(expect).max()
    # partial: each constituent about its own velocity field
    for s in (0, 1):
        sel = P["species"] == s
        ms = m * A * sel
        us = (G @ (ms[:, None] * v)) / np.where(G @ ms > 0, G @ ms, np.inf)[:, None]
        vps = v - us
        exp_s = np.einsum("pi,i,ia,ib->pab", Gz, ms, vps, vps)
        assert np.abs(prof.partial[s].kinetic_stress - exp_s).max() <= 1e-9 * np.abs(exp_s).max()


def test_profile_of_a_sheared_bed_has_no_spurious_temperature():
    """A bed whose velocity is exactly linear in z with no fluctuation: about the profile's own
    velocity field the fluctuations vanish up to the kernel's curvature of a linear field, which
    is zero in the bulk, so T is far below the mean-flow energy; the 3D local reference agrees."""
    rng = np.random.default_rng(4)
    n = 3000
    L = np.array([0.04, 0.04, 0.04])
    pos = rng.uniform(0, 1, (n, 3)) * L
    vel = np.zeros((n, 3)); vel[:, 0] = 10.0 * pos[:, 2]        # shear rate 10 1/s
    P = dict(id=np.arange(n), species=np.zeros(n, np.int64), radius=np.full(n, 5e-4),
             mass=np.full(n, 1e-6), pos=pos, vel=vel)
    z = np.linspace(0.015, 0.025, 5)                            # the bulk, > 3w from the ends
    cell = (L[0], L[1], 0.0)
    for ref in ("view", "local3d"):
        prof = DepthProfile(z, width=1.5e-3, kinetic_reference=ref).compute((P, None, cell))
        T = prof.fields.temperature
        umean = prof.fields.velocity[:, 0]
        assert np.allclose(umean, 10.0 * z, rtol=0.02)
        assert np.all(T < 1e-3 * umean ** 2)


def test_grid_view_and_local3d_are_identical(frame):
    P, C = frame
    x = np.linspace(0.0, 0.03, 7); y = np.linspace(0.0, 0.02, 4); z = np.linspace(0.0, 0.025, 6)
    a = Grid3D(x, y, z, width=3e-3).compute((P, C)).fields.kinetic_stress
    b = Grid3D(x, y, z, width=3e-3, kinetic_reference="local3d").compute((P, C)).fields.kinetic_stress
    assert np.abs(a - b).max() <= 1e-12 * np.abs(b).max()


def test_plane_view_fast_equals_reference(frame):
    """x-z plane, 'view': the dense-block path (y set to zero) against the pair engine."""
    P, C = frame
    x = np.linspace(0.0, 0.03, 9); z = np.linspace(0.0, 0.025, 8)
    ref = PlaneXZ(x, z, width=3e-3, engine="pairs").compute((P, C)).fields.kinetic_stress
    fast = PlaneXZ(x, z, width=3e-3).compute((P, C)).fields.kinetic_stress
    assert np.abs(fast - ref).max() <= 1e-10 * np.abs(ref).max()


def test_bad_kinetic_reference_names_the_argument():
    with pytest.raises(ValueError, match="kinetic_reference"):
        DepthProfile(np.linspace(0, 1e-2, 3), kinetic_reference="grid").compute(
            (dict(pos=np.zeros((1, 3)), mass=np.ones(1), radius=np.ones(1) * 1e-3), None))


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(1, 300), st.integers(3, 80), st.floats(0.05, 1.5), st.floats(1.0, 5.0),
       st.integers(0, 2 ** 31))
def test_uniform_grid_transform_equals_dense(K, n, h_over_w, cutoff, seed):
    """separable._grid1_uniform (grid-aligned fast Gauss transform) against the dense cut sum
    and its analytic derivative, sources inside and around the grid, two groups."""
    from postproc.cg.separable import _grid1_uniform
    rng = np.random.default_rng(seed)
    w = 1e-3
    k = GaussianKernel(w, cutoff)
    h = h_over_w * w
    u = np.arange(n) * h
    x = rng.uniform(-k.reach - 2 * h, u[-1] + k.reach + 2 * h, K)
    if seed % 4 == 0:
        # next to a grid point's cut (1e-9 w off it: an exact tie |u - x| = c is decided by rounding)
        x[: K // 2] = (u[rng.integers(0, n, K // 2)] + k.reach * rng.choice([-1, 1], K // 2)
                       + 1e-9 * w * rng.choice([-1, 1], K // 2))
    W = rng.normal(size=(K, 3))
    g = rng.integers(0, 2, K)
    out = _grid1_uniform(k, 0.0, h, n, x, W, g, 2, [0, 2])
    if out is None:                        # grid too coarse for the series: the caller goes dense
        assert h_over_w * (cutoff + h_over_w) > 0.3
        return
    d = u[:, None] - x[None]
    E = g1(k, d)
    for gi in range(2):
        sel = g == gi
        ref = E[:, sel] @ W[sel]
        dref = (-d / w ** 2 * E)[:, sel] @ W[sel][:, [0, 2]]
        scale = max(np.abs(W).sum() * k.norm1d, 1e-300)
        assert np.abs(out[:, gi, :3] - ref).max() <= 1e-11 * scale
        assert np.abs(out[:, gi, 3:] - dref).max() <= 1e-11 * scale / w


# -- kinetic_reference="point" (thesis eq. 5.7; Weinhart et al. 2012; MercuryCG) -------------------
def test_point_reference_is_the_momentum_flux_minus_rho_u_u(frame):
    """K(r) = sum m v v psi(r - r_i) - p p / rho at r, for the mixture and each constituent
    (fluctuations about that constituent's CG velocity at r), against a dense numpy sum."""
    from postproc.cg import coarse_grain, CoarseGrainer
    P, C = frame
    k = GaussianKernel(3e-3, 3.0)
    rng = np.random.default_rng(2)
    pts = rng.uniform([0, 0, 0], [0.03, 0.02, 0.025], (40, 3))
    cg = CoarseGrainer(3e-3, 3.0, kinetic_reference="point").compute(P, C, pts)
    psi = k.psi(pts[:, None, :] - P["pos"][None])                       # (M, N)
    m, v = P["mass"], P["vel"]
    for sel, f in [(np.ones(len(m), bool), cg.fields)] + [(P["species"] == s, cg.partial[s]) for s in (0, 1)]:
        ps = psi[:, sel]
        rho = ps @ m[sel]
        p = ps @ (m[sel, None] * v[sel])
        flux = np.einsum("mi,i,ia,ib->mab", ps, m[sel], v[sel], v[sel])
        K = flux - p[:, :, None] * p[:, None, :] / np.where(rho > 0, rho, 1)[:, None, None]
        assert np.abs(f.kinetic_stress - K).max() <= 1e-10 * np.abs(flux).max()
        assert np.allclose(f.kinetic_stress + np.einsum("ma,mb,m->mab", f.momentum, f.momentum,
                                                        1 / np.where(f.density > 0, f.density, 1)),
                           flux, rtol=0, atol=1e-10 * np.abs(flux).max())
    # the scattered-point (pair engine) and the grid paths agree
    x = np.linspace(0.0, 0.03, 5); y = np.linspace(0.0, 0.02, 4); z = np.linspace(0.0, 0.025, 6)
    a = Grid3D(x, y, z, width=3e-3, kinetic_reference="point").compute((P, C)).fields.kinetic_stress
    X = np.column_stack([q.ravel() for q in np.meshgrid(x, y, z, indexing="ij")])
    b = coarse_grain(P, C, X, width=3e-3, kinetic_reference="point", engine="pairs").kinetic_stress
    assert np.abs(a - b).max() <= 1e-10 * np.abs(b).max()


def test_point_reference_in_uniform_shear_is_rho_gamma2_w2():
    """Uniform shear v_x = gamma z without fluctuations on a periodic lattice: about the CG
    velocity at the point r the kinetic stress is the mean shear inside the kernel,
    K_xx = rho gamma^2 Var(kernel) = rho gamma^2 w^2 (1 - 2 a phi(a) / erf(a / sqrt 2)) for a
    cut at a = c / w (the variance of the cut Gaussian), all other components 0; about the
    profile's velocity at each particle ('view') it vanishes."""
    from postproc.testing import lattice
    a_, n, gamma = 1e-3, (8, 8, 60), 20.0
    P = lattice(n=n, a=a_, r=0.45 * a_)
    P["vel"][:, 0] = gamma * P["pos"][:, 2]
    cell = (n[0] * a_, n[1] * a_, 0.0)
    w, cut = 2e-3, 4.0
    z = np.linspace(0.025, 0.035, 6)                                    # the bulk, > c from the ends
    f = DepthProfile(z, width=w, cutoff=cut, kinetic_reference="point").compute((P, None, cell)).fields
    var = w ** 2 * (1 - 2 * cut * np.exp(-0.5 * cut ** 2) / np.sqrt(2 * np.pi) / erf(cut / np.sqrt(2)))
    # the lattice samples the cut kernel (its jump at c): 1e-3 of the continuum value
    assert np.allclose(f.kinetic_stress[:, 0, 0], f.density * gamma ** 2 * var, rtol=1e-3)
    k = GaussianKernel(w, cut)
    zi = np.unique(P["pos"][:, 2])
    gz = g1(k, z[:, None] - zi[None])                                  # the layers' weights
    zbar = (gz @ zi) / gz.sum(1)
    exact = f.density * gamma ** 2 * ((gz * (zi[None] - zbar[:, None]) ** 2).sum(1) / gz.sum(1))
    assert np.allclose(f.kinetic_stress[:, 0, 0], exact, rtol=1e-9)
    rest = f.kinetic_stress.copy(); rest[:, 0, 0] = 0
    assert np.abs(rest).max() <= 1e-9 * f.kinetic_stress[:, 0, 0].max()
    view = DepthProfile(z, width=w, cutoff=cut).compute((P, None, cell)).fields
    assert np.abs(view.kinetic_stress).max() <= 1e-6 * f.kinetic_stress[:, 0, 0].max()


def test_point_reference_keeps_the_momentum_balance_exact():
    """Free-streaming particles (no forces): d p / dt = - div(rho u u + K) exactly for the
    eq. 5.7 kinetic stress (Weinhart et al. 2012 eq. 17-20), checked with a central time
    difference of two frames against the analytic divergence (stress_divergence, gradients) on
    a 3D grid; the fluctuations about each particle's own CG velocity ('view' = 'local3d' on a
    grid) break it by orders of magnitude more."""
    from postproc.testing import grid
    rng = np.random.default_rng(5)
    n = 60
    pos = rng.uniform(0.005, 0.025, (n, 3))
    vel = rng.normal(0, 0.2, (n, 3)); vel[:, 0] += 30.0 * pos[:, 2]
    P = dict(id=np.arange(n), species=rng.integers(0, 2, n), radius=np.full(n, 1e-3),
             mass=np.full(n, 1e-5), pos=pos, vel=vel)
    pts, _ = grid((0.008,) * 3, (0.022,) * 3, 2e-3)
    pts = pts + np.array([np.sqrt(2), np.sqrt(3), np.sqrt(5)]) * 1e-5
    dt = 1e-6
    kw = dict(width=3e-3, cutoff=7.0, stress_divergence=True)          # 7w: the kernel's jump ~1e-11
    from postproc.cg import coarse_grain
    resid = {}
    for ref in ("point", "view"):
        f = coarse_grain(P, None, pts, kinetic_reference=ref, **kw)
        fp = coarse_grain(dict(P, pos=pos + vel * dt), None, pts, kinetic_reference=ref, **kw)
        fm = coarse_grain(dict(P, pos=pos - vel * dt), None, pts, kinetic_reference=ref, **kw)
        dpdt = (fp.momentum - fm.momentum) / (2 * dt)
        u = f.velocity
        dp, drho = f.momentum_gradient, f.density_gradient                # [i, j] = d p_i / d x_j
        div_puu = (np.einsum("mij,mj->mi", dp, u) + u * np.einsum("mjj->m", dp)[:, None]
                   - u * np.einsum("mj,mj->m", u, drho)[:, None])
        r = dpdt + div_puu + f.stress_divergence
        resid[ref] = np.abs(r).max() / np.abs(dpdt).max()
    assert resid["point"] <= 1e-6
    assert resid["view"] >= 1e-2             # measured 0.17 of dp/dt; point: 3e-8 (the time step's dt^2)
