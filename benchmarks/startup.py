"""Start-up of `screenflow post profile` as a whole process (issue 20: < 0.2 s wall before any work).

    .venv/bin/python benchmarks/startup.py [--repeats 15]

Times, in turn (A/B/C/D, each a fresh interpreter of the project's .venv), what `post profile`
imports before its first frame, the numpy + h5py floor, `screenflow --help` as a whole command, and
a bare interpreter; medians and the pair-by-pair difference to the floor.  Writes
docs/startup.md (generated section) and docs/startup.json.  Pause other work on the machine for
the measurement (the figures are wall times of ~0.1 s).
"""
import argparse
import os
import statistics
import subprocess
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _harness import ROOT, machine, machine_header, publish  # noqa: E402

PY = os.path.join(ROOT, ".venv", "bin", "python")
CASES = (
    ("post profile imports", ["-c", "import screenflow.cli, postproc.cli, numpy, postproc.cg.views, postproc.io, postproc.vtkio"]),
    ("numpy + h5py (the floor)", ["-c", "import numpy, h5py"]),
    ("screenflow --help", ["-m", "screenflow.cli", "--help"]),
    ("bare interpreter", ["-c", "pass"]),
)


def measure(repeats):
    t = {name: [] for name, _ in CASES}
    for _ in range(repeats):
        for name, args in CASES:
            t0 = time.perf_counter()
            subprocess.run([PY, *args], check=True, stdout=subprocess.DEVNULL, cwd=ROOT)
            t[name].append(time.perf_counter() - t0)
    floor = t[CASES[1][0]]
    return {name: {"median_s": statistics.median(v), "min_s": min(v),
                   "over_floor_s": statistics.median([a - b for a, b in zip(v, floor)])} for name, v in t.items()}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--page", default=os.path.join(ROOT, "docs", "startup.md"))
    a = ap.parse_args(argv)
    if a.repeats < 1:
        raise SystemExit("startup.py: --repeats must be >= 1, got %d" % a.repeats)
    if not os.path.exists(PY):
        raise SystemExit("startup.py: %s missing: run ./setup.sh first" % PY)
    start = machine()
    r = measure(a.repeats)
    L = [machine_header(start, __file__), "", "Command: `benchmarks/startup.py --repeats %d`." % a.repeats, "",
         "| process | median wall [s] | fastest [s] | median over the numpy + h5py floor, pair by pair [s] |",
         "|---|---|---|---|"]
    L += ["| %s | %.3f | %.3f | %+.3f |" % (n, v["median_s"], v["min_s"], v["over_floor_s"]) for n, v in r.items()]
    L += ["", "Goal (issue 20): `post profile` start-up < 0.2 s wall before any work: **%s** (%.3f s)." % (
        "met" if r[CASES[0][0]]["median_s"] < 0.2 else "not met", r[CASES[0][0]]["median_s"])]
    text = "\n".join(L)
    publish(a.page, "startup", text, dict(r, machine=start, repeats=a.repeats))


if __name__ == "__main__":
    sys.exit(main())
