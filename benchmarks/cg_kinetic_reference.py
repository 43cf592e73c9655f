"""Effect of the kinetic reference (view / local3d / point, docs/coarse-graining.md) on the
granular temperature T, the normal-stress differences and mu of a real run's time-averaged
depth profile (issue 14, bug 6).  Prints a markdown table.

    .venv/bin/python benchmarks/cg_kinetic_reference.py RUN.h5 [--width 2e-3 5e-3]

Bed = the profile points with phi > 0.2 and z > w (the study's fit rule, postproc.study);
values are density-weighted means over it: T, N1 / p = (s_xx - s_zz) / p, N2 / p =
(s_yy - s_zz) / p, mu = |s_xz| / p with p = tr(sigma) / 3 (kinetic + contact), and the kinetic
share of p.  Time window: the second half of the run (the study's default).
"""
from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from postproc.cg import CGConfig, DepthProfile  # noqa: E402
from postproc.io import open_run  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("run")
    ap.add_argument("--width", type=float, nargs="+", default=[2e-3, 5e-3])
    a = ap.parse_args()
    with open_run(a.run) as run:
        t = run.times
        idx = run.indices(0.5 * (t[0] + t[-1]), t[-1], 1)
        frames = [run.frame(int(i)) for i in idx]
    zmax = max(float(np.max(f.to_screen().particles["pos"][:, 2])) for f in frames) + 5e-3
    z = np.arange(0.0, zmax, 0.5e-3)
    print("%s: %d frames, t = %.3g..%.3g s, study settings (CGConfig.for_rheology), line rule auto" % (
        os.path.basename(a.run), len(frames), t[idx[0]], t[idx[-1]]))
    print()
    print("| w [mm] | kinetic_reference | T [m^2/s^2] | N1 / p | N2 / p | mu | kinetic share of p | time [s] |")
    print("|---|---|---|---|---|---|---|---|")
    for w in a.width:
        for ref in ("view", "local3d", "point"):
            t0 = time.perf_counter()
            v = DepthProfile(z, config=CGConfig.for_rheology(width=w, kinetic_reference=ref)).compute_series(frames)
            dt = time.perf_counter() - t0
            f = v.fields
            bed = (f.volume_fraction > 0.2) & (z > w)
            s = f.stress[bed]
            p = np.trace(s, axis1=1, axis2=2) / 3
            pk = np.trace(f.kinetic_stress[bed], axis1=1, axis2=2) / 3
            wt = f.density[bed] / f.density[bed].sum()
            mean = lambda q: float(np.sum(wt * q))  # noqa: E731
            print("| %.1f | %s | %.3e | %.4f | %.4f | %.4f | %.4f | %.2f |" % (
                w * 1e3, ref, mean(f.temperature[bed]), mean((s[:, 0, 0] - s[:, 2, 2]) / p),
                mean((s[:, 1, 1] - s[:, 2, 2]) / p), mean(np.abs(s[:, 0, 2]) / p), mean(pk / p), dt))


if __name__ == "__main__":
    main()
