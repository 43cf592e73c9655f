"""Where the study's work runs: here, frame by frame (`Serial`), or on Dask workers (`DaskMap`,
`screenflow study ... --cluster/--scheduler`).  Both are one protocol, which postproc.study uses
for every probe layout:

- `map(fn, items)`: fn over the runs, order kept (Dask: in client threads that mostly wait);
- `per_frame(run, view, idx, each=None)`: the view's per-frame results (`View.compute_frame`) of
  frames idx of the open run, in frame order; `each(frame)` is called on every frame (screen
  coordinates) read here, for cheap bookkeeping beside the CG.  The caller time-averages them
  with the view's own `View.average`, so both mappers give the same numbers
  (tests/test_cluster.py, tests/test_positions.py).

On Dask, each run's frames are cut into chunks that the workers coarse-grain (the CG of a frame
is the cost; the fits are cheap and stay on the client).  A worker reads its frames from the run
file itself (a shared file system on a cluster), so only the per-frame CG profiles (kB) travel.
"""
from __future__ import annotations

import concurrent.futures as cf
import math


class Serial:
    """Everything here, in order (the default of postproc.study.Study.compute)."""

    def map(self, fn, items):
        return map(fn, items)

    def per_frame(self, run, view, idx, each=None):
        out = []
        for i in idx:
            fr = run.frame(int(i)).to_screen()
            if each is not None:
                each(fr)
            out.append(view.compute_frame(fr))
        return out


def _frame_chunk(path, view, idx):
    """On a worker: the view's per-frame results for frames idx of the run at path."""
    from .io import open_run
    with open_run(path) as run:
        return [view.compute_frame(run.frame(int(i))) for i in idx]


class DaskMap:
    """The mapper on a distributed.Client: runs concurrently, their frames in worker tasks."""

    def __init__(self, client, frames_per_task=0, max_runs_at_once=64):
        self.client = client
        self.frames_per_task = int(frames_per_task)   # 0: about one task per worker overall
        self.max_runs_at_once = max_runs_at_once
        self.n_runs = 1

    def _chunks(self, idx):
        """Frame chunks: frames_per_task each, or (0) such that all runs together make about one
        task per worker: one long run is split over every worker, 1000 short runs are one
        task each (no flood of tiny tasks through the scheduler)."""
        idx = [int(i) for i in idx]
        n = self.frames_per_task
        if n <= 0:
            workers = max(1, sum(self.client.nthreads().values()))
            n = max(1, math.ceil(len(idx) * self.n_runs / workers))
        return [idx[k:k + n] for k in range(0, len(idx), n)]

    def per_frame(self, run, view, idx, each=None):
        futs = [self.client.submit(_frame_chunk, run.path, view, c, pure=False) for c in self._chunks(idx)]
        if each is not None:            # the cheap bookkeeping read here, while the workers run
            for i in idx:
                each(run.frame(int(i)).to_screen())
        return [s for f in futs for s in f.result()]      # frame order kept

    def map(self, fn, items):
        """fn over items in client threads (each waits on its runs' frame tasks); order kept."""
        items = list(items)
        self.n_runs = max(1, len(items))
        with cf.ThreadPoolExecutor(max_workers=max(1, min(len(items), self.max_runs_at_once))) as ex:
            yield from ex.map(fn, items)
