"""Is the fast full screen the same physics?  Runs of the full 450 x 308 mm screen compared
along the deck on what the study reads: bed depth h(x), mean velocity <V>(x), the passage of
fines along x, and CG depth profiles phi(z), u_x(z) at three positions; each difference set
against the run-to-run scatter (two runs that differ only in the feed's seed).

    .venv/bin/python benchmarks/full_screen_accuracy.py REF.h5 FAST.h5 [REPLICA.h5] --t0 1.5

REF: the reference (examples/full_screen_reference.toml: moving screen, dt 0.5 x PWave);
FAST: examples/full_screen.toml (the levers); REPLICA: FAST with another feed.seed (the
scatter).  Writes docs/full-screen-accuracy.md, docs/full_screen_accuracy.png and a JSON of
the numbers.

Measures (issue 11's first look, kept so the numbers compare): windows of 45 mm along x, the
central 200 mm of the width, time-averaged over the frames with t >= t0; depth h = solid volume
of the beads over the window / (window area x 0.55); <V> = mass-weighted mean x velocity of those
beads; d = 4 mm (Table 4.1).  Profiles: Gaussian CG, w = 3 mm, cut-off 3w, over a 45 mm x 200 mm
window, 0.5 mm z grid.  Scatter: |REPLICA - FAST|; a REF - FAST difference inside about twice
the scatter is not a measured effect.
"""
import argparse
import json
import os
import time

import numpy as np

from _harness import ROOT, rel_l2, shown  # noqa: F401  (rel_l2: ||a - b|| / ||b|| over a mask, NaNs left out)

from postproc.along import PHI_REF as PHI_BULK, solid_depth  # noqa: E402  (postproc's along-x bookkeeping)
from postproc.io import open_run  # noqa: E402
from screenlib.schema import PASSAGE_THROUGH  # noqa: E402

D_MEAN = 4e-3
DX, BAND = 0.045, 0.200


def along(run, t0):
    cfg = run.config
    L, W = cfg["screen"]["length_m"], cfg["screen"]["width_m"]
    rho = cfg["material"]["particle_density_kg_m3"]
    edges = np.arange(0.0, L + 1e-9, DX)
    nx = len(edges) - 1
    vol = np.zeros(nx)
    mom = np.zeros(nx)
    mass = np.zeros(nx)
    vol_s = np.zeros(nx)
    zc = np.zeros((nx, 2))
    nc = np.zeros((nx, 2))
    n = 0
    for fr in run.frames(t0=t0, screen=True):
        P = fr.particles
        x, y, z = P["pos"][:, 0], P["pos"][:, 1], P["pos"][:, 2]
        r = P["radius"]
        v = (4.0 / 3.0) * np.pi * r ** 3
        keep = (np.abs(y - 0.5 * W) < 0.5 * BAND) & (z > -r) & (x >= 0) & (x < L)
        k = np.clip(np.searchsorted(edges, x[keep], side="right") - 1, 0, nx - 1)
        vol += np.bincount(k, v[keep], nx)
        m = rho * v[keep]
        mass += np.bincount(k, m, nx)
        mom += np.bincount(k, m * P["vel"][keep, 0], nx)
        sp = P["species"][keep]
        vol_s += np.bincount(k, v[keep] * (sp == 0), nx)
        for s in (0, 1):
            zc[:, s] += np.bincount(k, z[keep] * (sp == s), nx)
            nc[:, s] += np.bincount(k, (sp == s).astype(float), nx)
        n += 1
    if n == 0:
        raise SystemExit("%s: no frame at t >= %g s" % (run.path, t0))
    area = DX * BAND
    h = solid_depth(vol, n, area, PHI_BULK)
    with np.errstate(invalid="ignore", divide="ignore"):
        V = mom / mass
        small_frac = vol_s / vol
        zmean = zc / nc
    pas = run.screen_passage          # the passage positions in screen coordinates
    tp = pas["time"]
    through = (pas["kind"] == PASSAGE_THROUGH) & (tp >= t0)
    pp = pas["pos"]
    t_last = float(run.times[-1])
    rate = np.zeros((nx, 2))
    for s in (0, 1):
        m = through & (pas["species"] == s)
        kk = np.clip(np.searchsorted(edges, pp[m, 0], side="right") - 1, 0, nx - 1)
        rate[:, s] = np.bincount(kk, minlength=nx) / max(t_last - t0, 1e-9) / (DX * W)
    fed = run.fed(-1)
    present = run.frame(-1).n_particles
    return {"x": (0.5 * (edges[:-1] + edges[1:])).tolist(), "h_over_d": (h / D_MEAN).tolist(),
            "V": V.tolist(), "small_volume_fraction": small_frac.tolist(),
            "z_small_mm": (1e3 * zmean[:, 0]).tolist(), "z_large_mm": (1e3 * zmean[:, 1]).tolist(),
            "passage_rate_small": rate[:, 0].tolist(), "frames": n, "t_last": t_last,
            "fed": None if fed is None else fed.tolist(), "present": int(present),
            "passed_small_total": int(np.sum((pas["kind"] == PASSAGE_THROUGH) & (pas["species"] == 0))),
            "passed_large_total": int(np.sum((pas["kind"] == PASSAGE_THROUGH) & (pas["species"] == 1)))}


def profiles(run, t0, xs, width=3e-3):
    from postproc.cg.views import CGConfig, DepthProfile
    W = run.config["screen"]["width_m"]
    z = np.arange(0.0, 0.03 + 1e-9, 5e-4)
    out = {}
    cfg = CGConfig(width=width, cutoff=3.0, gradients=False)
    for x in xs:
        prof = DepthProfile(z, x_window=(x - 0.5 * DX, x + 0.5 * DX),
                            y_window=(0.5 * (W - BAND), 0.5 * (W + BAND)), config=cfg)
        prof.compute_series(run.frames(t0=t0), keep_series=False)
        f = prof.fields
        out["%.3f" % x] = {"z": z.tolist(), "phi": np.asarray(f.volume_fraction).tolist(),
                           "u_x": np.asarray(f.velocity)[:, 0].tolist()}
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("runs", nargs="+", help="REF FAST [REPLICA [OTHER ...]]: each compared with REF; "
                    "the scatter is REPLICA against FAST")
    ap.add_argument("--t0", type=float, default=1.5)
    ap.add_argument("--labels", default="reference,fast,fast (seed 2),grid + dt 0.85")
    ap.add_argument("--x-profiles", default="0.0675,0.1575,0.2475")
    ap.add_argument("--pairs", default="", help="more pairs I:J (0-based run indices) to compare "
                    "with each other, e.g. two seeds of another configuration: 3:4")
    ap.add_argument("--out", default=os.path.join(ROOT, "docs", "full-screen-accuracy.md"))
    a = ap.parse_args()
    os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
    labels = a.labels.split(",")[:len(a.runs)]
    xs = [float(v) for v in a.x_profiles.split(",")]
    t_start = time.time()
    res = []
    for path, lab in zip(a.runs, labels):
        run = open_run(path)
        r = along(run, a.t0)
        r["profiles"] = profiles(run, a.t0, xs)
        r["label"], r["path"] = lab, path
        perf = os.path.splitext(path)[0] + ".perf.jsonl"
        if os.path.exists(perf):
            rows = [json.loads(ln) for ln in open(perf)]
            r["wall_min"] = rows[-1]["wall_s"] / 60
            r["threads"] = rows[-1].get("threads")
        r["config"] = {"method": run.config["vibration"]["method"], "dt": float(run.dt) if hasattr(run, "dt") else None,
                       "dt_safety": run.config["time"]["dt_safety"], "seed": run.config["feed"]["seed"],
                       "box_layout": run.config["screen"].get("box_layout", "pieces")}
        res.append(r)
        run.close()
    ref = res[0]
    x = np.array(ref["x"])
    bed = np.array(ref["h_over_d"]) > 0.05
    lines = ["# The fast full screen against the reference", "",
             "Written by `benchmarks/full_screen_accuracy.py %s --t0 %g` on %s (%.1f min).  %s" % (
                 " ".join(shown(p) for p in a.runs), a.t0,
                 time.strftime("%Y-%m-%d %H:%M"), (time.time() - t_start) / 60,
                 "Windows of 45 mm along x, central 200 mm of the width, frames with t >= %g s; h = solid "
                 "volume / (area x 0.55), d = 4 mm; profiles: CG w = 3 mm.  Relative L2 differences over the "
                 "windows with a bed (h/d > 0.05)." % a.t0), "",
             "| run | method | plate boxes | dt / PWave | seed | threads | wall [min] | frames | present at end | fines through (all t) | large through |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in res:
        lines.append("| %s | %s | %s | %.2f | %s | %s | %s | %d | %d | %d | %d |" % (
            r["label"], r["config"]["method"], r["config"]["box_layout"], r["config"]["dt_safety"],
            r["config"]["seed"], r.get("threads", "-"),
            "%.1f" % r["wall_min"] if "wall_min" in r else "-", r["frames"], r["present"],
            r["passed_small_total"], r["passed_large_total"]))
    lines += ["", "| x [mm] | " + " | ".join("h/d %s" % r["label"] for r in res) + " | " +
              " | ".join("<V> %s [m/s]" % r["label"] for r in res) + " | " +
              " | ".join("fines through %s [1/(s m^2)]" % r["label"] for r in res) + " |",
              "|---" * (1 + 3 * len(res)) + "|"]
    for i in range(len(x)):
        lines.append("| %.0f | " % (1e3 * x[i]) + " | ".join("%.2f" % r["h_over_d"][i] for r in res) + " | " +
                     " | ".join("%.3f" % r["V"][i] for r in res) + " | " +
                     " | ".join("%.3g" % r["passage_rate_small"][i] for r in res) + " |")
    def differences(r, base, label):
        """Relative L2 of r against base along x (windows with a bed in the reference) and
        over each profile (where base's phi > 0.05)."""
        d = {"label": label, "h": rel_l2(r["h_over_d"], base["h_over_d"], bed), "V": rel_l2(r["V"], base["V"], bed),
             "passage": rel_l2(r["passage_rate_small"], base["passage_rate_small"], bed)}
        for key in base["profiles"]:
            pb, pr = base["profiles"][key], r["profiles"][key]
            m = np.array(pb["phi"]) > 0.05
            d["phi@" + key] = rel_l2(pr["phi"], pb["phi"], m)
            d["u@" + key] = rel_l2(pr["u_x"], pb["u_x"], m)
        return d

    cmp_rows = [differences(r, ref, r["label"]) for r in res[1:]]
    pairs = [(1, 2)] if len(res) >= 3 else []     # the scatter: replica against fast
    pairs += [tuple(int(v) for v in p.split(":")) for p in a.pairs.split(",") if p.strip()]
    cmp_rows += [differences(res[j], res[i], "%s vs %s" % (res[j]["label"], res[i]["label"])) for i, j in pairs]
    keys = [k for k in cmp_rows[0] if k != "label"] if cmp_rows else []
    lines += ["", "Relative L2 differences against %s (rows \"A vs B\": the two runs against each other):" % ref["label"], "",
              "| compared | " + " | ".join(keys) + " |", "|---" * (1 + len(keys)) + "|"]
    for d in cmp_rows:
        lines.append("| %s | " % d["label"] + " | ".join("%.3f" % d[k] for k in keys) + " |")
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(1, 4, figsize=(15, 3.6))
        for r in res:
            ax[0].plot(1e3 * x, r["h_over_d"], "o-", label=r["label"])
            ax[1].plot(1e3 * x, r["V"], "o-", label=r["label"])
            key = list(r["profiles"])[0]
            pz = np.array(r["profiles"][key]["z"]) * 1e3
            ax[2].plot(r["profiles"][key]["phi"], pz, label=r["label"])
            ax[3].plot(r["profiles"][key]["u_x"], pz, label=r["label"])
        ax[0].set_ylabel("h / d")
        ax[1].set_ylabel("<V> [m/s]")
        for q in ax[:2]:
            q.set_xlabel("x along the screen [mm]")
        key = list(res[0]["profiles"])[0]
        ax[2].set_xlabel("phi at x = %.0f mm" % (1e3 * float(key)))
        ax[3].set_xlabel("u_x [m/s] at x = %.0f mm" % (1e3 * float(key)))
        ax[2].set_ylabel("z [mm]")
        for q in ax:
            q.grid(alpha=0.3)
        ax[0].legend(fontsize=7)
        fig.tight_layout()
        png = os.path.join(os.path.dirname(a.out),
                           os.path.basename(os.path.splitext(a.out)[0]).replace("-", "_") + ".png")
        fig.savefig(png, dpi=110)
        lines += ["", "![fast vs reference](%s)" % os.path.basename(png)]
    except ImportError:
        pass
    with open(a.out, "w") as fh:
        fh.write("\n".join(lines) + "\n")
    with open(os.path.splitext(a.out)[0] + ".json", "w") as fh:
        json.dump({"runs": res, "differences": cmp_rows}, fh)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
