"""Exact fast paths of the kernel sums, using that the cube-cut Gaussian is separable:
psi(d) = prod_k g(d_k), each 1D factor cut at |d_k| <= c (Weinhart et al. 2012 eq. 3.4 with a
per-axis cut-off; kernel.py).

* grid_sum: point sources on a rectilinear grid (the views' points).  Per-axis weight matrices
  g(u_j - x_i) are contracted with BLAS: along the loop axis one grid line at a time (the sources
  within reach are a contiguous run of the sources sorted there), across the other two axes dense
  (rows x sources) @ (sources x (columns x F)) products, the sources banded so that each band
  touches a compact block of the grid.  Gradients use g' = -(u - x)/w^2 g in the differentiated
  axis.  Each source carries its own support interval [lo, hi] per axis (x +- c for a particle);
  an interval of zero width (lo = hi = a grid coordinate) is a source acting on that one grid line.
* block_sum: point sources at scattered points (the CG velocity at every particle's position):
  dense (targets x candidates) kernel blocks from a cell list, contracted with BLAS.

Both are exact (rounding only) against the pair engine (engine.py), which stays the reference.
"""
from __future__ import annotations

import contextlib
import ctypes
import functools
import math
import re
import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from .engine import CellList, _chunks, _expand

_BLAS_LOCK = threading.Lock()
# grid_sum: tap by tap (_grid_taps) where n sqrt(P) <= TAPS_LIMIT[D], with P the grid points a
# source reaches (its taps per axis multiplied) and n = K P / M the sources in reach of a grid
# point on average; else the banded BLAS contraction.  The crossover measured on 2 vCPUs
# (random sources, 24 weights + 4 gradients, h = 0.5..3 w; docs/cg-performance.md): the tap
# sums won by 1.35-7x below it and lost by 1.02-3.3x above it
TAPS_LIMIT = {2: 1000.0, 3: 2000.0}
# block_sum: sources with at most this many candidates per target (mean, cell list of side c/2)
# are summed pair by pair, denser ones as BLAS kernel blocks (crossover: docs/cg-performance.md)
PAIRS_MAX = 100
# gauss_sum_1d: a block's edges pair by pair (masked BLAS products) up to this many (target,
# edge source) pairs, else by prefix sums (measured on the strip frame's velocity at its 2424
# particles, ~90 targets and ~120 edge sources per block: 9.0 -> 4.8 ms; the 3 x 3 tiled
# frame's blocks, ~800 x 2000, stay on the prefix sums, whose cost grows with m + edge)
GAUSS_EDGE_PAIRS = 30_000


def _openblas():
    """(set, get) thread-count functions of the OpenBLAS that numpy loaded, or None."""
    try:
        with open("/proc/self/maps") as fh:
            maps = fh.read()
    except OSError:
        return None
    for path in sorted(set(re.findall(r"(/\S*openblas\S*\.so\S*)", maps))):
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for sfx in ("64_", "_64_", ""):
            try:
                st = getattr(lib, "scipy_openblas_set_num_threads" + sfx)
                gt = getattr(lib, "scipy_openblas_get_num_threads" + sfx)
            except AttributeError:
                try:
                    st, gt = lib.openblas_set_num_threads, lib.openblas_get_num_threads
                except AttributeError:
                    continue
            gt.restype = ctypes.c_int
            return st, gt
    return None


_OB = [None, False, 0, 1]          # (set, get), looked up, active count, saved thread count


@contextlib.contextmanager
def single_threaded_blas():
    """Run BLAS single-threaded inside (our own thread pool parallelises): OpenBLAS's threads
    on these small products spin against each other on a shared 2-vCPU machine (10x slower
    measured, docs/cg-performance.md)."""
    if not _OB[1]:
        _OB[0], _OB[1] = _openblas(), True
    ob = _OB[0]
    if ob is None:
        yield
        return
    st, gt = ob
    with _BLAS_LOCK:
        if _OB[2] == 0:
            _OB[3] = gt()
            st(1)
        _OB[2] += 1
    try:
        yield
    finally:
        with _BLAS_LOCK:
            _OB[2] -= 1
            if _OB[2] == 0:
                st(_OB[3])


def rectilinear(pts, max_fill=4.0):
    """If the points (M, D) lie on the tensor grid of their unique coordinates (any order,
    repeats allowed, grid at most max_fill times larger than M): (coords list, index (M,) of
    each point in the ij-raveled grid); else None."""
    M, D = pts.shape
    if M == 0:
        return None
    us = [np.unique(pts[:, k]) for k in range(D)]
    n = [u.size for u in us]
    if np.prod(n, dtype=float) > max_fill * M:
        return None
    idx = [np.searchsorted(u, pts[:, k]) for k, u in enumerate(us)]
    return us, np.ravel_multi_index(idx, n)


def _factor(k, u, x, lo, hi, deriv=False):
    """1D kernel factor g(u_j - x_i) on lo_i <= u_j <= hi_i, (len(u), len(x)) (eq. 3.4, one
    axis of the separable psi); with deriv also dg/du = -(u - x)/w^2 g (analytic gradient)."""
    d = u[:, None] - x[None, :]
    E = np.exp(d * d * (-0.5 / k.width ** 2))
    E *= k.norm1d
    E *= (u[:, None] >= lo[None, :]) & (u[:, None] <= hi[None, :])
    if deriv:
        return E, d * E * (-1.0 / k.width ** 2)
    return E, None


def _spacing(u):
    return float(np.median(np.diff(u))) if u.size > 1 else np.inf


def grid_sum(k, coords, x, lo, hi, W, group, G, grad_cols=None, workers=1, widx=None, wscale=None,
             band_frac=0.35, ab_frac=0.6, loop_axis=None, lines_per_product=None):
    """out[p, g, :] for p on the ij-raveled grid of coords (D arrays, sorted, unique):
    columns [0:F] = sum_s W_s prod_k g(p_k - x_sk) over sources of group g, then for each kept
    axis j the gradient d/dp_j of the columns grad_cols (columns F + j*ng ...), the same layout
    as engine.kernel_sum.  x, lo, hi: (K, D) source positions and support intervals; the
    weights of source s are W[s], or wscale[s] * W[widx[s]] if widx is given (quadrature nodes
    sharing their segment's tensor).  loop_axis: force the axis looped over one grid line at a
    time (default: the one with most points); lines_per_product: grid lines per BLAS product
    along it (default ~0.6 c / spacing; 1 for sources that act on single lines)."""
    D = len(coords)
    n = [u.size for u in coords]
    F = W.shape[1]
    gc = list(grad_cols) if grad_cols is not None else []
    ng = len(gc)
    nout = F + D * ng
    M = int(np.prod(n))
    if x.shape[0] == 0 or M == 0:
        return np.zeros((M, G, nout))
    # sources with an empty support on some axis contribute nothing
    jlo = np.stack([np.searchsorted(coords[j], lo[:, j], "left") for j in range(D)], 1)
    jhi = np.stack([np.searchsorted(coords[j], hi[:, j], "right") for j in range(D)], 1)
    ok = np.all(jhi > jlo, axis=1)
    plain = widx is None                 # the sources' own rows of W, unscaled
    if widx is None:
        widx, wscale = np.arange(x.shape[0]), np.ones(x.shape[0])
    if not np.all(ok):
        x, lo, hi, group, jlo, jhi = x[ok], lo[ok], hi[ok], group[ok], jlo[ok], jhi[ok]
        widx, wscale = widx[ok], wscale[ok]
    if x.shape[0] == 0:                  # no source reaches the grid (issue 14, bug 1)
        return np.zeros((M, G, nout))

    def weights(idx):
        return W[widx[idx]] if plain else W[widx[idx]] * wscale[idx, None]

    if D == 1:
        return _grid1(k, coords[0], x[:, 0], lo[:, 0], hi[:, 0], jlo[:, 0], jhi[:, 0], weights, F,
                      group, G, gc)
    P = float(np.prod([int((jhi[:, j] - jlo[:, j]).max()) for j in range(D)]))
    if x.shape[0] * P / M * math.sqrt(P) <= TAPS_LIMIT.get(D, 0.0):
        return _grid_taps(k, coords, x, jlo, jhi, W.T[:, widx] * wscale, group, G, gc)
    # roles: loop axis (most points), rows (fewest, or a dummy axis in 2D), columns
    order = sorted(range(D), key=lambda j: -n[j])
    if loop_axis is not None:            # e.g. sources acting on single planes of that axis
        order = [loop_axis] + [j for j in order if j != loop_axis]
    L = order[0]
    if D == 2:
        R, C = None, order[1]
    else:
        R, C = order[2], order[1]
    nR = n[R] if R is not None else 1
    out = np.zeros((G, n[L], nR, nout, n[C]))
    strideC = max(1, int(round(band_frac * k.reach / _spacing(coords[C]))))
    strideR = max(1, int(round(band_frac * k.reach / _spacing(coords[R])))) if R is not None else 1
    keyC = jlo[:, C] // strideC
    keyR = jlo[:, R] // strideR if R is not None else np.zeros(x.shape[0], np.int64)
    band = (group * (keyR.max() + 1) + keyR) * (keyC.max() + 1) + keyC
    srt = np.lexsort((lo[:, L], band))
    band = band[srt]
    cuts = np.flatnonzero(np.diff(band)) + 1
    edges = np.concatenate([[0], cuts, [band.size]])
    jobs = [srt[a:b] for a, b in zip(edges[:-1], edges[1:])]
    N1 = k.norm1d
    w2 = k.width ** 2
    uL = coords[L]
    ab = max(1, 1 + int(ab_frac * k.reach / _spacing(uL))) if lines_per_product is None else int(lines_per_product)
    cols = slice(0, F)
    gL = slice(F + L * ng, F + (L + 1) * ng)
    gR = slice(F + R * ng, F + (R + 1) * ng) if R is not None else None
    gC = slice(F + C * ng, F + (C + 1) * ng)

    def run(job_list, res):
        for idx in job_list:
            g = int(group[idx[0]])
            c0, c1 = int(jlo[idx, C].min()), int(jhi[idx, C].max())
            EC, ECd = _factor(k, coords[C][c0:c1], x[idx, C], lo[idx, C], hi[idx, C], deriv=ng > 0)
            if R is not None:
                r0, r1 = int(jlo[idx, R].min()), int(jhi[idx, R].max())
                ER, ERd = _factor(k, coords[R][r0:r1], x[idx, R], lo[idx, R], hi[idx, R], deriv=ng > 0)
            else:
                r0, r1 = 0, 1
                ER, ERd = np.ones((1, idx.size)), None
            nr, nc = r1 - r0, c1 - c0
            Wb = weights(idx)
            Z = (Wb[:, :, None] * EC.T[:, None, :]).reshape(idx.size, F * nc)
            if ng:
                Zg = np.ascontiguousarray(Z.reshape(idx.size, F, nc)[:, gc, :]).reshape(idx.size, ng * nc)
                Zd = (Wb[:, gc][:, :, None] * ECd.T[:, None, :]).reshape(idx.size, ng * nc)
            loL, hiL, xL = lo[idx, L], hi[idx, L], x[idx, L]
            maxw = float((hiL - loL).max())
            a0 = int(np.searchsorted(uL, loL[0], "left"))
            a1 = int(np.searchsorted(uL, hiL.max(), "right"))
            ends = np.searchsorted(loL, uL[a0:a1], "right")
            starts = np.searchsorted(loL, uL[a0:a1] - maxw, "left")
            for b0 in range(a0, a1, ab):                  # ab grid lines per product
                b1 = min(a1, b0 + ab)
                s0, e = int(starts[b0 - a0]), int(ends[b1 - 1 - a0])
                if e <= s0:
                    continue
                na = b1 - b0
                ua = uL[b0:b1, None]
                dl = ua - xL[s0:e]
                r = N1 * np.exp(dl * dl * (-0.5 / w2)) * ((hiL[s0:e] >= ua) & (loL[s0:e] <= ua))
                ERs = ER[:, s0:e]
                Lm = (r[:, None, :] * ERs[None]).reshape(na * nr, e - s0)
                blk = res[g, b0:b1, r0:r1]
                blk[:, :, cols, c0:c1] += (Lm @ Z[s0:e]).reshape(na, nr, F, nc)
                if ng:
                    rd = dl * r * (-1.0 / w2)
                    blk[:, :, gL, c0:c1] += ((rd[:, None, :] * ERs[None]).reshape(na * nr, e - s0)
                                             @ Zg[s0:e]).reshape(na, nr, ng, nc)
                    if R is not None:
                        blk[:, :, gR, c0:c1] += ((r[:, None, :] * ERd[None, :, s0:e]).reshape(na * nr, e - s0)
                                                 @ Zg[s0:e]).reshape(na, nr, ng, nc)
                    blk[:, :, gC, c0:c1] += (Lm @ Zd[s0:e]).reshape(na, nr, ng, nc)
        return res

    if workers > 1 and len(jobs) > 1:
        # balance by source count; each worker accumulates into its own array
        sizes = np.array([j.size for j in jobs])
        parts = [[] for _ in range(workers)]
        load = np.zeros(workers)
        for i in np.argsort(-sizes):
            w = int(np.argmin(load)); parts[w].append(jobs[i]); load[w] += sizes[i]
        bufs = [out] + [np.zeros_like(out) for _ in range(workers - 1)]
        with ThreadPoolExecutor(workers) as ex:
            list(ex.map(run, parts, bufs))
        for b_ in bufs[1:]:
            out += b_
    else:
        run(jobs, out)
    # (G, nL, nR, nout, nC) -> grid ij order of the original axes, (M, G, nout)
    if R is None:
        arr = out[:, :, 0]                                   # (G, nL, nout, nC)
        perm = {L: 1, C: 3}
        arr = np.transpose(arr, (perm[0], perm[1], 0, 2))
    else:
        perm = {L: 1, R: 2, C: 4}
        arr = np.transpose(out, (perm[0], perm[1], perm[2], 0, 3))
    return np.ascontiguousarray(arr).reshape(M, G, nout)


def _grid_taps(k, coords, x, jlo, jhi, WT, group, G, gc, max_entries=32_768):
    """grid_sum for sources that each reach few grid points (a grid spacing comparable with the
    kernel's reach; WT (F, K): the sources' weights, transposed): per source and axis its taps,
    the grid indices jlo..jhi-1 in its support (at most T_j), the 1D factors g(u - x) on them
    (and g' for the gradients), their outer product the source's weight at each of its prod T_j
    points (eq. 3.4, separable), summed per output column by np.bincount.  The sources in
    chunks of at most max_entries (source, point) entries (cache-sized: measured fastest), each
    chunk's sums into the range of rows it touches, compact on large grids where the sources
    are sorted by their first grid point.  The same sums as the banded BLAS contraction, whose
    loops over grid lines cost more than they save here."""
    D = len(coords)
    n = [u.size for u in coords]
    F, K = WT.shape
    ng = len(gc)
    nout = F + D * ng
    M = int(np.prod(n))
    T = [int((jhi[:, j] - jlo[:, j]).max()) for j in range(D)]
    P = int(np.prod(T))
    N1, w2 = k.norm1d, k.width ** 2
    if M * G > 65_536:                   # an output row beyond the caches: sort the sources
        order = np.argsort(np.ravel_multi_index(jlo.T, n), kind="stable")
        x, jlo, jhi, group, WT = x[order], jlo[order], jhi[order], group[order], WT[:, order]
    WT = np.ascontiguousarray(WT)
    out = np.zeros((nout, M * G))
    step = max(1, max_entries // P)
    for a in range(0, K, step):
        b = min(K, a + step)
        fac, dfac, lin = [], [], None
        for j in range(D):
            jj = jlo[a:b, j, None] + np.arange(T[j])
            valid = jj < jhi[a:b, j, None]                   # lo <= u <= hi (searchsorted)
            jj = np.minimum(jj, n[j] - 1)
            d = coords[j][jj] - x[a:b, j, None]
            E = np.exp(d * d * (-0.5 / w2))
            E *= N1
            E *= valid
            fac.append(E)
            if ng:
                dfac.append(d * E * (-1.0 / w2))
            lin = jj if lin is None else (lin[:, :, None] * n[j] + jj[:, None, :]).reshape(b - a, -1)

        def outer(fs):
            v = fs[0]
            for f_ in fs[1:]:
                v = (v[:, :, None] * f_[:, None, :]).reshape(b - a, -1)
            return v
        V = outer(fac)
        rows = lin * G + group[a:b, None]
        r0, r1 = int(rows.min()), int(rows.max()) + 1
        rows -= r0
        nz = V != 0
        dense = nz.mean() > 0.75                 # few empty taps: all kept, else compressed
        if dense:
            src, rows, v = None, rows.ravel(), V.ravel()
        else:
            src = np.nonzero(nz)[0]
            rows, v = rows[nz], V[nz]
        blk = out[:, r0:r1]

        def add(col, Vf, vf, f):
            wf = (Vf * WT[f, a:b, None]).ravel() if src is None else vf * WT[f, a:b][src]
            blk[col] += np.bincount(rows, weights=wf, minlength=r1 - r0)
        for f in range(F):
            add(f, V, v, f)
        for j in range(D if ng else 0):                  # d/du_j: g' in axis j
            Vj = outer(fac[:j] + [dfac[j]] + fac[j + 1:])
            vj = None if src is None else Vj[nz]
            for i, f in enumerate(gc):
                add(F + j * ng + i, Vj, vj, f)
    return np.ascontiguousarray(out.T).reshape(M, G, nout)


def _grid1(k, u, x, lo, hi, jlo, jhi, weights, F, group, G, gc, chunk=2048):
    """1D grid: sources sorted by (group, single-point support, first index), chunks of sources
    against the rows they reach, (rows x chunk) @ (chunk x F).  On a uniform grid the sources
    whose support is their own reach x -+ c take the grid-aligned fast Gauss transform
    (_grid1_uniform) instead."""
    n = u.size
    ng = len(gc)
    out = np.zeros((n, G, F + ng))
    h = (u[-1] - u[0]) / (n - 1) if n > 2 else 0.0
    if n > 2 and h > 0 and np.abs(np.diff(u) - h).max() <= 1e-9 * h:
        c = k.reach
        own = (np.abs(lo - (x - c)) <= 1e-12 * c) & (np.abs(hi - (x + c)) <= 1e-12 * c)
        if own.sum() > 4 * n:
            sel = np.flatnonzero(own)
            done = _grid1_uniform(k, u[0], h, n, x[sel], lambda i: weights(sel[i]), group[sel], G, gc)
            if done is not None:
                out += done
                rest = np.flatnonzero(~own)
                if rest.size == 0:
                    return out
                x, lo, hi, jlo, jhi, group = x[rest], lo[rest], hi[rest], jlo[rest], jhi[rest], group[rest]
                wfun = weights
                weights = lambda idx: wfun(rest[idx])       # noqa: E731
    single = (jhi - jlo) == 1
    srt = np.lexsort((jlo, single, group))
    key = (group * 2 + single)[srt]
    cuts = np.flatnonzero(np.diff(key)) + 1
    edges = np.concatenate([[0], cuts, [key.size]])
    for a, b in zip(edges[:-1], edges[1:]):
        for s in range(a, b, chunk):
            idx = srt[s:min(b, s + chunk)]
            g = int(group[idx[0]])
            r0, r1 = int(jlo[idx].min()), int(jhi[idx].max())
            E, Ed = _factor(k, u[r0:r1], x[idx], lo[idx], hi[idx], deriv=ng > 0)
            Wb = weights(idx)
            out[r0:r1, g, :F] += E @ Wb
            if ng:
                out[r0:r1, g, F:] += Ed @ Wb[:, gc]
    return out


def _grid1_uniform(k, u0, h, n, x, Wt, group, G, gc, tol=1e-16, max_terms=24):
    """sum_s Wt_s g(u_j - x_s) (Wt (K, F), or a function of source indices giving their rows:
    gathered once, in the order the cells need) on the uniform grid u_j = u0 + j h (and d/du for the columns gc),
    each source cut at its own reach |u_j - x_s| <= c: a grid-aligned fast Gauss transform
    (Greengard & Strain 1991).  With m_s the nearest grid index, delta_s = x_s - u_{m_s} and
    a_s = delta_s / w:  g(u_j - x_s) = N exp(-(n h)^2 / 2w^2) exp(-a^2/2) sum_p (n h / w)^p a^p / p!
    (n = j - m_s), so the sum is a short convolution of per-cell moments H_p = sum Wt exp(-a^2/2)
    a^p / p! with taps K_p(n).  Taps wholly inside every source's reach use the series; the one
    or two boundary taps on each side, where the cut depends on delta, get exact per-cell sums
    of their own.  All per-cell sums are small BLAS products.  Exact to ~1e-15; None if h is too
    coarse for the series."""
    w, c = k.width, k.reach
    wfun = Wt if callable(Wt) else Wt.__getitem__
    F = wfun(np.zeros(0, np.int64)).shape[1]
    ng = len(gc)
    r = (c + h) / w * (0.5 * h / w)
    terms, rem = 1, 1.0
    while rem * math.exp(r) > tol or terms < 4:
        rem *= r / terms
        terms += 1
        if terms > max_terms:
            return None
    P = terms + (1 if ng else 0)                       # one more moment for the gradient
    n_in = int(math.floor((c - 0.5 * h) / h + 1e-12))  # |n| <= n_in: always within reach
    n_out = int(math.ceil((c + 0.5 * h) / h))          # |n| > n_out: never
    bt = [nn for nn in range(-n_out, n_out + 1) if abs(nn) > n_in]
    m = np.rint((x - u0) / h).astype(np.int64)
    keep = (m >= -n_out) & (m <= n - 1 + n_out)        # cells some tap of which reaches the grid
    src = np.flatnonzero(keep)
    m, x, group = m[src], x[src], group[src]
    delta = x - (u0 + m * h)
    a = delta / w
    nb = n + 2 * n_out
    cell = group * nb + (m + n_out)
    order = np.argsort(cell, kind="stable")
    cs = cell[order]
    out = np.zeros((n, G, F + ng))
    if cs.size == 0:
        return out
    starts = np.flatnonzero(np.r_[True, cs[1:] != cs[:-1]])
    ends = np.r_[starts[1:], cs.size]
    N1 = k.norm1d
    nrow = P + len(bt) * (2 if ng else 1)
    V = np.empty((nrow, cs.size))
    ao, do = a[order], delta[order]
    V[0] = np.exp(-0.5 * ao * ao)
    for p_ in range(1, P):
        np.multiply(V[p_ - 1], ao, out=V[p_])
        V[p_] *= 1.0 / p_
    for i, nn in enumerate(bt):                        # boundary taps, exact: value (and d/du)
        d = nn * h - do
        e = N1 * np.exp(-0.5 * d * d / w ** 2) * (np.abs(d) <= c)
        V[P + i] = e
        if ng:
            V[P + len(bt) + i] = -d / w ** 2 * e
    Wo = wfun(src[order])
    H = np.zeros((nb, nrow, G, F))              # the layout of the convolution's products
    hm, hg = cs[starts] % nb, cs[starts] // nb
    cnt = ends - starts
    maxc = int(cnt.max())
    if starts.size * maxc <= 4 * cs.size + 4096:
        # every cell's moments in one batched product, the cells padded to the fullest one
        cid = np.repeat(np.arange(starts.size), cnt)
        at = np.arange(cs.size) - starts[cid]
        Vp = np.zeros((starts.size, nrow, maxc))
        Vp[cid, :, at] = V.T
        Wp = np.zeros((starts.size, maxc, F))
        Wp[cid, at] = Wo
        H[hm, :, hg] = np.matmul(Vp, Wp)
    else:                                  # a few crowded cells: one product per cell
        for a0, a1, m_, g_ in zip(starts, ends, hm, hg):
            H[m_, :, g_] = V[:, a0:a1] @ Wo[a0:a1]
    jb = min(n, 32)
    Tb, Tg = _taps_matrix(N1, w, h, terms, P, n_in, n_out, tuple(bt), nrow, jb, bool(ng))
    Hm = H.reshape(nb * nrow, G * F)
    if ng:
        Hg = np.ascontiguousarray(H[..., gc]).reshape(nb * nrow, G * ng)
    for j0 in range(0, n, jb):
        r = min(n, j0 + jb) - j0
        mw = r + 2 * n_out
        rows = slice(j0 * nrow, (j0 + mw) * nrow)
        out[j0:j0 + r, :, :F] += (Tb[:r, :mw].reshape(r, mw * nrow) @ Hm[rows]).reshape(r, G, F)
        if ng:
            out[j0:j0 + r, :, F:] += (Tg[:r, :mw].reshape(r, mw * nrow) @ Hg[rows]).reshape(r, G, ng)
    return out


@functools.lru_cache(maxsize=32)
def _taps_matrix(N1, w, h, terms, P, n_in, n_out, bt, nrow, jb, grad):
    """The convolution of _grid1_uniform as a banded (Toeplitz) matrix over a block of jb grid
    rows: out[j] = sum_(m, row) T[j, m, row] H[m, row] for m = j - tap + n_out, (jb, jb + 2 n_out,
    nrow): the series taps K_p(n) on the moment rows, 1 on each boundary tap's own row; with grad
    also the matrix of d/du.  Depends on the kernel and the grid only: cached."""
    taps = np.arange(-n_in, n_in + 1)
    t = taps * h / w
    Kp = N1 * np.exp(-0.5 * t * t)[None, :] * (t[None, :] ** np.arange(P)[:, None])   # (P, taps)
    jl = np.arange(jb)[:, None]
    Tb = np.zeros((jb, jb + 2 * n_out, nrow))
    Tb[jl, jl - taps + n_out, :terms] = Kp[:terms].T[None]
    bt = np.asarray(bt, np.int64)
    Tb[jl, jl - bt + n_out, P + np.arange(bt.size)] = 1.0
    Tg = None
    if grad:
        # d/du g = -(u - x)/w^2 g = -(n h - delta)/w^2 g:  -(n h K_p H_p - w (p+1) K_p H_(p+1)) / w^2
        Tg = np.zeros((jb, jb + 2 * n_out, nrow))
        Tg[jl, jl - taps + n_out, :terms] -= (Kp[:terms] * (taps * h / w ** 2)).T[None]
        Tg[jl, jl - taps + n_out, 1:terms + 1] += (Kp[:terms] * np.arange(1, terms + 1)[:, None] * (w / w ** 2)).T[None]
        Tg[jl, jl - bt + n_out, P + bt.size + np.arange(bt.size)] = 1.0
    for a in (Tb, Tg):
        if a is not None:
            a.flags.writeable = False
    return Tb, Tg


def _kernel_block(t, xs, c2, sc):
    """exp(-|t - x|^2 / 2w^2) on the cube max_k |t_k - x_k| <= c, 0 outside, (len(t), len(xs))
    (eq. 3.4 without the normalisation)."""
    d = t[:, 0:1] - xs[:, 0]
    q = d * d
    m = q.copy()
    for a in (1, 2):
        d = np.subtract(t[:, a:a + 1], xs[:, a], out=d)
        d *= d
        np.maximum(m, d, out=m)
        q += d
    q *= sc
    E = np.exp(q, out=q)
    E[m > c2] = 0.0
    return E


def _sym_sum(k, p, WG, workers):
    """out = sum_j WG_j psi(p_i - p_j) for the points' own kernel sum, each pair evaluated once
    (psi is even): cells of side c/R, each cell against itself and the half of its (2R+1)^3
    stencil that follows it in cell order, used both ways."""
    N = p.shape[0]
    c = k.reach
    # cells of side c/R (|dx| <= c -> cell indices differ by <= R): R = 2 (half-stencil of
    # 62 cells of c/2, less waste) unless that leaves too few points per cell
    span = np.maximum(np.ptp(p, axis=0), c)
    R = 2 if N * (c / 2) ** 3 / np.prod(span) >= 12 else 1
    h = c / R * (1 + 1e-9)
    c2, sc, N3 = c * c, -0.5 / k.width ** 2, k.norm1d ** 3
    lo = p.min(0)
    ci = np.floor((p - lo) / h).astype(np.int64)
    nc = ci.max(0) + 1
    lin = np.ravel_multi_index(ci.T, nc)
    order = np.argsort(lin, kind="stable")
    ps, Ws = p[order], WG[order]
    starts = np.searchsorted(lin[order], np.arange(int(np.prod(nc)) + 1))
    cells = np.unique(lin)
    offs = [(dx, dy) for dx in range(0, R + 1) for dy in range(-R if dx else 0, R + 1)]

    def run(cell_list, out):
        for cl in cell_list:
            ix, iy, iz = np.unravel_index(cl, nc)
            s0, e0 = starts[cl], starts[cl + 1]
            rng = [(s0, e0)]
            for dx, dy in offs:
                jx, jy = ix + dx, iy + dy
                if jx >= nc[0] or not 0 <= jy < nc[1]:
                    continue
                z0 = iz + 1 if (dx == 0 and dy == 0) else max(iz - R, 0)
                z1 = min(iz + R, nc[2] - 1)
                if z1 < z0:
                    continue
                base = (jx * nc[1] + jy) * nc[2]
                a, b = starts[base + z0], starts[base + z1 + 1]
                if b > a:
                    rng.append((a, b))
            cand = np.concatenate([np.arange(a, b) for a, b in rng])
            E = _kernel_block(ps[s0:e0], ps[cand], c2, sc)
            out[s0:e0] += E @ Ws[cand]
            n0 = e0 - s0
            if cand.size > n0:
                out[cand[n0:]] += E[:, n0:].T @ Ws[s0:e0]
        return None

    bufs = [np.zeros_like(Ws) for _ in range(max(1, workers))]
    if workers > 1 and cells.size > 1:
        with ThreadPoolExecutor(workers) as ex:
            list(ex.map(run, [cells[i::workers] for i in range(workers)], bufs))
    else:
        run(cells, bufs[0])
    out = sum(bufs[1:], bufs[0]) * N3
    res = np.empty_like(out)
    res[order] = out
    return res


def _pairs(k, cells, q, counts=None, first=None, max_pairs=32768):
    """The pairs (query index i, index j in the cell list's order, psi(q_i - x_j)) of the
    points q (n, D) and the points of a CellList within the cube cut |q - x| <= c (eq. 3.4), in
    chunks of at most max_pairs candidates (counts: cells.count of the boxes q -+ c, if known);
    first (n,): only the candidates j >= first_i."""
    c, D = k.reach, q.shape[1]
    sc = -0.5 / k.width ** 2
    N = k.norm1d ** D
    xs = cells.sorted_points
    blo, bhi = q - c, q + c
    for a, b in _chunks(cells.count(blo, bhi) if counts is None else counts, max_pairs):
        i, start, end = cells._columns(blo[a:b], bhi[a:b])
        if first is not None:
            start = np.maximum(start, first[a:b][i])
            end = np.maximum(end, start)
        own, off = _expand(end - start)
        j = start[own] + off
        i = i[own] + a
        r2 = ok = None
        for ax in range(D):
            d = q[i, ax] - xs[j, ax]
            m = np.abs(d) <= c
            ok = m if ok is None else ok & m
            d *= d
            r2 = d if r2 is None else r2 + d
        E = np.exp(r2[ok] * sc)
        E *= N
        yield i[ok], j[ok], E


def pair_sum(k, targets, src, W, group, G, counts=None, self_sources=0):
    """out[t, g, :] = sum over sources s of group g of W_s psi(targets_t - x_s) (eq. 3.4, the
    cube cut, any number of coordinates D), pair by pair from src, a CellList over the sources
    x (K, D) (counts: its candidate counts of the targets' boxes, if known); the kernel values
    summed per column by np.bincount.  If the sources are the targets themselves
    (self_sources = M = K, same order), each pair is evaluated once and used both ways (psi is
    even; from its member first in the cell list's order: 1.3-1.6x faster on the strip's x-z
    planes); with periodic images (K > M) one way (the images apart measured no faster)."""
    M, D = targets.shape
    F = W.shape[1]
    out = np.zeros((F, M * G))
    group = np.asarray(group, np.int64)
    gs = group[src.order]                      # the sources in the cell list's order
    WsT = np.ascontiguousarray(W[src.order].T)

    def add(rows, E, WT, cols):
        for f in range(F):
            out[f] += np.bincount(rows, weights=E * WT[f][cols], minlength=M * G)

    if self_sources and src.points.shape[0] == M:
        rank = np.empty(M, np.int64)
        rank[src.order] = np.arange(M)
        WT = np.ascontiguousarray(W.T)
        own = np.arange(M)
        add(own * G + group, np.full(M, k.norm1d ** D), WT, own)       # each target itself
        for i, j, E in _pairs(k, src, targets, counts, first=rank + 1):
            add(i * G + gs[j], E, WsT, j)
            add(src.order[j] * G + group[i], E, WT, i)
    else:
        for i, j, E in _pairs(k, src, targets, counts):
            add(i * G + gs[j], E, WsT, j)
    return np.ascontiguousarray(out.T).reshape(M, G, F)


def block_sum(k, targets, x, W, group, G, workers=1, block=0.4, self_sources=0, pairs_max=PAIRS_MAX):
    """out[t, g, :] = sum over sources s of group g of W_s psi(targets_t - x_s), exact (eq. 3.4),
    targets (M, D) and sources x (K, D) in D = 1..3 coordinates.  Where the sources are sparse
    (at most pairs_max candidates per target on average in a cell list of side c/2; None:
    never): pair by pair (pair_sum).  Else as dense (targets x candidates) kernel blocks @ W, in 3D (a
    coordinate not given is 0 for all, its factor norm1d taken out): self_sources = M says that
    the first M sources are the targets themselves (same order) and the rest their periodic
    images: then every pair of the sources is evaluated once (_sym_sum over all sources, the
    images' own sums discarded); with self_sources = 0, blocks of targets (side block * c)
    against their candidate sources from a cell list."""
    M, D = targets.shape
    F = W.shape[1]
    out = np.zeros((M, G, F))
    if M == 0 or x.shape[0] == 0:
        return out
    ns = int(self_sources)
    if ns not in (0, M):
        raise ValueError("self_sources: 0 or the number of targets (%d), got %d" % (M, ns))
    c = k.reach
    if pairs_max is not None:
        cells = CellList(x, c / 2)
        counts = cells.count(targets - c, targets + c)
        if counts.mean() <= pairs_max:
            return pair_sum(k, targets, cells, W, group, G, counts, self_sources=ns)
    if D < 3:                            # dense blocks are 3D: the missing coordinates 0
        pad = lambda a: np.column_stack([a, np.zeros((a.shape[0], 3 - D))])   # noqa: E731
        return block_sum(k, pad(targets), pad(x), W, group, G, workers, block, ns,
                         pairs_max=None) / k.norm1d ** (3 - D)
    WG = np.zeros((x.shape[0], G * F))
    for g in range(G):
        s = group == g
        WG[s, g * F:(g + 1) * F] = W[s]
    if ns:
        return _sym_sum(k, x, WG, workers)[:M].reshape(M, G, F)
    res = np.zeros((M, G * F))
    c2 = c * c
    sc = -0.5 / k.width ** 2
    N3 = k.norm1d ** 3
    src = CellList(x, c / 8)
    WG = WG[src.order]
    xs_all = src.sorted_points
    lo = targets.min(0)
    h = block * c
    ci = np.floor((targets - lo) / h).astype(np.int64)
    lin = np.ravel_multi_index(ci.T, ci.max(0) + 1)
    order = np.argsort(lin, kind="stable")
    cuts = np.flatnonzero(np.diff(lin[order])) + 1
    blocks = np.split(order, cuts)

    def run(blist):
        for idx in blist:
            t = targets[idx]
            _, st, en = src._columns((t.min(0) - c)[None], (t.max(0) + c)[None])
            own, off = _expand(en - st)
            cand = st[own] + off
            if cand.size == 0:
                continue
            res[idx] += (_kernel_block(t, xs_all[cand], c2, sc) @ WG[cand]) * N3
        return None

    if workers > 1 and len(blocks) > 1:
        with ThreadPoolExecutor(workers) as ex:
            list(ex.map(run, [blocks[i::workers] for i in range(workers)]))
    else:
        run(blocks)
    return res.reshape(M, G, F)


def _direct_1d(t, xs, Ws, lo, hi, w):
    """sum over the sources lo_i..hi_i - 1 (sorted xs, within reach of t_i) of W exp(-(t - x)^2
    / 2w^2), (len(t), F): the pairs one by one (eq. 3.4, one kept coordinate)."""
    own, off = _expand(hi - lo)
    j = lo[own] + off
    d = (t[own] - xs[j]) / w
    val = np.exp(-0.5 * d * d)
    out = np.zeros((t.size, Ws.shape[1]))
    for f in range(Ws.shape[1]):
        out[:, f] = np.bincount(own, weights=val * Ws[j, f], minlength=t.size)
    return out


def gauss_sum_1d(k, t, x, W, block_frac=0.5, direct_max=16, edge_pairs=GAUSS_EDGE_PAIRS):
    """out[i, :] = sum_j W_j g(t_i - x_j) over |t_i - x_j| <= c, the 1D cut Gaussian (eq. 3.4,
    one kept coordinate), exact to ~1e-14 at scattered targets t (M,) for sources x (K,) with
    weights W (K, F), in O((M + K) F) per block instead of O(M K).

    Targets are cut into blocks of width block_frac * w around centres t_B; with a = (t - t_B)/w
    and s = (x - t_B)/w,  exp(-(a - s)^2 / 2) = exp(-a^2/2) exp(-s^2/2) sum_n a^n s^n / n!
    (the Taylor series of a fast Gauss transform, Greengard & Strain 1991; |a s| <= 0.81 at
    c = 3w: ~17 terms leave 1e-17).  The cut-off, which depends on each target, is exact: the
    sources within reach of every target of a block are summed once (the core, a BLAS product),
    those near the edges of the reach by prefix sums over the sorted sources where a block has
    more than edge_pairs (target, edge source) pairs, else pair by pair with the series' kernel
    values (A V, masked by each target's reach: two more BLAS products, no prefix arrays).
    Blocks of at most direct_max targets (a dilute layer above the bed) are summed pair by pair
    instead."""
    t = np.asarray(t, float)
    x = np.asarray(x, float)
    W = np.asarray(W, float)
    M, F = t.size, W.shape[1]
    out = np.zeros((M, F))
    if M == 0 or x.size == 0:
        return out
    w, c = k.width, k.reach
    xo = np.argsort(x, kind="stable")
    xs, Ws = x[xo], W[xo]
    to = np.argsort(t, kind="stable")
    ts = t[to]
    lo_all = np.searchsorted(xs, ts - c, "left")     # first source with x >= t - c
    hi_all = np.searchsorted(xs, ts + c, "right")    # first source with x > t + c
    delta = block_frac * w
    # Taylor terms: |a s| <= r, remainder r^n / n! e^r below 1e-17
    r = 0.5 * block_frac * (k.cutoff + 0.5 * block_frac)
    terms, rem = 1, 1.0
    while rem * math.exp(r) > 1e-17 or terms < 8:
        rem *= r / terms
        terms += 1
    key = np.floor((ts - ts[0]) / delta).astype(np.int64)
    cuts = np.flatnonzero(np.diff(key)) + 1
    edges = np.concatenate([[0], cuts, [M]])
    res = np.empty((M, F))
    TF = terms * F
    # blocks of few targets (a dilute layer): their pairs summed directly, all such blocks in one
    # pass (exact; a block's series costs ~25 numpy calls whatever its size)
    nblk = np.diff(edges)
    few = nblk <= direct_max
    if np.any(few):
        sel = np.concatenate([np.arange(a, b) for a, b in zip(edges[:-1][few], edges[1:][few])])
        res[sel] = _direct_1d(ts[sel], xs, Ws, lo_all[sel], hi_all[sel], w)
    if np.all(few):
        out[to] = res * k.norm1d
        return out
    i0s, i1s = edges[:-1][~few], edges[1:][~few]
    j0s = np.minimum.reduceat(lo_all, edges[:-1])[~few]
    j1s = np.maximum.reduceat(hi_all, edges[:-1])[~few]
    jAs = np.maximum.reduceat(lo_all, edges[:-1])[~few]   # the core: in reach of every target
    hmin = np.minimum.reduceat(hi_all, edges[:-1])[~few]
    jBs = np.maximum(hmin, jAs)          # reaches that do not overlap: no core, edges masked both ways
    tbs = 0.5 * (ts[i0s] + ts[i1s - 1])
    # exp(-a^2/2) a^n / n! of every target of the series blocks at once (the sources' factor
    # below is exp(-s^2/2) s^n: one product per term)
    sel = np.concatenate([np.arange(a, b) for a, b in zip(i0s, i1s)])
    a_ = (ts[sel] - np.repeat(tbs, i1s - i0s)) / w
    A = np.empty((sel.size, terms))
    A[:, 0] = np.exp(-0.5 * a_ * a_)
    for p in range(1, terms):
        np.multiply(A[:, p - 1], a_ * (1.0 / p), out=A[:, p])
    arow = 0
    for i0, i1, j0, j1, jA, jB, hm, tb in zip(i0s, i1s, j0s, j1s, jAs, jBs, hmin, tbs):
        m = i1 - i0
        Ab = A[arow:arow + m]
        arow += m
        if j1 <= j0:
            res[i0:i1] = 0.0
            continue
        s = (xs[j0:j1] - tb) / w
        V = np.empty((terms, s.size))                # exp(-s^2/2) s^n
        np.exp(-0.5 * s * s, out=V[0])
        for p in range(1, terms):
            np.multiply(V[p - 1], s, out=V[p])
        cA, cB = jA - j0, jB - j0
        Wb = Ws[j0:j1]
        core = (V[:, cA:cB] @ Wb[cA:cB]).reshape(TF) if cB > cA else np.zeros(TF)
        if m * (j1 - j0 - (cB - cA)) > edge_pairs:
            # many targets: the edges by prefix sums of the series' terms (O((edge + m) TF))
            def prefix(a0, a1):
                """cumulative sums over sources a0..a1 of V (x) W, (a1 - a0 + 1, terms * F)."""
                P = np.zeros((a1 - a0 + 1, TF))
                if a1 > a0:
                    np.cumsum((V[:, a0:a1].T[:, :, None] * Wb[a0:a1, None, :]).reshape(a1 - a0, TF),
                              axis=0, out=P[1:])
                return P
            lo, hi = lo_all[i0:i1] - j0, hi_all[i0:i1] - j0
            if hm >= jA:
                Pl, Pr = prefix(0, cA), prefix(cB, j1 - j0)
                D = core[None] + (Pl[-1][None] - Pl[lo]) + Pr[hi - cB]
            else:                                    # reaches that do not overlap: all by prefix
                P = prefix(0, j1 - j0)
                D = P[hi] - P[lo]
            res[i0:i1] = np.einsum("mn,mnf->mf", Ab, D.reshape(-1, terms, F))
            continue
        # few targets: the edges pair by pair with the series' kernel values A V (O(m edge))
        acc = Ab @ core.reshape(terms, F)
        if cA > 0:                                   # lower edge: sources j >= lo_i
            E = Ab @ V[:, :cA]
            jj = np.arange(j0, jA)[None, :]
            E *= jj >= lo_all[i0:i1, None]
            if hm < jA:
                E *= jj < hi_all[i0:i1, None]
            acc += E @ Wb[:cA]
        if j1 > jB:                                  # upper edge: sources j < hi_i
            E = Ab @ V[:, cB:]
            E *= np.arange(jB, j1)[None, :] < hi_all[i0:i1, None]
            acc += E @ Wb[cB:]
        res[i0:i1] = acc
    out[to] = res * k.norm1d
    return out
