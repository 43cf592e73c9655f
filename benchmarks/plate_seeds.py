"""Two plate layouts (or any two groups of full-screen runs), seed against seed (issue 19, point 5).

    .venv/bin/python benchmarks/plate_seeds.py \
        --group "grid=docs/engines-parity.json@full/yade/seed=1,docs/engines-parity.json@full/yade/seed=2,docs/engines-parity.json@full/yade/seed=3" \
        --group "pieces=docs/full-screen-accuracy.json@runs/fast (pieces),docs/full-screen-accuracy.json@runs/fast (pieces; seed 2),runs/full_pieces_s3/full_screen.h5" \
        --t0 1.5

Each group is a list of runs that differ only in the feed's seed: a run file (measured here with
benchmarks/full_screen_accuracy.py's `along`: 45 mm windows along x, the central 200 mm, frames
t >= t0) or a stored measurement of the same kind, `FILE.json@KEY/KEY/...` (a list element is
picked by its `label`, or by `seed=N`).  Per window, the seed mean and scatter of h/d and <V> of
each group and the module's two-sample test (postproc.seeds: |m_a - m_b| > 2 sqrt(s_a^2/n_a +
s_b^2/n_b)).  Writes docs/plate-seeds.md (generated section) and docs/plate-seeds.json.
"""
import argparse
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))   # _harness, full_screen_accuracy
from _harness import ROOT, machine_header, publish, shown

from postproc.seeds import group_stats, two_sample  # noqa: E402

MEASURES = (("h_over_d", "h/d", "%.3f"), ("V", "<V> [m/s]", "%.4f"))


def _pick(obj, key, src):
    if isinstance(obj, dict):
        if key not in obj:
            raise SystemExit("plate_seeds.py: %s: no key %r (keys: %s)" % (src, key, ", ".join(map(str, obj))))
        return obj[key]
    if isinstance(obj, list):
        if key.startswith("seed="):
            hit = [e for e in obj if isinstance(e, dict) and str(e.get("seed")) == key[5:]]
        else:
            hit = [e for e in obj if isinstance(e, dict) and e.get("label") == key]
        if len(hit) != 1:
            raise SystemExit("plate_seeds.py: %s: %d entries match %r" % (src, len(hit), key))
        return hit[0]
    raise SystemExit("plate_seeds.py: %s: %r is not a table" % (src, key))


def load(src, t0):
    """The along-x measurement of one run: a run file, or FILE.json@KEY/KEY/..."""
    if "@" in src and src.split("@", 1)[0].endswith(".json"):
        path, keys = src.split("@", 1)
        if not os.path.isfile(path):
            raise SystemExit("plate_seeds.py: %s: no such file" % path)
        obj = json.load(open(path))
        for k in keys.split("/"):
            obj = _pick(obj, k, src)
        return obj
    if not os.path.isfile(src):
        raise SystemExit("plate_seeds.py: %s: no such file" % src)
    import warnings
    from full_screen_accuracy import along
    from postproc.io import open_run
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        with open_run(src) as run:
            return along(run, t0)


def compare(groups, t0):
    (na, srcs_a), (nb, srcs_b) = groups
    A = [load(s, t0) for s in srcs_a]
    B = [load(s, t0) for s in srcs_b]
    x = np.asarray(A[0]["x"], float)
    for r, s in zip(A + B, srcs_a + srcs_b):
        if not np.allclose(np.asarray(r["x"], float), x):
            raise SystemExit("plate_seeds.py: %s: its windows differ from the first run's" % s)
    out = {"x": x.tolist(), "groups": {na: srcs_a, nb: srcs_b}, "t0": t0, "measures": {}}
    for key, _, _ in MEASURES:
        ga = group_stats([r[key] for r in A])
        gb = group_stats([r[key] for r in B])
        d = two_sample(ga, gb)
        out["measures"][key] = {"mean_a": ga.mean.tolist(), "sd_a": ga.sd.tolist(), "n_a": ga.n.tolist(),
                                "mean_b": gb.mean.tolist(), "sd_b": gb.sd.tolist(), "n_b": gb.n.tolist(),
                                "diff": d.diff.tolist(), "bound": d.bound.tolist(),
                                "flagged": d.flagged.tolist(), "n_flagged": d.n_flagged, "n_tested": d.n_tested}
    return out


def page(r, header, command):
    (na, _), (nb, _) = r["groups"].items()
    L = [header, "", "Command: `%s`." % command, "",
         "Groups (seeds): **%s**: %s; **%s**: %s.  Frames t >= %g s." % (
             na, "; ".join(map(str, r["groups"][na])), nb, "; ".join(map(str, r["groups"][nb])), r["t0"]), ""]
    for key, name, f in MEASURES:
        m = r["measures"][key]
        L += ["### %s: %d of %d windows beyond the bound" % (name, m["n_flagged"], m["n_tested"]), "",
              "| x [mm] | %s: mean +- s (n) | %s: mean +- s (n) | difference | bound (2 SE) | beyond? |" % (na, nb),
              "|---|---|---|---|---|---|"]
        for i, x in enumerate(r["x"]):
            L.append("| %.0f | %s +- %s (%d) | %s +- %s (%d) | %s | %s | %s |" % (
                1e3 * x, f % m["mean_a"][i], f % m["sd_a"][i], m["n_a"][i], f % m["mean_b"][i], f % m["sd_b"][i],
                m["n_b"][i], f % m["diff"][i], f % m["bound"][i], "**yes**" if m["flagged"][i] else "no"))
        L.append("")
    return "\n".join(L)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--group", action="append", default=[], metavar="NAME=SRC,SRC,...",
                    help="a group of seeds (run files or FILE.json@KEY/...); exactly two groups")
    ap.add_argument("--t0", type=float, default=1.5, help="first time of the window [s] (run files)")
    ap.add_argument("--page", default=os.path.join(ROOT, "docs", "plate-seeds.md"))
    a = ap.parse_args(argv)
    groups = []
    for g in a.group:
        name, sep, srcs = g.partition("=")
        if not sep or not name or not srcs:
            raise SystemExit("plate_seeds.py: --group %r: expected NAME=SRC,SRC,..." % g)
        groups.append((name, [s.strip() for s in srcs.split(",") if s.strip()]))
    if len(groups) != 2:
        raise SystemExit("plate_seeds.py: give exactly two --group, got %d" % len(groups))
    r = compare(groups, a.t0)
    cmd = "benchmarks/plate_seeds.py " + " ".join('--group "%s=%s"' % (n, ",".join(shown(s) if os.path.isfile(s) else s for s in ss))
                                                  for n, ss in groups) + " --t0 %g" % a.t0
    text = page(r, machine_header(None, __file__), cmd)
    publish(a.page, "plate-seeds", text, r)


if __name__ == "__main__":
    sys.exit(main())
