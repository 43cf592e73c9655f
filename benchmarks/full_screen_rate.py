"""The full 450 x 308 mm screen: where a step's time goes, and what each speed lever buys.

Two parts, both written to docs/full-screen-rate.md (+ docs/full_screen_rate.png):

1. levers: one bed (a frame of a full-screen run, default t = 2.0 s, or the last frame) is
   rebuilt in fresh scenes, one per variant (vibration method, dt, collider verletDist, tick
   cadence), each run for --steps steps after --warm steps, variants interleaved and repeated
   (--repeats) in ONE process per thread count (OpenMP's thread count is fixed at import):
   ratios within a process are what counts on this noisy 2-vCPU machine.  Per variant: wall
   time per step, per engine (O.timingEnabled), cost per simulated second, interactions
   (real / potential, sphere-sphere / sphere-screen), and the checkpoint (O.save) cost.
2. along: the per-frame rows that every run writes to <file>.perf.jsonl (screenlib.scene:
   cumulative wall time, beads, interactions, engine times), for each run given: beads on the
   deck, steps/s and particle-steps/s along the run.

    /usr/bin/python3 benchmarks/full_screen_rate.py levers --run RUN.h5 [--t 2.0] [--threads 1,2]
    /usr/bin/python3 benchmarks/full_screen_rate.py along LABEL=RUN.perf.jsonl [...]
    (PYTHONPATH=<project>; the levers part needs YADE, the along part only numpy + matplotlib
    if present: run it from .venv to get the figure)
"""
import argparse
import json
import os
import sys
import tempfile
import time

from _harness import ROOT, emit, machine, shown, shown_args, yade_child
from screenlib.xdmf import write_text_atomic
DOC = os.path.join(ROOT, "docs", "full-screen-rate.md")
# (label, overrides): the base case as examples/full_screen.toml sets it, then each lever alone
# and the combination examples/full_screen_fast.toml uses
VARIANTS = [
    ("base: moving, dt 0.5, verlet 0.25, tick 200, speed check 10", {}),
    ("frame", {"method": "frame"}),
    ("dt 0.7", {"dt_safety": 0.7}),
    ("tick 2000, speed check 50", {"check_every_steps": 2000, "speed_check_steps": 50}),
    ("verlet 0.1", {"verlet_fraction": 0.1}),
    ("verlet 0.5", {"verlet_fraction": 0.5}),
    ("fast: frame, dt 0.7, tick 2000, speed check 50",
     {"method": "frame", "dt_safety": 0.7, "check_every_steps": 2000, "speed_check_steps": 50}),
    ("fast + verlet 0.1", {"method": "frame", "dt_safety": 0.7, "check_every_steps": 2000,
                           "speed_check_steps": 50, "verlet_fraction": 0.1}),
]
# round 2 (--variants round2): from the fast configuration, the plate's body count
# (screen.box_layout "grid": 169 long boxes instead of 6869 pieces) and a larger dt
_FAST = {"method": "frame", "dt_safety": 0.7, "check_every_steps": 2000, "speed_check_steps": 50}
ROUND2 = [
    ("fast (pieces, dt 0.7)", dict(_FAST)),
    ("fast + grid plate", dict(_FAST, box_layout="grid")),
    ("fast + dt 0.85", dict(_FAST, dt_safety=0.85)),
    ("fast + grid + dt 0.85", dict(_FAST, box_layout="grid", dt_safety=0.85)),
    ("fast + grid + dt 1.0", dict(_FAST, box_layout="grid", dt_safety=1.0)),
]
VARIANT_SETS = {"levers": VARIANTS, "round2": ROUND2}


def load_bed(run_path, t_want):
    """Particles (lab frame) of the frame nearest t_want, with the screen motion then."""
    import h5py
    import numpy as np
    with h5py.File(run_path, "r", locking=False) as f:
        names = sorted(n for n in f["frames"] if f["frames"][n].attrs.get("complete", 0) == 1)
        times = np.array([f["frames"][n].attrs["time"] for n in names])
        k = int(np.argmin(np.abs(times - t_want))) if t_want is not None else len(names) - 1
        g = f["frames"][names[k]]
        P = {key: g["particles"][key][...] for key in ("species", "pos", "vel", "radius")}
        disp, svel = g["screen"]["displacement"][...], g["screen"]["velocity"][...]
        cfg = json.loads(f.attrs["config"])
    return float(times[k]), P, disp, svel, cfg


def interaction_census(O, sphere_cls, n_plate_ids):
    real = pot = ss_real = ss_pot = sw_real = sw_pot = 0
    long_pot = 0
    for i in O.interactions.all(False):           # all, real and potential
        b1, b2 = O.bodies[i.id1], O.bodies[i.id2]
        both = b1.shape.__class__ is sphere_cls and b2.shape.__class__ is sphere_cls
        is_real = i.isReal
        real += is_real
        pot += not is_real
        if both:
            ss_real += is_real
            ss_pot += not is_real
        else:
            sw_real += is_real
            sw_pot += not is_real
            wid = i.id1 if b1.shape.__class__ is not sphere_cls else i.id2
            long_pot += (not is_real) and wid in n_plate_ids
    return {"real": real, "potential": pot, "ss_real": ss_real, "ss_potential": ss_pot,
            "screen_real": sw_real, "screen_potential": sw_pot, "long_bar_potential": long_pot}


def child(threads, run_path, t_want, steps, warm, repeats, variants="levers"):
    sys.path.insert(0, ROOT)
    import numpy as np
    from screenlib import config as C
    from screenlib import geometry as geo
    from screenlib import scene
    from screenlib.yadeenv import import_yade
    yade = import_yade(threads=threads)
    O = yade.wrapper.Omega()
    t_bed, P, disp, svel, cfg0 = load_bed(run_path, t_want)
    out = {"threads": threads, "t_bed": t_bed, "beads": int(len(P["radius"])), "variants": []}
    for rep in range(repeats):
        for label, over in VARIANT_SETS[variants]:
            flat = {"kind": "full", "surface": "boxes", "rate_per_s": 0.0, "initial_particles": 0,
                    "duration_s": 100.0, "progress_every_s": 1e9, "threads": threads,
                    "checkpoint_every_frames": 0, "every_s": 1e3, "perf_log": False}
            flat.update(over)
            cfg = C.from_flat(flat)
            tmp = tempfile.mkdtemp(prefix="sf_fsr_")
            sess = scene.build(cfg, os.path.join(tmp, "b.h5"), yade, quiet=True)
            # the bed at rest relative to the screen at its position then, in this scene's frame
            d0, v0 = sess.screen_motion()
            rel_v = P["vel"] - svel
            if cfg.vibration.method == "frame":
                pos, vel = P["pos"] - disp, rel_v
            else:
                pos, vel = P["pos"] - disp + d0, rel_v + v0
            for s in (scene.SMALL, scene.LARGE):
                m = P["species"] == s
                sess._add_spheres([s] * int(m.sum()), pos[m], (0.0, 0.0, 0.0))
            ids = sorted(sess.sphere_ids) if sess.sphere_ids else [b.id for b in O.bodies
                                                                   if b.shape.__class__ is yade.wrapper.Sphere]
            order = np.concatenate([np.flatnonzero(P["species"] == s) for s in (scene.SMALL, scene.LARGE)])
            for bid, k in zip(ids, order):
                O.bodies[bid].state.vel = tuple(map(float, vel[k]))
            sess.export()
            O.run(warm, True)
            O.timingEnabled = True
            for e in O.engines:
                e.execTime = 0
            t0 = time.perf_counter()
            O.run(steps, True)
            wall = time.perf_counter() - t0
            eng = {(getattr(e, "label", "") or e.__class__.__name__): e.execTime / 1e9 / steps for e in O.engines}
            O.timingEnabled = False
            row = {"label": label, "rep": rep, "overrides": over, "dt": O.dt, "wall_per_step": wall / steps,
                   "cost_per_sim_s": wall / steps / O.dt, "engines_per_step": eng,
                   "beads": sum(1 for _ in sess._live_spheres())}
            if rep == 0:
                row["census"] = interaction_census(O, yade.wrapper.Sphere, set(sess.screen_ids[:sess.n_plate]))
                t1 = time.perf_counter()
                O.save(os.path.join(tmp, "ck.yade.bin"))
                row["checkpoint_s"] = time.perf_counter() - t1
                row["checkpoint_bytes"] = os.path.getsize(os.path.join(tmp, "ck.yade.bin"))
                t1 = time.perf_counter()
                for _ in range(3):
                    sess._spheres()
                row["gather_s"] = (time.perf_counter() - t1) / 3
            out["variants"].append(row)
            sess.writer.close()
            print("# %d threads rep %d %-40s %.3f ms/step %.0f s per sim s" % (
                threads, rep, label, 1e3 * wall / steps, wall / steps / O.dt), file=sys.stderr, flush=True)
    emit(out)


def levers(a):
    results = []
    t_start = time.time()
    m0 = machine()
    for th in [int(x) for x in a.threads.split(",")]:
        cmd = [os.path.abspath(__file__), "child", "--threads", th, "--run", a.run, "--steps", a.steps,
               "--warm", a.warm, "--repeats", a.repeats, "--variants", a.variants]
        if a.t is not None:
            cmd += ["--t", a.t]
        results.append(yade_child(cmd, threads=th, timeout=7200, stderr=None))   # progress on stderr
    meta = {"date": m0["date"], "host": m0["host"], "cpus": m0["cpus"],
            "minutes": (time.time() - t_start) / 60, "load_start": m0["load"], "load_end": machine()["load"],
            "run": shown(a.run),
            "steps": a.steps, "warm": a.warm, "repeats": a.repeats, "variants": a.variants}
    js = os.path.join(ROOT, "docs", "full_screen_levers%s.json" % ("" if a.variants == "levers" else "_" + a.variants))
    with open(js, "w") as fh:
        json.dump({"meta": meta, "results": results}, fh, indent=1)
    print(render_levers(meta, results, VARIANT_SETS[a.variants]))
    return 0


def _median(xs):
    xs = sorted(xs)
    n = len(xs)
    return xs[n // 2] if n % 2 else 0.5 * (xs[n // 2 - 1] + xs[n // 2])


def render_levers(meta, results, variants=VARIANTS):
    lines = ["## Levers (one bed, fresh scenes, ratios within one process)", "",
             "`benchmarks/full_screen_rate.py levers --run %s`, %s, %s (%s CPUs), %.0f min; load average "
             "%.1f at the start, %.1f at the end.  Bed: the frame at t = %.2f s of that run (%d beads), "
             "rebuilt without contact history, %d warm-up steps then %d measured steps per variant, "
             "%d repeats interleaved (the table gives the median).  **Cost** = wall seconds per "
             "simulated second (the rate that decides a run's time); **x base** = base cost / cost." % (
                 meta["run"], meta["date"], meta["host"], meta["cpus"], meta["minutes"], meta["load_start"],
                 meta["load_end"], results[0]["t_bed"], results[0]["beads"], meta["warm"], meta["steps"],
                 meta["repeats"]), "",
             "| threads | variant | dt [us] | ms/step | cost [s/sim s] | x base | iloop | newton | collider | "
             "screen motion | tick | speed check | interactions real / potential (screen potential) | gather [ms] |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for res in results:
        by = {}
        for r in res["variants"]:
            by.setdefault(r["label"], []).append(r)
        base = _median([r["cost_per_sim_s"] for r in by[variants[0][0]]])
        for label, _ in variants:
            rs = by[label]
            r0 = [r for r in rs if "census" in r][0]
            e = {k: _median([r["engines_per_step"].get(k, 0.0) for r in rs]) for k in rs[0]["engines_per_step"]}
            py = sum(v for k, v in e.items() if k.startswith("sf_"))
            mot = e.get("vib", 0.0) + e.get("sf_gravity", 0.0)
            c = r0["census"]
            cost = _median([r["cost_per_sim_s"] for r in rs])
            lines.append("| %d | %s | %.2f | %.3f | %.0f | %.2f | %.3f | %.3f | %.3f | %.3f | %.3f | %.3f | %d / %d (%d) | %.1f |" % (
                res["threads"], label, 1e6 * rs[0]["dt"], 1e3 * _median([r["wall_per_step"] for r in rs]),
                cost, base / cost, 1e3 * e.get("iloop", 0), 1e3 * e.get("newton", 0),
                1e3 * e.get("collider", 0), 1e3 * mot, 1e3 * e.get("sf_tick", 0), 1e3 * e.get("sf_speed", 0),
                c["real"], c["potential"],
                c["screen_potential"], 1e3 * r0["gather_s"]))
        r0 = [r for r in res["variants"] if "checkpoint_s" in r][0]
        lines.append("")
        lines.append("%d threads: one checkpoint (O.save) of this bed takes %.2f s and %.1f MB; potential "
                     "interactions with plate boxes: %d (full-length bar rows included)." % (
                         res["threads"], r0["checkpoint_s"], r0["checkpoint_bytes"] / 1e6,
                         r0["census"]["long_bar_potential"]))
        lines.append("")
    lines.append("Engine columns: ms per step (O.timingEnabled).  'screen motion' = HarmonicMotionEngine "
                 "(moving) or the g(t) PyRunner (frame); 'tick' = feed, removal, guard and progress "
                 "(every guard.check_every_steps); 'speed check' = the kinetic-energy guard every 10 steps.")
    return "\n".join(lines) + "\n"


def read_perf(path):
    rows = []
    with open(path) as fh:
        for ln in fh:
            try:
                rows.append(json.loads(ln))
            except ValueError:
                break
    return rows


def read_progress_log(path, dt):
    """Rows like the perf log's from the progress lines of a run's console log (runs made
    before the perf log existed): each line gives t and the steps/s since its segment began
    (a start or a resume), so the wall time at each line is (iterations since the segment's
    start) / rate, accumulated over segments.  No engine times."""
    import re
    pat = re.compile(r"t = ([0-9.eE+-]+) / \S+ s\s+particles (\d+).*?([0-9.]+) steps/s")
    rows, seg_t0, seg_wall0, last_wall, t_prev = [], None, 0.0, 0.0, -1.0
    with open(path) as fh:
        for ln in fh:
            if ln.startswith("resumed ") or ln.startswith("scene "):
                m = re.search(r"at t = ([0-9.eE+-]+) s", ln)
                seg_t0 = float(m.group(1)) if m else 0.0
                rows = [r for r in rows if r["t"] <= seg_t0 + 1e-12]
                seg_wall0 = rows[-1]["wall_s"] if rows else 0.0
                continue
            m = pat.search(ln)
            if not m or seg_t0 is None:
                continue
            t, n, rate = float(m.group(1)), int(m.group(2)), float(m.group(3))
            if rate <= 0 or t <= t_prev - 1e-12 and rows and t <= rows[-1]["t"]:
                continue
            wall = seg_wall0 + (t - seg_t0) / dt / rate
            rows.append({"t": t, "iter": int(round(t / dt)), "wall_s": wall, "beads": n, "threads": None})
            t_prev = t
    return rows


def along(a):
    import numpy as np
    series = []
    for spec in a.perf:
        label, path = spec.rsplit("=", 1) if "=" in spec else (os.path.basename(spec), spec)
        if path.startswith("log:"):       # log:DT:PATH, a console log of progress lines
            _, dt, path = path.split(":", 2)
            rows = read_progress_log(path, float(dt))
        else:
            rows = read_perf(path)
        if len(rows) < 3:
            print("%s: fewer than 3 rows" % path, file=sys.stderr)
            return 2
        series.append((label, path, rows))
    lines = ["## Along the run (from each run's <file>.perf.jsonl)", "",
             "`benchmarks/full_screen_rate.py along %s`, %s.  Each row is the mean over a window of "
             "simulated time: beads on the deck, steps/s and particle-steps/s, wall-clock share of the "
             "interaction loop, Newton, collider and the Python hooks (where the run had engine "
             "timing on)." % (" ".join(shown_args(a.perf)), time.strftime("%Y-%m-%d")), ""]
    fig_data = []
    for label, path, rows in series:
        t = np.array([r["t"] for r in rows])
        it = np.array([r["iter"] for r in rows], float)
        w = np.array([r["wall_s"] for r in rows])
        n = np.array([r["beads"] for r in rows], float)
        lines += ["### %s" % label, "", "threads %s, %d frames, %.1f s simulated in %.1f min wall (%.0f s)." % (
            rows[-1].get("threads"), len(rows), t[-1], w[-1] / 60, w[-1]), "",
            "| t [s] | beads | steps/s | particle-steps/s | iloop | newton | collider | python hooks |",
            "|---|---|---|---|---|---|---|---|"]
        edges = np.arange(0.0, t[-1] + 1e-9, a.window)
        for t0, t1 in zip(edges[:-1], edges[1:]):
            m = (t > t0 + 1e-9) & (t <= t1 + 1e-9)
            if m.sum() < 1:
                continue
            j = np.flatnonzero(m)
            i0 = j[0] - 1 if j[0] > 0 else j[0]
            dw, di = w[j[-1]] - w[i0], it[j[-1]] - it[i0]
            if dw <= 0 or di <= 0:
                continue
            beads = float(n[j].mean())
            sh = {}
            for k in ("iloop", "newton", "collider"):
                v = [rows[q].get("engines_s", {}).get(k) for q in j]
                sh[k] = (100 * sum(v) / dw) if all(x is not None for x in v) else None
            pv = [sum(x for kk, x in rows[q].get("engines_s", {}).items() if kk.startswith("sf_"))
                  if "engines_s" in rows[q] else None for q in j]
            sh["py"] = (100 * sum(pv) / dw) if all(x is not None for x in pv) else None
            f = lambda x: "-" if x is None else "%.0f %%" % x
            lines.append("| %.2f-%.2f | %.0f | %.0f | %.3g | %s | %s | %s | %s |" % (
                t0, t1, beads, di / dw, beads * di / dw, f(sh["iloop"]), f(sh["newton"]),
                f(sh["collider"]), f(sh["py"])))
            fig_data.append((label, 0.5 * (t0 + t1), beads, di / dw, beads * di / dw))
        lines.append("")
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(1, 3, figsize=(13, 3.6))
        for label, *_ in series:
            d = np.array([r[1:] for r in fig_data if r[0] == label])
            ax[0].plot(d[:, 0], d[:, 1], "o-", label=label)
            ax[1].plot(d[:, 0], d[:, 2], "o-", label=label)
            ax[2].plot(d[:, 0], d[:, 3] / 1e6, "o-", label=label)
        for x, yl in zip(ax, ("beads on the deck", "steps / s (wall)", "particle-steps / s [1e6]")):
            x.set_xlabel("simulated time t [s]")
            x.set_ylabel(yl)
            x.grid(alpha=0.3)
        ax[0].legend(fontsize=7)
        fig.suptitle("Full screen (450 x 308 mm, 7000 beads/s): rate along the run", fontsize=10)
        fig.tight_layout()
        fig.savefig(os.path.join(ROOT, "docs", "full_screen_rate.png"), dpi=110)
        lines.append("![rate along the run](full_screen_rate.png)")
        lines.append("")
    except ImportError:
        pass
    write_text_atomic(os.path.join(ROOT, "docs", "full-screen-along.md"), "\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


def main():
    ap = argparse.ArgumentParser()
    sub = ap.add_subparsers(dest="cmd", required=True)
    for name in ("levers", "child"):
        p = sub.add_parser(name)
        p.add_argument("--run", required=True)
        p.add_argument("--t", type=float, default=2.0)
        p.add_argument("--threads", default="1,2")
        p.add_argument("--steps", type=int, default=2000)
        p.add_argument("--warm", type=int, default=1000)
        p.add_argument("--repeats", type=int, default=2)
        p.add_argument("--variants", choices=sorted(VARIANT_SETS), default="levers",
                       help="levers: each lever of examples/full_screen.toml alone (docs table 1); "
                            "round2: the grid plate and dt 0.85-1.0 on top of it")
    p = sub.add_parser("along")
    p.add_argument("perf", nargs="+")
    p.add_argument("--window", type=float, default=0.25)
    a = ap.parse_args()
    if a.cmd == "child":
        return child(int(a.threads), a.run, a.t, a.steps, a.warm, a.repeats, a.variants)
    if a.cmd == "levers":
        return levers(a)
    return along(a)


if __name__ == "__main__":
    sys.exit(main())
