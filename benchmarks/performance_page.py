"""Write the generated sections of docs/performance.md from the benchmark JSON files in docs/:

    python3 benchmarks/performance_page.py [--check]

    docs/full_screen_levers*.json   benchmarks/full_screen_rate.py levers: cost per simulated
                                    second of each speed lever, per thread count
    docs/full-screen-accuracy.json  benchmarks/full_screen_accuracy.py: the fast settings
                                    against the reference run, and seed against seed
    docs/micro-baseline.json        benchmarks/micro.py --save: the CG kernels' baseline times

Each goes between its <!-- generated:NAME --> markers; the rest of the page (the hand tables of
figures that exist only in the measurement pages' prose) is kept.  --check: exit 1 if the page
is not what the JSON gives (the page drifted or a JSON changed without regenerating).
Stdlib only.
"""
import argparse
import glob
import json
import os
import sys

from _harness import ROOT, replace_section, write_page

DOCS = os.path.join(ROOT, "docs")
PAGE = os.path.join(DOCS, "performance.md")


def _median(xs):
    xs = sorted(xs)
    n = len(xs)
    return xs[n // 2] if n % 2 else 0.5 * (xs[n // 2 - 1] + xs[n // 2])


def levers_section():
    out = []
    for path in sorted(glob.glob(os.path.join(DOCS, "full_screen_levers*.json"))):
        d = json.load(open(path))
        m, results = d["meta"], d["results"]
        labels = []
        for res in results:
            for r in res["variants"]:
                if r["label"] not in labels:
                    labels.append(r["label"])
        cost = {}                                   # (threads, label) -> median cost
        for res in results:
            for lab in labels:
                rs = [r["cost_per_sim_s"] for r in res["variants"] if r["label"] == lab]
                if rs:
                    cost[res["threads"], lab] = _median(rs)
        threads = [res["threads"] for res in results]
        out += ["### `%s`" % os.path.basename(path), "",
                "`benchmarks/full_screen_rate.py levers --run %s` (variants `%s`), %s, %s (%d CPUs), load "
                "average %.1f -> %.1f; the bed at t = %.2f s (%d beads), %d steps per variant, median of %d "
                "repeats.  Cost = wall seconds per simulated second; x base = the first row's cost / cost "
                "(> 1: faster)." % (m["run"], m.get("variants", "levers"), m["date"], m["host"], m["cpus"],
                                    m["load_start"], m["load_end"], results[0]["t_bed"], results[0]["beads"],
                                    m["steps"], m["repeats"]), "",
                "| variant | " + " | ".join("cost, %d thread%s | x base" % (t, "s" if t > 1 else "") for t in threads) + " |",
                "|---|" + "---|---|" * len(threads)]
        for lab in labels:
            cells = []
            for t in threads:
                c, b = cost.get((t, lab)), cost.get((t, labels[0]))
                cells += ["%.0f" % c, "%.2f" % (b / c)] if c else ["-", "-"]
            out.append("| %s | %s |" % (lab, " | ".join(cells)))
        out.append("")
    return "\n".join(out)


def accuracy_section():
    path = os.path.join(DOCS, "full-screen-accuracy.json")
    d = json.load(open(path))
    ref = d["runs"][0]["label"]
    out = ["From `docs/full-screen-accuracy.json` (`benchmarks/full_screen_accuracy.py`; page: "
           "[full-screen-accuracy.md](full-screen-accuracy.md)).  Relative L2 differences [%%] over the "
           "windows with a bed, against **%s**; rows \"A vs B\" are two runs against each other (the seed "
           "scatter).  phi(z), u(z): the largest over the profile positions." % ref, "",
           "| run | h | <V> | passage | phi(z) | u(z) |", "|---|---|---|---|---|---|"]

    def pct(v):
        return "-" if v is None or v != v else "%.1f" % (100 * v)
    for r in d["differences"]:
        phi = [v for k, v in r.items() if k.startswith("phi@")]
        u = [v for k, v in r.items() if k.startswith("u@")]
        out.append("| %s | %s | %s | %s | %s | %s |" % (r["label"], pct(r["h"]), pct(r["V"]), pct(r["passage"]),
                                                        pct(max(phi) if phi else None), pct(max(u) if u else None)))
    return "\n".join(out) + "\n"


def micro_section():
    path = os.path.join(DOCS, "micro-baseline.json")
    d = json.load(open(path))
    m = d["machine"]
    out = ["From `docs/micro-baseline.json` (`benchmarks/micro.py --save`, best of %d, one thread, on %s "
           "(%s, %d CPUs), %s, load average %.2f).  `benchmarks/micro.py` prints today's time as a ratio "
           "to these." % (d["repeats"], m["host"], m["cpu"], m["cpus"], m["date"], m["load"]), "",
           "| case | baseline [ms] |", "|---|---|"]
    for k, v in d["cases"].items():
        out.append("| `%s` | %.1f |" % (k, 1e3 * v))
    return "\n".join(out) + "\n"


SECTIONS = {"levers": levers_section, "accuracy": accuracy_section, "micro": micro_section}


def render(text):
    for name, fn in SECTIONS.items():
        text = replace_section(text, name, fn())
    return text


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="exit 1 if docs/performance.md is stale")
    ap.add_argument("--page", default=PAGE)
    a = ap.parse_args(argv)
    old = open(a.page).read() if os.path.exists(a.page) else ""
    if a.check:
        if render(old) != old:
            print("%s is stale: run benchmarks/performance_page.py" % os.path.relpath(a.page, ROOT), file=sys.stderr)
            return 1
        print("%s is up to date" % os.path.relpath(a.page, ROOT))
        return 0
    for name, fn in SECTIONS.items():
        write_page(a.page, name, fn())
    print("wrote %s" % os.path.relpath(a.page, ROOT))
    return 0


if __name__ == "__main__":
    sys.exit(main())
