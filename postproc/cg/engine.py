"""Neighbour search and accumulation for kernel sums  F(p) = sum_s W_s K(p - x_s).

A vectorised cell list over the evaluation points (points sorted by cell, cells contiguous
along the last axis), queried with each source's axis-aligned support box: every candidate
(source, point) pair comes out of numpy index arithmetic, with no Python loop over sources.
Sources are processed in chunks of bounded pair count (memory), chunks in a thread pool
(numpy releases the GIL), each worker accumulating into its own output.
"""
from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np


def _expand(counts):
    """For counts (K,), return owner (sum counts,) and the offset of each item within its owner."""
    counts = np.asarray(counts, np.int64)
    total = int(counts.sum())
    owner = np.repeat(np.arange(counts.size), counts)
    first = np.cumsum(counts) - counts
    offset = np.arange(total, dtype=np.int64) - first[owner]
    return owner, offset


class CellList:
    """Evaluation points (M, D) binned into cells of size `cell` (D,)."""

    def __init__(self, points, cell, max_cells=4_000_000):
        p = np.ascontiguousarray(points, float)
        self.points = p
        M, D = p.shape
        self.D = D
        self.lo = p.min(0) if M else np.zeros(D)
        span = (p.max(0) - self.lo) if M else np.zeros(D)
        cell = np.asarray(cell, float) * np.ones(D)
        while True:
            n = np.maximum(np.floor(span / cell).astype(np.int64) + 1, 1)
            if np.prod(n) <= max_cells:
                break
            cell = cell * 1.5
        self.cell, self.n = cell, n
        ci = np.minimum(np.floor((p - self.lo) / cell).astype(np.int64), n - 1)
        lin = np.ravel_multi_index(ci.T, n) if M else np.zeros(0, np.int64)
        self.order = np.argsort(lin, kind="stable")
        self.starts = np.searchsorted(lin[self.order], np.arange(np.prod(n) + 1))
        self.sorted_points = p[self.order]

    def _cell_range(self, blo, bhi):
        clo = np.floor((blo - self.lo) / self.cell).astype(np.int64)
        chi = np.floor((bhi - self.lo) / self.cell).astype(np.int64)
        valid = np.all((chi >= 0) & (clo <= self.n - 1), axis=1)
        return np.clip(clo, 0, self.n - 1), np.clip(chi, 0, self.n - 1), valid

    def count(self, blo, bhi):
        """Number of candidate points of each box (K,), cheap (columns only)."""
        src, start, end = self._columns(blo, bhi)
        return np.bincount(src, weights=end - start, minlength=len(blo)).astype(np.int64)

    def _columns(self, blo, bhi):
        clo, chi, valid = self._cell_range(blo, bhi)
        ext = np.where(valid[:, None], chi - clo + 1, 0)
        ncol = np.prod(ext[:, :-1], axis=1) if self.D > 1 else valid.astype(np.int64)
        src, k = _expand(ncol)
        idx = []
        for a in range(self.D - 2, -1, -1):          # decode the mixed-radix column index
            e = ext[src, a]
            idx.append(clo[src, a] + k % e)
            k = k // e
        idx = idx[::-1]
        if self.D > 1:
            base = np.ravel_multi_index(idx, self.n[:-1]) * self.n[-1]
        else:
            base = np.zeros(src.size, np.int64)
        start = self.starts[base + clo[src, -1]]
        end = self.starts[base + chi[src, -1] + 1]
        return src, start, end

    def pairs(self, blo, bhi):
        """Candidate pairs for boxes [blo, bhi] (K, D): (source index (sorted, non-decreasing),
        index of the point in the cell order, the point's coordinates)."""
        src, start, end = self._columns(blo, bhi)
        owner, off = _expand(end - start)
        j = start[owner] + off
        s = src[owner]
        p = self.sorted_points[j]
        inside = np.ones(s.size, bool)
        for a in range(self.D):
            pa = p[:, a]
            inside &= (pa >= blo[s, a]) & (pa <= bhi[s, a])
        return s[inside], j[inside], p[inside]

    def source_order(self, blo, bhi):
        """A spatial order of boxes (by the cell of their centre) so that a chunk of sources
        touches a compact band of sorted points."""
        mid = 0.5 * (blo + bhi)
        ci = np.clip(np.floor((mid - self.lo) / self.cell).astype(np.int64), 0, self.n - 1)
        return np.argsort(np.ravel_multi_index(ci.T, self.n), kind="stable")


def default_workers():
    """Threads for the kernel sums unless the caller sets `workers`: one, or SCREENFLOW_CG_WORKERS.
    On the project's 2-vCPU machines a second worker was slower in 5 of 6 paired timings of the
    50 x 25 x 40 grid (1 worker 1.32-1.76 s, 2 workers 1.61-2.04 s; equal on profiles): the
    contractions are memory-bound (docs/cg-performance.md).  Machines with more cores and memory
    bandwidth may gain from SCREENFLOW_CG_WORKERS=2 or workers=N."""
    v = os.environ.get("SCREENFLOW_CG_WORKERS", "").strip()
    if not v:
        return 1
    try:
        n = int(v)
    except ValueError:
        n = 0
    if n < 1:
        raise ValueError("SCREENFLOW_CG_WORKERS must be a positive integer, got %r" % v)
    return n


def _chunks(counts, chunk_pairs):
    csum = np.cumsum(counts)
    K = counts.size
    edges = [0]
    while edges[-1] < K:
        base = csum[edges[-1] - 1] if edges[-1] else 0
        e = int(np.searchsorted(csum, base + chunk_pairs, side="right"))
        edges.append(min(K, max(e, edges[-1] + 1)))
    return list(zip(edges[:-1], edges[1:]))


def kernel_sum(cells, blo, bhi, terms, nout, group=None, ngroups=1, chunk_pairs=262_144,
               workers=None, progress=None):
    """out[p, g, :] = sum over sources s of group g near p of the kernel terms of (s, p).

    terms(idx, s, p) is called per chunk of sources (idx: their indices) with the candidate
    pairs (s: position in idx, p: the point's coordinates (P, D)); it returns a list of
    (weights (P,), W (len(idx), F), columns) meaning out[point, group, columns] += weights *
    W[s]: the per-pair scalar kernel weight contracted with per-source quantities, accumulated
    per output column by np.bincount over the pairs (in the pairs' order, as a CSC product
    would: no scipy.sparse at import).
    Returns out (M, ngroups, nout).
    """
    M = cells.points.shape[0]
    K = blo.shape[0]
    out_shape = (M, ngroups, nout)
    if K == 0 or M == 0:
        return np.zeros(out_shape)
    group = np.zeros(K, np.int64) if group is None else np.asarray(group, np.int64)
    perm = cells.source_order(blo, bhi)
    blo, bhi, group = blo[perm], bhi[perm], group[perm]
    chunks = _chunks(cells.count(blo, bhi), chunk_pairs)
    workers = workers or default_workers()
    G = ngroups

    def run(chunk_list):
        out = np.zeros((M * G, nout))
        for a, b in chunk_list:
            s, j, p = cells.pairs(blo[a:b], bhi[a:b])
            if s.size:
                rows = j * G + group[a:b][s]
                r0, r1 = int(rows.min()), int(rows.max()) + 1
                rows -= r0
                for wts, W, cols in terms(perm[a:b], s, p):
                    blk = out[r0:r1, cols]
                    for f in range(W.shape[1]):
                        blk[:, f] += np.bincount(rows, weights=W[:, f][s] * wts, minlength=r1 - r0)
            if progress is not None:
                progress.update(b - a)
        return out

    if workers == 1 or len(chunks) == 1:
        res = run(chunks)
    else:
        groups = [chunks[i::workers] for i in range(workers)]
        with ThreadPoolExecutor(workers) as ex:
            res = sum(ex.map(run, groups))
    out = np.empty(out_shape)
    out[cells.order] = res.reshape(out_shape)
    return out
