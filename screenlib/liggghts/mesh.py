"""The screen as triangle meshes for LIGGGHTS's mesh walls (fix mesh/surface), from the
plate layouts of screenlib.geometry, in the global (= plate) frame of screenlib.scene_spec.

The plate is the top face of the YADE plate in each layout:
* screen.surface = "facets": geometry.perforated_plate, the YADE facet plate (two triangles per
  rectangle, rectangles at most one pitch long);
* "flat": geometry.flat_deck_rects, the deck without holes (two triangles per cap length);
* "boxes" + box_layout "pieces": geometry.plate_box_rects (full-length bar rows and the pieces
  between holes), two coplanar triangles per rectangle;
* "boxes" + box_layout "grid": geometry.plate_grid_rects, the rows at z = 0 and the full-width
  cross bars screen.grid_step_m lower, so a crossing belongs to its row (as the grid boxes).
* "woven": geometry.woven_mesh, the plain-weave wire mesh (wires as tubes of flat faces, the
  top of the weave at z = 0, as YADE's woven facets).
In the box layouts no triangle is longer than liggghts.mesh_max_pitches pitches (the rows are
cut at mid-hole positions): a long triangle sits in the neighbour bins of every particle along
it.  The walls (side, back) are a second mesh of rectangles cut likewise.
"""
from __future__ import annotations

import numpy as np

from .. import geometry as geo


def rect_triangles(rects, z=0.0):
    """Two triangles (counter-clockwise seen from +z: normal +z) per rectangle (x0, y0, x1, y1)."""
    r = np.asarray(rects, float).reshape(-1, 4)
    n = len(r)
    a = np.c_[r[:, 0], r[:, 1], np.full(n, z)]
    b = np.c_[r[:, 2], r[:, 1], np.full(n, z)]
    c = np.c_[r[:, 2], r[:, 3], np.full(n, z)]
    d = np.c_[r[:, 0], r[:, 3], np.full(n, z)]
    return np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)]).reshape(-1, 3, 3)


def plate_triangles(cfg, lay):
    """The plate's triangles (n, 3, 3) in the global frame (top face at z = lay.oz)."""
    s = cfg.screen
    L, W, px, py = lay.plate_length, lay.plate_width, lay.periodic_x, lay.periodic_y
    cap = cfg.liggghts.mesh_max_pitches * (s.aperture_m + s.bar_m)
    if s.surface == "facets":
        tris = geo.perforated_plate(L, W, s.aperture_m, s.bar_m, px, py)
    elif s.surface == "woven":
        tris = geo.woven_mesh(L, W, s.aperture_m, s.bar_m, s.weave_sides, s.weave_segments, px, py)
    elif s.surface == "flat":      # no holes: two triangles (more only past the cap)
        tris = rect_triangles(geo.flat_deck_rects(L, W, cap, cap))
    elif s.box_layout == "grid":
        rows, cross = geo.plate_grid_rects(L, W, s.aperture_m, s.bar_m, px, py, cap, cap)
        tris = np.concatenate([rect_triangles(rows), rect_triangles(cross, -s.grid_step_m)])
    else:
        tris = rect_triangles(geo.plate_box_rects(L, W, s.aperture_m, s.bar_m, px, py, cap, cap))
    return tris + np.array([lay.ox, 0.0, lay.oz])


def wall_triangles(cfg, lay):
    """Side and back walls (n, 3, 3) in the global frame; (0, 3, 3) when the scene has none."""
    s = cfg.screen
    piece = cfg.liggghts.mesh_max_pitches * (s.aperture_m + s.bar_m)
    parts = []
    if lay.side_walls:
        parts.append(geo.side_walls(lay.plate_length, lay.plate_width, s.wall_height_m, piece))
    if lay.back_wall:
        parts.append(geo.back_wall(lay.plate_width, s.wall_height_m, piece))
    if not parts:
        return np.zeros((0, 3, 3))
    return np.concatenate(parts) + np.array([lay.ox, 0.0, lay.oz])


# LIGGGHTS's default `curvature` of fix mesh/surface (its doc, "Default"): no element may have an
# angle below it, or the mesh is refused ("Bad mesh, cannot continue") at the run's set-up
LIGGGHTS_CURVATURE_DEG = 0.256235


def min_angle_deg(tris):
    """The smallest interior angle [deg] over triangles (n, 3, 3); 180 for none."""
    t = np.asarray(tris, float).reshape(-1, 3, 3)
    if not len(t):
        return 180.0
    best = 180.0
    for k in range(3):
        u = t[:, (k + 1) % 3] - t[:, k]
        v = t[:, (k + 2) % 3] - t[:, k]
        c = np.sum(u * v, 1) / (np.linalg.norm(u, axis=1) * np.linalg.norm(v, axis=1))
        best = min(best, float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))).min()))
    return best


def curvature_keyword(tris, tolerant=False):
    """The mesh/surface keyword that lets LIGGGHTS accept these triangles: "" when their
    smallest angle is above the default curvature, else a curvature of half that angle (long
    thin plate triangles: a 450 x 1 mm row is 0.13 deg); " curvature_tolerant yes" if asked."""
    if tolerant:
        return " curvature_tolerant yes"
    a = min_angle_deg(tris)
    return "" if a > LIGGGHTS_CURVATURE_DEG else " curvature %.6g" % (0.5 * a)


def write_stl(path, tris, name="screen"):
    """An ASCII STL of triangles (n, 3, 3) (LIGGGHTS 3.8 reads ASCII STL)."""
    tris = np.asarray(tris, float)
    e1, e2 = tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0]
    nrm = np.cross(e1, e2)
    nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-300)
    out = ["solid %s" % name]
    for t, n in zip(tris, nrm):
        out.append(" facet normal %.7e %.7e %.7e\n  outer loop\n%s  endloop\n endfacet" % (
            n[0], n[1], n[2], "".join("   vertex %.10e %.10e %.10e\n" % tuple(v) for v in t)))
    out.append("endsolid %s\n" % name)
    tmp = path + ".tmp"
    with open(tmp, "w") as fh:
        fh.write("\n".join(out))
    import os
    os.replace(tmp, path)
    return len(tris)
