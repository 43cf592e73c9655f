"""How a bed fills the deck: h(x) and <V>(x) in 45 mm windows, averaged over successive time
windows, the deck inventory per species, and `screenflow steady`'s verdict, for one or more runs
(issue 19: is the thesis's "steady at t = 1.5 s" true; the third reading of the feed).

    .venv/bin/python benchmarks/steady_beds.py LABEL=RUN.h5 [LABEL=RUN.h5 ...] [--every 0.5]
        [--json docs/steady-beds.json] [--page docs/steady-beds.md]

The measures are postproc.steady's (the one bookkeeping: solid depth h = solid volume /
(window area x 0.55), mass-weighted <V>, the central band of the width).  A run still being
written can be read from a copy (HDF5 files are not opened while the engine writes them).
"""
import argparse
import json
import os
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)


def bed_table(path, every):
    from postproc import steady
    from postproc.io import open_run
    import h5py
    from screenlib.schema import read_engine
    with h5py.File(path, "r", locking=False) as f:
        engine = read_engine(f)[0]
    run = open_run(path)
    s = steady.deck_series(run)
    t = np.asarray(s.times)
    h, V, inv = np.asarray(s.h), np.asarray(s.V), np.asarray(s.inventory)
    rows = []
    for t0 in np.arange(0.0, t[-1] - 0.5 * every + 1e-9, every):
        m = (t >= t0) & (t < t0 + every)
        if m.sum() < 2:
            continue
        import warnings
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)      # windows the bed has not reached
            rows.append(dict(t0=round(float(t0), 3), t1=round(float(t0 + every), 3),
                             h_mm=[round(float(v) * 1e3, 2) for v in np.nanmean(h[m], 0)],
                             V=[None if not np.isfinite(v) else round(float(v), 4) for v in np.nanmean(V[m], 0)],
                             inventory=[int(round(float(v))) for v in inv[m][-1]]))
    res = steady.steady_from(run)
    cfg = run.config
    return dict(path=os.path.relpath(path, ROOT), engine=str(engine),
                x_mm=[round(float(x) * 1e3, 1) for x in s.x], species=list(s.species), rows=rows,
                t_end=float(t[-1]), steady=res.line(),
                feed=dict(rate_per_s=cfg["feed"]["rate_per_s"], small_volume_fraction=cfg["feed"]["small_volume_fraction"]))


def page(results, cmd):
    out = ["# How the beds fill the deck (issue 19)", "",
           "Written by `%s` on %s. h [mm] and <V> [m/s] in 45 mm windows along x (screen frame, "
           "central band), averaged over each time window; the inventory (beads on the deck per species) "
           "at the window's end; the steadiness verdict of `screenflow steady` (T = 0.5 s, one run: "
           "SteadyConfig's default tolerances)." % (cmd, time.strftime("%Y-%m-%d %H:%M")), ""]
    for label, r in results.items():
        xs = r["x_mm"][:10]
        out += ["## %s" % label, "", "`%s`, feed %g /s, small volume fraction %g, t_end %.2f s." % (
            r["path"], r["feed"]["rate_per_s"], r["feed"]["small_volume_fraction"], r["t_end"]), "",
            "| t [s] | " + " | ".join("h@%g" % x for x in xs) + " | <V>@22 | <V>@158 | inventory (" + ", ".join(r["species"]) + ") |",
            "|---|" + "---|" * (len(xs) + 3)]
        for row in r["rows"]:
            v = row["V"]
            out.append("| %.1f-%.1f | " % (row["t0"], row["t1"]) + " | ".join("%.1f" % h for h in row["h_mm"][:10])
                       + " | %s | %s | %s |" % (v[0], v[3] if len(v) > 3 else "", ", ".join(map(str, row["inventory"]))))
        out += ["", "Steady? " + r["steady"], ""]
    return "\n".join(out) + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", metavar="LABEL=RUN.h5")
    ap.add_argument("--every", type=float, default=0.5)
    ap.add_argument("--json", default=os.path.join(ROOT, "docs", "steady-beds.json"))
    ap.add_argument("--page", default=os.path.join(ROOT, "docs", "steady-beds.md"))
    a = ap.parse_args(argv)
    results = {}
    for spec in a.runs:
        label, _, path = spec.partition("=")
        if not path:
            ap.error("give LABEL=RUN.h5, not %r" % spec)
        if not os.path.exists(path):
            ap.error("%s: no such run file" % path)
        results[label] = bed_table(path, a.every)
        print(label, results[label]["steady"], flush=True)
    cmd = "benchmarks/steady_beds.py " + " ".join(a.runs)
    with open(a.json, "w") as fh:
        json.dump(results, fh, indent=1)
    with open(a.page, "w") as fh:
        fh.write(page(results, cmd))
    print("-> %s, %s" % (os.path.relpath(a.json, ROOT), os.path.relpath(a.page, ROOT)))


if __name__ == "__main__":
    main()
