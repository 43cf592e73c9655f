"""The measured inputs of docs/scale-out.md: bytes per frame of a run file, the study's CG cost
per frame on it, and the Dask overhead per task on a LocalCluster here.

    .venv/bin/python benchmarks/scale_out.py RUN.h5 [--frames 6]

RUN.h5: a full-screen run file (e.g. a copy of runs/full_ref/full_screen.h5).  Prints a
markdown table (stdout); the numbers are copied by hand into docs/scale-out.md.
"""
import argparse
import os
import sys
import time

import h5py
import numpy as np


def frame_bytes(path):
    """(bytes, particles, contacts) of the last complete frames, from the HDF5 storage sizes."""
    rows = []
    with h5py.File(path, "r", locking=False) as f:
        names = [n for n in sorted(f["frames"]) if f["frames"][n].attrs["complete"]]
        for n in names[-5:]:
            g = f["frames"][n]
            size = []
            g.visititems(lambda k, o: size.append(o.id.get_storage_size()) if isinstance(o, h5py.Dataset) else None)
            nc = g["contacts/id1"].shape[0] if "contacts/id1" in g else 0
            rows.append((sum(size), g["particles/id"].shape[0], nc, float(g.attrs["time"])))
        n_frames = len(names)
    return rows, n_frames, os.path.getsize(path)


def cg_seconds_per_frame(path, n):
    from postproc.cg import CGConfig, DepthProfile
    from postproc.io import open_run
    with open_run(path) as run:
        idx = list(range(run.n_frames))[-n:]
        z = np.arange(0.0, 0.03, 0.5e-3)
        view = DepthProfile(z, config=CGConfig(width=5e-3, cutoff=4.0))
        t, c = time.perf_counter(), time.process_time()
        view.compute_series((run.frame(i) for i in idx), keep_series=False)
        return (time.perf_counter() - t) / len(idx), (time.process_time() - c) / len(idx)


def _noop(x):
    return x


def dask_overhead(n=400):
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    from screenflow.backends import dask_client
    with dask_client(cluster="local:2") as c:
        c.wait_for_workers(2)
        c.gather(c.map(_noop, range(20), pure=False))        # warm up
        t, cpu = time.perf_counter(), time.process_time()
        c.gather(c.map(_noop, range(n), pure=False))
        return (time.perf_counter() - t) / n, (time.process_time() - cpu) / n


def main():
    p = argparse.ArgumentParser()
    p.add_argument("run")
    p.add_argument("--frames", type=int, default=6)
    a = p.parse_args()
    rows, n_frames, fsize = frame_bytes(a.run)
    b = np.array([r[0] for r in rows], float)
    npart = np.array([r[1] for r in rows], float)
    ncon = np.array([r[2] for r in rows], float)
    print("| quantity | value |\n|---|---|")
    print("| run file | %s: %d frames, %.1f MB, last t = %.3f s |" % (a.run, n_frames, fsize / 1e6, rows[-1][3]))
    print("| particles / contacts per frame (last 5) | %.0f / %.0f |" % (npart.mean(), ncon.mean()))
    print("| bytes per frame (last 5) | %.3g |" % b.mean())
    print("| bytes per particle per frame (contacts included) | %.1f |" % (b / npart).mean())
    print("| load average at start | %.2f |" % os.getloadavg()[0])
    s, c = cg_seconds_per_frame(a.run, a.frames)
    print("| study CG depth profile per frame (60 depths, w = 5 mm, 4w): wall [s] | %.3f |" % s)
    print("| same: CPU time of this process [s] (the figure that survives a loaded machine) | %.3f |" % c)
    w, c = dask_overhead()
    print("| Dask LocalCluster(2) overhead per task (400 no-op tasks): wall [ms] | %.2f |" % (1e3 * w))
    print("| same: CPU time of the client + scheduler process per task [ms] | %.2f |" % (1e3 * c))
    print("| load average at end | %.2f |" % os.getloadavg()[0])


if __name__ == "__main__":
    main()
