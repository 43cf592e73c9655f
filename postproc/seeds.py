"""Groups of runs that differ only in the feed's seed: the seed mean and seed scatter of a
measure, and whether two groups differ beyond their scatter.  Pure numpy, no run files
(benchmarks/engine_parity.py and benchmarks/stiffness.py compare engines and settings with it).

    group_stats(values)                       -> GroupStats(mean, sd, n)    (over axis 0)
    two_sample(a, b)                          -> Difference(diff, bound, flagged, ...)
    largest(d)                                -> the window where |diff| / bound is largest
    intervals_overlap((lo, hi), (lo, hi))     -> True / False / None (an interval missing)

The test of two groups a, b with seed means m, seed standard deviations s (ddof 1) and seed
counts n: |m_a - m_b| > 2 sqrt(s_a^2 / n_a + s_b^2 / n_b) flags a difference (the
two-sample z bound at about 95 % for many seeds; with 3 seeds a side its false-alarm rate is
larger, ~11 % per window for normal scatter, so one flagged window among many is expected).
A group of one run has no scatter of its own: its s is taken as the other group's (the same
scatter for both assumed, `Difference.assumed`); with neither scatter known there is no test
(bound and flagged NaN / False, `Difference.tested` False).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

BOUND_SIGMAS = 2.0      # the bound in standard errors of the difference (about 95 %)


@dataclass(frozen=True)
class GroupStats:
    """Seed mean, seed standard deviation (ddof 1; NaN with fewer than 2 values) and count,
    element by element over the runs (NaN entries of a run left out)."""
    mean: np.ndarray
    sd: np.ndarray
    n: np.ndarray

    @property
    def n_runs(self) -> int:
        return int(np.max(self.n)) if np.size(self.n) else 0


def group_stats(values) -> GroupStats:
    """GroupStats of `values` (runs along axis 0: a list of scalars or of equal-shape arrays)."""
    a = np.asarray(values, float)
    if a.ndim == 0 or a.shape[0] == 0:
        raise ValueError("group_stats: no run in the group")
    fin = np.isfinite(a)
    n = fin.sum(axis=0)
    s = np.where(fin, a, 0.0).sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(n > 0, s / np.maximum(n, 1), np.nan)
        dev = np.where(fin, a - mean, 0.0)
        sd = np.where(n > 1, np.sqrt((dev ** 2).sum(axis=0) / np.maximum(n - 1, 1)), np.nan)
    return GroupStats(np.asarray(mean, float), np.asarray(sd, float), np.asarray(n, int))


@dataclass(frozen=True)
class Difference:
    """Group a against group b, element by element: diff = mean_a - mean_b, bound =
    BOUND_SIGMAS x the difference's standard error, flagged where |diff| > bound; assumed where
    one group's scatter was taken from the other (a single run); tested where a bound exists."""
    diff: np.ndarray
    bound: np.ndarray
    flagged: np.ndarray
    assumed: np.ndarray
    tested: np.ndarray

    @property
    def n_flagged(self) -> int:
        return int(np.sum(self.flagged))

    @property
    def n_tested(self) -> int:
        return int(np.sum(self.tested))

    @property
    def ratio(self) -> np.ndarray:
        """|diff| / bound (> 1: flagged; NaN where untested)."""
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(self.tested, np.abs(self.diff) / np.where(self.bound > 0, self.bound, np.nan), np.nan)


def two_sample(a: GroupStats, b: GroupStats, sigmas=BOUND_SIGMAS) -> Difference:
    """The two-sample test of the seed means of a and b (the module's rule)."""
    sa, sb = np.asarray(a.sd, float), np.asarray(b.sd, float)
    na, nb = np.asarray(a.n, float), np.asarray(b.n, float)
    assumed = (~np.isfinite(sa) & np.isfinite(sb)) | (np.isfinite(sa) & ~np.isfinite(sb))
    sa_, sb_ = np.where(np.isfinite(sa), sa, sb), np.where(np.isfinite(sb), sb, sa)
    with np.errstate(invalid="ignore", divide="ignore"):
        bound = sigmas * np.sqrt(sa_ ** 2 / na + sb_ ** 2 / nb)
    diff = np.asarray(a.mean, float) - np.asarray(b.mean, float)
    tested = np.isfinite(bound) & np.isfinite(diff) & (na > 0) & (nb > 0)
    bound = np.where(tested, bound, np.nan)
    flagged = tested & (np.abs(np.where(tested, diff, 0.0)) > np.where(tested, bound, np.inf))
    return Difference(diff, bound, flagged, assumed & tested, tested)


def largest(d: Difference, mask=None):
    """(index, diff, bound) of the element with the largest |diff| / bound among the tested
    ones (within mask); (None, NaN, NaN) if none is tested."""
    r = np.array(d.ratio, float).ravel()
    if mask is not None:
        r = np.where(np.asarray(mask, bool).ravel(), r, np.nan)
    if not np.any(np.isfinite(r)):
        return None, float("nan"), float("nan")
    i = int(np.nanargmax(r))
    return i, float(np.ravel(d.diff)[i]), float(np.ravel(d.bound)[i])


def intervals_overlap(a, b):
    """Whether the closed intervals a = (lo, hi) and b = (lo, hi) share a point; None if either
    is missing or not finite (an undetermined parameter has no interval to compare)."""
    if a is None or b is None:
        return None
    try:
        lo_a, hi_a = (float(v) for v in a)
        lo_b, hi_b = (float(v) for v in b)
    except (TypeError, ValueError):
        return None
    if not all(np.isfinite([lo_a, hi_a, lo_b, hi_b])):
        return None
    return bool(max(lo_a, lo_b) <= min(hi_a, hi_b))
