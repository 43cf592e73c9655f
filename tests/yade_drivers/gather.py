"""The tick's gather against a fresh scan of YADE's bodies (real YADE).

Usage: gather.py OUT_DIR -> prints one line "RESULT <json>" (screenlib.result): after every
0.01 s of the strip of examples/small_strip.toml (feed on, beads passing the apertures and
erased by the tick), whether Session._spheres() and _spheres(full=True) (the tracked spheres
and their cached State objects) equal a scan of O.bodies in id order (id, radius, mass, pos,
vel, angVel read through each Body); the run's fed / passed / discharged counts and the steps
in which both a feed and a removal had happened before the check."""
import os
import sys

import numpy as np

from screenlib import config as C
from screenlib import scene
from screenlib import result
from screenlib.yadeenv import import_yade

yade = import_yade(threads=1)
O = yade.wrapper.Omega()
ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
cfg = C.load(os.path.join(ROOT, "examples", "small_strip.toml"), {
    "progress_every_s": 1e9, "checkpoint_every_frames": 0, "duration_s": 0.1})
sess = scene.build(cfg, os.path.join(sys.argv[1], "gather.h5"), yade, quiet=True)
Sphere = yade.wrapper.Sphere


def scan(full):
    rows = []
    for b in O.bodies:
        if b is None or b.shape.__class__ is not Sphere:
            continue
        s = b.state
        row = [b.id, b.shape.radius] + ([s.mass] if full else []) + list(s.pos) + list(s.vel)
        rows.append(row + (list(s.angVel) if full else []))
    rows.sort(key=lambda r: r[0])
    return np.array(rows, float).reshape(-1, 12 if full else 8)


checks = []
step = int(round(0.01 / O.dt))
while O.time < cfg.time.duration_s:
    O.run(step, True)
    st = sess.state
    checks.append({"t": O.time, "fed": sum(st.fed), "gone": sum(st.passed) + sum(st.discharged),
                   "same": bool(np.array_equal(sess._spheres(), scan(False))),
                   "same_full": bool(np.array_equal(sess._spheres(full=True), scan(True))),
                   "n": int(len(scan(False)))})
sess.writer.close()
result.emit({"checks": checks, "fed_initial": cfg.feed.initial_particles})
sys.exit(0)
