"""What makes the base stick (issue 19, item 3): the slip at the deck of single-condition runs
against the seed scatter of the base runs of the same scene.

    .venv/bin/python benchmarks/base_causes.py --base 'runs/stiff/G10/liggghts/strip7k_s*/base_case_strip.h5' \
        fps1=runs/causes/fps1/liggghts/strip7k_s1/base_case_strip.h5 ... [--t0 5 --t1 10 --stride 2] \
        [--out docs/base-causes.md]

Per run (postproc.slip, the `screenflow slip` measurement; definitions in docs/slip.md), at each
position: the basal large beads' x velocity relative to the deck u_base, the slip ratio
u_base / u_surface, the fraction of holes holding a seated large bead and its residence.  For
each condition: the difference from the base runs' seed mean in units of their seed scatter s
(standard deviation over seeds), flagged (**) beyond t s sqrt(1 + 1/n), t the 97.5 % quantile of
Student's t with n - 1 degrees of freedom (a single run against n replicas: the 95 % prediction
bound for normal scatter; 4.97 s with three seeds.  Before 2026-12-24 the bound was 2 s sqrt(1 +
1/n), 2.31 s with three seeds, which flags a run of the base scene about one time in five).  A base that "moves with the deck" has u_base ~ 0.
"""
import argparse
import glob
import json
import math
import os
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

POSITIONS = (0.025, 0.075, 0.125, 0.175, 0.225, 0.35)
MEASURES = (("u_base", "m/s", "%.3f"), ("slip_ratio", "1", "%.2f"), ("seated_fraction", "1", "%.3f"),
            ("residence", "s", "%.2f"))


def measure(path, t0, t1, stride, positions):
    """{label: {measure: value}} of the large beads at each position, and the run's settings."""
    from postproc.slip import slip_from
    res = slip_from(path, t_start_s=t0, t_end_s=t1, stride=stride, positions_m=positions)
    out = {}
    for w in res.windows:
        lg = w["species"]["large"]
        rt = w["residence"] or {}
        out["%.0f" % (1e3 * w["x_m"])] = {
            "u_base": lg["u_base"]["mean"], "slip_ratio": lg["slip_ratio"]["value"],
            "seated_fraction": lg["seated_fraction"]["mean"],
            "residence": rt.get("mean_exponential") if isinstance(rt, dict) else None}
    return out, len(res.times)


def prediction_bound(n, level=0.95):
    """The half-width of the prediction interval of one new value, in units of the standard
    deviation s of n replicas: t_{n-1, (1 + level)/2} sqrt(1 + 1/n) (normal scatter; e.g.
    Hahn and Meeker 1991, Statistical Intervals, eq. 4.7).  4.97 for n = 3, 3.56 for n = 4."""
    from scipy.stats import t
    return float(t.ppf(0.5 + 0.5 * level, n - 1) * math.sqrt(1 + 1 / n))


def prediction_flag(value, group):
    """(z, flagged): |value - mean(group)| / s and whether it is beyond the 95 % prediction
    bound of a single run against the n replicas of group (prediction_bound)."""
    g = np.array([v for v in group if v is not None and np.isfinite(v)], float)
    if value is None or not np.isfinite(value) or g.size < 2:
        return math.nan, False
    s = float(np.std(g, ddof=1))
    if s <= 1e-12 * abs(float(g.mean())):          # replicas that agree to rounding: no scatter
        return (math.inf, True) if not math.isclose(value, float(g.mean()), rel_tol=1e-12) else (0.0, False)
    z = abs(value - float(g.mean())) / s
    return z, bool(z > prediction_bound(g.size))


def settings_of(path):
    import h5py
    with h5py.File(path, "r") as f:
        c = json.loads(f.attrs["config"])
    return {"friction_ps": c["material"]["friction_ps"], "rolling_friction": c["material"]["rolling_friction"],
            "rolling_friction_ps": c["material"].get("rolling_friction_ps", -1.0),   # < 0: = rolling_friction
            "rolling_model": c["material"].get("rolling_model", "mindlin"),
            "direction": c["vibration"]["direction"], "method": c["vibration"]["method"],
            "surface": c["screen"]["surface"], "G": c["material"]["particle_shear_modulus_pa"],
            "seed": c["feed"]["seed"]}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="*", help="LABEL=RUN.h5: one condition changed")
    ap.add_argument("--base", required=True, help="glob of the base runs (seed replicas)")
    ap.add_argument("--t0", type=float, default=5.0)
    ap.add_argument("--t1", type=float, default=10.0)
    ap.add_argument("--stride", type=int, default=2)
    ap.add_argument("--positions", default=",".join("%g" % x for x in POSITIONS))
    ap.add_argument("--out", default=os.path.join(ROOT, "docs", "base-causes.md"))
    a = ap.parse_args()
    from screenlib.schema import read_status
    pos = tuple(float(x) for x in a.positions.split(","))
    base_paths = [p for p in sorted(glob.glob(a.base)) if read_status(p) == "finished"]
    if len(base_paths) < 2:
        raise SystemExit("base_causes: need at least two finished base runs for a scatter, found %d (%s)"
                         % (len(base_paths), a.base))
    base = [measure(p, a.t0, a.t1, a.stride, pos)[0] for p in base_paths]
    s0 = settings_of(base_paths[0])
    runs = []
    for spec in a.runs:
        label, path = spec.split("=", 1)
        if not os.path.exists(path) or read_status(path) != "finished":
            print("base_causes: %s not finished, left out" % path, flush=True)
            continue
        m, n = measure(path, a.t0, a.t1, a.stride, pos)
        st = settings_of(path)
        runs.append({"label": label, "path": os.path.relpath(path, ROOT), "frames": n, "measures": m,
                     "changed": {k: v for k, v in st.items() if s0.get(k) != v and k != "seed"}})
    keys = list(base[0])
    lines = ["# What makes the base stick: one condition at a time, against the seed scatter", "",
             "Written by `benchmarks/base_causes.py --base %s %s --t0 %g --t1 %g --stride %d` on %s.  "
             "Large (5 mm) beads; u_base = basal beads' x velocity relative to the deck; slip ratio = "
             "u_base / u_surface; seated = fraction of holes holding a seated bead; residence = mean time "
             "a seated bead stays (docs/slip.md).  Base: %d seeds (mean, and s = seed-to-seed standard "
             "deviation).  Each condition: one run (seed 1); `z` = |run - base mean| / s, ** beyond "
             "t_{n-1} sqrt(1 + 1/n) (the 95 %% prediction bound: %.2f s here)." % (
                 os.path.relpath(a.base, ROOT) if a.base.startswith(ROOT) else a.base,
                 " ".join("%s=%s" % (r["label"], r["path"]) for r in runs), a.t0, a.t1, a.stride,
                 time.strftime("%Y-%m-%d %H:%M"), len(base), prediction_bound(len(base))), ""]
    hdr = "| x [mm] | " + " | ".join("%s [%s]" % (m, u) for m, u, _ in MEASURES) + " |"
    sep = "|---" * (1 + len(MEASURES)) + "|"
    lines += ["## Base (seeds %s)" % ", ".join(str(settings_of(p)["seed"]) for p in base_paths), "", hdr, sep]
    for k in keys:
        cells = []
        for m, _, f in MEASURES:
            g = [b[k][m] for b in base if b[k][m] is not None]
            cells.append(("%s +- %s" % (f % np.mean(g), f % np.std(g, ddof=1))) if len(g) >= 2 else "-")
        lines.append("| %s | %s |" % (k, " | ".join(cells)))
    out = {"base": {"paths": [os.path.relpath(p, ROOT) for p in base_paths], "measures": base}, "runs": []}
    for r in runs:
        lines += ["", "## %s: %s" % (r["label"], ", ".join("%s = %s (base %s)" % (k, v, s0[k])
                                                          for k, v in r["changed"].items()) or "-"),
                  "", hdr, sep]
        zs = {}
        for k in keys:
            cells = []
            for m, _, f in MEASURES:
                v = r["measures"][k][m]
                z, flag = prediction_flag(v, [b[k][m] for b in base])
                zs.setdefault(k, {})[m] = {"value": v, "z": z, "flagged": flag}
                cells.append("-" if v is None else "%s (z %.1f)%s" % (f % v, z, " **" if flag else ""))
            lines.append("| %s | %s |" % (k, " | ".join(cells)))
        out["runs"].append(dict(r, vs_base=zs))
    with open(a.out, "w") as fh:
        fh.write("\n".join(lines) + "\n")
    with open(os.path.splitext(a.out)[0] + ".json", "w") as fh:
        json.dump(out, fh, default=float)
    print("\n".join(lines))


if __name__ == "__main__":
    sys.exit(main())
