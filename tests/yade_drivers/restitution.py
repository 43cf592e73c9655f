"""Measured restitution with the project's materials and contact engines (real YADE).

Usage: restitution.py [DT_SAFETY (default 0.5)] [woven] -> prints one line "RESULT <json>" (screenlib.result):
  {"wall_bar": e, "wall_bar_contacts": n, "wall_diagonal": e, "wall_diagonal_contacts": n,
   "wall_offset_mm": {...}, "pp": e, "dt_safety": ...,                    (facets, as before)
   "surfaces": {"facets" | "boxes": {"bar" | "diagonal" | "seam": {"e": e, "contacts": n}},
                "grid": {"bar" | "crossing" | "cross" | "edge" | "bar_slow" | "crossing_slow": {...}}},
   "boxes_seam_offset_mm": {...}}
A 3 mm sphere hits the perforated plate at 1 m/s (no gravity), built either of facets
(geometry.perforated_plate) or of boxes (geometry.plate_boxes), at three points of one interior
pitch cell: on a bar away from every internal edge ("bar"), on the diagonal shared by the two
triangles of the bar-row rectangle ("diagonal", inside one row box for boxes), and on the
seam where the piece between two holes meets the bar row ("seam": a shared edge for both
surfaces).  "contacts" is the largest number of simultaneous contacts with a force.  Two 3 mm
spheres also collide head-on at 1 m/s relative speed ("pp").

With the argument `woven` only the woven wire mesh is measured (screen.surface = "woven",
geometry.woven_mesh over 4 x 4 pitches, the config's weave_sides / weave_segments, further
`key=value` arguments override the config): {"woven": {"crest" | "crest_1m_s" | "side" |
"side_1m_s": {"e": e, "contacts": n}, "seat": {...}}}, a 5 mm bead dropped at 0.2 and 1 m/s on
the crest of a wire at a crossing ("crest": the top of the upper wire) and on the upper wire's top
face 1/4 segment from the crossing and 0.1 mm across ("side"); "seat": a 5 mm bead settled under
gravity along -z in an aperture (the centre's height above the top of the weave, against
geometry.weave_seat on these triangles and on round wires, and the contacts it rests on).
With `weave_wires=cylinders surface=woven method=frame` the wires are round (chains of YADE
GridConnection cylinders along the same centre lines, scene.build_round_wires) and the seat is
compared with the round wires' only ("mesh_seat" is then geometry.weave_seat on round wires);
every impact also reports "kn_radius_m", the radius YADE's Ip2_FrictMat_FrictMat_MindlinPhys
puts in the Hertz stiffness (from kno = 4/3 E* sqrt(R))."""
import sys

import numpy as np

from screenlib import config as C
from screenlib import geometry as geo
from screenlib import scene
from screenlib import result
from screenlib.yadeenv import import_yade

yade = import_yade(threads=1)
from yade import utils  # noqa: E402
W = yade.wrapper
O = W.Omega()
WOVEN = "woven" in sys.argv[2:]
cfg = C.from_flat({"dt_safety": float(sys.argv[1]) if len(sys.argv) > 1 else 0.5,
                   **dict(a.split("=", 1) for a in sys.argv[2:] if "=" in a)})
R = cfg.feed.d_small_m / 2


def setup():
    O.reset()
    mp, ms, ip2 = scene.materials(cfg, yade)
    collider, loop = scene.contact_engines(cfg, yade, ip2, verlet=0.25 * cfg.feed.d_small_m)
    O.engines = [W.ForceResetter(), collider, loop, W.NewtonIntegrator(damping=0.0, gravity=(0, 0, 0))]
    return mp, ms


OBS = {}


def _observe():
    n, kno = 0, 0.0
    for i in O.interactions.all(True):
        if i.phys.normalForce.norm() > 0:
            n += 1
            kno = max(kno, getattr(i.phys, "kno", 0.0))
    OBS["nmax"] = max(OBS["nmax"], n)
    OBS["kno"] = max(OBS["kno"], kno)
    if n and not OBS["started"]:
        OBS["started"] = True
    elif OBS["started"] and n == 0:
        O.pause()


def run_contact(get_vn, max_steps=200000):
    """Step until a contact has started and ended; returns (vn_in, vn_out, max contacts).  The
    contacts are counted after every step by a PyRunner (one O.run, not one per step)."""
    vin = get_vn()
    OBS.update(nmax=0, kno=0.0, started=False)
    O.engines = O.engines + [W.PyRunner(iterPeriod=1, command="_observe()", label="observe")]
    O.run(max_steps, True)
    O.engines = O.engines[:-1]
    return vin, get_vn(), OBS["nmax"]


def kn_radius():
    """The radius in YADE's Hertz stiffness of the last impact: kno = 4/3 E* sqrt(R)
    (Ip2_FrictMat_FrictMat_MindlinPhys, pkg/dem/HertzMindlin.cpp), E* of the pair."""
    m = cfg.material
    from screenlib import timestep as ts
    e1, n1 = ts.young(m.particle_shear_modulus_pa, m.particle_poisson), m.particle_poisson
    e2, n2 = ts.young(m.screen_shear_modulus_pa, m.screen_poisson), m.screen_poisson
    estar = e1 * e2 / (e1 * (1 - n2 ** 2) + e2 * (1 - n1 ** 2))
    return (3.0 * OBS["kno"] / (4.0 * estar)) ** 2


def wall(xy, v=1.0, surface="facets"):
    mp, ms = setup()
    a, b = cfg.screen.aperture_m, cfg.screen.bar_m
    L = 5 * (a + b) + b
    if surface in ("boxes", "grid"):   # top face at z = 0, one bar thick, as scene.screen_boxes
        if surface == "grid":          # screen.box_layout = "grid": cross bars a step lower
            cen, half = geo.plate_grid_boxes(L, L, a, b, b, cfg.screen.grid_step_m)
        else:
            cen, half = geo.plate_boxes(L, L, a, b, b)
        O.bodies.append([utils.box(tuple(map(float, c)), tuple(map(float, h)), fixed=True,
                                   material=ms, mask=scene.SCREEN_MASK) for c, h in zip(cen, half)])
    else:
        tris = geo.perforated_plate(L, L, a, b)
        O.bodies.append([utils.facet([tuple(map(float, p)) for p in t], fixed=True, material=ms,
                                     mask=scene.SCREEN_MASK) for t in tris])
    s = O.bodies.append(utils.sphere((xy[0], xy[1], R + 1e-5), R, material=mp, mask=scene.SPHERE_MASK))
    O.bodies[s].state.vel = (0, 0, -v)
    O.dt = cfg.time.dt_safety * utils.PWaveTimeStep()
    vin, vout, nmax = run_contact(lambda: O.bodies[s].state.vel[2])
    return abs(vout / vin), nmax


def pp(v=1.0):
    mp, ms = setup()
    s1 = O.bodies.append(utils.sphere((0, 0, 0), R, material=mp, mask=scene.SPHERE_MASK))
    s2 = O.bodies.append(utils.sphere((2 * R + 1e-5, 0, 0), R, material=mp, mask=scene.SPHERE_MASK))
    O.bodies[s1].state.vel = (v / 2, 0, 0)
    O.bodies[s2].state.vel = (-v / 2, 0, 0)
    O.dt = cfg.time.dt_safety * utils.PWaveTimeStep()
    vin, vout, nmax = run_contact(lambda: O.bodies[s2].state.vel[0] - O.bodies[s1].state.vel[0])
    return abs(vout / vin)


def woven_patch():
    """The woven mesh over 4 x 4 pitches (2 x 2 weave periods), as facets; returns the triangles."""
    s = cfg.screen
    L = 4 * (s.aperture_m + s.bar_m)
    tris = geo.woven_mesh(L, L, s.aperture_m, s.bar_m, s.weave_sides, s.weave_segments, True, True)
    return tris


CYL = cfg.screen.weave_wires == "cylinders"
NODE1 = {}


def dedupe():
    scene.erase_wire_duplicates(yade, NODE1)


def woven_drop(xy, v, radius, gravity=None, t_settle=0.0):
    """A bead of `radius` at xy, its bottom 10 um above the top of the weave (or, with gravity,
    released at its seat + 0.05 mm and left t_settle s): (e of v_z, max contacts) or the final
    state."""
    mp, ms = setup()
    s_ = cfg.screen
    if CYL:
        # not periodic (round wires need a non-periodic scene, config.validate): 4 x 4 apertures
        # and their 5 x 5 wires, the same interior crest and aperture as woven_patch's
        L = 4 * (s_.aperture_m + s_.bar_m) + s_.bar_m
        lines = geo.weave_polylines(L, L, s_.aperture_m, s_.bar_m, s_.weave_segments, False, False)
        scene.build_round_wires(lines, 0.5 * s_.bar_m, ms, yade)
        NODE1.clear()
        NODE1.update(scene.wire_first_nodes(yade))
        O.engines = O.engines + [W.PyRunner(iterPeriod=cfg.guard.speed_check_steps, command="dedupe()")]
        tris = None
        top = float(max(l[:, 2].max() for l in lines)) + 0.5 * s_.bar_m
    else:
        tris = woven_patch()
        O.bodies.append([utils.facet([tuple(map(float, q)) for q in t], fixed=True, material=ms,
                                     mask=scene.SCREEN_MASK) for t in tris])
        top = float(np.max(tris[:, :, 2]))
    if gravity is None:
        z0 = radius + 1e-5 + top
    else:
        z0 = geo.weave_seat(radius, cfg.screen.aperture_m, cfg.screen.bar_m, tris, tol=1e-8) + 5e-5
    s = O.bodies.append(utils.sphere((xy[0], xy[1], z0), radius, material=mp, mask=scene.SPHERE_MASK))
    O.bodies[s].state.vel = (0, 0, -v)
    # the bead's P-wave step (utils.PWaveTimeStep, which also scans the massless GridNodes: 0)
    mat = O.bodies[s].material
    O.dt = cfg.time.dt_safety * radius * (mat.density / mat.young) ** 0.5
    if gravity is None:
        vin, vout, nmax = run_contact(lambda: O.bodies[s].state.vel[2])
        return abs(vout / vin), nmax
    [e for e in O.engines if isinstance(e, W.NewtonIntegrator)][0].gravity = gravity
    O.run(int(t_settle / O.dt), True)
    b = O.bodies[s]
    contacts = [i for i in O.interactions.all(True) if i.phys.normalForce.norm() > 0]
    return {"z": float(b.state.pos[2]), "x": float(b.state.pos[0]), "y": float(b.state.pos[1]),
            "speed": float(b.state.vel.norm()), "contacts": len(contacts),
            "mesh_seat": float(z0 - 5e-5),
            "round_wire_seat": geo.weave_seat(radius, cfg.screen.aperture_m, cfg.screen.bar_m, tol=1e-8),
            "plate_seat": geo.plate_seat(radius, cfg.screen.aperture_m),
            "weight_n": float(b.state.mass * 9.81)}


if WOVEN:
    s = cfg.screen
    p = s.aperture_m + s.bar_m
    xs = (geo.weave_wire_positions(4 * p + s.bar_m, s.aperture_m, s.bar_m, False) if CYL
          else geo.weave_wire_positions(4 * p, s.aperture_m, s.bar_m, True))
    Rw = cfg.feed.d_large_m / 2
    h = p / s.weave_segments
    pts = {"crest": (xs[2], xs[2]),                         # warp 2 over weft 2: its top at z = 0
           "side": (xs[2] + 0.25 * h, xs[2] + 1e-4)}
    res = {"dt_safety": cfg.time.dt_safety, "weave_sides": s.weave_sides,
           "weave_segments": s.weave_segments, "weave_wires": s.weave_wires, "woven": {}}
    for name, xy in pts.items():
        for v, suffix in ((0.2, ""), (1.0, "_1m_s")):
            e, n = woven_drop(xy, v, Rw)
            res["woven"][name + suffix] = {"e": e, "contacts": n, "kn_radius_m": kn_radius()}
    res["woven"]["seat"] = woven_drop((xs[1] + 0.5 * p, xs[1] + 0.5 * p), 0.0, Rw,
                                      gravity=(0.0, 0.0, -9.81), t_settle=0.3)
    result.emit(res)
    sys.exit(0)

a, b = cfg.screen.aperture_m, cfg.screen.bar_m
p = a + b
bars, holes = geo.hole_layout(5 * p + b, a, b)
x0, y0 = bars[2][0], bars[2][0]           # an interior pitch cell: its bottom bar [x0, x0+p] x [y0, y0+b]
res = {"dt_safety": cfg.time.dt_safety}
res["wall_bar"], res["wall_bar_contacts"] = wall((x0 + 3.6e-3, y0 + 0.3e-3))
res["wall_diagonal"], res["wall_diagonal_contacts"] = wall((x0 + p / 2, y0 + b / 2))
offs = {}
for d in (0.1e-3, 0.2e-3, 0.3e-3, 0.4e-3):       # distance from the diagonal, perpendicular
    n = np.array([-b, p]) / np.hypot(p, b)       # unit normal of the diagonal (towards +y)
    xy = np.array([x0 + p / 2, y0 + b / 2]) - d * n
    offs["%.1f" % (d * 1e3)] = wall(xy)[0]
res["wall_offset_mm"] = offs
# both surfaces at the same three points
points = {"bar": (x0 + 3.6e-3, y0 + 0.3e-3),            # on the bar row, away from every edge
          "diagonal": (x0 + p / 2, y0 + b / 2),         # the facets' rectangle diagonal
          "seam": (x0 + b / 2, y0 + b)}                 # piece between holes meets the bar row
res["surfaces"] = {}
for surface in ("facets", "boxes"):
    res["surfaces"][surface] = {}
    for name, xy in points.items():
        e, n = wall(xy, surface=surface)
        res["surfaces"][surface][name] = {"e": e, "contacts": n}
offs = {}
for d in (0.1e-3, 0.2e-3, 0.3e-3, 0.4e-3):       # boxes: distance from the seam, into the bar row
    offs["%.1f" % (d * 1e3)] = wall((x0 + b / 2, y0 + b - d), surface="boxes")[0]
res["boxes_seam_offset_mm"] = offs
# the grid plate: on a row, on the crossing of a row and a cross bar (the cross bar's top a step
# below), on a cross bar between two rows, and where a cross bar meets a row's edge
grid_points = {"bar": points["bar"], "crossing": (x0 + b / 2, y0 + b / 2),
               "cross": (x0 + b / 2, y0 + b + a / 2), "edge": (x0 + b / 2, y0 + b)}
res["surfaces"]["grid"] = {}
for name, xy in grid_points.items():
    e, n = wall(xy, surface="grid")
    res["surfaces"]["grid"][name] = {"e": e, "contacts": n}
for name in ("bar", "crossing"):      # a gentle impact (0.2 m/s): the overlap stays below the step
    e, n = wall(grid_points[name], v=0.2, surface="grid")
    res["surfaces"]["grid"][name + "_slow"] = {"e": e, "contacts": n}
res["pp"] = pp()
result.emit(res)
sys.exit(0)
