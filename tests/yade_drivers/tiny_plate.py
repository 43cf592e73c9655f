"""Tiny real-YADE scene for the launcher test: spheres on a plate of facets, a few hundred
steps, written through the schema's RunWriter.  Usage: tiny_plate.py OUT.h5 [--fail]
[--sleep S] (sleep keeps the process alive while the test lists listening sockets)."""
import json
import sys
import time

import numpy as np

from screenlib import schema
from screenlib.yadeenv import import_yade

out = sys.argv[1]
yade = import_yade(threads=1)
from yade import utils  # noqa: E402
from yade.wrapper import (ForceResetter, InsertionSortCollider, Bo1_Sphere_Aabb, Bo1_Facet_Aabb,  # noqa: E402
                          InteractionLoop, Ig2_Sphere_Sphere_ScGeom, Ig2_Facet_Sphere_ScGeom,
                          Ip2_FrictMat_FrictMat_MindlinPhys, Law2_ScGeom_MindlinPhys_Mindlin,
                          NewtonIntegrator, FrictMat, Sphere, Omega)

O = Omega()
if "--fail" in sys.argv:
    raise RuntimeError("deliberate failure inside the YADE run")
mat = O.materials.append(FrictMat(young=59.8e6, poisson=0.3, density=2678, frictionAngle=0.5))
L = 0.02
O.bodies.append([utils.facet(((0, 0, 0), (L, 0, 0), (L, L, 0)), fixed=True, material=mat),
                 utils.facet(((0, 0, 0), (L, L, 0), (0, L, 0)), fixed=True, material=mat)])
for k in range(4):
    O.bodies.append(utils.sphere((0.004 + 0.004 * k, 0.01, 0.001501), 1.5e-3, material=mat))
O.engines = [ForceResetter(), InsertionSortCollider([Bo1_Sphere_Aabb(), Bo1_Facet_Aabb()]),
             InteractionLoop([Ig2_Sphere_Sphere_ScGeom(), Ig2_Facet_Sphere_ScGeom()],
                             [Ip2_FrictMat_FrictMat_MindlinPhys()], [Law2_ScGeom_MindlinPhys_Mindlin()]),
             NewtonIntegrator(gravity=(0, 0, -9.81))]
O.dt = 0.5 * utils.PWaveTimeStep()
w = schema.RunWriter(out, config={"tiny": True}, yade_version=yade.config.version, dt=O.dt,
                     gravity=(0, 0, -9.81), species=[{"name": "small", "radius": 1.5e-3, "density": 2678.0}],
                     overwrite=True)
for frame in range(3):
    O.run(100, True)
    sph = [b for b in O.bodies if isinstance(b.shape, Sphere)]
    p = schema.empty_particles(len(sph))
    for i, b in enumerate(sph):
        p["id"][i] = b.id; p["radius"][i] = b.shape.radius; p["mass"][i] = b.state.mass
        p["pos"][i] = tuple(b.state.pos); p["vel"][i] = tuple(b.state.vel); p["angvel"][i] = tuple(b.state.angVel)
    w.write_frame(O.time, O.iter, p, schema.empty_contacts(0), fed=[len(sph)])
w.set_status("finished")
w.close()
if "--sleep" in sys.argv:
    time.sleep(float(sys.argv[sys.argv.index("--sleep") + 1]))
print(json.dumps({"iter": O.iter, "z": [b.state.pos[2] for b in O.bodies if isinstance(b.shape, Sphere)]}))
