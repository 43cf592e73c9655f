"""The kinetic stress of the views (postproc.cg.fields, kinetic_reference) and the exact 1D
Gaussian sum behind the fast depth profile (separable.gauss_sum_1d), against brute-force
numpy written from the definitions (Weinhart et al. 2012 eq. 3.4, 3.10; fluctuations about the
CG velocity at each particle's own position)."""
import os
import sys

import numpy as np
import pytest
from scipy.special import erf
from hypothesis import given, settings, strategies as st, HealthCheck

sys.path.insert(0, os.path.dirname(__file__))
from test_cg_synth import random_frame  # noqa: E402

from postproc.cg import DepthProfile, GaussianKernel, Grid3D, PlaneXZ  # noqa: E402
from postproc.cg.separable import gauss_sum_1d  # noqa: E402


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
       st.integers(0, 2 ** 31))
def test_gauss_sum_1d_equals_dense_sum(K, M, cutoff, block_frac, seed):
    rng = np.random.default_rng(seed)
    k = GaussianKernel(2e-3, cutoff)
    x = rng.uniform(0, 0.03, K)
    t = rng.uniform(-0.01, 0.04, M)
    if seed % 3 == 0:
        t[: M // 2] = x[: M // 2] if M // 2 <= K else t[: M // 2]   # targets on sources
    W = rng.normal(size=(K, 3))
    ref = g1(k, t[:, None] - x[None]) @ W
    out = gauss_sum_1d(k, t, x, W, block_frac=block_frac)
    scale = max(np.abs(W).sum(0).max() * k.norm1d, 1e-300)
    assert np.abs(out - ref).max() <= 1e-12 * scale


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
