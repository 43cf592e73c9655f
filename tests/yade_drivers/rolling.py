"""A 5 mm bead rolling on a flat plate, through the project's scene (real YADE).

Usage: rolling.py OUT_DIR MU_R -> prints one line "RESULT <json>" (screenlib.result) {MODEL: {...}} for MODEL in mindlin, cdt:
the distance the bead rolled before it stopped (or in 0.2 s), its initial speed and the
theoretical stopping distance of a sphere rolling without slip against a resisting torque
mu_r R m g: deceleration (5/7) mu_r g, distance v0^2 / (2 a).

The scene: the strip of examples/small_strip.toml with no feed, no vibration, no inclination,
and a flat screen box laid over the perforated plate (the bead must not roll over holes)."""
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
out_dir, mu_r = sys.argv[1], float(sys.argv[2])
V0 = 0.05
res = {}
for model in ("mindlin", "cdt"):
    cfg = C.load(os.path.join(ROOT, "examples", "small_strip.toml"), {
        "inclination_deg": 0.0, "amplitude_m": 0.0, "rate_per_s": 0.0, "initial_particles": 0,
        "progress_every_s": 1e9, "checkpoint_every_frames": 0, "rolling_model": model,
        "rolling_friction": mu_r, "every_s": 0.1, "dt_safety": 1.0})
    sess = scene.build(cfg, os.path.join(out_dir, "%s.h5" % model), yade, quiet=True)
    lay = sess.lay
    top = lay.oz + 2e-3                      # a flat deck 2 mm above the plate
    # (a body must be shorter than half the periodic cell along every periodic axis)
    deck = yade.utils.box((lay.ox + 0.035, 0.5 * lay.plate_width, top - 1e-3),
                          (0.03, 0.2 * lay.plate_width, 1e-3), fixed=True,
                          material=sess.mat_s, mask=scene.SCREEN_MASK)
    O.bodies.append(deck)
    r = cfg.feed.d_large_m / 2
    x0 = lay.ox + 0.01
    (bid,) = sess._add_spheres([scene.LARGE], np.array([[x0, 0.5 * lay.plate_width, top + r]]),
                               (0.0, 0.0, 0.0))
    O.run(int(0.01 / O.dt), True)            # settle on the deck
    b = O.bodies[bid]
    b.state.vel = (V0, 0.0, 0.0)
    b.state.angVel = (0.0, V0 / r, 0.0)       # rolling without slip along +x
    xs = b.state.pos[0]
    O.run(int(0.2 / O.dt), True)             # stops after 0.14 s for mu_r = 0.05
    a = 5.0 / 7.0 * mu_r * 9.81
    res[model] = {"distance": float(b.state.pos[0] - xs), "speed_end": float(b.state.vel.norm()),
                  "expected": (V0 ** 2 / (2 * a)) if a > 0 else None, "v0": V0}
    sess.writer.close()
result.emit(res)
sys.exit(0)
