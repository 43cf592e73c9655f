"""A bead at rest on the screen, through the project's scene and export (real YADE).

Usage: resting_sphere.py -> prints one line "RESULT <json>" (screenlib.result) {SURFACE: {POINT: {...}}} for SURFACE in
facets, boxes and POINT in bar (away from every internal edge), seam (where the piece between
two holes meets a bar row; for facets also a shared edge): the exported screen contacts of the
bead (Session.frame_arrays, id2 = -1), their summed force, the bead's weight m g, the raw YADE
order of the screen interactions (class names of id1 and id2), the branch vectors, and the
pair parameters YADE derived (refR1/refR2, Hertz coefficient kno, rolling limit maxBendPl).

The scene: the strip of examples/small_strip.toml with no feed, no vibration and no
inclination (a bead on a 25 degree slope rolls), one 3 mm bead placed 1 um above the plate and
left to settle for 0.05 s."""
import os
import sys

import numpy as np

from screenlib import config as C
from screenlib import geometry as geo
from screenlib import scene
from screenlib import result
from screenlib.yadeenv import import_yade

yade = import_yade(threads=1)
O = yade.wrapper.Omega()
ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
out_dir = sys.argv[1]
res = {}
for surface in ("facets", "boxes"):
    res[surface] = {}
    for point in ("bar", "seam"):
        cfg = C.load(os.path.join(ROOT, "examples", "small_strip.toml"), {
            "surface": surface, "inclination_deg": 0.0, "amplitude_m": 0.0, "rate_per_s": 0.0,
            "initial_particles": 0, "progress_every_s": 1e9, "checkpoint_every_frames": 0})
        sess = scene.build(cfg, os.path.join(out_dir, "%s_%s.h5" % (surface, point)), yade, quiet=True)
        lay = sess.lay
        s = cfg.screen
        bx, _ = geo.hole_layout(lay.plate_length, s.aperture_m, s.bar_m, lay.periodic_x)
        by, _ = geo.hole_layout(lay.plate_width, s.aperture_m, s.bar_m, lay.periodic_y)
        r = cfg.feed.d_small_m / 2
        if point == "bar":        # on bar row 2 beside hole (2, 2), 0.3 mm from its edge
            xy = (bx[2][0] + 3.6e-3, by[2][0] + 0.3e-3)
        else:                     # the seam between the piece left of hole (2, 2) and bar row 2
            xy = (bx[2][0] + 0.5 * s.bar_m, by[2][1])
        pos = np.array([[lay.ox + xy[0], xy[1], lay.oz + r + 1e-6]])
        (bid,) = sess._add_spheres([scene.SMALL], pos, (0.0, 0.0, 0.0))
        O.run(int(0.05 / O.dt), True)
        particles, contacts, _ = sess.frame_arrays()
        b = O.bodies[bid]
        mine = (contacts["id1"] == bid) & (contacts["id2"] == -1)
        raw = sorted({(O.bodies[i.id1].shape.__class__.__name__, O.bodies[i.id2].shape.__class__.__name__)
                      for i in O.interactions.all(True)})
        scr = [i for i in O.interactions.all(True) if i.id2 == bid or i.id1 == bid]
        g = np.array(sess.g0)
        res[surface][point] = {
            "n_contacts": int(mine.sum()),
            "force_sum": contacts["force"][mine].sum(axis=0).tolist(),
            "weight": (b.state.mass * g).tolist(),
            "speed": float(np.linalg.norm(particles["vel"][0])),
            "raw_order": raw,
            "branch_norm_over_r": (np.linalg.norm(contacts["branch1"][mine], axis=1) / r).tolist(),
            "point_minus_pos_minus_branch": float(np.abs(
                contacts["point"][mine] - particles["pos"][0] - contacts["branch1"][mine]).max()),
            "screen_bodies": len(sess.screen_ids),
            # the pair parameters YADE derives from the geometry's reference radii
            "refR": [[i.geom.refR1, i.geom.refR2] for i in scr],
            "kno": [i.phys.kno for i in scr], "maxBendPl": [i.phys.maxBendPl for i in scr],
            "eta": cfg.material.rolling_friction, "radius": r}
        sess.writer.close()
result.emit(res)
sys.exit(0)
