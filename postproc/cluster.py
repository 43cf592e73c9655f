"""`screenflow study ... --cluster/--scheduler`: the study's work on Dask workers.

Runs are analysed concurrently (client-side threads that mostly wait), and each run's frames
are cut into chunks that the workers coarse-grain (the CG of a frame is the cost; the fits
are cheap and stay on the client).  A worker reads its frames from the run file itself (a
shared file system on a cluster), so only the per-frame CG profiles (kB) travel.  The time
average is then taken on the client by the view's own average() over the same per-frame
results in the same order, so the numbers equal the serial path's (tests/test_cluster.py).
"""
from __future__ import annotations

import concurrent.futures as cf
import math


def _frame_chunk(path, view, idx):
    """On a worker: the view's per-frame results for frames idx of the run at path."""
    from .io import open_run
    with open_run(path) as run:
        return [view.compute_frame(run.frame(i)) for i in idx]


class ClusterMap:
    """The mapper for Study.compute(paths, mapper=...) on a distributed.Client."""

    def __init__(self, client, frames_per_task=0, max_runs_at_once=64):
        self.client = client
        self.frames_per_task = int(frames_per_task)   # 0: about one task per worker overall
        self.max_runs_at_once = max_runs_at_once
        self.n_runs = 1

    def _chunks(self, idx):
        """Frame chunks: frames_per_task each, or (0) such that all runs together make about one
        task per worker: one long run is split over every worker, 1000 short runs are one
        task each (no flood of tiny tasks through the scheduler)."""
        idx = list(idx)
        n = self.frames_per_task
        if n <= 0:
            workers = max(1, sum(self.client.nthreads().values()))
            n = max(1, math.ceil(len(idx) * self.n_runs / workers))
        return [idx[k:k + n] for k in range(0, len(idx), n)]

    def frame_map(self, path, view, idx):
        futs = [self.client.submit(_frame_chunk, path, view, c, pure=False) for c in self._chunks(idx)]
        return [s for f in futs for s in f.result()]      # frame order kept

    def map(self, fn, items):
        """fn over items in client threads (each waits on its runs' frame tasks); order kept."""
        items = list(items)
        self.n_runs = max(1, len(items))
        with cf.ThreadPoolExecutor(max_workers=max(1, min(len(items), self.max_runs_at_once))) as ex:
            yield from ex.map(fn, items)
