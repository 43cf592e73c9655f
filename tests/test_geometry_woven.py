"""The woven wire-mesh deck (screen.surface = "woven", screenlib.geometry.woven_mesh): its apertures
are the plate's holes, its wires touch at the crossings without overlapping, its top is the
plate's top plane, its seats and triangle counts; pure geometry (no engine)."""
import math

import numpy as np
import pytest

from screenlib import config as C
from screenlib import geometry as g
from screenlib import scene_spec

A, D = 3.5e-3, 1e-3
P = A + D


def _cell(sides=8, segments=6, n=4):
    L = n * P
    return L, g.woven_mesh(L, L, A, D, sides, segments, True, True)


@pytest.mark.parametrize("L,W,px,py", [(4 * P, 4 * P, True, True), (0.03, 0.02, False, False),
                                       (0.09, 6 * P, False, True)])
def test_the_weave_opens_exactly_the_plates_holes(L, W, px, py):
    t = g.woven_mesh(L, W, A, D, 8, 6, px, py)
    holes = g.hole_rectangles(L, W, A, D, px, py)
    assert g.check_weave(t, holes, L, W, A, D, px, py, samples=10) == pytest.approx((3.5 / 4.5) ** 2, rel=1e-12)
    assert t[:, :, 2].max() == pytest.approx(0.0, abs=1e-12)        # the top of the weave: the plate's top
    assert t[:, :, 2].min() == pytest.approx(-2 * D, abs=1e-12)     # two wires deep
    assert len(t) == g.woven_triangle_count(L, W, A, D, 8, 6, px, py)


def test_check_weave_fails_on_a_shifted_or_thick_weave():
    L, t = _cell()
    holes = g.hole_rectangles(L, L, A, D, True, True)
    with pytest.raises(AssertionError):
        g.check_weave(t + np.array([0.0, 3e-4, 0.0]), holes, L, L, A, D, True, True, samples=8)
    wide = t.copy()
    wide[:, :, 1] = 1.1 * (wide[:, :, 1] - L / 2) + L / 2           # wires spread across: over the holes
    with pytest.raises(AssertionError):
        g.check_weave(wide, holes, L, L, A, D, True, True, samples=8)


def _centre_line(w, n=1201, ext=4 * P):
    axis, pos, sign, s0 = w
    s = np.linspace(0, ext, n)
    z, _ = g.crimp_centre(s, s0, P, D, sign)
    return np.c_[s, np.full_like(s, pos), z] if axis == 0 else np.c_[np.full_like(s, pos), s, z]


def test_wires_touch_at_every_crossing_and_never_overlap():
    wires = g.weave_wires(4 * P, 4 * P, A, D, True, True)
    warps = [w for w in wires if w[0] == 0]
    wefts = [w for w in wires if w[0] == 1]
    assert len(warps) == len(wefts) == 4
    for wa in warps:
        ca = _centre_line(wa)
        for wb in wefts:
            cb = _centre_line(wb)
            near = cb[np.abs(cb[:, 1] - wa[1]) < 0.6 * P]
            d = np.min(np.linalg.norm(ca[:, None, :] - near[None, :, :], axis=2))
            assert d == pytest.approx(D, abs=2e-6)         # centre lines one wire diameter apart
            # at the crossing one is over, the other under
            za = ca[np.argmin(np.abs(ca[:, 0] - wb[1])), 2]
            zb = cb[np.argmin(np.abs(cb[:, 1] - wa[1])), 2]
            assert {round(za / D, 3), round(zb / D, 3)} == {-0.5, -1.5}


def test_periodic_axes_must_be_whole_weave_periods():
    with pytest.raises(ValueError, match="odd number of pitches"):
        g.weave_wire_positions(5 * P, A, D, True)
    assert g.weave_period_extent(0.0225, A, D) == pytest.approx(0.027)      # 2.5 periods -> 3
    cfg = C.from_flat({"surface": "woven"})
    L, W, px, py = g.plate_extent(cfg)
    assert (W, px, py) == (pytest.approx(0.027), False, True)
    assert g.plate_extent(C.from_flat({"surface": "boxes"}))[1] == pytest.approx(0.0225)


def test_point_triangle_distance_matches_a_dense_sampling():
    rng = np.random.default_rng(3)
    tris = rng.normal(size=(20, 3, 3))
    u, v = np.meshgrid(np.linspace(0, 1, 301), np.linspace(0, 1, 301))
    keep = (u + v) <= 1
    u, v = u[keep], v[keep]
    for p in rng.normal(size=(5, 3)) * 2:
        d = g.point_triangle_distance(p, tris)
        for t, dk in zip(tris, d):
            q = t[0] + u[:, None] * (t[1] - t[0]) + v[:, None] * (t[2] - t[0])
            brute = np.min(np.linalg.norm(q - p, axis=1))
            assert dk <= brute + 1e-12 and dk == pytest.approx(brute, abs=5e-3 * np.ptp(t))


def test_tube_faces_point_outward_and_touch_the_round_wire():
    _, t = _cell(8, 6, n=2)
    wires = g.weave_wires(2 * P, 2 * P, A, D, True, True)
    lines = np.concatenate([_centre_line(w, 801, 2 * P) for w in wires])
    c = t.mean(axis=1)
    nrm = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    k = np.argmin(np.linalg.norm(c[:, None, :] - lines[None, :, :], axis=2), axis=1)
    assert np.all(np.einsum("ij,ij->i", nrm, c - lines[k]) > 0)
    # the circumscribed polygon: no triangle centroid inside the round wire by more than the
    # chord sag of a segment at the crest, h^2 / (8 rho) with rho = p^2 / (pi^2 d / 2) the crimp's
    # radius of curvature, none outside by more than the vertex overshoot r (1 / cos(pi / 8) - 1)
    d = np.linalg.norm(c - lines[k], axis=1)
    sag = (P / 6) ** 2 / (8 * P ** 2 / (math.pi ** 2 * D / 2))
    assert d.min() >= 0.5 * D - sag and d.max() <= 0.5 * D / math.cos(math.pi / 8) + 1e-6


def test_seat_of_a_large_bead_is_deeper_than_in_the_plate():
    R = 2.5e-3
    z = g.weave_seat(R, A, D, tol=1e-9)
    # at that height the bead touches the four wires round the aperture (all at R + d/2)
    L = 4 * P
    xs = g.weave_wire_positions(L, A, D, True)
    c = np.array([xs[1] + 0.5 * P, xs[1] + 0.5 * P, z])
    wires = [w for w in g.weave_wires(L, L, A, D, True, True) if abs(w[1] - c[1 - w[0]]) < P]
    dist = [g.wire_distance(c, *w, P, D) for w in wires]
    assert len(wires) == 4 and np.allclose(dist, R + 0.5 * D, atol=2e-8)
    plate = g.plate_seat(R, A)
    assert plate == pytest.approx(math.sqrt(2.5 ** 2 - 1.75 ** 2) * 1e-3)
    assert z < plate - 0.5e-3                          # more than 0.5 mm deeper than in the plate
    _, t = _cell(8, 6)
    assert g.weave_seat(R, A, D, t, tol=1e-8) == pytest.approx(z, abs=2e-5)   # the facets: within 20 um


def test_woven_scene_layout_and_the_full_screen_refusal():
    cfg = C.from_flat({"surface": "woven", "strip_length_m": 0.09})
    lay = scene_spec.layout(cfg)
    tris, n_deck = scene_spec.screen_triangles(cfg, lay)
    deck = tris[:n_deck]
    assert deck[:, :, 2].min() - lay.oz > -lay.below_depth     # removal depth below the weave's bottom
    assert deck[:, :, 2].max() == pytest.approx(lay.oz)
    assert n_deck == g.woven_triangle_count(0.09, 0.027, A, D, 8, 6, False, True)
    with pytest.raises(C.ConfigError, match="triangles") as e:
        C.from_flat({"surface": "woven", "kind": "full"})
    assert "\n" not in str(e.value) and "1321600" in str(e.value)
    for bad in ({"weave_sides": 6}, {"weave_segments": 1}, {"bar_m": 5e-3, "aperture_m": 3.5e-3}):
        with pytest.raises(C.ConfigError):
            C.from_flat({"surface": "woven", **bad})


def test_a_run_from_before_the_woven_deck_still_resumes():
    """A checkpoint's configuration without the weave's keys (runs before them) matches today's."""
    import json
    new = json.loads(C.RunConfig().to_json())
    old = json.loads(C.RunConfig().to_json())
    del old["screen"]["weave_sides"], old["screen"]["weave_segments"]
    assert scene_spec.config_difference(old, new) is None
    old["screen"]["weave_sides"] = 16
    assert scene_spec.config_difference(old, new) == "screen.weave_sides"


def test_round_wires_follow_the_crimped_centre_lines_at_the_ring_stations():
    # screen.weave_wires = "cylinders": one polyline per wire of weave_wires, nodes on
    # crimp_centre at woven_mesh's ring stations, so the tubes and the cylinders share centre lines
    L, W = 10 * P, 6 * P
    lines = g.weave_polylines(L, W, A, D, 6, False, True)
    wires = g.weave_wires(L, W, A, D, False, True)
    assert len(lines) == len(wires)
    for line, (axis, pos, sign, s0) in zip(lines, wires):
        s = line[:, axis]
        assert np.all(np.diff(s) > 0) and s[0] == 0.0 and s[-1] == pytest.approx(L if axis == 0 else W)
        assert np.allclose(line[:, 1 - axis], pos)
        assert np.allclose(line[:, 2], g.crimp_centre(s, s0, P, D, sign)[0])
        # a crossing every pitch, 6 segments a pitch: the top of an over-wire is a node at z = -d/2
        k = np.round((s - s0) / (P / 6), 9)
        assert np.all(k[1:-1] == np.round(k[1:-1]))
    tri_nodes = sum(len(x) - 1 for x in lines)
    assert 2 * 8 * tri_nodes == g.woven_triangle_count(L, W, A, D, 8, 6, False, True)
    assert max(x[:, 2].max() for x in lines) == pytest.approx(-0.5 * D)   # the crests at z = 0


def test_round_wires_config_one_line_refusals():
    full = {"surface": "woven", "weave_wires": "cylinders", "method": "frame", "kind": "full"}
    cfg = C.from_flat(full)
    assert cfg.screen.weave_wires == "cylinders"        # and the full screen is not refused:
    assert C.RunConfig().screen.weave_wires == "facets"  # no triangles (WOVEN_MAX_TRIANGLES)
    for bad, word in (({"surface": "boxes"}, "screen.surface"), ({"engine": "liggghts"}, "liggghts"),
                      ({"method": "moving"}, "vibration.method"), ({"kind": "strip"}, "periodic"),
                      ({"weave_wires": "tubes"}, "one of facets, cylinders")):
        with pytest.raises(C.ConfigError) as ei:
            C.from_flat({**full, **bad})
        msg = str(ei.value)
        assert "screen.weave_wires" in msg and word in msg and "\n" not in msg
