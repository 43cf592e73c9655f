"""YADE and LIGGGHTS on the same scene: the along-x measures and the CG profiles of each engine,
each difference set beside the seed-to-seed scatter of each engine.

    .venv/bin/python benchmarks/engine_parity.py run --engine liggghts --scenes full,strip7k --seeds 1,2,3
    .venv/bin/python benchmarks/engine_parity.py run --engine yade --scenes full,strip7k --seeds 1,2,3
    .venv/bin/python benchmarks/engine_parity.py compare [--t0 1.5]      # -> docs/engines-parity.md

`run` starts one run at a time (1 thread / 1 rank each), skips finished runs and resumes killed
ones (`screenflow run --resume`), so the command can be repeated after an interruption.
Scenes: `full` = examples/full_screen.toml (the stated base case, the levers of docs/full-screen-
rate.md); `strip7k` = examples/base_case_strip.toml with the thesis-depth feed and the same
levers (yade_scripts/sweeps/thesis_strip_7k.table, f04_a1.0).  Runs go to runs/parity/ENGINE/.

`compare` reads them: h(x), <V>(x) and the passage of fines along x in 45 mm windows over the
deck's width (the central 200 mm on the full screen, as benchmarks/full_screen_accuracy.py), and
phi(z), u_x(z) at x = 67.5, 157.5, 247.5 mm (Gaussian CG, w = 3 mm, cut-off 3w), averaged over
t >= t0.  For each measure: the engines' seed means, the difference of the means, and each
engine's seed scatter (standard deviation over seeds); the test: |difference| against
2 sqrt(s_Y^2/n_Y + s_L^2/n_L) (about a 95 % two-sample bound; postproc.seeds.two_sample), window
by window.
"""
import argparse
import json
import os
import subprocess
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

SCENES = {
    "full": ("examples/full_screen.toml", ["threads=1"]),
    "strip7k": ("examples/base_case_strip.toml",
                ["rate_per_s=14000", "small_volume_fraction=0.17763", "feed_height_m=0.04",
                 "method=frame", "box_layout=grid", "dt_safety=0.7", "check_every_steps=2000",
                 "speed_check_steps=50", "threads=1"]),
}
# the deck bookkeeping (windows, band, h, <V>) is postproc.steady's: one definition for the
# benchmark and `screenflow steady`
from postproc.steady import BAND, D_MEAN, DX, PHI_BULK, deck_mask, window_sums, x_edges  # noqa: E402
from postproc.seeds import group_stats, two_sample  # noqa: E402
XS = (0.0675, 0.1575, 0.2475)


def run_dir(out, engine, scene, seed):
    return os.path.join(out, engine, "%s_s%d" % (scene, seed))


def cmd_run(a):
    for scene in a.scenes.split(","):
        toml, sets = SCENES[scene]
        for seed in (int(s) for s in a.seeds.split(",")):
            d = run_dir(a.out, a.engine, scene, seed)
            stem = os.path.splitext(os.path.basename(toml))[0]
            h5 = os.path.join(d, stem + ".h5")
            if os.path.exists(h5):
                from screenlib.schema import read_status
                if read_status(h5) == "finished":
                    print("engine_parity: %s finished, skipped" % h5, flush=True)
                    continue
            cmd = [os.path.join(ROOT, ".venv", "bin", "screenflow"), "run", os.path.join(ROOT, toml),
                   "--out", d, "--set", "engine=%s" % a.engine, "--set", "seed=%d" % seed]
            for s in sets + list(a.set):
                cmd += ["--set", s]
            if os.path.exists(h5):
                cmd.append("--resume")
            print("engine_parity: " + " ".join(cmd), flush=True)
            t = time.time()
            rc = subprocess.call(cmd)
            print("engine_parity: rc %d, %.1f min" % (rc, (time.time() - t) / 60), flush=True)


def along(run, t0, t1=None, stride=1):
    """h/d, <V> and passage of fines in 45 mm windows (screen frame), frames (every stride-th)
    and passage rows with t0 <= t <= t1 (t1 None: the last frame)."""
    L, W, px, py = run.plate
    rho = run.config["material"]["particle_density_kg_m3"]
    band = min(BAND, W)
    edges = x_edges(L, DX)
    nx = len(edges) - 1
    vol, mom, mass = np.zeros(nx), np.zeros(nx), np.zeros(nx)
    n = 0
    for fr in run.frames(t0=t0, t1=t1, stride=stride, screen=True):
        P = fr.particles
        r = P["radius"]
        v = (4.0 / 3.0) * np.pi * r ** 3
        keep = deck_mask(P["pos"], r, L, W, BAND)
        s = window_sums(P["pos"][keep, 0], v[keep], rho * v[keep], P["vel"][keep, 0], edges)
        vol += s[0]
        mass += s[1]
        mom += s[2]
        n += 1
    if n == 0:
        raise SystemExit("%s: no frame at %g <= t <= %s s" % (run.path, t0, "the end" if t1 is None else "%g" % t1))
    h = vol / n / (DX * band * PHI_BULK)
    with np.errstate(invalid="ignore", divide="ignore"):
        V = mom / mass
    pas = run.passage
    R = np.asarray(run.screen_axes, float)
    o = np.asarray(run.screen_origin, float)
    pp = (np.asarray(pas["pos"], float) - o) @ R.T          # lab -> screen frame
    t_end = float(run.times[-1]) if t1 is None else min(float(t1), float(run.times[-1]))
    m = (pas["kind"] == 0) & (pas["time"] >= t0) & (pas["time"] <= t_end) & (pas["species"] == 0)
    kk = np.clip(np.searchsorted(edges, pp[m, 0], side="right") - 1, 0, nx - 1)
    rate = np.bincount(kk, minlength=nx) / max(t_end - t0, 1e-9) / (DX * W)
    return {"x": (0.5 * (edges[:-1] + edges[1:])).tolist(), "h_over_d": (h / D_MEAN).tolist(),
            "V": V.tolist(), "passage_small": rate.tolist(), "frames": n}


def profiles(run, t0, width=3e-3, t1=None, stride=1):
    """phi(z) and u_x(z) at XS (45 mm windows, the central band), frames t0 <= t <= t1 (every
    stride-th)."""
    from postproc.cg.views import CGConfig, DepthProfile
    L, W, _, _ = run.plate
    band = min(BAND, W)
    z = np.arange(0.0, 0.03 + 1e-9, 5e-4)
    cfg = CGConfig(width=width, cutoff=3.0, gradients=False)
    out = {}
    for x in XS:
        prof = DepthProfile(z, x_window=(x - 0.5 * DX, x + 0.5 * DX),
                            y_window=(0.5 * (W - band), 0.5 * (W + band)), config=cfg)
        prof.compute_series(run.frames(t0=t0, t1=t1, stride=stride), keep_series=False)
        f = prof.fields
        out["%.4f" % x] = {"z": z.tolist(), "phi": np.asarray(f.volume_fraction).tolist(),
                           "u_x": np.asarray(f.velocity)[:, 0].tolist()}
    return out


def measure(path, t0, t1=None, stride=1):
    """along() and profiles() of one run over t0 <= t <= t1 (every stride-th frame), with its
    wall time (perf log), last frame's time, seed and time steps."""
    from postproc.io import open_run
    run = open_run(path)
    try:
        r = along(run, t0, t1, stride)
        r["profiles"] = profiles(run, t0, t1=t1, stride=stride)
        perf = os.path.splitext(path)[0] + ".perf.jsonl"
        if os.path.exists(perf):
            rows = [json.loads(ln) for ln in open(perf)]
            r["wall_min"] = rows[-1]["wall_s"] / 60
        r["t_last"] = float(run.times[-1])
        r["seed"] = run.config["feed"]["seed"]
        r["steps"] = int(round(r["t_last"] / float(run.dt)))
    finally:
        run.close()
    return r


def _from_accuracy_json(path, labels):
    """YADE full-screen runs measured earlier by benchmarks/full_screen_accuracy.py with the same
    windows, band, t0 and CG settings (its `along`/`profiles`; the seeds 1 and 2 of
    examples/full_screen.toml are its rows "grid" and "grid (seed 2)")."""
    with open(path) as fh:
        d = json.load(fh)
    out = []
    for r in d["runs"]:
        if r["label"] not in labels:
            continue
        prof = {}
        for x in XS:
            key = min(r["profiles"], key=lambda k: abs(float(k) - x))
            prof["%.4f" % x] = r["profiles"][key]
        out.append({"x": r["x"], "h_over_d": r["h_over_d"], "V": r["V"],
                    "passage_small": r["passage_rate_small"], "frames": r["frames"],
                    "profiles": prof, "wall_min": r.get("wall_min", float("nan")),
                    "seed": r["config"]["seed"], "source": os.path.basename(path) + ": " + r["label"]})
    return out


def stats(values):
    """(seed mean, seed standard deviation) over the runs (postproc.seeds.group_stats)."""
    g = group_stats(values)
    return g.mean, g.sd


def cmd_compare(a):
    import glob
    res = {}
    for scene in SCENES:
        for eng in ("yade", "liggghts"):
            paths = sorted(glob.glob(os.path.join(a.out, eng, scene + "_s*", "*.h5")))
            done = []
            for p in paths:
                from screenlib.schema import read_status
                if read_status(p) != "finished":
                    print("engine_parity: %s not finished, left out" % p)
                    continue
                done.append(measure(p, a.t0))
            if scene == "full" and eng == "yade" and a.yade_full_json:
                done = _from_accuracy_json(a.yade_full_json, a.yade_full_labels.split("|")) + done
            if done:
                res[(scene, eng)] = done
    lines = ["# YADE and LIGGGHTS on the same scene", "",
             "Written by `benchmarks/engine_parity.py compare --t0 %g` on %s from the runs of "
             "`benchmarks/engine_parity.py run` (one run at a time, 1 thread / 1 rank).  Frames "
             "with t >= %g s; 45 mm windows along x; h = solid volume / (area x 0.55), d = 4 mm; "
             "profiles: Gaussian CG, w = 3 mm.  Mean over seeds; s = seed-to-seed standard "
             "deviation; a difference is flagged (**) where |mean_Y - mean_L| > 2 sqrt(s_Y^2/n_Y + "
             "s_L^2/n_L)." % (a.t0, time.strftime("%Y-%m-%d %H:%M"), a.t0), ""]
    summary = {}
    for scene in SCENES:
        Y, Lg = res.get((scene, "yade"), []), res.get((scene, "liggghts"), [])
        if not Y or not Lg:
            lines += ["## %s" % scene, "", "Not compared: %d YADE and %d LIGGGHTS finished runs." % (len(Y), len(Lg)), ""]
            continue
        x = np.array(Y[0]["x"])
        src = [r["source"] for r in Y if "source" in r]
        lines += ["## %s (YADE: %d seeds, LIGGGHTS: %d seeds)" % (scene, len(Y), len(Lg)), ""]
        if src:
            lines += ["YADE seeds measured earlier, same definitions (%s): %s." % (
                "benchmarks/full_screen_accuracy.py", "; ".join(src)), ""]
        lines += [
                  "| engine | seeds | wall [min] each | frames used |", "|---|---|---|---|"]
        for eng, rr in (("YADE", Y), ("LIGGGHTS", Lg)):
            lines.append("| %s | %s | %s | %s |" % (eng, ",".join(str(r["seed"]) for r in rr),
                                                 ", ".join("%.1f" % r.get("wall_min", float("nan")) for r in rr),
                                                 ", ".join(str(r["frames"]) for r in rr)))
        sc = {}
        flagged = {}
        for key in ("h_over_d", "V", "passage_small"):
            gy, gl = group_stats([r[key] for r in Y]), group_stats([r[key] for r in Lg])
            d = two_sample(gy, gl)
            sc[key] = (gy.mean, gy.sd, gl.mean, gl.sd, d.flagged)
            flagged[key] = d.n_flagged
        lines += ["", "| x [mm] | h/d YADE | h/d LIGGGHTS | <V> YADE [m/s] | <V> LIGGGHTS | fines through YADE [1/(s m^2)] | LIGGGHTS |",
                  "|---|---|---|---|---|---|---|"]
        for i in range(len(x)):
            cells = []
            for key, fmt in (("h_over_d", "%.2f"), ("V", "%.3f"), ("passage_small", "%.3g")):
                my, sy, ml, sl, beyond = sc[key]
                flag = "**" if beyond[i] else ""
                cells += [(fmt + " +- " + fmt) % (my[i], sy[i]), flag + (fmt + " +- " + fmt) % (ml[i], sl[i]) + flag]
            lines.append("| %.0f | " % (1e3 * x[i]) + " | ".join(cells) + " |")
        prof_rows = []
        for key in Y[0]["profiles"]:
            for q in ("phi", "u_x"):
                gy = group_stats([r["profiles"][key][q] for r in Y])
                gl = group_stats([r["profiles"][key][q] for r in Lg])
                my, sy, ml, sl = gy.mean, gy.sd, gl.mean, gl.sd
                m = my > 0.05 if q == "phi" else stats([r["profiles"][key]["phi"] for r in Y])[0] > 0.05
                beyond = two_sample(gy, gl).flagged
                rms_d = float(np.sqrt(np.nanmean((my[m] - ml[m]) ** 2))) if m.any() else float("nan")
                rms_sy = float(np.sqrt(np.nanmean(sy[m] ** 2))) if m.any() else float("nan")
                rms_sl = float(np.sqrt(np.nanmean(sl[m] ** 2))) if m.any() else float("nan")
                nflag = int(np.sum(beyond[m]))
                prof_rows.append((key, q, rms_d, rms_sy, rms_sl, nflag, int(m.sum())))
        lines += ["", "Profiles (z points where YADE's phi > 0.05):", "",
                  "| x [mm] | field | rms difference of the means | rms seed s YADE | rms seed s LIGGGHTS | points beyond the bound |",
                  "|---|---|---|---|---|---|"]
        for key, q, d, sy, sl, nf, nm in prof_rows:
            lines.append("| %.1f | %s | %.4f | %.4f | %.4f | %d of %d |" % (1e3 * float(key), q, d, sy, sl, nf, nm))
        summary[scene] = {"flagged_windows": flagged, "windows": len(x), "profiles": prof_rows,
                          "yade": Y, "liggghts": Lg}
        lines += ["", "Windows beyond the bound: h %d, <V> %d, fines through %d of %d." % (
            flagged["h_over_d"], flagged["V"], flagged["passage_small"], len(x)), ""]
        try:
            import matplotlib
            matplotlib.use("Agg")
            import matplotlib.pyplot as plt
            fig, ax = plt.subplots(1, 4, figsize=(15, 3.6))
            for rr, lab, c in ((Y, "YADE", "C0"), (Lg, "LIGGGHTS", "C3")):
                for j, r in enumerate(rr):
                    kw = dict(color=c, alpha=0.7, label=lab if j == 0 else None)
                    ax[0].plot(1e3 * x, r["h_over_d"], "o-", ms=3, **kw)
                    ax[1].plot(1e3 * x, r["V"], "o-", ms=3, **kw)
                    key = "%.4f" % XS[0]
                    pz = 1e3 * np.array(r["profiles"][key]["z"])
                    ax[2].plot(r["profiles"][key]["phi"], pz, **kw)
                    ax[3].plot(r["profiles"][key]["u_x"], pz, **kw)
            ax[0].set_ylabel("h / d"); ax[1].set_ylabel("<V> [m/s]")
            ax[0].set_xlabel("x [mm]"); ax[1].set_xlabel("x [mm]")
            ax[2].set_xlabel("phi at x = %.1f mm" % (1e3 * XS[0])); ax[3].set_xlabel("u_x [m/s]")
            ax[2].set_ylabel("z [mm]")
            for q in ax:
                q.grid(alpha=0.3)
            ax[0].legend(fontsize=8)
            fig.suptitle(scene)
            fig.tight_layout()
            png = os.path.join(ROOT, "docs", "engines_parity_%s.png" % scene)
            fig.savefig(png, dpi=110)
            plt.close(fig)
            lines += ["![%s](engines_parity_%s.png)" % (scene, scene), ""]
        except ImportError:
            pass
    out = os.path.join(ROOT, "docs", "engines-parity.md")
    with open(out, "w") as fh:
        fh.write("\n".join(lines) + "\n")
    with open(os.path.join(ROOT, "docs", "engines-parity.json"), "w") as fh:
        json.dump(summary, fh, default=float)
    print("\n".join(lines))


def cmd_levers(a):
    """Single-lever runs of one scene against the base runs (same scene, same engine: mean and
    seed scatter, wall time) and, when given, against the reference engine's runs."""
    import glob
    from screenlib.schema import read_status

    def finished(pattern):
        return [p for p in sorted(glob.glob(pattern)) if read_status(p) == "finished"]
    base = [measure(p, a.t0) for p in finished(a.base)]
    if len(base) < 2:
        raise SystemExit("engine_parity levers: need at least two base runs for a scatter, found %d" % len(base))
    ref = [measure(p, a.t0) for p in finished(a.reference)] if a.reference else []
    import h5py

    def settings(cfg):
        return {"G": cfg["material"]["particle_shear_modulus_pa"], "dt_safety": cfg["time"]["dt_safety"],
                      "mesh_max_pitches": cfg.get("liggghts", {}).get("mesh_max_pitches"),
                      "skin_fraction": cfg.get("liggghts", {}).get("skin_fraction"),
                      "method": cfg["vibration"]["method"], "rolling": cfg["material"]["rolling_model"],
                      "e_pp": cfg["material"]["restitution_pp"], "e_ps": cfg["material"]["restitution_ps"]}
    with h5py.File(finished(a.base)[0], "r") as f:
        base_set = settings(json.loads(f.attrs["config"]))
    lev = []
    for p in finished(a.runs):
        r = measure(p, a.t0)
        r["label"] = os.path.relpath(p, a.levers_root).split(os.sep)[0]
        with h5py.File(p, "r") as f:
            r["lever"] = settings(json.loads(f.attrs["config"]))
        r["changed"] = {k: v for k, v in r["lever"].items() if base_set.get(k) != v}
        lev.append(r)
    wall0 = np.nanmean([r.get("wall_min", np.nan) for r in base])
    bed = np.array(stats([r["h_over_d"] for r in base])[0]) > 0.05

    def distance(r, group):
        """Per measure: the largest |r - mean(group)| over the windows, in units of the group's
        seed scatter; profiles: rms difference over z / rms scatter (largest of the positions)."""
        row = {}
        for key in ("h_over_d", "V", "passage_small"):
            m, sd = stats([b[key] for b in group])
            with np.errstate(invalid="ignore", divide="ignore"):
                z = np.abs(np.array(r[key], float) - m) / np.where(sd > 0, sd, np.nan)
            row[key] = float(np.nanmax(z[bed])) if np.any(np.isfinite(z[bed])) else float("nan")
        for q in ("phi", "u_x"):
            vals = []
            for key in group[0]["profiles"]:
                m, sd = stats([b["profiles"][key][q] for b in group])
                mk = stats([b["profiles"][key]["phi"] for b in group])[0] > 0.05
                dd = np.array(r["profiles"][key][q], float)[mk] - m[mk]
                vals.append(float(np.sqrt(np.nanmean(dd ** 2)) / max(np.sqrt(np.nanmean(sd[mk] ** 2)), 1e-12)))
            row[q] = max(vals)
        return row

    def means(r):
        return "h/d %.2f, <V> %.3f" % (float(np.nanmean(np.array(r["h_over_d"])[bed][:4])),
                                        float(np.nanmean(np.array(r["V"])[bed][:4])))
    lines = ["# %s" % a.title, "",
             "Written by `benchmarks/engine_parity.py levers --t0 %g --base %s --runs %s%s` on %s.  Base: %d "
             "runs (seeds %s, mean wall %.1f min); each lever run (seed 1) changes one setting.  Speed-up: "
             "the base runs' mean wall time over the lever run's; the runs shared the machine with other "
             "runs and tests in different amounts, so this column is indicative only; `steps` (the time "
             "steps the run took) is exact.  Accuracy: per measure, the largest |lever - mean| over the 45 mm windows "
             "with a bed, in units of the seed scatter s of the base runs (above ~2: beyond the scatter); "
             "profiles phi(z), u_x(z): rms difference over z / rms scatter, the largest of three positions.%s" % (
                 a.t0, os.path.relpath(a.base, ROOT), os.path.relpath(a.runs, ROOT),
                 (" --reference %s" % os.path.relpath(a.reference, ROOT)) if a.reference else "",
                 time.strftime("%Y-%m-%d %H:%M"), len(base), ",".join(str(r["seed"]) for r in base), wall0,
                 ("  Against the reference (%d runs of the other engine): the same distances in units of its "
                  "scatter; the base itself is listed first." % len(ref)) if ref else ""), "",
             "| run | setting | wall [min] | speed-up (wall) | steps | mean h/d, <V> (first 4 windows) | vs base: h | <V> | fines | phi(z) | u_x(z) |%s" % (
                 " vs reference: h | <V> | phi(z) | u_x(z) |" if ref else ""),
             "|---|---|---|---|---|---|---|---|---|---|---|" + ("---|---|---|---|" if ref else "")]
    steps0 = np.mean([r["steps"] for r in base])
    out = []
    rows = [("base mean", "", None)] + [(r["label"], r, r) for r in lev]
    for label, r, _ in rows:
        if r == "":
            if ref:
                m = {k: np.mean([b[k] for b in base], axis=0).tolist() for k in ("h_over_d", "V", "passage_small")}
                m["profiles"] = {key: {q: np.mean([b["profiles"][key][q] for b in base], axis=0).tolist()
                                       for q in ("phi", "u_x")} for key in base[0]["profiles"]}
                dr = distance(m, ref)
                lines.append("| base mean (%d seeds) | the defaults | %.1f | 1.00x | %d | %s | - | - | - | - | - | %.1f | %.1f | %.1f | %.1f |" % (
                    len(base), wall0, steps0, means(m), dr["h_over_d"], dr["V"], dr["phi"], dr["u_x"]))
            continue
        d = distance(r, base)
        lv = r["lever"]
        setting = ", ".join("%s %s (was %s)" % (k, v, base_set.get(k)) for k, v in r["changed"].items()) or "-"
        cells = "| %s | %s | %.1f | %.2fx | %d | %s | %.1f | %.1f | %.1f | %.1f | %.1f |" % (
            label, setting, r.get("wall_min", float("nan")), wall0 / r.get("wall_min", float("nan")), r["steps"], means(r),
            d["h_over_d"], d["V"], d["passage_small"], d["phi"], d["u_x"])
        if ref:
            dr = distance(r, ref)
            cells += " %.1f | %.1f | %.1f | %.1f |" % (dr["h_over_d"], dr["V"], dr["phi"], dr["u_x"])
            d["vs_reference"] = dr
        lines.append(cells)
        out.append({"label": label, "lever": lv, "wall_min": r.get("wall_min"), "vs_base": d})
    with open(a.page, "w") as fh:
        fh.write("\n".join(lines) + "\n")
    with open(os.path.splitext(a.page)[0] + ".json", "w") as fh:
        json.dump(out, fh, default=float)
    print("\n".join(lines))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run")
    r.add_argument("--engine", choices=("yade", "liggghts"), required=True)
    r.add_argument("--scenes", default="full,strip7k")
    r.add_argument("--seeds", default="1,2,3")
    r.add_argument("--set", action="append", default=[])
    r.add_argument("--out", default=os.path.join(ROOT, "runs", "parity"))
    c = sub.add_parser("compare")
    c.add_argument("--t0", type=float, default=1.5)
    c.add_argument("--out", default=os.path.join(ROOT, "runs", "parity"))
    c.add_argument("--yade-full-json", default=os.path.join(ROOT, "docs", "full-screen-accuracy.json"),
                   help="earlier YADE full-screen measures to pool with the new runs ('' : none)")
    c.add_argument("--yade-full-labels", default="grid|grid (seed 2)")
    lv = sub.add_parser("levers")
    lv.add_argument("--t0", type=float, default=1.5)
    lv.add_argument("--base", default=os.path.join(ROOT, "runs", "parity", "liggghts", "full_s*", "*.h5"))
    lv.add_argument("--runs", default=os.path.join(ROOT, "runs", "levers", "*", "liggghts", "full_s1", "*.h5"))
    lv.add_argument("--reference", default="", help="runs of the other engine (same scene), e.g. runs/parity/yade/full_s*/*.h5")
    lv.add_argument("--levers-root", default=os.path.join(ROOT, "runs", "levers"))
    lv.add_argument("--page", default=os.path.join(ROOT, "docs", "engines-levers.md"))
    lv.add_argument("--title", default="LIGGGHTS's levers on the full screen: speed against accuracy")
    a = ap.parse_args()
    return {"run": cmd_run, "compare": cmd_compare, "levers": cmd_levers}[a.cmd](a)


if __name__ == "__main__":
    sys.exit(main())
