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
    pitches.  The scene (screenlib.scene.layout) and postproc (a run's stored configuration)
    both read the layout through this function."""
    s, sc = cfg.screen, cfg.scene
    if sc.kind == "full":
        return s.length_m, s.width_m, False, False
    a, b = s.aperture_m, s.bar_m
    W = periodic_extent(sc.strip_width_m, a, b)
    L = sc.strip_length_m if sc.strip_length_m > 0 else s.length_m
    px = bool(sc.periodic_flow)
    if px:
        L = periodic_extent(L, a, b)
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
