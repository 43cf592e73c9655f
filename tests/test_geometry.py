"""screenlib.geometry: pure numpy, exact plate area, no triangle over a hole, walls, helpers."""
import math

import numpy as np
import pytest

from screenlib import geometry as g


def _point_in_triangles(tris, p):
    """True if point p (x, y) is inside any triangle (z = 0)."""
    a, b, c = tris[:, 0, :2], tris[:, 1, :2], tris[:, 2, :2]

    def cross(u, v, w):
        return (v[:, 0] - u[:, 0]) * (w[1] - u[:, 1]) - (v[:, 1] - u[:, 1]) * (w[0] - u[:, 0])
    d1, d2, d3 = cross(a, b, p), cross(b, c, p), cross(c, a, p)
    neg = (d1 < 0) | (d2 < 0) | (d3 < 0)
    pos = (d1 > 0) | (d2 > 0) | (d3 > 0)
    return bool(np.any(~(neg & pos)))


@pytest.mark.parametrize("L,W,a,b,px,py", [
    (0.450, 0.308, 3.5e-3, 1e-3, False, False),     # thesis screen
    (0.100, 0.0225, 3.5e-3, 1e-3, False, True),     # strip, periodic across
    (0.045, 0.0225, 3.5e-3, 1e-3, True, True),      # fully periodic strip
    (0.0301, 0.0177, 2.0e-3, 0.7e-3, False, False),
])
def test_plate_area_exact(L, W, a, b, px, py):
    tris = g.perforated_plate(L, W, a, b, px, py)
    holes = g.hole_rectangles(L, W, a, b, px, py)
    assert tris.shape[1:] == (3, 3)
    assert np.all(tris[:, :, 2] == 0)
    area = g.triangle_areas(tris).sum()
    assert area == pytest.approx(L * W - len(holes) * a * a, rel=1e-12)
    assert g.check_plate(tris, holes, L, W)
    assert tris[:, :, 0].min() >= -1e-15 and tris[:, :, 0].max() <= L + 1e-12
    assert tris[:, :, 1].min() >= -1e-15 and tris[:, :, 1].max() <= W + 1e-12


def test_thesis_plate_counts():
    holes = g.hole_rectangles(0.450, 0.308, 3.5e-3, 1e-3)
    bx, hx = g.hole_layout(0.450, 3.5e-3, 1e-3)
    by, hy = g.hole_layout(0.308, 3.5e-3, 1e-3)
    assert (len(hx), len(hy)) == (99, 68)
    assert len(holes) == 99 * 68
    # holes are exactly aperture wide, internal bars exactly bar wide, edges at least one bar
    assert np.allclose([h1 - h0 for h0, h1 in hx], 3.5e-3)
    assert np.allclose([b1 - b0 for b0, b1 in bx[1:-1]], 1e-3)
    assert bx[0][1] - bx[0][0] >= 1e-3 - 1e-15 and bx[-1][1] - bx[-1][0] >= 1e-3 - 1e-15
    assert bx[0][1] - bx[0][0] == pytest.approx(bx[-1][1] - bx[-1][0])


def test_no_triangle_covers_a_hole():
    L, W, a, b = 0.03, 0.02, 3.5e-3, 1e-3
    tris = g.perforated_plate(L, W, a, b)
    rng = np.random.default_rng(0)
    for h in g.hole_rectangles(L, W, a, b):
        for p in rng.random((20, 2)):
            q = (h[0] + (0.001 + 0.998 * p[0]) * (h[2] - h[0]), h[1] + (0.001 + 0.998 * p[1]) * (h[3] - h[1]))
            assert not _point_in_triangles(tris, q)
    # and every bar point is covered
    bx, hx = g.hole_layout(L, a, b)
    for x in (0.5 * (b0 + b1) for b0, b1 in bx):
        assert _point_in_triangles(tris, (x, W / 2 + 1e-5))


def test_periodic_tiles():
    a, b = 3.5e-3, 1e-3
    bars, holes = g.hole_layout(5 * (a + b), a, b, periodic=True)
    assert len(holes) == 5 and bars[0] == (0.0, b)
    with pytest.raises(ValueError):
        g.hole_layout(0.0226, a, b, periodic=True)
    assert g.periodic_extent(0.0226, a, b) == pytest.approx(5 * (a + b))


def test_small_triangles():
    tris = g.perforated_plate(0.45, 0.05, 3.5e-3, 1e-3)
    ext = tris.max(axis=1) - tris.min(axis=1)
    assert ext[:, :2].max() <= 2 * 4.5e-3


def test_walls_split():
    w = g.wall_rectangle((0, 0, 0), (0.1, 0, 0), (0, 0, 0.04), max_piece=0.01)
    assert w.shape == (2 * 10 * 4, 3, 3)
    assert g.triangle_areas(w).sum() == pytest.approx(0.1 * 0.04)
    assert (w.max(axis=1) - w.min(axis=1)).max() <= 0.01 + 1e-12
    s = g.side_walls(0.45, 0.3, 0.04, 0.02)
    assert set(np.unique(s[:, :, 1])) == {0.0, 0.3}
    bw = g.back_wall(0.0225, 0.04, 0.01)
    assert np.all(bw[:, :, 0] == 0) and g.triangle_areas(bw).sum() == pytest.approx(0.0225 * 0.04)


def test_gravity_and_directions():
    gv = g.gravity_vector(25.0)
    assert np.linalg.norm(gv) == pytest.approx(9.81)
    assert gv[0] > 0 and gv[2] < 0
    assert math.degrees(math.atan2(gv[0], -gv[2])) == pytest.approx(25.0)
    up = g.vibration_direction("vertical", 25.0)
    assert np.dot(up, gv) == pytest.approx(-9.81)
    assert np.allclose(g.vibration_direction("normal", 25.0), (0, 0, 1))
    assert np.allclose(g.vibration_direction("throw", 25.0, 115.0), up)
    with pytest.raises(ValueError):
        g.vibration_direction("sideways", 25.0)
    d, v = g.screen_motion(1 / 16.0, 1e-3, 4.0, (0, 0, 1))    # quarter period: max
    assert np.allclose(d, (0, 0, 1e-3)) and np.allclose(v, 0, atol=1e-15)


def test_feed_split():
    assert g.number_fraction_small(0.5, 1.5e-3, 2.5e-3) == pytest.approx(0.8224, abs=1e-4)
    vol = [0.0, 0.0]
    vs, vl = (1.5e-3) ** 3, (2.5e-3) ** 3
    for _ in range(2000):
        s = g.next_species(vol, 0.5)
        vol[s] += vs if s == 0 else vl
    assert vol[0] / sum(vol) == pytest.approx(0.5, abs=0.01)


def test_place_spheres_no_overlap_periodic():
    rng = np.random.default_rng(3)
    r = np.where(rng.random(80) < 0.8, 1.5e-3, 2.5e-3)
    period = (0, 0.0225, 0)
    pos, ok = g.place_spheres(rng, r, (0, 0, 0), (0.03, 0.0225, 0.02), period=period)
    rr = r[ok]
    assert ok.sum() > 60
    d = np.linalg.norm(g.min_image(pos[:, None] - pos[None], period), axis=2)
    np.fill_diagonal(d, np.inf)
    assert np.all(d >= (rr[:, None] + rr[None]) * (1 - 1e-9))


def test_place_spheres_no_overlap_with_a_bed_below():
    # the feeder's case: a box over a bed whose top reaches into it; the pre-filter of the
    # others by the box must never let a new sphere overlap one of them
    rng = np.random.default_rng(5)
    bed_r = np.where(rng.random(600) < 0.8, 1.5e-3, 2.5e-3)
    bed = rng.random((600, 3)) * (0.06, 0.05, 0.012)
    r = np.where(rng.random(60) < 0.8, 1.5e-3, 2.5e-3)
    lo, hi = (0.0, 0.0, 0.008), (0.03, 0.05, 0.02)
    pos, ok = g.place_spheres(rng, r, lo, hi, bed, bed_r)
    assert ok.sum() > 30
    rr = r[ok]
    d = np.linalg.norm(pos[:, None] - bed[None], axis=2)
    assert np.all(d >= (rr[:, None] + bed_r[None]) * (1 - 1e-9))
    d = np.linalg.norm(pos[:, None] - pos[None], axis=2)
    np.fill_diagonal(d, np.inf)
    assert np.all(d >= (rr[:, None] + rr[None]) * (1 - 1e-9))
    assert np.all(pos >= np.array(lo) + rr[:, None] - 1e-12) and np.all(pos <= np.array(hi) - rr[:, None] + 1e-12)


# ---------------------------------------------------------------- the plate as boxes
@pytest.mark.parametrize("L,W,a,b,px,py,mx,my", [
    (0.450, 0.308, 3.5e-3, 1e-3, False, False, math.inf, math.inf),   # thesis screen, one box per row
    (0.100, 0.0225, 3.5e-3, 1e-3, False, True, 0.06, 0.009),          # open strip: rows cut once
    (0.045, 0.0225, 3.5e-3, 1e-3, True, True, 0.018, 0.009),          # fully periodic: rows are rings
    (0.0315, 0.0225, 3.5e-3, 1e-3, True, True, 0.004, 0.009),         # cap below one pitch
    (0.0301, 0.0177, 2.0e-3, 0.7e-3, False, False, 0.01, 0.004),
])
def test_plate_boxes_exact(L, W, a, b, px, py, mx, my):
    rects = g.plate_box_rects(L, W, a, b, px, py, mx, my)
    holes = g.hole_rectangles(L, W, a, b, px, py)
    assert g.check_boxes(rects, holes, L, W, px, mx, my)
    ext = rects[:, 2:] - rects[:, :2]
    assert ext[:, 0].max() <= mx * (1 + 1e-9) and ext[:, 1].max() <= my * (1 + 1e-9)
    # far fewer bodies and internal edges than the triangles
    tris = g.perforated_plate(L, W, a, b, px, py)
    seams = g.seam_length(rects, L if px else 0.0, W if py else 0.0)
    edges = g.facet_edge_length(L, W, a, b, px, py)
    assert 0 < seams
    if mx >= a + b:              # (a cap below one pitch cuts the rows into many short pieces)
        assert len(rects) < 0.45 * len(tris)
        assert seams < 0.3 * edges
    # boxes: top face at z = 0, given thickness, same footprint as the rectangles
    c, h = g.plate_boxes(L, W, a, b, 0.8e-3, px, py, mx, my)
    assert np.allclose(c[:, 2] + h[:, 2], 0.0) and np.allclose(h[:, 2], 0.4e-3)
    assert np.allclose(np.c_[c[:, :2] - h[:, :2], c[:, :2] + h[:, :2]], rects)


def test_plate_boxes_thesis_layout():
    """Full-length bar rows plus one piece between each pair of holes: 2 mm of seam per pitch
    cell (the two ends of the piece) instead of 11.25 mm of triangle edges."""
    L, W, a, b = 0.450, 0.308, 3.5e-3, 1e-3
    rects = g.plate_box_rects(L, W, a, b)
    by, hy = g.hole_layout(W, a, b)
    bx, hx = g.hole_layout(L, a, b)
    assert len(rects) == len(by) + len(bx) * len(hy)
    rows = rects[np.isclose(rects[:, 2] - rects[:, 0], L)]
    assert len(rows) == len(by)
    n_cells = len(hx) * len(hy)
    assert g.seam_length(rects) / n_cells == pytest.approx(2 * b, rel=0.05)


def test_periodic_rows_wrap_and_tile_the_ring():
    a, b = 3.5e-3, 1e-3
    L, W = 10 * (a + b), 5 * (a + b)
    rects = g.plate_box_rects(L, W, a, b, True, True, 0.4 * L, 0.4 * W)
    rows = rects[np.isclose(rects[:, 3] - rects[:, 1], b) & (rects[:, 2] - rects[:, 0] > 2 * b)]
    for y0 in np.unique(rows[:, 1]):
        r = rows[rows[:, 1] == y0]
        assert (r[:, 2] - r[:, 0]).sum() == pytest.approx(L)         # the ring is covered once
        assert r[:, 2].max() > L                                     # one piece wraps past x = L
        assert len(r) >= 3                                           # each < half the period
        mids = {round(x, 9) for x in (r[:, 0] % L)}                  # cuts at mid-hole positions
        _, hx = g.hole_layout(L, a, b, periodic=True)
        assert mids <= {round(0.5 * (h0 + h1), 9) for h0, h1 in hx}


def test_check_boxes_catches_errors():
    L, W, a, b = 0.0225, 0.0225, 3.5e-3, 1e-3
    rects = g.plate_box_rects(L, W, a, b)
    holes = g.hole_rectangles(L, W, a, b)
    assert g.check_boxes(rects, holes, L, W)
    with pytest.raises(AssertionError):                  # a piece missing
        g.check_boxes(rects[1:], holes, L, W)
    over = rects.copy()                                  # one piece moved over a hole
    h = holes[3]
    k = int(np.argmin(over[:, 2] - over[:, 0]))
    wx, wy = over[k, 2] - over[k, 0], over[k, 3] - over[k, 1]
    over[k] = (h[0], h[1], h[0] + wx, h[1] + wy)
    with pytest.raises(AssertionError):
        g.check_boxes(over, holes, L, W)
    with pytest.raises(AssertionError):                  # two overlapping halves of a row
        cut = rects.copy()
        cut[0, 2] = 0.6 * L
        g.check_boxes(np.vstack([cut, (0.4 * L, cut[0, 1], L, cut[0, 3])]), holes, L, W)
    with pytest.raises(AssertionError):                  # the size cap
        g.check_boxes(rects, holes, L, W, max_x=0.01)


def test_box_wall_pieces():
    c, h = g.box_wall((-1e-3, 0, 0), (0, 0.0225, 0.04), (math.inf, 0.009, 0.05))
    assert len(c) == 3 and np.all(2 * h[:, 1] <= 0.009 + 1e-12)
    assert np.sum(8 * h.prod(axis=1)) == pytest.approx(1e-3 * 0.0225 * 0.04)
    assert np.allclose(c[:, 0] + h[:, 0], 0.0)                       # inner face at x = 0


# ---------------------------------------------------------------- the plate as a grid of long boxes
@pytest.mark.parametrize("L,W,a,b,px,py,mx,my", [
    (0.450, 0.308, 3.5e-3, 1e-3, False, False, math.inf, math.inf),   # thesis screen
    (0.100, 0.0225, 3.5e-3, 1e-3, False, True, 0.06, 0.009),          # open strip
    (0.045, 0.0225, 3.5e-3, 1e-3, True, True, 0.018, 0.009),          # fully periodic
    (0.0301, 0.0177, 2.0e-3, 0.7e-3, False, False, 0.01, 0.004),
])
def test_grid_plate_exact(L, W, a, b, px, py, mx, my):
    rows, cross = g.plate_grid_rects(L, W, a, b, px, py, mx, my)
    holes = g.hole_rectangles(L, W, a, b, px, py)
    assert g.check_grid(rows, cross, holes, L, W, px, py)
    for r in (rows, cross):
        ext = r[:, 2:] - r[:, :2]
        assert ext[:, 0].max() <= mx * (1 + 1e-9) and ext[:, 1].max() <= my * (1 + 1e-9)
    # a cross bar is cut only inside a row band (the cut lies under a row's top)
    by, _ = g.hole_layout(W, a, b, py)
    for y in np.r_[cross[:, 1], cross[:, 3]]:
        yw = y - W * math.floor(y / W + 1e-12) if py else y
        on_edge = (not py) and (abs(yw) < 1e-12 or abs(yw - W) < 1e-12)
        assert on_edge or any(y0 - 1e-12 <= yw <= y1 + 1e-12 for y0, y1 in by), y
    # far fewer bodies than the disjoint pieces
    if mx >= L and my >= W:
        assert len(rows) + len(cross) < 0.05 * len(g.plate_box_rects(L, W, a, b, px, py))
    # boxes: rows' top at z = 0, cross bars' top at -step, the same bottom
    step = 0.1 * b
    c, h = g.plate_grid_boxes(L, W, a, b, b, step, px, py, mx, my)
    n = len(rows)
    assert np.allclose(c[:n, 2] + h[:n, 2], 0.0) and np.allclose(c[n:, 2] + h[n:, 2], -step)
    assert np.allclose(c[:, 2] - h[:, 2], -b)
    assert np.allclose(np.c_[c[:, :2] - h[:, :2], c[:, :2] + h[:, :2]], np.r_[rows, cross])


def test_grid_thesis_counts_and_checker_can_fail():
    L, W, a, b = 0.450, 0.308, 3.5e-3, 1e-3
    rows, cross = g.plate_grid_rects(L, W, a, b)
    bx, hx = g.hole_layout(L, a, b)
    by, hy = g.hole_layout(W, a, b)
    assert (len(rows), len(cross)) == (len(by), len(bx)) == (69, 100)
    holes = g.hole_rectangles(L, W, a, b)
    with pytest.raises(AssertionError):            # one cross bar missing: the area is short
        g.check_grid(rows, cross[1:], holes, L, W)
    wide = cross.copy()
    wide[5, 2] += 0.5 * a                          # a cross bar reaching into the holes
    with pytest.raises(AssertionError):
        g.check_grid(rows, wide, holes, L, W)


@pytest.mark.parametrize("step", [0.0, -1e-4, 1e-3, 2e-3])
def test_grid_step_must_lie_inside_the_plate(step):
    with pytest.raises(ValueError, match="grid step"):
        g.plate_grid_boxes(0.05, 0.05, 3.5e-3, 1e-3, 1e-3, step)


@pytest.mark.parametrize("n_others", [0, 40, 400])
def test_place_spheres_takes_the_first_free_candidate(n_others):
    # the candidates are tested a few at a time; the result must be the plain rule: per sphere,
    # the first of its `tries` random candidates that overlaps nothing placed so far
    lo, hi, tries = np.array([0.0, 0.0, 0.0]), np.array([0.03, 0.05, 0.012]), 60
    rng = np.random.default_rng(3)
    others = lo + rng.random((n_others, 3)) * (hi - lo)
    orad = np.full(n_others, 2e-3)
    radii = np.where(rng.random(120) < 0.7, 1.5e-3, 2.5e-3)
    pos, ok = g.place_spheres(np.random.default_rng(9), radii, lo, hi, others, orad, tries=tries)
    ref_rng, op, orr, ref = np.random.default_rng(9), others.copy(), orad.copy(), []
    for r in radii:
        a, b = lo + r, hi - r
        c = a + ref_rng.random((tries, 3)) * (b - a)
        free = [k for k in range(tries)
                if np.all(np.sum((op - c[k]) ** 2, axis=1) > ((orr + r) * 1.0001) ** 2)]
        if free:
            ref.append(c[free[0]])
            op, orr = np.vstack([op, c[free[0]]]), np.append(orr, r)
    assert ok.sum() == len(ref) and 0 < len(ref) < len(radii) + 1
    assert np.array_equal(pos, np.array(ref).reshape(-1, 3))
