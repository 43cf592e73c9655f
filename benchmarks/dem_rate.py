"""DEM rate of the strip scene: particle-steps per second for a few sizes, with and without the
export hook at its default cadence, on 1 and 2 threads.  Writes docs/dem-performance.md.

    /usr/bin/python3 benchmarks/dem_rate.py [--quick] [--out docs/dem-performance.md]

(run with PYTHONPATH=<project>; it starts one clean child process per thread count, because
OpenMP's thread count is fixed when YADE is imported.)"""
import argparse
import json
import os
import sys
import tempfile

from _harness import ROOT, emit, machine_header, write_page, yade_child
SURFACE = "boxes"   # the default screen surface (facets: docs/facet-artefact.md)
SIZES = [  # (strip length [m], initial particles)
    (0.09, 300), (0.18, 800), (0.45, 2000)]


def child(threads, sizes, settle_s, steps):
    sys.path.insert(0, ROOT)
    from screenlib import config as C
    from screenlib import scene
    from screenlib.yadeenv import import_yade
    yade = import_yade(threads=threads)
    O = yade.wrapper.Omega()
    rows = []
    for length, n in sizes:
        cfg = C.from_flat({"kind": "strip", "surface": SURFACE, "strip_length_m": length, "initial_particles": n,
                           "rate_per_s": 0.0, "duration_s": 10.0, "dt_safety": 0.5, "threads": threads,
                           "progress_every_s": 1e9})
        tmp = tempfile.mkdtemp(prefix="sf_bench_")
        sess = scene.build(cfg, os.path.join(tmp, "b.h5"), yade, quiet=True)
        exp = [e for e in O.engines if getattr(e, "label", "") == "sf_export"][0]
        sess.export()
        O.run(int(settle_s / O.dt), True)             # let the bed fall onto the plate
        res = {"threads": threads, "length_m": length}
        for hook in (False, True, False):
            exp.dead = not hook
            nb = sess.mass_balance()["present"]
            h0, f0 = sess.hook_time, sess.state.frames
            t0 = time.perf_counter()
            O.run(steps, True)
            wall = time.perf_counter() - t0
            key = "with" if hook else "without"
            res["particles"] = nb
            if key in res.get("_seen", ()):
                res["rate_" + key] = 0.5 * (res["rate_" + key] + nb * steps / wall)
            else:
                res["rate_" + key] = nb * steps / wall
            res.setdefault("_seen", []).append(key)
            if hook:
                res["frames"] = sess.state.frames - f0
                res["hook_s_per_frame"] = (sess.hook_time - h0) / max(1, res["frames"])
                res["hook_fraction"] = (sess.hook_time - h0) / wall
        # the export alone: the same cadence without the per-frame checkpoint (O.save)
        k_saved = sess.cfg.export.checkpoint_every_frames
        sess.cfg.export.checkpoint_every_frames = 0
        exp.dead = False
        h0, f0 = sess.hook_time, sess.state.frames
        O.run(steps, True)
        res["export_s_per_frame"] = (sess.hook_time - h0) / max(1, sess.state.frames - f0)
        sess.cfg.export.checkpoint_every_frames = k_saved
        res["contacts"] = O.interactions.countReal()
        res["steps_per_frame"] = cfg.export.every_s / O.dt
        sess.writer.close()
        rows.append(res)
    emit(rows)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="two small sizes, fewer steps")
    ap.add_argument("--out", default=os.path.join(ROOT, "docs", "dem-performance.md"))
    ap.add_argument("--child", type=int, default=0)
    ap.add_argument("--sizes", default="")
    ap.add_argument("--steps", type=int, default=6000)
    ap.add_argument("--settle", type=float, default=0.12)
    a = ap.parse_args()
    if a.child:
        return child(a.child, json.loads(a.sizes), a.settle, a.steps)
    sizes = SIZES[:2] if a.quick else SIZES
    steps = 3000 if a.quick else a.steps
    rows = []
    for th in (1, 2):
        rows += yade_child([os.path.abspath(__file__), "--child", th, "--sizes", json.dumps(sizes),
                            "--steps", steps, "--settle", a.settle], threads=th, timeout=3600)
    lines = [
        "## DEM rate (strip scene)", "",
        machine_header(script=__file__),
        "Strip 22.5 mm wide (periodic across), screen.surface = %s, settled initial bed, no feed, vibration 4 Hz / 1 mm, "
        "dt = 0.5 x PWave, %d steps measured per case.  The export hook (particles + contacts with "
        "branch vectors, one HDF5 frame) runs at its default cadence (every 0.01 s of simulated "
        "time, i.e. every ~%d steps); its share is hook time per frame / (that + the steps between two "
        "frames), from the measured times.  The 'with hook' column is the rate "
        "over the same number of steps with the hook at that cadence; the difference between the "
        "two rate columns is mostly noise on a shared machine." % (
            SURFACE, steps, round(0.01 / (0.5 * 1.004e-5))), "",
        "| threads | strip length [m] | particles | contacts | particle-steps/s without hook | "
        "with hook | hook per frame [ms] | hook share of wall time | export alone per frame [ms] | "
        "export alone share (no checkpoint) |",
        "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        step_s = r["particles"] / r["rate_without"]
        between = r["steps_per_frame"] * step_s
        share = r["hook_s_per_frame"] / (r["hook_s_per_frame"] + between)
        share_e = r["export_s_per_frame"] / (r["export_s_per_frame"] + between)
        lines.append("| %d | %.2f | %d | %d | %.3g | %.3g | %.1f | %.2f %% | %.1f | %.2f %% |" % (
            r["threads"], r["length_m"], r["particles"], r["contacts"], r["rate_without"],
            r["rate_with"], 1e3 * r["hook_s_per_frame"], 100 * share, 1e3 * r["export_s_per_frame"],
            100 * share_e))
    lines += ["", "Goal: the hook costs at most 5 % of the wall time at its default cadence.", ""]
    write_page(a.out, "dem-rate", "\n".join(lines))      # the notes and the MPI section are kept
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
