"""Micro-benchmarks of the coarse-graining kernels: seconds, not hours (as freud's benchmarks/
and xarray's asv_bench: a setup that is not timed, a run that is).

    .venv/bin/python benchmarks/micro.py              # time each case, print ratios to the baseline
    .venv/bin/python benchmarks/micro.py --save       # (re)write docs/micro-baseline.json
    .venv/bin/python benchmarks/micro.py --only profile --repeats 9

Cases (synthetic inputs from postproc.testing; one thread, BLAS single-threaded):
    gauss_sum_1d   separable.gauss_sum_1d: 20 000 sources, 4 weights, 2 000 scattered targets
    grid_sum       separable.grid_sum: 5 000 point sources, 4 weights, a 60 x 40 x-z grid
    grid_taps      separable.grid_sum on a coarse grid (h = 2w: the tap sums): 2 500 sources in a
                   0.48 x 0.0225 x 0.03 m strip, 24 weights + 4 gradients, two groups, 120 x 6 x 8
    pair_sum       separable.block_sum at 2 500 particles of that strip with their periodic images
                   in y (the CG velocity at the particles, pair by pair), 4 weights, two groups
    profile        DepthProfile of 100 depths over a 3 000-bead frame with contacts (every field)

Each case is run `--repeats` times after one warm-up; the best time counts (the least disturbed
by other jobs on a shared machine).  The output is the ratio to the stored baseline
(> 1: slower).  Ratios are for reading, never asserted by the tests: timings on a shared
machine are not pass/fail material.  Compare ratios taken on the machine the baseline names.
"""
import argparse
import json
import os
import sys
import time

import numpy as np

from _harness import ROOT, machine, machine_header

BASELINE = os.path.join(ROOT, "docs", "micro-baseline.json")


# ---------------------------------------------------------------- cases: setup() -> run()
def case_gauss_sum_1d():
    from postproc.cg import GaussianKernel
    from postproc.cg.separable import gauss_sum_1d
    rng = np.random.default_rng(1)
    k = GaussianKernel(2e-3, 3.0)
    x = rng.uniform(0, 0.05, 20000)
    W = rng.normal(size=(20000, 4))
    t = rng.uniform(-0.005, 0.055, 2000)
    return lambda: gauss_sum_1d(k, t, x, W)


def case_grid_sum():
    from postproc.cg import GaussianKernel
    from postproc.cg.separable import grid_sum
    rng = np.random.default_rng(2)
    k = GaussianKernel(2e-3, 3.0)
    coords = [np.linspace(0, 0.06, 60), np.linspace(0, 0.02, 40)]
    x = rng.uniform([0, 0], [0.06, 0.02], (5000, 2))
    lo, hi = x - k.reach, x + k.reach
    W = rng.normal(size=(5000, 4))
    group = np.zeros(5000, np.int64)
    return lambda: grid_sum(k, coords, x, lo, hi, W, group, 1)


def _strip(n, seed):
    """n random points in a 0.48 x 0.0225 x 0.03 m strip (the LIGGGHTS strip's size, periodic
    in y), 2 mm kernel."""
    from postproc.cg import GaussianKernel
    rng = np.random.default_rng(seed)
    return rng, GaussianKernel(2e-3, 3.0), np.array([0.48, 0.0225, 0.03]), rng.uniform(0, 1, (n, 3)) * [0.48, 0.0225, 0.03]


def case_grid_taps():
    from postproc.cg.separable import grid_sum
    rng, k, L, x = _strip(2500, 4)
    coords = [np.arange(0.0, l, 4e-3) + 2e-3 for l in L]
    W = rng.normal(size=(x.shape[0], 24))
    group = rng.integers(0, 2, x.shape[0])
    return lambda: grid_sum(k, coords, x, x - k.reach, x + k.reach, W, group, 2, [0, 2, 3, 4])


def case_pair_sum():
    from postproc.cg.separable import block_sum
    rng, k, L, t = _strip(2500, 5)
    lo, hi = t[t[:, 1] < k.reach], t[t[:, 1] > L[1] - k.reach]
    x = np.concatenate([t, lo + [0, L[1], 0], hi - [0, L[1], 0]])     # the periodic images in y
    W = rng.normal(size=(x.shape[0], 4))
    group = rng.integers(0, 2, x.shape[0])
    return lambda: block_sum(k, t, x, W, group, 2, self_sources=t.shape[0])


def case_profile():
    from postproc.cg import DepthProfile
    from postproc.testing import random_frame
    P, C = random_frame(3000, box=(0.06, 0.03, 0.03), seed=3)
    z = np.linspace(0.0, 0.03, 100)
    view = DepthProfile(z, width=2e-3, cutoff=3.0, workers=1)
    return lambda: view.compute((P, C))


CASES = {"gauss_sum_1d": case_gauss_sum_1d, "grid_sum": case_grid_sum, "grid_taps": case_grid_taps,
         "pair_sum": case_pair_sum, "profile": case_profile}


def time_case(setup, repeats):
    run = setup()
    run()                                     # warm-up: imports, caches, first allocations
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        run()
        best = min(best, time.perf_counter() - t0)
    return best


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--only", nargs="+", choices=sorted(CASES), default=None)
    ap.add_argument("--save", action="store_true", help="write the times as the new baseline")
    ap.add_argument("--baseline", default=BASELINE)
    a = ap.parse_args(argv)
    from postproc.cg.separable import single_threaded_blas
    base = json.load(open(a.baseline)) if os.path.exists(a.baseline) else {"cases": {}}
    times = {}
    print(machine_header(script=__file__))
    if base.get("machine"):
        b = base["machine"]
        print("baseline: %s (%s, %d CPUs), %s, load average %.2f" % (b["host"], b["cpu"], b["cpus"], b["date"], b["load"]))
    print("%-14s %12s %12s %8s" % ("case", "best [ms]", "baseline", "ratio"))
    with single_threaded_blas():
        for name in a.only or CASES:
            times[name] = time_case(CASES[name], a.repeats)
            ref = base["cases"].get(name)
            print("%-14s %12.2f %12s %8s" % (name, 1e3 * times[name], "%.2f" % (1e3 * ref) if ref else "-",
                                            "%.2f" % (times[name] / ref) if ref else "-"), flush=True)
    if a.save:
        out = {"machine": machine(), "repeats": a.repeats, "cases": {**base.get("cases", {}), **times}}
        from screenlib.xdmf import write_text_atomic
        write_text_atomic(a.baseline, json.dumps(out, indent=1) + "\n")
        print("baseline written: %s" % os.path.relpath(a.baseline, ROOT))
    return 0


if __name__ == "__main__":
    sys.exit(main())
