"""Single-contact measurements on LIGGGHTS with the scene's own material and contact lines
(session.material_lines): restitution sphere-sphere and sphere-plate (on a bar, on a crossing
of the grid plate, on a cross bar), a rolling bead's stopping distance on a flat plate, and on
the woven wire mesh (screen.surface = "woven") a 5 mm bead's restitution on a wire's crest and
top face with its contact count, and its seat in an aperture (`--only woven`).
The YADE counterparts are tests/yade_drivers/restitution.py and rolling.py.

    /usr/bin/python3 -m screenlib.liggghts.probes [--set key=value ...]  -> one JSON line

Each measurement runs in its own LIGGGHTS instance; no gravity for the impacts, the bead starts
two radii from its target.  e = -v_out / v_in of the normal velocity (Table 3.1 targets: 0.1
sphere-sphere, 0.2 sphere-plate).
"""
from __future__ import annotations

import json
import math
import os
import sys
import tempfile

import numpy as np

from .. import config as C
from .. import geometry as geo
from .. import timestep as ts
from . import lib as L
from . import mesh
from .session import contact_model, material_lines, model_settings


def _instance(cfg, dt, box, plate=None, periodic="f f f"):
    work = tempfile.mkdtemp(prefix="screenflow-lig-probe-")
    lm = L.Liggghts(os.path.join(work, "screen.txt"), library=cfg.liggghts.library)
    lines = ["atom_style granular", "atom_modify map array", "boundary %s" % periodic, "newton off",
             "communicate single vel yes", "units si", "hard_particles yes"] + (
                 ["soft_particles yes"] if 2 * cfg.material.particle_shear_modulus_pa * (1 + cfg.material.particle_poisson) < 5e6 else []) + [
             "region domain block %r %r %r %r %r %r units box" % box, "create_box 2 domain",
             "neighbor %r bin" % (0.25 * cfg.feed.d_small_m), "neigh_modify delay 0"]
    lines += material_lines(cfg, dt)
    if plate is not None:
        path = os.path.join(work, "plate.stl")
        mesh.write_stl(path, plate)
        # liggghts.curvature_tolerant: as the scene's mesh (session.py, mesh.curvature_keyword)
        tol = " curvature_tolerant yes" if cfg.liggghts.curvature_tolerant else ""
        lines += ["fix plate all mesh/surface file %s type 2%s" % (path, tol),
                  "fix wall all wall/gran %s mesh n_meshes 1 meshes plate%s" % (contact_model(cfg), model_settings(cfg))]
    lines += ["fix integr all nve/sphere", "thermo_modify lost ignore norm no", "thermo 1000000000"]
    lm.commands(lines)
    return lm


def _add(lm, pos, radius, density, vel):
    n0 = lm.nlocal()
    lm.command("create_atoms 1 single %r %r %r units box" % tuple(map(float, pos)))
    tag = n0 + 1
    lm.command("set atom %d diameter %r density %r" % (tag, 2 * radius, density))
    lm.command("velocity all set %r %r %r units box" % tuple(map(float, vel))) if n0 == 0 else None
    return tag


def _impact(lm, vz_of, n_max=400000, chunk=20):
    """Run until the normal velocity has reversed and stopped changing; returns its final value."""
    v_prev, reversed_ = None, False
    for _ in range(n_max // chunk):
        lm.command("run %d pre no post no" % chunk)
        v = vz_of()
        if v > 0:
            reversed_ = True
        if reversed_ and v_prev is not None and abs(v - v_prev) < 1e-9 * max(abs(v), 1e-12):
            return v
        v_prev = v
    return v_prev


def restitution_pp(cfg, speed=1.0):
    """Two small beads head-on at relative speed `speed`."""
    R = cfg.feed.d_small_m / 2
    rho = cfg.material.particle_density_kg_m3
    dt = ts.choose_dt(cfg)[0]
    lm = _instance(cfg, dt, (-0.02, 0.02, -0.02, 0.02, -0.02, 0.02))
    lm.command("create_atoms 1 single %r 0 0 units box" % (-1.2 * R))
    lm.command("create_atoms 1 single %r 0 0 units box" % (1.2 * R))
    lm.command("set atom 1*2 diameter %r density %r" % (2 * R, rho))
    lm.command("set atom 1 vx %r" % (0.5 * speed))
    lm.command("set atom 2 vx %r" % (-0.5 * speed))
    lm.command("run 0 post no")

    def rel():
        v = lm.atom_array("v")
        tag = lm.atom_vector("id", __import__("ctypes").c_int)
        v = v[np.argsort(tag)]
        return v[1, 0] - v[0, 0]        # > 0: separating
    e = _impact(lm, rel) / speed
    lm.close()
    return e


def plate_points(cfg, n=5):
    """Impact points (x, y) in the middle of an n x n pitch plate (geometry.hole_layout): on a
    bar row between two holes ("bar"), on a crossing of a row and a cross bar ("crossing"), on a
    cross bar between two holes ("cross")."""
    s = cfg.screen
    bars, holes = geo.hole_layout(n * (s.aperture_m + s.bar_m), s.aperture_m, s.bar_m)
    k = n // 2
    mid = (lambda iv: 0.5 * (iv[0] + iv[1]))
    return {"bar": (mid(holes[k]), mid(bars[k])), "crossing": (mid(bars[k]), mid(bars[k])),
            "cross": (mid(bars[k]), mid(holes[k]))}


def restitution_plate(cfg, where="bar", speed=0.2, radius=None):
    """A bead dropped onto the plate (cfg's layout, liggghts/mesh.py) at `speed`."""
    s = cfg.screen
    p = s.aperture_m + s.bar_m
    n = 5
    R = radius or cfg.feed.d_small_m / 2
    rho = cfg.material.particle_density_kg_m3
    dt = ts.choose_dt(cfg)[0]

    class Lay:                  # a 5 x 5 pitch plate at the origin, no walls
        plate_length = plate_width = n * p
        periodic_x = periodic_y = False
        ox = oz = 0.0
    plate = mesh.plate_triangles(cfg, Lay)
    lm = _instance(cfg, dt, (-0.005, n * p + 0.005, -0.005, n * p + 0.005, -0.01, 0.02), plate=plate)
    x, y = plate_points(cfg)[where]
    lm.command("create_atoms 1 single %r %r %r units box" % (x, y, R + 0.2e-3))
    lm.command("set atom 1 diameter %r density %r" % (2 * R, rho))
    lm.command("set atom 1 vz %r" % (-speed))
    lm.command("run 0 post no")
    e = _impact(lm, lambda: lm.atom_array("v")[0, 2]) / speed
    lm.close()
    return e


def _woven_instance(cfg, dt, gravity=False):
    """A LIGGGHTS instance with the woven mesh over 4 x 4 pitches (as the YADE driver's patch) and
    a wall/gran/local compute whose force rows count the bead's mesh contacts."""
    s = cfg.screen
    L = 4 * (s.aperture_m + s.bar_m)
    tris = geo.woven_mesh(L, L, s.aperture_m, s.bar_m, s.weave_sides, s.weave_segments, True, True)
    lm = _instance(cfg, dt, (-0.005, L + 0.005, -0.005, L + 0.005, -0.01, 0.02), plate=tris)
    lm.commands(["compute wg all wall/gran/local pos id force", "compute wgs all reduce sum c_wg[9]",
                 "compute wga all reduce ave c_wg[9]"] + (["fix grav all gravity 9.81 vector 0 0 -1"] if gravity else []))
    return lm, tris


def _wall_contacts(lm):
    """The number of mesh contacts with a force now (rows of wall/gran/local)."""
    tot, ave = lm.compute_scalar("wgs"), lm.compute_scalar("wga")
    n = int(round(tot / ave)) if ave > 0 else 0
    rows = lm.compute_local("wg", n, 12)
    return int(np.sum(np.any(rows[:, 9:12] != 0, axis=1))) if n else 0


def woven_points(cfg):
    """Impact points (x, y) on the 4 x 4 pitch woven patch: the crest of warp 2 at its crossing
    with weft 2 (the top of the weave, z = 0), and its top face a quarter segment along and
    0.1 mm across from it; and the centre of an aperture (the seat)."""
    s = cfg.screen
    p = s.aperture_m + s.bar_m
    xs = geo.weave_wire_positions(4 * p, s.aperture_m, s.bar_m, True)
    h = p / s.weave_segments
    return {"crest": (xs[2], xs[2]), "side": (xs[2] + 0.25 * h, xs[2] + 1e-4),
            "aperture": (xs[1] + 0.5 * p, xs[1] + 0.5 * p)}


def restitution_woven(cfg, where="crest", speed=0.2):
    """A 5 mm bead dropped at `speed` onto the woven mesh at woven_points()[where] (no gravity):
    (e of the vertical velocity, the largest number of simultaneous mesh contacts)."""
    R = cfg.feed.d_large_m / 2
    dt = ts.choose_dt(cfg)[0]
    lm, tris = _woven_instance(cfg, dt)
    x, y = woven_points(cfg)[where]
    lm.command("create_atoms 1 single %r %r %r units box" % (x, y, R + 1e-5 + float(tris[:, :, 2].max())))
    lm.command("set atom 1 diameter %r density %r" % (2 * R, cfg.material.particle_density_kg_m3))
    lm.command("set atom 1 vz %r" % (-speed))
    lm.command("run 0 post no")
    nmax, started, vz = 0, False, -speed
    for _ in range(200000):
        lm.command("run 2 pre no post no")
        n = _wall_contacts(lm)
        nmax = max(nmax, n)
        vz = lm.atom_array("v")[0, 2]
        if n:
            started = True
        elif started:
            break
    lm.close()
    return {"e": float(vz / speed), "contacts": nmax}


def woven_seat(cfg, t_settle=0.3):
    """A 5 mm bead released 0.05 mm above its seat in an aperture (geometry.weave_seat on the
    patch's triangles) under gravity along -z, left t_settle s: its centre's height against the
    computed seats (on the triangles and on round wires) and the contacts it rests on."""
    s = cfg.screen
    R = cfg.feed.d_large_m / 2
    dt = ts.choose_dt(cfg)[0]
    lm, tris = _woven_instance(cfg, dt, gravity=True)
    x, y = woven_points(cfg)["aperture"]
    seat = geo.weave_seat(R, s.aperture_m, s.bar_m, tris, tol=1e-8)
    lm.command("create_atoms 1 single %r %r %r units box" % (x, y, seat + 5e-5))
    lm.command("set atom 1 diameter %r density %r" % (2 * R, cfg.material.particle_density_kg_m3))
    lm.command("run 0 post no")
    lm.command("run %d pre no post no" % int(t_settle / dt))
    pos, vel = lm.atom_array("x")[0], lm.atom_array("v")[0]
    n = _wall_contacts(lm)
    lm.close()
    return {"z": float(pos[2]), "x": float(pos[0]), "y": float(pos[1]), "speed": float(np.linalg.norm(vel)),
            "contacts": n, "mesh_seat": float(seat),
            "round_wire_seat": geo.weave_seat(R, s.aperture_m, s.bar_m, tol=1e-8),
            "plate_seat": geo.plate_seat(R, s.aperture_m)}


def rolling_distance(cfg, v0=0.05, t_max=1.5):
    """A large bead rolling without slip on a flat plate: the distance it rolls before it stops
    (or in t_max), and the theory for a resisting torque mu_r R m g: v0^2 / (2 (5/7) mu_r g)."""
    R = cfg.feed.d_large_m / 2
    rho = cfg.material.particle_density_kg_m3
    dt = ts.choose_dt(cfg)[0]
    plate = mesh.rect_triangles([[0.0, 0.0, 0.3, 0.02]])
    lm = _instance(cfg, dt, (-0.01, 0.31, -0.01, 0.03, -0.01, 0.02), plate=plate)
    lm.command("fix grav all gravity 9.81 vector 0 0 -1")
    lm.command("create_atoms 1 single 0.01 0.01 %r units box" % (R - 1e-6))
    lm.command("set atom 1 diameter %r density %r" % (2 * R, rho))
    lm.command("run 20000 post no")          # settle on the plate
    lm.command("set atom 1 vx %r omegay %r" % (v0, v0 / R))   # rolling without slip
    x0 = lm.atom_array("x")[0, 0]
    steps = int(t_max / dt)
    chunk = 500
    stopped_at = None
    for k in range(steps // chunk):
        lm.command("run %d pre no post no" % chunk)
        if abs(lm.atom_array("v")[0, 0]) < 1e-4 * v0:
            stopped_at = (k + 1) * chunk * dt
            break
    dist = lm.atom_array("x")[0, 0] - x0
    lm.close()
    mu = cfg.material.rolling_friction
    theory = v0 ** 2 / (2 * (5 / 7) * mu * 9.81) if mu > 0 else math.inf
    return {"distance_m": float(dist), "stopped_s": stopped_at, "v0_m_s": v0,
            "theory_m": theory if math.isfinite(theory) else None, "model": cfg.material.rolling_model,
            "mu_r": mu}


def main(argv=None):
    import argparse
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--set", action="append", default=[])
    ap.add_argument("--only", default="", help="comma list of: pp, bar, crossing, cross, rolling, woven "
                    "(woven only when asked)")
    a = ap.parse_args(argv)
    base = C.from_flat(dict(kv.split("=", 1) for kv in a.set)) if a.set else C.RunConfig()
    only = set(filter(None, a.only.split(","))) or {"pp", "bar", "crossing", "cross", "rolling"}
    out = {"engine": "liggghts", "version": L.version(base.liggghts.library)}
    if "pp" in only:
        out["pp"] = restitution_pp(base)
    for where in ("bar", "crossing", "cross"):
        if where in only:
            cfg = C.from_flat({"box_layout": "grid", **dict(kv.split("=", 1) for kv in a.set)})
            out[where] = restitution_plate(cfg, where)
            out[where + "_1m_s"] = restitution_plate(cfg, where, speed=1.0)
    if "woven" in only:
        cfg = C.from_flat({**dict(kv.split("=", 1) for kv in a.set), "surface": "woven"})
        out["woven"] = {"weave_sides": cfg.screen.weave_sides, "weave_segments": cfg.screen.weave_segments}
        for where in ("crest", "side"):
            out["woven"][where] = restitution_woven(cfg, where, 0.2)
            out["woven"][where + "_1m_s"] = restitution_woven(cfg, where, 1.0)
        out["woven"]["seat"] = woven_seat(cfg)
    if "rolling" in only:
        out["rolling"] = {}
        for model in ("cdt", "mindlin"):
            cfg = C.from_flat({**dict(kv.split("=", 1) for kv in a.set), "rolling_model": model})
            out["rolling"][model] = rolling_distance(cfg)
    print("RESULT " + json.dumps(out), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
