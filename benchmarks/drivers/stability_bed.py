"""YADE driver (runs under /usr/bin/python3): a bed of 3/5 mm beads poured into a box of
facets with Hertz-Mindlin (Table 3.1 moduli, restitution e for every pair), integrated with
dt = factor * PWaveTimeStep until t_end or until it blows up.  Prints one line "RESULT <json>" (screenlib.result).

usage: stability_bed.py E FACTOR [T_END] [N]"""
import math
import sys
import time

from screenlib import result
from screenlib.yadeenv import import_yade

e, factor = float(sys.argv[1]), float(sys.argv[2])
t_end = float(sys.argv[3]) if len(sys.argv) > 3 else 0.3
n = int(sys.argv[4]) if len(sys.argv) > 4 else 400
yade = import_yade(1)
from yade import pack, utils  # noqa: E402
from yade.wrapper import *  # noqa: E402,F401,F403

O = Omega()  # noqa: F405
G_P, NU_P, RHO = 23e6, 0.3, 2678.0
E_P = 2 * G_P * (1 + NU_P)
E_S = 2 * 79.92e9 * 1.29
mP = O.materials.append(FrictMat(young=E_P, poisson=NU_P, density=RHO, frictionAngle=math.atan(0.545)))  # noqa: F405
mS = O.materials.append(FrictMat(young=E_S, poisson=0.29, density=7861, frictionAngle=math.atan(0.5)))  # noqa: F405
L, H = 0.03, 0.06
fac = []
corners = [(0, 0), (L, 0), (L, L), (0, L)]
fac.append(utils.facet(((0, 0, 0), (L, 0, 0), (L, L, 0)), material=mS, fixed=True))
fac.append(utils.facet(((0, 0, 0), (L, L, 0), (0, L, 0)), material=mS, fixed=True))
for k in range(4):
    (x0, y0), (x1, y1) = corners[k], corners[(k + 1) % 4]
    fac.append(utils.facet(((x0, y0, 0), (x1, y1, 0), (x1, y1, H)), material=mS, fixed=True))
    fac.append(utils.facet(((x0, y0, 0), (x1, y1, H), (x0, y0, H)), material=mS, fixed=True))
O.bodies.append(fac)
sp = pack.SpherePack()
sp.makeCloud((0.003, 0.003, 0.003), (L - 0.003, L - 0.003, H), rMean=2.5e-3, rRelFuzz=0, num=n // 5, seed=3)
sp.makeCloud((0.002, 0.002, 0.002), (L - 0.002, L - 0.002, H), rMean=1.5e-3, rRelFuzz=0, num=n - n // 5, seed=4)
sids = sp.toSimulation(material=mP)
en = MatchMaker(matches=((mP, mP, e), (mP, mS, e), (mS, mS, e)))  # noqa: F405
O.engines = [
    ForceResetter(),  # noqa: F405
    InsertionSortCollider([Bo1_Sphere_Aabb(), Bo1_Facet_Aabb()], verletDist=0.3e-3),  # noqa: F405
    InteractionLoop([Ig2_Sphere_Sphere_ScGeom(), Ig2_Facet_Sphere_ScGeom()],  # noqa: F405
                    [Ip2_FrictMat_FrictMat_MindlinPhys(en=en, es=en, eta=0.01, krot=1e-4)],  # noqa: F405
                    [Law2_ScGeom_MindlinPhys_Mindlin(includeMoment=True)]),  # noqa: F405
    NewtonIntegrator(gravity=(0, 0, -9.81)),  # noqa: F405
]
pwave = utils.PWaveTimeStep()
O.dt = factor * pwave
steps = int(t_end / O.dt)
chunk = 200
t0 = time.time()
blown, vmax = False, 0.0
while O.iter < steps:
    O.run(min(chunk, steps - O.iter), True)
    vmax = max(O.bodies[i].state.vel.norm() for i in sids)
    zmin = min(O.bodies[i].state.pos[2] for i in sids)
    if not math.isfinite(vmax) or vmax > 3.0 or zmin < -0.01:
        blown = True
        break
result.emit({"e": e, "factor": factor, "pwave_dt": pwave, "dt": O.dt, "blown": blown,
             "t_blow": O.time if blown else None, "steps": O.iter, "wall_s": time.time() - t0,
             "vmax": vmax if math.isfinite(vmax) else 1e300, "n": len(sids)})
