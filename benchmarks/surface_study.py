"""The study sweep with both screen surfaces, side by side (issue 3: does the facet-edge
artefact change the study's results?).  Reads two `screenflow study` summaries and writes
docs/surface-study.md.

    screenflow batch yade_scripts/sweeps/thesis.table --out runs/thesis_boxes    (surface = boxes)
    screenflow study runs/thesis_boxes/*/run.h5 ... --out runs/thesis_boxes/report_w3 --width 3e-3
    .venv/bin/python benchmarks/surface_study.py runs/thesis/report_w3v/summary.json \\
        runs/thesis_boxes/report_w3/summary.json [--times facets.log boxes.log]
"""
from __future__ import annotations

import argparse
import json
import os
import re

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
KEYS = [("h_over_d", "h/d", "%.2f"), ("mean_velocity_m_s", "<V> [m/s]", "%.4f"),
        ("I_median", "median I", "%.3f"), ("mu_median", "median mu", "%.3f"),
        ("phi_max_measured", "phi max", "%.3f"), ("undersize_recovery", "undersize recovery", "%.3f"),
        ("passage_rate_small_per_s_m2", "passage rate [1/(s m^2)]", "%.3g")]


def wall_times(log_dir):
    """Wall time [s] of each run from its log ('wall N s')."""
    out = {}
    if not log_dir or not os.path.isdir(log_dir):
        return out
    for name in sorted(os.listdir(log_dir)):
        p = os.path.join(log_dir, name, "log.txt")
        if os.path.exists(p):
            m = re.findall(r"wall ([0-9.]+) s", open(p, errors="replace").read())
            if m:
                out[name] = float(m[-1])
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("facets")
    ap.add_argument("boxes")
    ap.add_argument("--facet-runs", default=os.path.join(ROOT, "runs", "thesis"))
    ap.add_argument("--box-runs", default=os.path.join(ROOT, "runs", "thesis_boxes"))
    ap.add_argument("--out", default=os.path.join(ROOT, "docs", "surface-study.md"))
    ap.add_argument("--alias", nargs="*", default=[], metavar="BOXNAME=FACETNAME",
                    help="pair runs whose names differ (e.g. study_strip=deep_f04_a1.0)")
    a = ap.parse_args()
    alias = dict(x.split("=", 1) for x in a.alias)
    F = {r["name"]: r for r in json.load(open(a.facets))}
    B = {alias.get(r["name"], r["name"]): r for r in json.load(open(a.boxes))}
    names = [n for n in F if n in B]
    tf, tb = wall_times(a.facet_runs), wall_times(a.box_runs)
    for extra, d in ((os.path.join(os.path.dirname(a.facet_runs), "deep_bed.log"), tf),
                     (os.path.join(os.path.dirname(a.box_runs), "deep_bed_boxes.log"), tb)):
        if os.path.exists(extra):                    # the deep bed runs were started by hand
            m = re.findall(r"wall ([0-9.]+) s", open(extra, errors="replace").read())
            if m:
                d["deep_f04_a1.0"] = float(m[-1])
    lines = ["# The study sweep on facets and on boxes", "",
             "Written by `benchmarks/surface_study.py` from two `screenflow study` summaries (w = 3 mm, the "
             "same probe): `%s` (screen.surface = facets, the runs of docs/study.md) and `%s` (boxes, the "
             "default since 2026-12-12; the same tables and seeds)." % (os.path.relpath(a.facets, ROOT),
                                                                         os.path.relpath(a.boxes, ROOT)), "",
             "| run | " + " | ".join("%s facets / boxes" % h for _, h, _ in KEYS) + " | wall time facets / boxes [s] |",
             "|---" * (len(KEYS) + 2) + "|"]
    rel = {k: [] for k, _, _ in KEYS}
    for n in names:
        cells = []
        for k, _, fmt in KEYS:
            f, b = F[n].get(k), B[n].get(k)
            cells.append((fmt % f if f is not None else "-") + " / " + (fmt % b if b is not None else "-"))
            if f is not None and b is not None and f != 0:
                rel[k].append(b / f - 1)
        t = "%s / %s" % ("%.0f" % tf[n] if n in tf else "-", "%.0f" % tb[n] if n in tb else "-")
        lines.append("| %s | %s | %s |" % (n, " | ".join(cells), t))
    lines += ["", "Boxes relative to facets over the runs (median, min..max):", ""]
    for k, h, _ in KEYS:
        v = np.array(rel[k])
        if v.size:
            lines.append("* %s: %+.1f %% (%+.1f..%+.1f %%)" % (h, 100 * np.median(v), 100 * v.min(), 100 * v.max()))
    both = [n for n in names if n in tf and n in tb]
    if both:
        r = np.array([tb[n] / tf[n] for n in both])
        lines.append("* wall time per run: boxes / facets = %.2f (%.2f..%.2f; the facet runs were timed in an "
                     "earlier session, two jobs at a time both times)" % (np.median(r), r.min(), r.max()))
    text = "\n".join(lines) + "\n"
    print(text)
    old = open(a.out).read() if os.path.exists(a.out) else ""
    verdict = old[old.index("## Verdict"):] if "## Verdict" in old else "## Verdict\n(written by hand after the run)\n"
    with open(a.out, "w") as fh:
        fh.write(text + "\n" + verdict)


if __name__ == "__main__":
    main()
