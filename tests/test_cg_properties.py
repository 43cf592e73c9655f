"""Property tests of the coarse-graining over random frames and point sets (postproc.testing):
no legal input raises; every engine and line rule agrees with the reference pair engine's exact
closed-form sum to its documented accuracy (docs/coarse-graining.md, "Accuracy"); the mass
integral and the Love-Weber identity hold; velocity is NaN exactly where density is 0."""
import math
import os
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from postproc.testing import frames, make_frame, point_sets
from postproc.cg import CoarseGrainer, DepthProfile, Grid3D, PlaneXZ, coarse_grain
from postproc.cg.fields import CGFields, FIELDS

SETTINGS = dict(max_examples=int(os.environ.get("CG_EXAMPLES", 40)), deadline=None, suppress_health_check=list(HealthCheck))
PARTICLE = [f.name for f in FIELDS if f.source == "particle"] + ["boundary_force"]
WIDTHS = st.floats(0.5, 2.0).map(lambda r: r * 2.86e-3)     # w / d_large 0.5..2


def _cg(frame, axes, windows, width, cutoff, **kw):
    P, C, cell = frame
    return CoarseGrainer(width, cutoff, axes=axes, windows=windows, **kw)


def _compute(frame, axes, pts, windows, width, cutoff, **kw):
    P, C, cell = frame
    return _cg(frame, axes, windows, width, cutoff, **kw).compute(P, C, pts, cell=cell)


def local_contact_scale(frame, axes, pts, windows, width, cutoff):
    """S(p) = psi_peak * A * sum |F| (|b1| + |b2|) over the contacts whose segment's reach box
    holds p (minimum image along periodic axes): the size of the contact stress there, the
    scale the line rules' errors are stated on (docs/coarse-graining.md)."""
    P, C, cell = frame
    M = pts.shape[0]
    if C is None or np.size(C["id1"]) == 0:
        return np.zeros(M)
    c = cutoff * width
    N1 = 1.0 / (math.sqrt(2 * math.pi) * width * math.erf(cutoff / math.sqrt(2)))
    A = 1.0
    for a, (lo, hi) in windows.items():
        A /= hi - lo
    pos = dict(zip(P["id"], P["pos"]))
    start = np.array([pos[i] for i in C["id1"]])
    b1, b2 = C["branch1"], C["branch2"]
    mid = start + 0.5 * b1
    half = np.abs(b1) + np.abs(b2)
    T = np.linalg.norm(C["force"], axis=1) * (np.linalg.norm(b1, axis=1) + np.linalg.norm(b2, axis=1))
    near = np.ones((M, mid.shape[0]), bool)
    for k, a in enumerate(axes):
        d = pts[:, k, None] - mid[None, :, a]
        if cell[a] > 0:
            d -= cell[a] * np.round(d / cell[a])
        near &= np.abs(d) <= c + half[None, :, a] + 1e-9
    return (near * T[None]).sum(1) * N1 ** len(axes) * A


def rule_tolerance(rule, cutoff, nd, lw=0.0):
    """Accuracy of a line rule on the local contact scale (docs/coarse-graining.md); lw = the
    longest contact line (|b1| + |b2|) over the kernel width."""
    if rule in ("exact",):
        return 1e-9
    if rule == "split":
        return 1e-5                      # 1e-7 in the cut; ~4e-6 where the window fraction kinks
    # gaussN: the kernel's jump at the cut-off per segment, plus the Gauss-Legendre remainder
    # on [0, 1], (n!)^4 / ((2n + 1) ((2n)!)^3) max|f^(2n)|, with f(s) = a Gaussian of width w
    # along a line of length l: |f^(2n)| <= (l / w)^(2n) max|He_2n| = (l/w)^(2n) (2n-1)!!
    n = int(rule[5:])
    rem = math.factorial(n) ** 4 / ((2 * n + 1) * math.factorial(2 * n) ** 3)
    he = math.prod(range(1, 2 * n, 2))
    return math.exp(-0.5 * cutoff ** 2) + rem * he * lw ** (2 * n)


@given(frame=frames(), ps=point_sets(), width=WIDTHS, cutoff=st.sampled_from([3.0, 4.0]),
       rule=st.sampled_from(["auto", "split", "gauss2", "gauss4", "exact"]),
       kref=st.sampled_from(["view", "local3d", "point"]))
@settings(**SETTINGS)
def test_engines_and_rules_agree_with_the_pair_sum(frame, ps, width, cutoff, rule, kref):
    axes, pts, windows = ps
    with warnings.catch_warnings():
        warnings.simplefilter("error")                # no division warnings either
        fast = _compute(frame, axes, pts, windows, width, cutoff, line_rule=rule, kinetic_reference=kref)
        ref = _compute(frame, axes, pts, windows, width, cutoff, engine="pairs", line_rule="exact",
                       kinetic_reference=kref)
        for f, r in [(fast.fields, ref.fields)] + list(zip(fast.partial, ref.partial)):
            P = frame[0]
            vmax = np.abs(P["vel"]).max(initial=0) + np.abs(np.nan_to_num(r.velocity)).max(initial=0)
            rho = max(np.abs(r.density).max(initial=0), 1e-300)
            # rounding scale of each sum: the size of its summands (kinetic: rho v^2, a difference)
            scale = {"momentum": rho * vmax, "kinetic_stress": rho * vmax ** 2,
                     "momentum_gradient": rho * vmax / width, "density_gradient": rho / width}
            for name in PARTICLE + ["density_gradient", "momentum_gradient"]:
                a, b = getattr(f, name), getattr(r, name)
                assert a.shape == b.shape
                sc = max(scale.get(name, 0.0), np.abs(b).max(initial=0), 1e-300)
                assert np.allclose(a, b, rtol=0, atol=1e-9 * sc), name
            S = local_contact_scale(frame, axes, pts, windows, width, cutoff)
            err = np.abs(f.contact_stress - r.contact_stress).max(axis=(1, 2))
            rl = fast.line_rule
            ratio = float(np.max(err / np.maximum(S, 1e-300)))
            C = frame[1]
            lw = 0.0 if C is None else float(np.max(
                np.linalg.norm(C["branch1"], axis=1) + np.linalg.norm(C["branch2"], axis=1), initial=0.0)) / width
            assert np.all(err <= rule_tolerance(rl, cutoff, len(axes), lw) * S + 1e-12 * S.max() + 1e-300), (rl, ratio)
            empty = f.density == 0
            assert np.all(np.isnan(f.velocity[empty])) and np.all(np.isfinite(f.velocity[~empty]))
            assert np.all(np.isnan(f.temperature[empty]))


def _integrals(frame, axes, width, cutoff, rule):
    """Fields on a uniform grid of the kept axes covering every kernel (h = w/2), windows over
    every kernel (or the periodic cell): returns (fields, partial, cell element)."""
    P, C, cell = frame
    c = cutoff * width
    pos = P["pos"]
    lo = np.array([-c, -c, -c]) + (pos.min(0) if pos.size else 0) - 1e-3
    hi = np.array([c, c, c]) + (pos.max(0) if pos.size else 0) + 1e-3
    for a in (0, 1):
        if cell[a] > 0:
            lo[a], hi[a] = 0.0, cell[a]
    windows = {a: (lo[a], hi[a]) for a in (0, 1, 2) if a not in axes}
    irr = np.array([math.sqrt(2), math.sqrt(3), math.sqrt(5)]) * 1e-5
    axs, dV = [], np.prod([hi[a] - lo[a] for a in windows])
    for a in axes:                       # spacing <= w/2; a whole number of cells if periodic
        n = int(np.ceil((hi[a] - lo[a]) / (width / 2)))
        h = (hi[a] - lo[a]) / n
        axs.append(lo[a] + h * np.arange(n + (0 if cell[a] > 0 else 1)) + irr[a])
        dV *= h
    X = np.meshgrid(*axs, indexing="ij")
    pts = np.column_stack([x.ravel() for x in X])
    cg = CoarseGrainer(width, cutoff, axes=axes, windows=windows, line_rule=rule).compute(P, C, pts, cell=cell)
    return cg, dV


@given(frame=frames(max_beads=25), width=WIDTHS, axes=st.sampled_from([(2,), (0, 2)]),
       rule=st.sampled_from(["split", "gauss2", "exact"]))
@settings(**{**SETTINGS, "max_examples": 20})
def test_mass_integral_and_love_weber(frame, width, axes, rule):
    """int rho dV = total mass (each constituent too), int phi = sum V_i, int p = sum m v,
    int sigma_c dV = sum f (x) (b2 - b1) (walls: -f (x) b1) for particle contacts, int t = the
    walls' force (Weinhart et al. 2012 eq. 29-30; Love 1927): the cut-off at 5w makes the Riemann
    sum the integral to ~1e-6."""
    P, C, cell = frame
    cg, dV = _integrals(frame, axes, width, 5.0, rule)
    f = cg.fields
    m = P["mass"]
    tol = 1e-5
    assert f.density.sum() * dV == pytest.approx(m.sum(), rel=tol, abs=1e-300)
    for s, pf in enumerate(cg.partial):
        assert pf.density.sum() * dV == pytest.approx(m[P["species"] == s].sum(), rel=tol, abs=1e-300)
    assert f.volume_fraction.sum() * dV == pytest.approx((4 / 3 * np.pi * P["radius"] ** 3).sum(), rel=tol, abs=1e-300)
    mom = (m[:, None] * P["vel"]).sum(0)
    assert np.allclose(f.momentum.sum(0) * dV, mom, rtol=0, atol=tol * max(np.abs(mom).max(), 1e-300))
    if C is None or np.size(C["id1"]) == 0:
        assert np.all(f.contact_stress == 0) and np.all(f.boundary_force == 0)
        return
    wall = C["id2"] < 0
    F, b1, b2 = C["force"], C["branch1"], C["branch2"]
    expect = np.einsum("ci,cj->ij", F[~wall], b2[~wall] - b1[~wall]) - np.einsum("ci,cj->ij", F[wall], b1[wall])
    got = f.contact_stress.sum(0) * dV
    assert np.allclose(got, expect, rtol=0, atol=tol * np.abs(expect).max())
    assert np.allclose(f.boundary_force.sum(0) * dV, F[wall].sum(0), rtol=0,
                       atol=tol * max(np.abs(F[wall]).max(initial=0), 1e-300))


# -- bug 1 (issue 14): empty source sets never raise ----------------------------------------------
def _far_grid(z0=0.1):
    x = np.linspace(0, 0.024, 5)
    return x, x[:4], np.linspace(z0, z0 + 0.01, 3)


@pytest.mark.parametrize("contacts", [True, False])
def test_grid_far_from_every_wall_contact(contacts):
    """Grid3D over the upper part of a bed (no wall contact within reach) raised 'zero-size
    array to reduction operation maximum' in separable.grid_sum."""
    P, C, cell = make_frame(60, 1, contacts=contacts)
    x, y, z = _far_grid(0.014)
    g = Grid3D(x, y, z, width=2e-3).compute((P, C))
    ref = coarse_grain(P, C, np.column_stack([a.ravel() for a in np.meshgrid(x, y, z, indexing="ij")]),
                       width=2e-3, engine="pairs", line_rule="exact")
    assert np.allclose(g.fields.density, ref.density, rtol=1e-12, atol=0)
    assert np.all(g.fields.boundary_force == 0)


@pytest.mark.parametrize("view", ["profile", "plane", "grid"])
@pytest.mark.parametrize("case", ["far", "empty frame", "one bead", "no contacts", "absent species"])
def test_empty_source_sets_give_zeros_and_nan_velocity(view, case):
    P, C, cell = make_frame(30, 2)
    x, y, z = _far_grid(0.1 if case == "far" else 0.0)
    if case == "empty frame":
        P, C, cell = make_frame(0, 2)
    elif case == "one bead":
        P, C, cell = make_frame(1, 2)
    elif case == "no contacts":
        C = None
    win = (0.0, 0.024)
    mk = {"profile": lambda: DepthProfile(z, x_window=win, y_window=win),
          "plane": lambda: PlaneXZ(x, z, y_window=win), "grid": lambda: Grid3D(x, y, z)}[view]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        v = mk().compute((P, C))
        f = v.fields
        sel = 5 if case == "absent species" else 0
        part = f if case != "absent species" else CoarseGrainer(axes=v.axes, windows={a: win for a in (0, 1, 2) if a not in v.axes}) \
            .compute(P, C, v.points).select(sel)
    for fl in (f, part):
        empty = fl.density == 0
        assert np.all(np.isnan(fl.velocity[empty])) and np.all(np.isnan(fl.temperature[empty]))
        if case in ("far", "empty frame"):
            assert np.all(empty)
            for name in CGFields.additive():
                a = getattr(fl, name)
                assert a is None or np.all(a == 0), name
    if case == "one bead":
        assert f.density.max() > 0 and np.all(np.isfinite(f.contact_stress))


def test_views_record_what_they_were_computed_from():
    P, C, cell = make_frame(30, 3)
    z = np.linspace(0, 0.02, 5)
    v = DepthProfile(z, width=3e-3, kinetic_reference="point")
    with pytest.raises(RuntimeError, match="DepthProfile: call compute"):
        v.provenance
    with pytest.raises(RuntimeError, match="CoarseGrainer: call compute"):
        CoarseGrainer().fields
    pv = v.compute_series([(P, C), (P, C)]).provenance
    assert pv["width_m"] == 3e-3 and pv["kinetic_reference"] == "point" and pv["line_rule"] == "split"
    assert pv["n_frames"] == 2 and set(pv["windows"]) == {"x", "y"} and pv["axes"] == "z"


@given(frame=frames(), ps=point_sets(), wr=st.floats(0.5, 0.7))
@settings(**SETTINGS)
def test_gauss2_stays_within_its_quadrature_bound_on_narrow_kernels(frame, ps, wr):
    # the regime where the cut-off jump alone (exp(-8) at cut-off 4) is not the bound: kernels
    # narrower than the contact lines (w/d 0.5-0.7); a targeted search found errors 7.8x that
    # jump and 0.6x the Gauss-Legendre remainder that rule_tolerance adds
    axes, pts, windows = ps
    width, cutoff = wr * 2.86e-3, 4.0
    C = frame[1]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fast = _compute(frame, axes, pts, windows, width, cutoff, line_rule="gauss2", kinetic_reference="view")
        ref = _compute(frame, axes, pts, windows, width, cutoff, engine="pairs", line_rule="exact",
                       kinetic_reference="view")
    S = local_contact_scale(frame, axes, pts, windows, width, cutoff)
    lw = 0.0 if C is None else float(np.max(
        np.linalg.norm(C["branch1"], axis=1) + np.linalg.norm(C["branch2"], axis=1), initial=0.0)) / width
    err = np.abs(fast.fields.contact_stress - ref.fields.contact_stress).max(axis=(1, 2))
    assert np.all(err <= rule_tolerance("gauss2", cutoff, len(axes), lw) * S + 1e-12 * S.max(initial=0) + 1e-300)
