"""The round-wire contact (screen.weave_wires = "cylinders", scene.build_round_wires) on two
tiny scenes of straight wires, real YADE, Table 3.1 materials, the plate pair:

  slide: a 5 mm bead resting on two parallel straight wires 3 mm apart (chains of 0.75 mm
         cylinders, as the weave's 6 segments a pitch), gravity along -z, pushed along them at
         0.05 m/s for 0.08 s (it crosses ~5 nodes of each wire); with and without
         scene.erase_wire_duplicates every 16 steps: the largest number of interactions with a
         force, and how far the bead's height moved from its rest height.
  image: a 5 mm bead spinning at 100 rad/s about x dropped at 0.5 m/s onto a wire along y in a
         20 mm periodic cell, directly and through the periodic image 1 cell away (the bead's
         y one cell off): the restitution of v_z.  (Why round wires refuse a periodic scene.)

Prints one line "RESULT <json>" (screenlib.result)."""
import sys

import numpy as np

from screenlib import config as C
from screenlib import result
from screenlib import scene
from screenlib.yadeenv import import_yade

yade = import_yade(threads=1)
from yade import utils  # noqa: E402
W = yade.wrapper
O = W.Omega()
cfg = C.from_flat({})
RW = 0.5 * cfg.screen.bar_m
R = 0.5 * cfg.feed.d_large_m
OBS = {}
NODE1 = {}


def _observe():
    n = sum(1 for i in O.interactions.all(True) if i.phys.normalForce.norm() > 0)
    OBS["nmax"] = max(OBS["nmax"], n)
    if n and not OBS["started"]:
        OBS["started"] = True
    elif OBS["started"] and n == 0 and OBS["stop_on_end"]:
        O.pause()


def _dedupe():
    scene.erase_wire_duplicates(yade, NODE1)


def setup(periodic=False, clean=False):
    O.reset()
    if periodic:
        O.periodic = True
        O.cell.setBox(0.02, 0.02, 0.05)
    mp, ms, ip2 = scene.materials(cfg, yade)
    c = C.from_flat({"surface": "woven", "weave_wires": "cylinders", "method": "frame", "kind": "full"})
    collider, loop = scene.contact_engines(c, yade, ip2, verlet=0.25 * cfg.feed.d_small_m)
    O.engines = [W.ForceResetter(), collider, loop, W.NewtonIntegrator(damping=0.0, gravity=(0, 0, 0))]
    if clean:
        O.engines = O.engines + [W.PyRunner(iterPeriod=16, command="_dedupe()")]
    O.engines = O.engines + [W.PyRunner(iterPeriod=1, command="_observe()")]
    OBS.update(nmax=0, started=False, stop_on_end=True)
    return mp, ms


def bead(mp, pos):
    s = O.bodies.append(utils.sphere(tuple(pos), R, material=mp, mask=scene.SPHERE_MASK))
    m = O.bodies[s].material
    O.dt = 0.5 * R * (m.density / m.young) ** 0.5        # the bead's P-wave step x 0.5
    return O.bodies[s]


def slide(clean):
    mp, ms = setup(clean=clean)
    lines = [np.array([(0.002 + 0.00075 * k, y, 0.0) for k in range(40)]) for y in (0.0085, 0.0115)]
    scene.build_round_wires(lines, RW, ms, yade)
    NODE1.clear()
    NODE1.update(scene.wire_first_nodes(yade))
    zc = ((R + RW) ** 2 - 0.0015 ** 2) ** 0.5
    b = bead(mp, (0.0051, 0.01, zc))
    [e for e in O.engines if isinstance(e, W.NewtonIntegrator)][0].gravity = (0, 0, -9.81)
    OBS["stop_on_end"] = False
    O.run(int(0.05 / O.dt), True)                        # at rest on the two wires
    z_rest = b.state.pos[2]
    OBS["nmax"] = 0
    b.state.vel = (0.05, 0, 0)
    b.state.angVel = (0, 0.05 / R, 0)
    drift = 0.0
    for _ in range(16):
        O.run(int(0.005 / O.dt), True)
        drift = max(drift, abs(b.state.pos[2] - z_rest))
    return {"contacts_max": OBS["nmax"], "height_drift_m": drift, "x_travel_m": b.state.pos[0] - 0.0051}


def image(cells):
    mp, ms = setup(periodic=True)
    scene.build_round_wires([np.array([(0.01, 0.002 + 0.002 * k, 0.0) for k in range(9)])], RW, ms, yade)
    b = bead(mp, (0.01, 0.0101 + 0.02 * cells, RW + R + 1e-4))
    b.state.vel = (0, 0, -0.5)
    b.state.angVel = (100.0, 0, 0)
    O.run(200000, True)
    return {"e": abs(b.state.vel[2] / 0.5), "contacts": OBS["nmax"]}


res = {"slide_clean": slide(True), "slide_raw": slide(False), "image_direct": image(0), "image_1_cell": image(1)}
result.emit(res)
