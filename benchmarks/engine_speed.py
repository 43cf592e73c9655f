"""Speed of the two engines from their runs' performance logs (<run>.perf.jsonl: wall time,
iteration and beads at every frame): wall time of the whole run, particle-steps per second along
the run, and LIGGGHTS's own breakdown of where its time goes.

    .venv/bin/python benchmarks/engine_speed.py LABEL=RUN.h5[@T] [LABEL=RUN.h5[@T] ...] [--out docs/engines-speed.md]

`@T`: the run up to simulated time T only (a longer run, or one still going: its file is read
from a copy).

Runs compared here should have run in the same machine state (e.g. side by side, one per core,
as benchmarks/engine_parity.py runs them, or one after another on an idle machine); the page says
which.  Ratios are of wall times of whole runs.
"""
import argparse
import json
import os
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def perf(path):
    rows = []
    with open(os.path.splitext(path)[0] + ".perf.jsonl") as fh:
        for ln in fh:
            try:
                rows.append(json.loads(ln))
            except ValueError:
                break
    return rows


def _attrs(path):
    """engine and config of a run file; a file still being written is read from a copy."""
    import shutil
    import tempfile
    import h5py
    def read(p):
        with h5py.File(p, "r") as f:
            eng = f.attrs.get("engine", "yade")
            return (eng.decode() if isinstance(eng, bytes) else str(eng)), json.loads(f.attrs["config"])
    try:
        return read(path)
    except OSError:
        with tempfile.TemporaryDirectory() as tmp:
            cp = os.path.join(tmp, "copy.h5")
            shutil.copy(path, cp)
            return read(cp)


def wall_at(rows, t):
    """wall time [s] when the run reached simulated time t (nan if it did not)."""
    ts = np.array([r["t"] for r in rows])
    if not len(ts) or ts[-1] < t - 1e-3:
        return float("nan")
    return float(np.interp(t, ts, [r["wall_s"] for r in rows]))


def summary(label, path, until=None):
    rows = perf(path)
    if until is not None:
        k = next((i for i, r in enumerate(rows) if r["t"] >= until - 1e-3), len(rows) - 1)
        rows = rows[:k + 1]                 # up to the first frame at T (within a step's rounding)
    eng, cfg = _attrs(path)
    t = np.array([r["t"] for r in rows])
    it = np.array([r["iter"] for r in rows], float)
    w = np.array([r["wall_s"] for r in rows])
    n = np.array([r["beads"] for r in rows], float)
    dps = np.diff(it) * 0.5 * (n[1:] + n[:-1])
    dw = np.maximum(np.diff(w), 1e-9)
    rate = dps / dw
    brk = {}
    for r in rows:
        for k, v in (r.get("engines_s") or {}).items():
            brk[k] = brk.get(k, 0.0) + v
    return {"label": label, "path": os.path.relpath(path, ROOT) if path.startswith(ROOT) else path,
            "engine": eng, "threads": cfg["time"].get("threads"), "ranks": cfg["time"].get("ranks", 1),
            "scene": cfg["scene"]["kind"], "rate_per_s": cfg["feed"]["rate_per_s"],
            "t_end": float(t[-1]), "wall_min": float(w[-1]) / 60, "beads_end": int(n[-1]),
            "wall_to_s": {str(k): wall_at(rows, k) for k in (1, 2, 3)},
            "mean_rate": float(dps.sum() / max(w[-1] - w[0], 1e-9)),
            "t": t[1:].tolist(), "rate": rate.tolist(), "beads": n[1:].tolist(), "breakdown": brk}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", help="LABEL=RUN.h5")
    ap.add_argument("--out", default=os.path.join(ROOT, "docs", "engines-speed.md"))
    ap.add_argument("--note", default="", help="the machine state, said on the page")
    a = ap.parse_args()
    res = []
    for r in a.runs:
        label, spec = r.split("=", 1)
        path, _, until = spec.partition("@")
        res.append(summary(label, path, float(until) if until else None))
    lines = ["# Engine speed", "",
             "Written by `benchmarks/engine_speed.py %s` on %s.  %s" % (
                 " ".join(a.runs).replace(ROOT + "/", ""), time.strftime("%Y-%m-%d %H:%M"), a.note), "",
             "| run | engine | cores | scene, feed [1/s] | simulated [s] | wall [min] | wall to 1 / 2 / 3 s [s] | beads at end | mean particle-steps/s |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in res:
        cores = r["ranks"] if r["engine"] == "liggghts" else r["threads"]
        lines.append("| %s | %s | %s | %s, %.0f | %.2f | %.1f | %s | %d | %.3g |" % (
            r["label"], r["engine"], cores, r["scene"], r["rate_per_s"], r["t_end"], r["wall_min"],
            " / ".join("%.0f" % v for v in r["wall_to_s"].values()),
            r["beads_end"], r["mean_rate"]))
    for eng, what in (("liggghts", "LIGGGHTS's own timing breakdown (share of its loop time; `other` "
                       "holds the fixes: the mesh walls, the integration, gravity)"),
                      ("yade", "YADE's engine times (O.timingEnabled; `iloop` = contacts, `newton` = integration)")):
        brk = [r for r in res if r["breakdown"] and r["engine"] == eng]
        if not brk:
            continue
        keys = sorted({k for r in brk for k in r["breakdown"]})
        lines += ["", what + ":", "",
                  "| run | " + " | ".join(keys) + " |", "|---" * (1 + len(keys)) + "|"]
        for r in brk:
            tot = sum(r["breakdown"].values()) or 1.0
            lines.append("| %s | " % r["label"] + " | ".join("%.1f %%" % (100 * r["breakdown"].get(k, 0) / tot)
                                                            for k in keys) + " |")
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(1, 2, figsize=(11, 3.6))
        for r in res:
            ax[0].plot(r["t"], np.array(r["rate"]) / 1e6, label=r["label"])
            ax[1].plot(r["t"], r["beads"], label=r["label"])
        ax[0].set_ylabel("particle-steps/s [1e6]"); ax[1].set_ylabel("beads")
        for q in ax:
            q.set_xlabel("simulated time [s]"); q.grid(alpha=0.3)
        ax[0].legend(fontsize=7)
        fig.tight_layout()
        png = os.path.splitext(a.out)[0].replace("-", "_") + ".png"
        fig.savefig(png, dpi=110)
        lines += ["", "![speed along the run](%s)" % os.path.basename(png)]
    except ImportError:
        pass
    with open(a.out, "w") as fh:
        fh.write("\n".join(lines) + "\n")
    with open(os.path.splitext(a.out)[0] + ".json", "w") as fh:
        json.dump(res, fh)
    print("\n".join(lines))


if __name__ == "__main__":
    sys.exit(main())
