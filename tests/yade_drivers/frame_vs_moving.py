"""The two vibration methods side by side (real YADE): the same beads on the same vibrating,
inclined strip, once with the screen moving (HarmonicMotionEngine) and once kept still with the
inertial force of its translation added to gravity (method = "frame").  For a rigid
translation the two are the same physics (d'Alembert): the lab-frame trajectories the export
writes must agree until contact chaos separates them.

Usage: frame_vs_moving.py OUT_DIR [FREQ_HZ AMPLITUDE_M] -> one line "RESULT <json>" (screenlib.result): per method the lab
positions and velocities of each bead at every frame, the gravity update period k, the
feed's lab velocity of a new bead, and the screen displacement."""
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
out_dir = sys.argv[1]
f_hz = float(sys.argv[2]) if len(sys.argv) > 2 else 12.0
amp = float(sys.argv[3]) if len(sys.argv) > 3 else 2e-3
res = {}
for method in ("moving", "frame"):
    cfg = C.load(os.path.join(ROOT, "examples", "small_strip.toml"), {
        "surface": "boxes", "method": method, "frequency_hz": f_hz, "amplitude_m": amp,
        "rate_per_s": 0.0, "initial_particles": 0, "progress_every_s": 1e9,
        "checkpoint_every_frames": 0, "every_s": 0.005, "perf_log": False})
    sess = scene.build(cfg, os.path.join(out_dir, method + ".h5"), yade, quiet=True)
    lay = sess.lay
    # three beads far apart (no bead-bead contact): one on the plate, two dropped from 2 and
    # 6 mm; velocities at rest in the lab (the frame method moves with -v_screen in its frame)
    r = cfg.feed.d_large_m / 2
    x0 = lay.ox + 0.2 * lay.plate_length
    pos = np.array([[x0, 0.3 * lay.plate_width, lay.oz + r + 1e-5],
                    [x0 + 0.012, 0.6 * lay.plate_width, lay.oz + r + 2e-3],
                    [x0 + 0.024, 0.45 * lay.plate_width, lay.oz + r + 6e-3]])
    disp, svel = sess.screen_motion()
    if method == "frame":
        sess._add_spheres([scene.LARGE] * 3, pos - disp, -svel)
    else:
        sess._add_spheres([scene.LARGE] * 3, pos, np.zeros(3))
    sess.run(0.25)
    rows = []
    import h5py
    sess.writer.close()
    with h5py.File(os.path.join(out_dir, method + ".h5"), "r") as fh:
        for name in sorted(fh["frames"]):
            g = fh["frames"][name]
            P = g["particles"]
            rows.append({"t": float(g.attrs["time"]), "pos": P["pos"][...].tolist(),
                         "vel": P["vel"][...].tolist(),
                         "disp": g["screen"]["displacement"][...].tolist()})
    res[method] = {"frames": rows, "gravity_period": sess.gravity_period, "dt": O.dt}
result.emit(res)
sys.exit(0)
