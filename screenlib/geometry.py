"""Screen geometry as plain triangles (pure numpy: no YADE here, testable in either Python).

Frame: the plate lies in the xy plane at z = 0, x runs down the slope (feed end at x = 0,
discharge end at x = length), y across the width, z along the plate normal into the bed.
The inclination is applied to gravity instead of the plate (tight bounding boxes, an
axis-aligned periodic cell); see ``gravity_vector``.

A perforated plate is a grid of square holes (side ``aperture``) separated by bars (width
``bar``).  The solid part is cut into rectangles and each rectangle into two triangles, so
the triangle area equals the plate area minus the holes exactly, and no triangle covers a
hole (``check_plate`` verifies both).  For a plate of YADE ``Box`` bodies the solid part is
instead cut into as few rectangles as possible (full-length bar rows plus the pieces between
holes, ``plate_box_rects``; ``check_boxes`` verifies the same exactness), which removes the
triangles' diagonals: fewer internal edges where a sphere touches two bodies at once.
"""
from __future__ import annotations

import math

import numpy as np


# ---------------------------------------------------------------- 1-D layout of bars/holes
def hole_layout(extent, aperture, bar, periodic=False):
    """Positions of bars and holes along one axis of the plate.

    Returns (bars, holes): lists of (start, end) intervals.  Non-periodic: n holes with
    n = floor((extent - bar) / pitch) and the leftover length split evenly between the two
    edge bars (each at least one bar wide).  Periodic: extent must be a whole number of
    pitches (within 1e-9 relative); every pitch is [bar][hole], bars[k] precedes holes[k].
    """
    pitch = aperture + bar
    if aperture <= 0 or bar <= 0 or extent <= 0:
        raise ValueError("extent, aperture and bar must be > 0")
    if periodic:
        n = int(round(extent / pitch))
        if n < 1 or abs(n * pitch - extent) > 1e-9 * max(extent, 1.0):
            raise ValueError("periodic extent %g is not a whole number of pitches %g" % (extent, pitch))
        bars = [(k * pitch, k * pitch + bar) for k in range(n)]
        holes = [(k * pitch + bar, (k + 1) * pitch) for k in range(n)]
        return bars, holes
    n = int(math.floor((extent - bar) / pitch + 1e-12))
    if n < 1:
        raise ValueError("extent %g too small for one hole of %g between bars of %g" % (extent, aperture, bar))
    edge = bar + (extent - bar - n * pitch) / 2.0      # each edge bar
    bars, holes = [], []
    x = 0.0
    for k in range(n):
        w = edge if k == 0 else bar
        bars.append((x, x + w))
        holes.append((x + w, x + w + aperture))
        x += w + aperture
    bars.append((x, extent))                           # closing edge bar
    return bars, holes


def periodic_extent(extent, aperture, bar):
    """The nearest whole number of pitches (>= 1) to `extent`: the period actually used."""
    pitch = aperture + bar
    return max(1, int(round(extent / pitch))) * pitch


def plate_extent(cfg):
    """(length, width, periodic_x, periodic_y) [m] of the plate a RunConfig builds: the whole
    screen (scene.kind = "full"), or the strip, whose periodic lengths are rounded to whole
    pitches (whole weave periods of two pitches for screen.surface = "woven").  The scene (screenlib.scene.layout) and postproc (a run's stored configuration)
    both read the layout through this function."""
    s, sc = cfg.screen, cfg.scene
    if sc.kind == "full":
        return s.length_m, s.width_m, False, False
    a, b = s.aperture_m, s.bar_m
    # a woven deck repeats every two pitches (weave_period_extent): 22.5 mm -> 27 mm
    per = weave_period_extent if getattr(s, "surface", "") == "woven" else periodic_extent
    W = per(sc.strip_width_m, a, b)
    L = sc.strip_length_m if sc.strip_length_m > 0 else s.length_m
    px = bool(sc.periodic_flow)
    if px:
        L = per(L, a, b)
    return L, W, px, True


def _rect_triangles(x0, y0, x1, y1, z=0.0):
    a, b, c, d = (x0, y0, z), (x1, y0, z), (x1, y1, z), (x0, y1, z)
    return [(a, b, c), (a, c, d)]


def plate_rectangles(length, width, aperture, bar, periodic_x=False, periodic_y=False):
    """The solid part of the plate as disjoint rectangles (x0, y0, x1, y1), array (n, 4).

    Per pitch cell: the bar below the hole row (bar-row x full pitch) and the bar left of the
    hole (bar x hole); non-periodic directions get a closing edge bar.  Rectangles are at most
    one pitch (plus an edge bar) long, so facet bounding boxes stay small.
    """
    bx, hx = hole_layout(length, aperture, bar, periodic_x)
    by, hy = hole_layout(width, aperture, bar, periodic_y)
    nx, ny = len(hx), len(hy)
    rects = []
    for i in range(nx):
        xa, xb = bx[i][0], hx[i][1]          # bar + hole along x
        for j in range(ny):
            ya, yb = by[j][0], hy[j][1]
            rects.append((xa, ya, xb, by[j][1]))            # bar row under the hole
            rects.append((xa, hy[j][0], bx[i][1], yb))      # bar column left of the hole
        if not periodic_y:
            rects.append((xa, by[ny][0], xb, by[ny][1]))    # closing bar at the far y edge
    if not periodic_x:
        for j in range(ny):
            rects.append((bx[nx][0], by[j][0], bx[nx][1], hy[j][1]))
        if not periodic_y:
            rects.append((bx[nx][0], by[ny][0], bx[nx][1], by[ny][1]))
    return np.array(rects, float)


def hole_rectangles(length, width, aperture, bar, periodic_x=False, periodic_y=False):
    """The holes as rectangles (x0, y0, x1, y1), array (nx * ny, 4)."""
    _, hx = hole_layout(length, aperture, bar, periodic_x)
    _, hy = hole_layout(width, aperture, bar, periodic_y)
    return np.array([(a, c, b, d) for (a, b) in hx for (c, d) in hy], float)


def perforated_plate(length, width, aperture, bar, periodic_x=False, periodic_y=False):
    """Triangles (n, 3, 3) of a perforated plate in its own frame (x along the length, y across,
    z = 0) with a regular grid of square holes of side `aperture` between bars of width `bar`.

    Exact by construction: total triangle area = length * width - n_holes * aperture**2, and
    no triangle overlaps a hole.  periodic_x / periodic_y: the pattern tiles with period
    aperture + bar along that axis (no edge bars; the extent must be whole pitches).
    """
    tris = []
    for x0, y0, x1, y1 in plate_rectangles(length, width, aperture, bar, periodic_x, periodic_y):
        tris += _rect_triangles(x0, y0, x1, y1)
    return np.array(tris, float)


def triangle_areas(tris):
    tris = np.asarray(tris, float)
    return 0.5 * np.linalg.norm(np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0]), axis=1)


def check_plate(tris, holes, length, width, rtol=1e-9):
    """Raise AssertionError unless the triangles cover exactly the plate minus the holes."""
    area = triangle_areas(tris).sum()
    expect = length * width - sum((h[2] - h[0]) * (h[3] - h[1]) for h in holes)
    assert abs(area - expect) <= rtol * length * width, (area, expect)
    c = np.asarray(tris).mean(axis=1)
    for h in holes:   # no triangle centroid inside a hole (triangles are axis-aligned halves)
        inside = (c[:, 0] > h[0]) & (c[:, 0] < h[2]) & (c[:, 1] > h[1]) & (c[:, 1] < h[3])
        assert not inside.any(), h
    return True


# ---------------------------------------------------------------- the plate as boxes
def _cut_points(x0, x1, candidates, cap):
    """Boundaries x0 = c_0 < c_1 < ... < c_m = x1 with every piece <= cap, the inner ones
    taken from `candidates` where possible (greedy: the farthest reachable candidate, so the
    fewest pieces); where the farthest candidate in reach would leave a piece shorter than
    cap / 2 (or there is none) the cut is made at cap instead."""
    cuts = [x0]
    cand = sorted(c for c in candidates if x0 + 1e-12 < c < x1 - 1e-12)
    s = x0
    while x1 - s > cap * (1 + 1e-12):
        reach = [c for c in cand if s + 0.5 * cap <= c <= s + cap * (1 + 1e-12)]
        s = reach[-1] if reach else s + cap
        cuts.append(s)
    cuts.append(x1)
    return cuts


def _span_cuts(extent, inner, periodic, cap):
    """Cut points along one axis, taken from `inner` where a cut is needed (_cut_points): from
    0 to extent, or around a ring starting at inner[0] when the axis is periodic (the last
    piece may reach past `extent`: it wraps)."""
    if periodic:
        return _cut_points(inner[0], inner[0] + extent, inner + [m + extent for m in inner], cap)
    return _cut_points(0.0, extent, inner, cap)


def _tiles(xs, ys):
    """The rectangles between consecutive cut points along x and along y."""
    return [(xa, ya, xb, yb) for xa, xb in zip(xs[:-1], xs[1:]) for ya, yb in zip(ys[:-1], ys[1:])]


def _bar_rows(length, aperture, bar, periodic_x, by, max_x, max_y):
    """Full-length bar rows along x, one per bar interval `by` across the width, cut at
    mid-hole positions only where max_x demands."""
    _, hx = hole_layout(length, aperture, bar, periodic_x)
    xs = _span_cuts(length, [0.5 * (h0 + h1) for h0, h1 in hx], periodic_x, max_x)
    return [t for y0, y1 in by for t in _tiles(xs, _cut_points(y0, y1, [], max_y))]


def plate_box_rects(length, width, aperture, bar, periodic_x=False, periodic_y=False,
                    max_x=math.inf, max_y=math.inf):
    """The solid part of the plate as few, large, disjoint rectangles (x0, y0, x1, y1), for a
    plate of Box bodies: one bar row along x per bar interval across the width (full length),
    plus one short piece between each pair of holes along x (bar x aperture).  The rows are
    cut (at mid-hole positions, where the cut seam touches holes only) so that no piece is
    longer than max_x along x or max_y along y: YADE aborts on a body wider than half a
    periodic cell.  Along a periodic x the rows form rings: the pieces tile the period exactly
    and one of them may reach past x = length (it wraps; positions are modulo the period)."""
    bx, _ = hole_layout(length, aperture, bar, periodic_x)
    by, hy = hole_layout(width, aperture, bar, periodic_y)
    rects = _bar_rows(length, aperture, bar, periodic_x, by, max_x, max_y)
    for y0, y1 in hy:                                  # pieces between the holes of a hole row
        ys = _cut_points(y0, y1, [], max_y)
        for x0, x1 in bx:
            rects += _tiles(_cut_points(x0, x1, [], max_x), ys)
    return np.array(rects, float).reshape(-1, 4)


def flat_deck_rects(length, width, max_x=math.inf, max_y=math.inf):
    """A deck without holes (screen.surface = "flat") as rectangles (x0, y0, x1, y1): the whole
    plate, cut into equal pieces only where max_x / max_y demand (a mesh's triangle cap)."""
    nx = max(1, int(math.ceil(length / max_x - 1e-12))) if math.isfinite(max_x) else 1
    ny = max(1, int(math.ceil(width / max_y - 1e-12))) if math.isfinite(max_y) else 1
    xs, ys = np.linspace(0.0, length, nx + 1), np.linspace(0.0, width, ny + 1)
    return np.array(_tiles(list(xs), list(ys)), float).reshape(-1, 4)


def flat_deck_boxes(length, width, thickness, max_x=math.inf, max_y=math.inf):
    """Boxes (centres (n, 3), half-extents (n, 3)) of the flat deck (flat_deck_rects): top face
    at z = 0, `thickness` below it."""
    return _slabs(flat_deck_rects(length, width, max_x, max_y), 0.0, -thickness)


def plate_boxes(length, width, aperture, bar, thickness, periodic_x=False, periodic_y=False,
                max_x=math.inf, max_y=math.inf):
    """Boxes (centres (n, 3), half-extents (n, 3)) of the solid plate with their top face at
    z = 0 and `thickness` below it (see plate_box_rects for the layout)."""
    return _slabs(plate_box_rects(length, width, aperture, bar, periodic_x, periodic_y, max_x, max_y),
                  0.0, -thickness)


def _slabs(r, top, bottom):
    """Boxes (centres, half-extents) over rectangles r (x0, y0, x1, y1) from z = bottom to top."""
    n = len(r)
    c = np.c_[0.5 * (r[:, 0] + r[:, 2]), 0.5 * (r[:, 1] + r[:, 3]), np.full(n, 0.5 * (top + bottom))]
    h = np.c_[0.5 * (r[:, 2] - r[:, 0]), 0.5 * (r[:, 3] - r[:, 1]), np.full(n, 0.5 * (top - bottom))]
    return c, h


def plate_grid_rects(length, width, aperture, bar, periodic_x=False, periodic_y=False,
                     max_x=math.inf, max_y=math.inf):
    """The plate as a grid of long bars, (rows, cross): the full-length bar rows along x of
    plate_box_rects (cut at mid-hole positions only where max_x demands), and one full-width
    cross bar along y per bar interval along x.  The two sets overlap at every crossing
    (bar x bar); plate_grid_boxes puts the cross bars' top a small step below the rows' so
    the crossings are the rows' alone.  A cross bar is cut (where max_y demands) only inside
    a row band, where the cut is hidden under the row's top.  On the thesis's plate: 169
    boxes instead of 6869."""
    bx, _ = hole_layout(length, aperture, bar, periodic_x)
    by, _ = hole_layout(width, aperture, bar, periodic_y)
    rows = _bar_rows(length, aperture, bar, periodic_x, by, max_x, max_y)
    ys = _span_cuts(width, [0.5 * (y0 + y1) for y0, y1 in by], periodic_y, max_y)   # inside row bands
    cross = [t for x0, x1 in bx for t in _tiles(_cut_points(x0, x1, [], max_x), ys)]
    return np.array(rows, float).reshape(-1, 4), np.array(cross, float).reshape(-1, 4)


def plate_grid_boxes(length, width, aperture, bar, thickness, step, periodic_x=False,
                     periodic_y=False, max_x=math.inf, max_y=math.inf):
    """Boxes (centres (n, 3), half-extents (n, 3)) of the grid plate (plate_grid_rects): rows
    with their top at z = 0 and `thickness` below it, then the cross bars with their top at
    z = -step (0 < step < thickness) and the same bottom.  A sphere on a crossing touches the
    row only while its overlap stays below `step` (Hertz overlaps here: ~1e-6 m at rest,
    1e-5-5e-5 m in impacts of 0.2-1 m/s), so a crossing carries one contact, as in the disjoint
    layout.  The step lowers the hole's edges across the flow: 1e-4 m sped the full-screen bed
    up by 10 %, 2e-5 m (the default, screen.grid_step_m) is within the run-to-run scatter
    (docs/full-screen-accuracy.md)."""
    if not 0 < step < thickness:
        raise ValueError("grid step %g must be > 0 and below the plate thickness %g" % (step, thickness))
    rows, cross = plate_grid_rects(length, width, aperture, bar, periodic_x, periodic_y, max_x, max_y)
    (cr, hr), (cc, hc) = _slabs(rows, 0.0, -thickness), _slabs(cross, -step, -thickness)
    return np.concatenate([cr, cc]), np.concatenate([hr, hc])


def check_grid(rows, cross, holes, length, width, periodic_x=False, periodic_y=False, rtol=1e-9):
    """Raise AssertionError unless the grid plate's top (rows united with cross bars) is
    exactly the plate minus the holes: area of the union exact, rows pairwise disjoint, cross
    bars pairwise disjoint, none over a hole, all inside the plate (modulo periodic axes)."""
    def unwrap(r):
        u = _unwrap_rects(r, length if periodic_x else 0.0)
        if periodic_y:   # the same along y, by swapping the axes
            u = _unwrap_rects(u[:, [1, 0, 3, 2]], width)[:, [1, 0, 3, 2]]
        return u
    R, X = unwrap(rows), unwrap(cross)
    tol = 1e-12 * max(length, width)
    for u in (R, X):
        assert u[:, 0].min() >= -tol and u[:, 2].max() <= length + tol, "outside the plate along x"
        assert u[:, 1].min() >= -tol and u[:, 3].max() <= width + tol, "outside the plate along y"
        self_overlap = _overlap_areas(u, u) - (u[:, 2] - u[:, 0]) * (u[:, 3] - u[:, 1])
        assert np.all(self_overlap <= rtol * length * width), "overlapping rectangles in one set"
        hole_overlap = _overlap_areas(u, np.asarray(holes, float).reshape(-1, 4))
        assert np.all(hole_overlap <= rtol * length * width), "a rectangle covers a hole"
    area = lambda u: float(np.sum((u[:, 2] - u[:, 0]) * (u[:, 3] - u[:, 1])))
    union = area(R) + area(X) - float(np.sum(_overlap_areas(X, R)))
    expect = length * width - sum((h[2] - h[0]) * (h[3] - h[1]) for h in holes)
    assert abs(union - expect) <= rtol * length * width, (union, expect)
    return True


def _unwrap_rects(rects, period_x):
    """Rectangles with any part beyond [0, period_x) along x moved back by a period (split in
    two where a rectangle crosses x = period_x); period_x <= 0: unchanged."""
    r = np.asarray(rects, float).reshape(-1, 4)
    if period_x <= 0:
        return r
    out = []
    for x0, y0, x1, y1 in r:
        k = math.floor(x0 / period_x + 1e-12)
        x0, x1 = x0 - k * period_x, x1 - k * period_x
        if x1 > period_x + 1e-12:
            out += [(x0, y0, period_x, y1), (0.0, y0, x1 - period_x, y1)]
        else:
            out.append((x0, y0, x1, y1))
    return np.array(out, float)


def _overlap_areas(a, b, block=256):
    """Total overlap area of each rectangle of a with all rectangles of b (blocked; only the
    rectangles of b whose x range meets the block's are compared)."""
    a, b = np.asarray(a, float).reshape(-1, 4), np.asarray(b, float).reshape(-1, 4)
    total = np.zeros(len(a))
    order = np.argsort(a[:, 0], kind="stable")
    for i in range(0, len(a), block):
        idx = order[i:i + block]
        A = a[idx]
        B = b[(b[:, 0] < A[:, 2].max()) & (b[:, 2] > A[:, 0].min())]
        dx = np.minimum(A[:, None, 2], B[None, :, 2]) - np.maximum(A[:, None, 0], B[None, :, 0])
        dy = np.minimum(A[:, None, 3], B[None, :, 3]) - np.maximum(A[:, None, 1], B[None, :, 1])
        total[idx] = np.sum(np.clip(dx, 0, None) * np.clip(dy, 0, None), axis=1)
    return total


def check_boxes(rects, holes, length, width, periodic_x=False, max_x=math.inf, max_y=math.inf,
                rtol=1e-9):
    """Raise AssertionError unless the rectangles (plate_box_rects) cover exactly the plate
    minus the holes: total area exact, inside the plate (modulo a periodic x), pairwise
    disjoint, none over a hole, and each within the size caps."""
    r = np.asarray(rects, float)
    ext = r[:, 2:4] - r[:, 0:2]
    assert np.all(ext > 0), "empty rectangle"
    assert ext[:, 0].max() <= max_x * (1 + 1e-9) and ext[:, 1].max() <= max_y * (1 + 1e-9), "size cap"
    expect = length * width - sum((h[2] - h[0]) * (h[3] - h[1]) for h in holes)
    area = float(np.sum(ext[:, 0] * ext[:, 1]))
    assert abs(area - expect) <= rtol * length * width, (area, expect)
    u = _unwrap_rects(r, length if periodic_x else 0.0)
    tol = 1e-12 * max(length, width)
    assert u[:, 0].min() >= -tol and u[:, 2].max() <= length + tol, "outside the plate along x"
    assert u[:, 1].min() >= -tol and u[:, 3].max() <= width + tol, "outside the plate along y"
    self_overlap = _overlap_areas(u, u) - (u[:, 2] - u[:, 0]) * (u[:, 3] - u[:, 1])
    assert np.all(self_overlap <= rtol * length * width), "overlapping rectangles"
    hole_overlap = _overlap_areas(u, np.asarray(holes, float).reshape(-1, 4))
    assert np.all(hole_overlap <= rtol * length * width), "a rectangle covers a hole"
    return True


def seam_length(rects, period_x=0.0, period_y=0.0, block=512):
    """Total length of the edges shared by two coplanar rectangles (the seams where a sphere
    can touch two bodies at once), periodic images included."""
    u = _unwrap_rects(rects, period_x)
    total = 0.0
    tol = 1e-9 * max(1.0, float(np.abs(u).max()))
    for ax, per in ((0, period_x), (1, period_y)):       # shared edges normal to x, then to y
        lo, hi, olo, ohi = ax, ax + 2, 1 - ax, 3 - ax
        order = np.argsort(u[:, 0], kind="stable")
        for i in range(0, len(u), block):
            A = u[order[i:i + block]]
            B = u
            if period_x <= 0:     # only rectangles whose x range meets the block's can touch
                B = u[(u[:, 0] <= A[:, 2].max() + tol) & (u[:, 2] >= A[:, 0].min() - tol)]
            touch = np.abs(A[:, hi][:, None] - B[:, lo][None, :]) < tol
            if per > 0:
                touch |= np.abs(A[:, hi][:, None] - per - B[:, lo][None, :]) < tol
            ov = (np.minimum(A[:, ohi][:, None], B[:, ohi][None, :])
                  - np.maximum(A[:, olo][:, None], B[:, olo][None, :]))
            total += float(np.sum(np.where(touch, np.clip(ov, 0, None), 0.0)))
    return total


def facet_edge_length(length, width, aperture, bar, periodic_x=False, periodic_y=False):
    """Internal edge length of the facet plate: the rectangles' seams plus one diagonal each."""
    r = plate_rectangles(length, width, aperture, bar, periodic_x, periodic_y)
    diag = float(np.sum(np.hypot(r[:, 2] - r[:, 0], r[:, 3] - r[:, 1])))
    return diag + seam_length(r, length if periodic_x else 0.0, width if periodic_y else 0.0)


def box_wall(lo, hi, max_piece=(math.inf, math.inf, math.inf)):
    """An axis-aligned wall slab [lo, hi] as boxes (centres, half-extents), cut into pieces no
    longer than max_piece[k] along axis k (YADE aborts on bodies wider than half a cell)."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    cuts = [_cut_points(lo[k], hi[k], [], max_piece[k]) for k in range(3)]
    c, h = [], []
    for xa, xb in zip(cuts[0][:-1], cuts[0][1:]):
        for ya, yb in zip(cuts[1][:-1], cuts[1][1:]):
            for za, zb in zip(cuts[2][:-1], cuts[2][1:]):
                c.append((0.5 * (xa + xb), 0.5 * (ya + yb), 0.5 * (za + zb)))
                h.append((0.5 * (xb - xa), 0.5 * (yb - ya), 0.5 * (zb - za)))
    return np.array(c, float).reshape(-1, 3), np.array(h, float).reshape(-1, 3)


# ---------------------------------------------------------------- walls
def wall_rectangle(origin, u, v, max_piece):
    """A flat rectangular wall spanned by vectors u and v from origin, cut into pieces no
    longer than max_piece along either side (YADE aborts on bodies wider than half a
    periodic cell; small pieces also keep bounding boxes tight).  Triangles (n, 3, 3)."""
    o, u, v = (np.asarray(a, float) for a in (origin, u, v))
    nu = max(1, int(math.ceil(np.linalg.norm(u) / max_piece - 1e-9)))
    nv = max(1, int(math.ceil(np.linalg.norm(v) / max_piece - 1e-9)))
    tris = []
    for i in range(nu):
        for j in range(nv):
            a = o + u * (i / nu) + v * (j / nv)
            b = o + u * ((i + 1) / nu) + v * (j / nv)
            c = o + u * ((i + 1) / nu) + v * ((j + 1) / nv)
            d = o + u * (i / nu) + v * ((j + 1) / nv)
            tris += [(a, b, c), (a, c, d)]
    return np.array(tris, float)


def side_walls(length, width, height, max_piece):
    """Two walls along the flow at y = 0 and y = width, from x = 0 to length, z = 0..height."""
    return np.concatenate([
        wall_rectangle((0, y, 0), (length, 0, 0), (0, 0, height), max_piece) for y in (0.0, width)])


def back_wall(width, height, max_piece, x=0.0):
    """The feed-end wall across the width at x (default the upper end of the plate)."""
    return wall_rectangle((x, 0, 0), (0, width, 0), (0, 0, height), max_piece)


# ---------------------------------------------------------------- gravity and vibration
def gravity_vector(inclination_deg, g=9.81):
    """Gravity in the plate frame for a plate inclined by inclination_deg (x down the slope)."""
    t = math.radians(inclination_deg)
    return np.array([g * math.sin(t), 0.0, -g * math.cos(t)])


def vibration_direction(direction, inclination_deg, throw_angle_deg=45.0):
    """Unit vector of the screen's translation in the plate frame.

    vertical: the global vertical (up); normal: the plate normal; throw: at throw_angle_deg
    from the plate, tilted towards the discharge end (d = (cos b, 0, sin b)), so that
    vertical == throw at 90 + inclination."""
    t = math.radians(inclination_deg)
    if direction == "vertical":
        return np.array([-math.sin(t), 0.0, math.cos(t)])
    if direction == "normal":
        return np.array([0.0, 0.0, 1.0])
    if direction == "throw":
        b = math.radians(throw_angle_deg)
        return np.array([math.cos(b), 0.0, math.sin(b)])
    raise ValueError("unknown vibration direction %r" % (direction,))


def screen_motion(t, amplitude, frequency, direction):
    """Displacement and velocity (3,) of the screen at time t: a sin(2 pi f t) along direction."""
    w = 2 * math.pi * frequency
    d = np.asarray(direction, float)
    return amplitude * math.sin(w * t) * d, amplitude * w * math.cos(w * t) * d


# ---------------------------------------------------------------- feed helpers
def number_fraction_small(volume_fraction_small, r_small, r_large):
    """Fraction by number of small particles for a given fraction by volume."""
    ws, wl = volume_fraction_small / r_small ** 3, (1 - volume_fraction_small) / r_large ** 3
    return ws / (ws + wl) if ws + wl > 0 else 0.0


def next_species(vol_fed, volume_fraction_small):
    """Deterministic choice (0 small, 1 large) keeping the fed volume split on target:
    feed small while its share of the fed volume is below the target."""
    vs, vl = vol_fed
    if volume_fraction_small >= 1:
        return 0
    if volume_fraction_small <= 0:
        return 1
    return 0 if vs <= volume_fraction_small * (vs + vl) else 1


def min_image(d, period):
    """Minimum-image differences along the axes with period > 0 (d: (..., 3))."""
    d = np.array(d, float)
    for k in range(3):
        if period[k] > 0:
            d[..., k] -= period[k] * np.round(d[..., k] / period[k])
    return d


def place_spheres(rng, radii, lo, hi, others_pos=None, others_r=None, period=(0, 0, 0), tries=60):
    """Random non-overlapping centres for spheres of `radii` inside the box [lo, hi] (centres
    kept one radius inside), not overlapping each other nor `others`.  Returns (pos (k,3),
    placed mask (n,)); spheres that found no room after `tries` attempts are not placed."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    radii = np.asarray(radii, float)
    op = np.zeros((0, 3)) if others_pos is None else np.asarray(others_pos, float).reshape(-1, 3)
    orr = np.zeros(0) if others_r is None else np.asarray(others_r, float).reshape(-1)
    out, ok = [], np.zeros(len(radii), bool)
    for k, r in enumerate(radii):
        a, b = lo + r, hi - r
        if np.any(b < a):
            continue
        c = a + rng.random((tries, 3)) * (b - a)
        p = None
        if len(orr):
            # only the others that can touch a candidate (within r + r_other of the box),
            # squared distances (no sqrt), minimum image only along periodic axes; the
            # candidates are tried in order, a few at a time (the first free one wins, as if
            # all were tested at once: same result, same random stream; 5x faster on the full
            # screen's feed box, where the first candidates are nearly always free)
            reach = r + (orr.max() if len(orr) else 0.0)
            near = np.all((op > a - reach) & (op < b + reach), axis=1) if not any(period) else slice(None)
            onear, rnear = op[near], ((orr[near] + r) * 1.0001) ** 2
            for j0, j1 in ((0, 4), (4, 16), (16, tries)):
                cc = c[j0:j1]
                dd = cc[:, None, :] - onear[None, :, :]
                if any(period):
                    dd = min_image(dd, period)
                d2 = np.einsum("ijk,ijk->ij", dd, dd)
                idx = np.flatnonzero(np.all(d2 > rnear[None, :], axis=1))
                if len(idx):
                    p = cc[idx[0]]
                    break
        else:
            p = c[0]
        if p is None:
            continue
        out.append(p)
        ok[k] = True
        op = np.vstack([op, p])
        orr = np.append(orr, r)
    return np.array(out, float).reshape(-1, 3), ok


# ---------------------------------------------------------------- the woven wire mesh
# A plain square weave of round wires (ISO 9044:2016 industrial woven wire cloth: aperture w,
# wire d, pitch w + d, open area A0 = (w / (w + d))^2).  Warp wires run along x, weft wires
# along y, one wire on every bar of the plate's hole layout (hole_layout), so the clear apertures
# are the plate's holes.  Each wire is crimped over and under the crossing wires; its centre line
# is the sinusoid z = z_mid +- (d/2) cos(pi s / pitch) (the sinusoidal approximation of the
# plain-weave crimp; Peirce 1937, J. Text. Inst. 28 T45, draws it as arcs and straight lines),
# the sign alternating from wire to wire so that the two wires touch at every crossing (centre
# lines d apart there).  The top of the weave (a crest) is at z = 0, the plate's top plane; the
# weave fills -2 d <= z <= 0.

def weave_period_extent(extent, aperture, wire):
    """The nearest whole number (>= 1, halves up) of weave periods (two pitches: a wire goes
    over and under once) to `extent`: a periodic axis of the woven mesh must be whole periods."""
    period = 2.0 * (aperture + wire)
    return max(1, int(math.floor(extent / period + 0.5 + 1e-9))) * period


def weave_wire_positions(extent, aperture, wire, periodic=False):
    """Centres of the wires across one axis: one per bar of hole_layout, the edge bars' wires
    against the hole (so the spacing is one pitch throughout and every hole is exactly
    `aperture` wide).  Periodic: extent must be a whole number of weave periods."""
    if periodic:
        p = aperture + wire
        n = int(round(extent / p))
        if n % 2:
            raise ValueError("periodic extent %g is an odd number of pitches (%d): the weave's period "
                             "is two pitches" % (extent, n))
    _, holes = hole_layout(extent, aperture, wire, periodic)
    c = [h0 - 0.5 * wire for h0, _ in holes]
    if not periodic:
        c.append(holes[-1][1] + 0.5 * wire)
    return np.array(c, float)


def crimp_centre(s, s0, pitch, wire, sign):
    """Height of a wire's centre line at s along it (z = 0 the top of the weave): the plain-weave
    crimp z = -d + sign (d/2) cos(pi (s - s0) / pitch), s0 a crossing (Peirce 1937, sinusoidal
    form), and its slope dz/ds."""
    k = math.pi / pitch
    ph = k * (np.asarray(s, float) - s0)
    return -wire + sign * 0.5 * wire * np.cos(ph), -sign * 0.5 * wire * k * np.sin(ph)


def _ring_stations(extent, s0, pitch, segments):
    """Ring positions along a wire from 0 to extent: s0 + k pitch / segments (so rings fall on
    every crossing and mid-span), plus the two ends (a station closer than a quarter segment to
    an end is dropped)."""
    h = pitch / segments
    k0, k1 = math.ceil(-s0 / h), math.floor((extent - s0) / h)
    inner = [s0 + k * h for k in range(k0, k1 + 1)]
    inner = [s for s in inner if 0.25 * h < s < extent - 0.25 * h]
    return np.array([0.0] + inner + [extent], float)


def tube_triangles(centre, tangent, e1, radius, sides):
    """A tube of `sides` flat faces around a centre-line polyline (m, 3): rings perpendicular to
    the tangents (m, 3), e1 (3,) a unit vector perpendicular to every tangent (the ring's angle
    0).  The polygon circumscribes the circle of `radius` (its faces are tangent to the round
    wire, with face normals at angles 2 pi k / sides from e1: the faces at e1, e2 = t x e1 ...
    touch the round wire's top, bottom and sides exactly).  Two triangles per face and segment,
    normals outward.  Returns (2 sides (m - 1), 3, 3)."""
    c, t = np.asarray(centre, float), np.asarray(tangent, float)
    t = t / np.linalg.norm(t, axis=1, keepdims=True)
    e1 = np.broadcast_to(np.asarray(e1, float), c.shape)
    e2 = np.cross(t, e1)
    th = 2.0 * math.pi * (np.arange(sides) + 0.5) / sides            # vertices between the faces
    rc = radius / math.cos(math.pi / sides)
    v = (c[:, None, :] + rc * (np.cos(th)[None, :, None] * e1[:, None, :]
                               + np.sin(th)[None, :, None] * e2[:, None, :]))   # (m, sides, 3)
    a, b = v[:-1], np.roll(v[:-1], -1, axis=1)                        # ring i, vertices k, k+1
    c2, d = v[1:], np.roll(v[1:], -1, axis=1)                         # ring i+1
    tri1 = np.stack([a, b, c2], axis=2)
    tri2 = np.stack([b, d, c2], axis=2)
    return np.concatenate([tri1, tri2], axis=1).reshape(-1, 3, 3)


def weave_wires(length, width, aperture, wire, periodic_x=False, periodic_y=False):
    """The wires of the plain weave: list of (axis, position, sign, s0) with axis 0 a warp (along
    x at y = position) and 1 a weft (along y at x = position); s0 the first crossing along the
    wire, sign +1 if the wire is over at s0.  Warp j is over at weft i when i + j is even."""
    xs = weave_wire_positions(length, aperture, wire, periodic_x)
    ys = weave_wire_positions(width, aperture, wire, periodic_y)
    out = [(0, float(y), 1.0 if j % 2 == 0 else -1.0, float(xs[0])) for j, y in enumerate(ys)]
    out += [(1, float(x), -1.0 if i % 2 == 0 else 1.0, float(ys[0])) for i, x in enumerate(xs)]
    return out


def woven_mesh(length, width, aperture, wire, sides, segments, periodic_x=False, periodic_y=False):
    """Triangles (n, 3, 3) of the plain-weave mesh in the plate frame (top at z = 0): every wire
    of weave_wires as a tube (tube_triangles) of `sides` faces, `segments` rings per pitch, from
    one edge of the plate to the other (along a periodic axis the end rings coincide modulo the
    period)."""
    p = aperture + wire
    parts = []
    for axis, pos, sign, s0 in weave_wires(length, width, aperture, wire, periodic_x, periodic_y):
        ext = length if axis == 0 else width
        s = _ring_stations(ext, s0, p, segments)
        z, dz = crimp_centre(s, s0, p, wire, sign)
        if axis == 0:      # warp along x: e1 = +y, e2 = t x e1 (up)
            centre = np.c_[s, np.full_like(s, pos), z]
            tang = np.c_[np.ones_like(s), np.zeros_like(s), dz]
            e1 = (0.0, 1.0, 0.0)
        else:              # weft along y: e1 = -x, so e2 = t x e1 is up as for the warps
            centre = np.c_[np.full_like(s, pos), s, z]
            tang = np.c_[np.zeros_like(s), np.ones_like(s), dz]
            e1 = (-1.0, 0.0, 0.0)
        parts.append(tube_triangles(centre, tang, e1, 0.5 * wire, sides))
    return np.concatenate(parts)


def weave_polylines(length, width, aperture, wire, segments, periodic_x=False, periodic_y=False):
    """The wires of weave_wires as polylines of their crimped centre lines (crimp_centre), one
    (m, 3) array per wire in the plate frame (top of the weave at z = 0), nodes at woven_mesh's
    ring stations (_ring_stations: every crossing, `segments` per pitch, and the two ends): the
    round-wire deck (screen.weave_wires = "cylinders") is a chain of straight cylinders of
    diameter `wire` between consecutive nodes, on the same centre lines as the facet tubes."""
    p = aperture + wire
    out = []
    for axis, pos, sign, s0 in weave_wires(length, width, aperture, wire, periodic_x, periodic_y):
        s = _ring_stations(length if axis == 0 else width, s0, p, segments)
        z, _ = crimp_centre(s, s0, p, wire, sign)
        q = np.full_like(s, pos)
        out.append(np.c_[s, q, z] if axis == 0 else np.c_[q, s, z])
    return out


def woven_triangle_count(length, width, aperture, wire, sides, segments, periodic_x=False,
                         periodic_y=False):
    """The number of triangles woven_mesh builds, without building it."""
    p = aperture + wire
    n = 0
    for axis, _, _, s0 in weave_wires(length, width, aperture, wire, periodic_x, periodic_y):
        n += 2 * sides * (len(_ring_stations(length if axis == 0 else width, s0, p, segments)) - 1)
    return n


def projected_cover(tris, points):
    """True where a point (x, y) lies under a triangle's projection on the xy plane (inclusive of
    the edges; a face seen edge-on covers nothing); points (k, 2), triangles (n, 3, 3).  The
    triangles are hashed on a grid of cells as large as the largest triangle, so a point is
    tested against the triangles of its own and the neighbouring cells only."""
    t = np.asarray(tris, float)[:, :, :2]
    pts = np.asarray(points, float).reshape(-1, 2)
    out = np.zeros(len(pts), bool)
    if not len(t) or not len(pts):
        return out
    lo, hi = t.min(axis=1), t.max(axis=1)
    cs = float(np.max(hi - lo)) * (1 + 1e-9) + 1e-300
    o = lo.min(axis=0)
    tk = np.floor((lo - o) / cs).astype(np.int64)                  # a triangle's cell: its bbox corner
    nx = int(tk[:, 0].max()) + 3
    key = tk[:, 0] + 1 + nx * (tk[:, 1] + 1)
    order = np.argsort(key, kind="stable")
    skey = key[order]
    pk = np.floor((pts - o) / cs).astype(np.int64)

    def cr(u, v, w):
        return (v[:, 0] - u[:, 0]) * (w[:, 1] - u[:, 1]) - (v[:, 1] - u[:, 1]) * (w[:, 0] - u[:, 0])
    for dx in (-1, 0):
        for dy in (-1, 0):
            k = (pk[:, 0] + dx + 1) + nx * (pk[:, 1] + dy + 1)
            ok = (pk[:, 0] + dx + 1 >= 0) & (pk[:, 0] + dx + 1 < nx) & (pk[:, 1] + dy + 1 >= 0)
            a0 = np.searchsorted(skey, k, "left")
            a1 = np.searchsorted(skey, k, "right")
            cnt = np.where(ok, a1 - a0, 0)
            if not cnt.sum():
                continue
            pi_ = np.repeat(np.arange(len(pts)), cnt)
            ti = order[np.concatenate([np.arange(b0, b0 + c) for b0, c in zip(a0[cnt > 0], cnt[cnt > 0])])]
            a, b, c = t[ti, 0], t[ti, 1], t[ti, 2]
            q = pts[pi_]
            d1, d2, d3 = cr(a, b, q), cr(b, c, q), cr(c, a, q)
            tol = 1e-18
            inside = ~(((d1 < -tol) | (d2 < -tol) | (d3 < -tol)) & ((d1 > tol) | (d2 > tol) | (d3 > tol)))
            inside &= np.abs(cr(a, b, c)) > 1e-18
            out[pi_[inside]] = True
    return out


def check_weave(tris, holes, length, width, aperture, wire, periodic_x=False, periodic_y=False,
                samples=24):
    """Raise AssertionError unless the woven mesh stands where the plate's bars are: every
    triangle inside one bar band (all three vertices within the wire's footprint |y - y_j| <= d/2
    of a warp or |x - x_i| <= d/2 of a weft, so none reaches over a hole), the projection of
    the triangles covers every bar band and no point of a hole (sampled on `samples` x `samples`
    points per hole and per pitch of bar), and the projected open area fraction of the interior
    of the weave equals (aperture / pitch)^2 (ISO 9044): every wire's footprint exactly d wide.
    Returns that open-area fraction."""
    t = np.asarray(tris, float)
    r = 0.5 * wire
    tol = 1e-9 * max(length, width)
    xs = weave_wire_positions(length, aperture, wire, periodic_x)
    ys = weave_wire_positions(width, aperture, wire, periodic_y)
    def band(v, centres, per):
        d = v[..., None] - centres
        if per > 0:
            d -= per * np.round(d / per)
        return np.argmin(np.abs(d), axis=-1), np.min(np.abs(d), axis=-1)
    jy, dy = band(t[:, :, 1], ys, width if periodic_y else 0.0)
    ix, dx = band(t[:, :, 0], xs, length if periodic_x else 0.0)
    in_warp = np.all(dy <= r + tol, axis=1) & np.all(jy == jy[:, :1], axis=1)
    in_weft = np.all(dx <= r + tol, axis=1) & np.all(ix == ix[:, :1], axis=1)
    assert np.all(in_warp | in_weft), "a triangle reaches out of its wire's footprint"
    # sampled: the holes are open, the pitch cells' bars covered
    u = (np.arange(samples) + 0.5) / samples
    H = np.asarray(holes, float).reshape(-1, 4)
    hp = np.stack([H[:, None, None, 0] + (H[:, 2] - H[:, 0])[:, None, None] * u[None, :, None]
                   + 0 * u[None, None, :],
                   H[:, None, None, 1] + (H[:, 3] - H[:, 1])[:, None, None] * u[None, None, :]
                   + 0 * u[None, :, None]], axis=-1).reshape(-1, 2)
    assert not projected_cover(t, hp).any(), "a triangle covers a hole"
    p = aperture + wire
    cx = xs[:-1] if not periodic_x else xs
    cy = ys[:-1] if not periodic_y else ys
    g = np.stack(np.meshgrid(u * p, u * p, indexing="ij"), -1).reshape(-1, 2)   # one pitch cell
    cells = (np.stack(np.meshgrid(cx - r, cy - r, indexing="ij"), -1).reshape(-1, 1, 2) + g[None]).reshape(-1, 2)
    if periodic_x:
        cells[:, 0] = np.mod(cells[:, 0], length)
    if periodic_y:
        cells[:, 1] = np.mod(cells[:, 1], width)
    cov = projected_cover(t, cells)
    # a cell point is a bar point iff it lies within d/2 of a wire centre line
    _, ddx = band(cells[:, 0], xs, length if periodic_x else 0.0)
    _, ddy = band(cells[:, 1], ys, width if periodic_y else 0.0)
    on_bar = (ddx < r) | (ddy < r)
    assert np.all(cov[on_bar]), "a bar point of the weave is not covered"
    assert not np.any(cov[~on_bar]), "an aperture point of the weave is covered"
    # the footprint of every wire is exactly d wide (its side faces at +-d/2): with the samples
    # above, a pitch cell is open over (pitch - d)^2, the fraction (aperture / pitch)^2
    for axis, centres, lat in ((0, ys, 1), (1, xs, 0)):
        k = (jy if axis == 0 else ix)[:, 0]
        sel = in_warp if axis == 0 else (in_weft & ~in_warp)
        for j in range(len(centres)):
            v = t[sel & (k == j)][:, :, lat]
            if len(v):
                per = (width if lat == 1 else length) if (periodic_y if lat == 1 else periodic_x) else 0.0
                d = v - centres[j]
                if per > 0:
                    d -= per * np.round(d / per)
                assert abs(d.max() - r) <= tol and abs(d.min() + r) <= tol, "a wire's footprint is not d wide"
    return ((p - wire) / p) ** 2


# ---------------------------------------------------------------- distances (seats, checks)
def point_triangle_distance(p, tris):
    """Distance from a point p (3,) to each triangle (n, 3, 3) (closest point on the triangle,
    Ericson 2005, Real-Time Collision Detection, sec. 5.1.5, vectorised)."""
    t = np.asarray(tris, float)
    p = np.asarray(p, float)
    a, b, c = t[:, 0], t[:, 1], t[:, 2]
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = np.einsum("ij,ij->i", ab, ap), np.einsum("ij,ij->i", ac, ap)
    bp = p - b
    d3, d4 = np.einsum("ij,ij->i", ab, bp), np.einsum("ij,ij->i", ac, bp)
    cp = p - c
    d5, d6 = np.einsum("ij,ij->i", ab, cp), np.einsum("ij,ij->i", ac, cp)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    denom = va + vb + vc
    with np.errstate(invalid="ignore", divide="ignore"):
        v = vb / denom
        w = vc / denom
        q = a + ab * v[:, None] + ac * w[:, None]                     # inside the face
        # edges
        vab = d1 / (d1 - d3)
        qab = a + ab * vab[:, None]
        wac = d2 / (d2 - d6)
        qac = a + ac * wac[:, None]
        wbc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        qbc = b + (c - b) * wbc[:, None]
    conds = [
        (d1 <= 0) & (d2 <= 0), (d3 >= 0) & (d4 <= d3), (d6 >= 0) & (d5 <= d6),
        (vc <= 0) & (d1 >= 0) & (d3 <= 0), (vb <= 0) & (d2 >= 0) & (d6 <= 0),
        (va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0)]
    choice = [a, b, c, qab, qac, qbc]
    out = q.copy()
    done = np.zeros(len(t), bool)
    for cond, val in zip(conds, choice):
        m = cond & ~done
        out[m] = val[m]
        done |= m
    return np.linalg.norm(out - p, axis=1)


def wire_distance(p, axis, pos, sign, s0, pitch, wire, n=4001, span=None):
    """Distance from a point p (3,) to a crimped wire's centre line (weave_wires' tuple),
    minimised over a dense sampling of the centre line within `span` (default one pitch) of p."""
    p = np.asarray(p, float)
    span = pitch if span is None else span
    along = p[0] if axis == 0 else p[1]
    s = np.linspace(along - span, along + span, n)
    z, _ = crimp_centre(s, s0, pitch, wire, sign)
    if axis == 0:
        q = np.c_[s, np.full_like(s, pos), z]
    else:
        q = np.c_[np.full_like(s, pos), s, z]
    return float(np.min(np.linalg.norm(q - p, axis=1)))


def weave_seat(radius, aperture, wire, tris=None, tol=1e-9):
    """Height of the centre of a bead of `radius` seated in an interior aperture of the weave (its
    centre on the aperture's axis, touching the wires around it), z = 0 the top of the weave:
    on the round wires (centre lines at radius + d/2) or, given `tris` of a woven_mesh over a
    cell of 2 x 2 weave periods (length = width = 4 pitches, periodic), on those triangles.
    Bisection on the height."""
    p = aperture + wire
    L = 4 * p
    wires = weave_wires(L, L, aperture, wire, True, True)
    xs = weave_wire_positions(L, aperture, wire, True)
    c = np.array([xs[1] + 0.5 * p, xs[1] + 0.5 * p])            # an aperture's centre
    def clear(z):
        q = np.array([c[0], c[1], z])
        if tris is not None:
            return float(np.min(point_triangle_distance(q, tris))) >= radius
        return min(wire_distance(q, *w, p, wire) for w in wires) >= radius + 0.5 * wire
    lo, hi = -2 * wire - radius, radius + wire
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if clear(mid) else (mid, hi)
    return hi


def plate_seat(radius, aperture):
    """Height of the centre of a bead of `radius` resting in a square hole of side `aperture` of
    a flat plate (top at z = 0), on the four edges' midpoints: sqrt(R^2 - (a/2)^2)."""
    return math.sqrt(radius ** 2 - (0.5 * aperture) ** 2)


def first_touch(tris, xy, radius, overlap=0.0, z_hi=None, tol=1e-9):
    """A bead of `radius` lowered vertically at xy (2,) onto triangles (n, 3, 3) until it overlaps
    the nearest by `overlap`: its centre height and the number of triangles it then overlaps.
    That number is the contact count of an engine that gives every touched triangle its own
    contact (YADE's Ig2_Facet_Sphere_ScGeom: a sphere over an edge or a vertex shared by k
    facets has k contacts at one point); bisection on the height."""
    t = np.asarray(tris, float)
    hi = float(t[:, :, 2].max()) + radius + 1e-3 if z_hi is None else z_hi
    lo = float(t[:, :, 2].min()) - radius
    q = np.asarray(xy, float)
    t = t[np.all(t[:, :, :2].min(axis=1) <= q + radius, axis=1) & np.all(t[:, :, :2].max(axis=1) >= q - radius, axis=1)]

    def dmin(z):
        return float(np.min(point_triangle_distance((q[0], q[1], z), t)))
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if dmin(mid) >= radius - overlap else (mid, hi)
    d = point_triangle_distance((xy[0], xy[1], hi), t)
    return hi, int(np.sum(d < radius))
