"""Screen geometry as plain triangles (pure numpy: no YADE here, testable in either Python).

Frame: the plate lies in the xy plane at z = 0, x runs down the slope (feed end at x = 0,
discharge end at x = length), y across the width, z along the plate normal into the bed.
The inclination is applied to gravity instead of the plate (tight bounding boxes, an
axis-aligned periodic cell); see ``gravity_vector``.

A perforated plate is a grid of square holes (side ``aperture``) separated by bars (width
``bar``).  The solid part is cut into rectangles and each rectangle into two triangles, so
the triangle area equals the plate area minus the holes exactly, and no triangle covers a
hole (``check_plate`` verifies both).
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
        if len(orr):
            d = np.linalg.norm(min_image(c[:, None, :] - op[None, :, :], period), axis=2)
            good = np.all(d > (orr[None, :] + r) * 1.0001, axis=1)
        else:
            good = np.ones(tries, bool)
        idx = np.flatnonzero(good)
        if len(idx) == 0:
            continue
        p = c[idx[0]]
        out.append(p)
        ok[k] = True
        op = np.vstack([op, p])
        orr = np.append(orr, r)
    return np.array(out, float).reshape(-1, 3), ok
