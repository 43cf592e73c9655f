"""Do the cases of a sweep differ from the base case beyond its seed scatter?  (issue 19, item 5:
every "within the scatter" or "differs" rests on three seeds and a stated test.)

    .venv/bin/python benchmarks/case_seeds.py --base runs/roll01_seeds_study/summary.json \
        --cases runs/roll01_tables_pos2/summary.json [--exclude f04_a1.0] [--out docs/case-seeds.md]

Both files are `screenflow study ... --positions ...` summaries (the same positions, window and
kernel width): --base over the base case's seeds (replicas), --cases over the sweep.  Per case,
position and measure (steady-window profiles of kind "centre"): the difference from the seeds'
mean in units of their seed scatter s (standard deviation over the seeds), flagged (**) beyond
the 95 % prediction bound of a single run against n replicas, t_{n-1} s sqrt(1 + 1/n) (4.97 s for
three seeds; benchmarks/base_causes.prediction_flag).  About 5 % of the tests of a case that does
not differ are flagged by chance; a condition that matters shows as a run of flags, not one.
"""
import argparse
import json
import math
import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from base_causes import prediction_bound, prediction_flag  # noqa: E402
from _harness import publish, shown  # noqa: E402

# (key, label, unit scale, format); qs: the layer with I <= 0.018 (thesis Table 5.1's QS bound)
MEASURES = (("h_m", "h [mm]", 1e3, "%.1f"), ("mean_velocity_m_s", "<V> [m/s]", 1.0, "%.3f"),
            ("mu_median", "median mu", 1.0, "%.2f"), ("phi_max_measured", "max phi", 1.0, "%.3f"),
            ("qs_m", "QS layer by I [mm]", 1e3, "%.1f"))


def profiles(path):
    """{run: {x_mm: {measure: value}}} of a study summary's steady centre profiles."""
    with open(path) as fh:
        d = json.load(fh)
    out = {}
    for p in d["profiles"]:
        if p.get("kind") != "centre" or p.get("when") != "steady":
            continue
        row = {k: p.get(k) for k, _, _, _ in MEASURES if k != "qs_m"}
        row["qs_m"] = (p.get("thickness_by_I_m") or {}).get("quasi-static", 0.0) or 0.0
        out.setdefault(p["run"], {})["%.0f" % (1e3 * p["x_m"])] = row
    return out, d


def compare(base, cases, exclude=()):
    """Rows: per case and position, per measure (value, z, flagged)."""
    xs = sorted({x for r in base.values() for x in r}, key=float)
    rows = []
    for case, by_x in cases.items():
        if case in exclude:
            continue
        for x in xs:
            if x not in by_x:
                continue
            cells = {}
            for k, _, _, _ in MEASURES:
                v = by_x[x].get(k)
                z, flag = prediction_flag(v, [b[x].get(k) for b in base.values() if x in b])
                cells[k] = {"value": v, "z": None if not math.isfinite(z) else z, "flag": flag}
            rows.append({"case": case, "x_mm": float(x), "cells": cells})
    return xs, rows


def seed_rows(base, xs):
    import numpy as np
    out = []
    for x in xs:
        cells = {}
        for k, _, _, _ in MEASURES:
            g = np.array([b[x][k] for b in base.values() if x in b and b[x].get(k) is not None], float)
            cells[k] = {"mean": float(g.mean()) if g.size else None,
                        "sd": float(g.std(ddof=1)) if g.size > 1 else None, "n": int(g.size)}
        out.append({"x_mm": float(x), "cells": cells})
    return out


def page(args, base, xs, rows, seeds):
    n_flag = sum(c["flag"] for r in rows for c in r["cells"].values())
    n_test = sum(c["z"] is not None or c["flag"] for r in rows for c in r["cells"].values())
    nb = len(base)
    out = ["Written by `.venv/bin/python benchmarks/case_seeds.py --base %s --cases %s%s`. Base seeds: %s "
           "(the study's run names). z = |case - seed mean| / seed scatter s; ** beyond the 95 %% prediction "
           "bound of one run against %d seeds, t_%d s sqrt(1 + 1/%d) = %.2f s. **%d of %d tests flagged** "
           "(about 5 %% expected by chance where a case does not differ)." % (
               shown(args.base), shown(args.cases), (" --exclude " + ",".join(args.exclude)) if args.exclude else "",
               ", ".join(sorted(base)), nb, nb - 1, nb, prediction_bound(nb), n_flag, n_test), "",
           "Per case: tests flagged / tests (five positions x five measures):", "",
           "| case | flagged | largest z (measure, x [mm]) |", "|---|---|---|"]
    for case in dict.fromkeys(r["case"] for r in rows):
        cs = [(math.inf if c["z"] is None else c["z"], k, r["x_mm"], c["flag"]) for r in rows if r["case"] == case
              for k, c in r["cells"].items() if c["z"] is not None or c["flag"]]
        zmax = max(cs, key=lambda q: q[0]) if cs else None
        out.append("| %s | %d / %d | %s |" % (case, sum(q[3] for q in cs), len(cs), "-" if zmax is None else
                                               "%.1f (%s, %.0f)" % (zmax[0], zmax[1], zmax[2])
                                               + ("; the seeds agree exactly there" if zmax[0] == math.inf else "")))
    out += ["",
           "Seed mean +- scatter (s):", "",
           "| x [mm] | " + " | ".join(lbl for _, lbl, _, _ in MEASURES) + " |",
           "|---|" + "---|" * len(MEASURES)]
    for s in seeds:
        cells = []
        for k, _, sc, fmt in MEASURES:
            c = s["cells"][k]
            cells.append("-" if c["mean"] is None else (fmt % (c["mean"] * sc)) + " +- " +
                         ("-" if c["sd"] is None else fmt % (c["sd"] * sc)))
        out.append("| %.0f | %s |" % (s["x_mm"], " | ".join(cells)))
    out += ["", "Cases (value, z):", "", "| case | x [mm] | " + " | ".join(lbl for _, lbl, _, _ in MEASURES) + " |",
            "|---|---|" + "---|" * len(MEASURES)]
    for r in rows:
        cells = []
        for k, _, sc, fmt in MEASURES:
            c = r["cells"][k]
            if c["value"] is None:
                cells.append("-")
                continue
            z = ("inf" if c["flag"] else "-") if c["z"] is None else "%.1f" % c["z"]
            cells.append("%s (%s)%s" % (fmt % (c["value"] * sc), z, " **" if c["flag"] else ""))
        out.append("| %s | %.0f | %s |" % (r["case"], r["x_mm"], " | ".join(cells)))
    return "\n".join(out), n_flag, n_test


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", required=True, help="study summary.json over the base case's seeds")
    ap.add_argument("--cases", required=True, help="study summary.json over the sweep's cases")
    ap.add_argument("--exclude", type=lambda s: [v for v in s.split(",") if v], default=[],
                    help="cases to leave out (comma-separated run names, e.g. the base seed itself)")
    ap.add_argument("--out", default="docs/case-seeds.md")
    ap.add_argument("--section", default="cases against the seed scatter")
    a = ap.parse_args(argv)
    try:
        base, _ = profiles(a.base)
        cases, _ = profiles(a.cases)
    except (OSError, ValueError, KeyError) as e:
        sys.exit("case_seeds: %s" % e)
    if len(base) < 2:
        sys.exit("case_seeds: --base %s holds %d run(s); the seed scatter needs at least two" % (a.base, len(base)))
    xs, rows = compare(base, cases, a.exclude)
    seeds = seed_rows(base, xs)
    text, n_flag, n_test = page(a, base, xs, rows, seeds)
    publish(a.out, a.section, text, {"base": sorted(base), "seeds": seeds, "rows": rows,
                                     "flagged": n_flag, "tests": n_test})


if __name__ == "__main__":
    main()
