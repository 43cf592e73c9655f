"""Steady state, defined and reached (issue 19, item 1).

    screenflow steady RUN.h5 [REPLICA.h5 ...] [--window 0.5] [--json OUT]
    steady_from(run_or_path, replicas=(), window=0.5)      # from a script: a SteadyResult

The measures, per frame (screen frame; the bookkeeping benchmarks/engine_parity.py `along()`
uses, moved here so both read one definition):

* the deck inventory per species: beads with 0 <= x < L and z > -r (centre above one radius
  below the deck's mean surface), over the whole width;
* h(x) in 45 mm windows from x = 0 (a trailing part shorter than 45 mm is left out): the solid
  volume of the beads in the window and in the central band of the width (min(200 mm, W)) /
  (window area x 0.55), issue 11's depth; h/d with d = 4 mm (thesis Table 4.1);
* <V>(x): the mass-weighted mean x velocity of those beads (nan in a window without one).

The criterion: a window [t, t + W] (W = fit_window, 2 s by default; one starting at every frame)
is steady when, for every measure, |drift| <= tolerance, the drift over T (window, 0.5 s) being
the least-squares slope over the fit window times T (with sin/cos terms at the vibration
frequency when the frames resolve it, so that the vibration's cycle is not read as a drift),
with its standard error.  The slope is fitted over W > T because a 45 mm window's h and <V>
wander on a time scale comparable to T in a steady bed: fitted over T alone, that stationary
wandering reads as a drift of several seed scatters (SteadyConfig).  The tolerance is the seed
scatter when replicas are given (the standard deviation across runs of the measure's mean over
T, pooled over the T-blocks of the fit window), else SteadyConfig's defaults.  With replicas the
scene is assessed too: its drift is the mean of the runs' drifts, its standard error their
spread / sqrt(k), so the drift common to the seeds (the filling) is told from each seed's own
wandering.  t_steady is the start of the first window after which every later window is steady;
its range is the same rule with |drift| -+ 1 standard error.  Defaults and their reasons:
SteadyConfig (one place).
"""
from __future__ import annotations

import argparse
import functools
import json
import math
import sys
from dataclasses import asdict, dataclass, field, fields, replace

import numpy as np

from ._util import json_default
from .compute import Compute, computed_property

# Issue 11's depth measure (benchmarks/engine_parity.py, full_screen_accuracy.py, study.md):
DX = 0.045          # window length along x [m]
BAND = 0.200        # central band of the width [m] (54 mm from each side wall on the 308 mm deck)
PHI_BULK = 0.55     # h = solid volume / (area x 0.55)
D_MEAN = 4e-3       # thesis Table 4.1: mean diameter d [m]


def _opt(help, flag=None):
    """metadata of a setting `screenflow steady` offers (as postproc/cg/config.py)."""
    return {"cli": True, "help": help, "flag": flag}


@dataclass(frozen=True)
class SteadyConfig:
    """Every setting and default of the steadiness criterion, in one place.

    Defaults, and why (the seed scatter measured on the full screen, docs/full-screen-accuracy.md,
    two runs that differ only in the feed's seed, time averages over t = 1.5-3 s): h differs by
    2.5 % (relative L2) between seeds, so rel_tol_h = rel_tol_inventory = 2 % is about one seed
    scatter; <V> differs by 0.001-0.003 m/s where the bed is deep (x < 120 mm, <V> ~ 0.1 m/s) and
    by 2-7 % where the layer is thin and fast (x > 200 mm, 0.3-0.8 m/s), hence
    max(v_tol = 0.005 m/s, rel_tol_v = 2 % of |<V>|).  T = 0.5 s is the issue's window: two
    periods of the 4 Hz base case, 25 frames at the 0.02 s export cadence.  fit_window W = 2 s:
    on three seeds of the thesis-depth strip (LIGGGHTS, G / 10, 10 s; docs/study.md, "Steady
    state"), slopes fitted over 0.5 s read the filled bed's wandering as drifts of 2-5 seed
    scatters in every window after 5 s, and the scene's drift had a standard error 1.4-1.7 x
    the seed scatter (no window could be resolved); fitted over 2 s the standard error is
    0.2-0.3 x the seed scatter, and the 5 s filling is still resolved (steady from 4.7 s)."""
    window: float = field(default=0.5, metadata=_opt("T [s]: the drift is stated per T"))
    fit_window: float = field(default=2.0, metadata=_opt(
        "W [s]: the time over which each drift's trend is fitted (at least T); drift = slope x T"))
    rel_tol_inventory: float = field(default=0.02, metadata=_opt(
        "default tolerance of the deck inventory: fraction of its window mean (at least one bead)"))
    rel_tol_h: float = field(default=0.02, metadata=_opt(
        "default tolerance of h(x): fraction of the window's mean h (at least that of the deck's mean h)"))
    v_tol: float = field(default=0.005, metadata=_opt("default tolerance of <V>(x) [m/s] (absolute floor)"))
    rel_tol_v: float = field(default=0.02, metadata=_opt("default tolerance of <V>(x): fraction of |<V>|"))
    min_frames: int = field(default=8, metadata=_opt("fewest frames a window must hold"))
    x_max: float = field(default=math.inf, metadata=_opt(
        "h(x) and <V>(x) only in the 45 mm windows that end by this x [m] (leave out a thin, sparse "
        "deck end whose drifts cannot be resolved); the inventory is always the whole deck's"))
    vibration_terms: bool = True     # fit sin/cos at the vibration frequency along with the trend
    dx: float = DX
    band: float = BAND
    phi_bulk: float = PHI_BULK

    def __post_init__(self):
        for name in ("window", "fit_window", "dx", "band", "phi_bulk"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError("%s: a finite number > 0, got %r" % (name, v))
        for name in ("rel_tol_inventory", "rel_tol_h", "v_tol", "rel_tol_v"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError("%s: a finite number >= 0, got %r" % (name, v))
        if not (isinstance(self.x_max, (int, float)) and self.x_max > 0 and not math.isnan(self.x_max)):
            raise ValueError("x_max: a number > 0 (inf: the whole deck), got %r" % (self.x_max,))
        if not (isinstance(self.min_frames, int) and self.min_frames >= 5):
            raise ValueError("min_frames: an integer >= 5 (a trend and its error need them), got %r"
                             % (self.min_frames,))

    @property
    def fit_span(self):
        """The fit window in use: max(fit_window, window)."""
        return max(self.fit_window, self.window)

    def replace(self, **kw):
        bad = [k for k in kw if k not in self.__dataclass_fields__]
        if bad:
            raise ValueError("%s: not a SteadyConfig setting (%s)" % (bad[0], ", ".join(self.__dataclass_fields__)))
        return replace(self, **kw)

    @classmethod
    def cli_settings(cls):
        return [(f.name, f.default, f.metadata) for f in fields(cls) if f.metadata.get("cli")]


DEFAULTS = SteadyConfig()


# ---------------------------------------------------------------- per-frame bookkeeping
def x_edges(length, dx=DX):
    """Edges of the whole dx windows from x = 0 over [0, length] (engine_parity's windows)."""
    return np.arange(0.0, float(length) + 1e-9, dx)


def deck_mask(pos, radius, length, width=None, band=None):
    """Beads on the deck: 0 <= x < length and z > -r; with band, only |y - W/2| <= min(band, W)/2."""
    pos = np.asarray(pos, float).reshape(-1, 3)
    x, y, z = pos[:, 0], pos[:, 1], pos[:, 2]
    on = (x >= 0) & (x < length) & (z > -np.asarray(radius, float))
    if band is not None:
        on &= np.abs(y - 0.5 * width) <= 0.5 * min(band, width)
    return on


def window_sums(x, volume, mass, vx, edges):
    """Solid volume, mass and x momentum per window edges[i] <= x < edges[i+1] (beyond: left out)."""
    nx = len(edges) - 1
    k = np.searchsorted(edges, x, side="right") - 1
    ok = (k >= 0) & (k < nx)
    k = k[ok]
    return (np.bincount(k, volume[ok], nx), np.bincount(k, mass[ok], nx),
            np.bincount(k, mass[ok] * vx[ok], nx))


def depth(volume, edges, band_width, phi=PHI_BULK):
    """h = solid volume / (window area x phi) [m] (issue 11)."""
    return volume / (np.diff(edges) * band_width * phi)


def mean_velocity(mass, momentum):
    """<V> = momentum / mass per window, nan where no bead."""
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(mass > 0, momentum / np.where(mass > 0, mass, 1.0), np.nan)


def frame_measures(particles, length, width, edges, n_species, band=BAND, phi=PHI_BULK):
    """(inventory per species (count), inventory mass per species, h (nx,), <V> (nx,)) of one
    frame's particles in screen coordinates."""
    P = particles
    pos = np.asarray(P["pos"], float).reshape(-1, 3)
    r = np.asarray(P["radius"], float)
    m = np.asarray(P["mass"], float)
    sp = np.asarray(P["species"], np.int64)
    on = deck_mask(pos, r, length)
    if sp.size and (sp.min() < 0 or sp.max() >= n_species):
        raise ValueError("species label %d is not in the species table (%d species)" % (
            sp.min() if sp.min() < 0 else sp.max(), n_species))
    inv = np.bincount(sp[on], minlength=n_species).astype(float)
    minv = np.bincount(sp[on], m[on], minlength=n_species)
    b = deck_mask(pos, r, length, width, band)
    vol, mass, mom = window_sums(pos[b, 0], 4.0 / 3.0 * np.pi * r[b] ** 3, m[b],
                                 np.asarray(P["vel"], float).reshape(-1, 3)[b, 0], edges)
    return inv, minv, depth(vol, edges, min(band, width), phi), mean_velocity(mass, mom)


@dataclass
class DeckSeries:
    """The measures of one run, frame by frame: times (n,), inventory / inventory_mass
    (n, species), h and V (n, windows), x (window centres), species names."""
    path: str
    times: np.ndarray
    inventory: np.ndarray
    inventory_mass: np.ndarray
    h: np.ndarray
    V: np.ndarray
    x: np.ndarray
    species: list
    vibration_hz: float = 0.0

    def columns(self):
        """(names, kinds, x, values (n, m)): every measure the criterion tests."""
        names = ["N[%s]" % s for s in self.species]
        kinds = ["inventory"] * len(self.species)
        xs = [math.nan] * len(self.species)
        for q, arr in (("h", self.h), ("V", self.V)):
            for j, xc in enumerate(self.x):
                names.append("%s[x=%.1f mm]" % (q, 1e3 * xc))
                kinds.append(q)
                xs.append(float(xc))
        return names, kinds, np.array(xs), self.values

    @functools.cached_property
    def values(self):
        """(n, m): every measure per frame, in columns()' order (stacked once)."""
        m = len(self.species) + 2 * len(self.x)
        return np.column_stack([self.inventory, self.h, self.V]) if len(self.times) else np.zeros((0, m))


def deck_series(run, config=DEFAULTS):
    """The DeckSeries of an open postproc.io.Run (every complete frame, screen coordinates)."""
    L, W, _, _ = run.plate
    edges = x_edges(L, config.dx)
    if len(edges) < 2:
        raise ValueError("%s: the deck (%.1f mm) is shorter than one %.0f mm window" % (
            run.path, 1e3 * L, 1e3 * config.dx))
    edges = edges[edges <= config.x_max + 1e-12]
    if len(edges) < 2:
        raise ValueError("x_max = %g m leaves no whole %.0f mm window on the deck" % (config.x_max, 1e3 * config.dx))
    ns = len(run.species["name"])
    rows = [frame_measures(fr.particles, L, W, edges, ns, config.band, config.phi_bulk)
            for fr in run.frames(screen=True)]
    nx = len(edges) - 1
    st = (lambda i, w: np.array([q[i] for q in rows], float).reshape(len(rows), w))
    try:
        f_hz = float(run.config.get("vibration", {}).get("frequency_hz", 0.0) or 0.0)
    except (AttributeError, TypeError, ValueError):
        f_hz = 0.0
    return DeckSeries(run.path, np.asarray(run.times, float), st(0, ns), st(1, ns), st(2, nx), st(3, nx),
                      0.5 * (edges[:-1] + edges[1:]), list(run.species["name"]), f_hz)


# ---------------------------------------------------------------- statistics
def drift(t, y, T, omega=None):
    """(drift, its standard error, frames used) of y(t) over a window of duration T: the
    least-squares slope of y = a + b (t - tbar) [+ c cos(omega t) + s sin(omega t)] times T.
    The standard error allows for lag-1 autocorrelated residuals through the effective number
    of frames n_eff = n (1 - r1) / (1 + r1), r1 clipped to [0, 0.9] (Santer et al. 2000,
    J. Geophys. Res. 105, 7337, eqs. 3-6).  nan where fewer than p + 2 finite values."""
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    ok = np.isfinite(y)
    t, y = t[ok], y[ok]
    n = t.size
    cols = [np.ones(n), t - t.mean() if n else t]
    if omega:
        cols += [np.cos(omega * t), np.sin(omega * t)]
    p = len(cols)
    if n < p + 2:
        return math.nan, math.nan, n
    X = np.column_stack(cols)
    coef, _, rank, _ = np.linalg.lstsq(X, y, rcond=None)
    if rank < p:                                   # vibration terms collinear with the trend
        return drift(t, y, T, None) if omega else (math.nan, math.nan, n)
    e = y - X @ coef
    ss = float(e @ e)
    scale = max(float(np.max(np.abs(y))), 1e-300)
    if ss <= (1e-12 * scale) ** 2 * n:             # an exact fit: no scatter to speak of
        return float(coef[1] * T), 0.0, n
    n_eff = effective_n(e)
    s2 = ss / max(n_eff - p, 1.0)
    cov = s2 * np.linalg.inv(X.T @ X)
    return float(coef[1] * T), float(math.sqrt(max(cov[1, 1], 0.0)) * T), n


def effective_n(residuals):
    """The effective number of independent values of a series of residuals with lag-1
    autocorrelation r1 (clipped to [0, 0.9]): n (1 - r1) / (1 + r1) (Santer et al. 2000,
    J. Geophys. Res. 105, 7337, eq. 6)."""
    e = np.asarray(residuals, float)
    n = e.size
    ss = float(e @ e)
    if n < 2 or ss <= 0:
        return float(n)
    r1 = float(np.clip((e[1:] @ e[:-1]) / ss, 0.0, 0.9))
    return n * (1.0 - r1) / (1.0 + r1)


def mean_se(y):
    """(mean, its standard error, frames used) of a time series y (nan values left out): the
    standard error s / sqrt(n_eff) with s the standard deviation (ddof 1) and n_eff the
    effective number of frames of its lag-1 autocorrelated values (effective_n, as drift()
    uses).  nan SE with fewer than 2 finite values; 0 for a constant series."""
    y = np.asarray(y, float)
    y = y[np.isfinite(y)]
    n = y.size
    if n == 0:
        return math.nan, math.nan, 0
    m = float(np.mean(y))
    if n < 2:
        return m, math.nan, 1
    e = y - m
    s = math.sqrt(float(e @ e) / (n - 1))
    return m, s / math.sqrt(max(effective_n(e), 1.0)), n


def vibration_omega(times, f_hz, T):
    """The angular frequency for drift()'s vibration terms, or None when the frames do not
    resolve the vibration: the frequency aliased by the export cadence (Nyquist) must make at
    least one cycle per window, else the cycle is indistinguishable from a trend or a constant."""
    times = np.asarray(times, float)
    if not f_hz or f_hz <= 0 or times.size < 3:
        return None
    fs = 1.0 / float(np.median(np.diff(times)))
    f_alias = abs(f_hz - round(f_hz / fs) * fs)
    return 2 * math.pi * f_hz if f_alias * T >= 1.0 else None


def window_starts(times, T):
    """(i0, i1) frame index ranges of the windows [t_i, t_i + T] that end by the last frame."""
    times = np.asarray(times, float)
    eps = 1e-9 * max(1.0, abs(float(times[-1]))) if times.size else 0.0
    out = []
    for i0, t in enumerate(times):
        if t + T > times[-1] + eps:
            break
        i1 = int(np.searchsorted(times, t + T + eps, side="right"))
        out.append((i0, i1))
    return out


def default_tolerance(kinds, means, config=DEFAULTS):
    """SteadyConfig's tolerance of each measure given its window mean (see SteadyConfig)."""
    kinds = np.asarray(kinds)
    means = np.abs(np.asarray(means, float))
    tol = np.full(means.shape, math.nan)
    inv = kinds == "inventory"
    tol[inv] = np.maximum(config.rel_tol_inventory * means[inv], 1.0)
    h = kinds == "h"
    if h.any():
        deck = np.nanmean(means[h]) if np.isfinite(means[h]).any() else 0.0
        tol[h] = config.rel_tol_h * np.maximum(np.nan_to_num(means[h]), deck)
    v = kinds == "V"
    tol[v] = np.maximum(config.v_tol, config.rel_tol_v * np.nan_to_num(means[v]))
    return tol


def block_means(times, vals, a, b, T):
    """Means of vals (n, m) over the T-blocks [a + i T, a + (i + 1) T) that fit in [a, b]
    (nan where a block holds no frame): (blocks, m)."""
    edges = np.arange(a, b + 1e-9 * max(1.0, abs(b)), T)
    out = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        sel = (times >= lo - 1e-9) & (times < hi - 1e-9)
        with np.errstate(invalid="ignore"), _quiet():
            out.append(np.nanmean(vals[sel], axis=0) if sel.any() else np.full(vals.shape[1], np.nan))
    return np.array(out).reshape(len(out), vals.shape[1])


def seed_tolerance(series, a, b, config=DEFAULTS):
    """The seed scatter over [a, b]: per measure, the standard deviation (ddof 1) across the runs
    of the measure's mean over T, pooled (root mean square) over the T-blocks of [a, b]; its
    standard error s / sqrt(2 (k - 1) blocks) (normal samples, pooled degrees of freedom: Ahn and
    Fessler 2003, eq. 6), and k.  nan where fewer than two runs have a value or the runs agree to
    rounding."""
    M = np.array([block_means(s.times, s.values, a, b, config.window) for s in series])  # k, blocks, m
    k = np.sum(np.isfinite(M), axis=0)                                                       # blocks, m
    with np.errstate(invalid="ignore"), _quiet():
        var = np.where(k >= 2, np.nanvar(M, axis=0, ddof=1), np.nan)
        nb = np.sum(np.isfinite(var), axis=0)
        sd = np.sqrt(np.nanmean(var, axis=0))
        level = np.nanmax(np.abs(M), axis=(0, 1))
        kk = np.nanmean(np.where(k >= 2, k, np.nan), axis=0)
    # replicas that agree to rounding (1e-9 of the level) carry no scatter: nan, the defaults apply
    sd = np.where(sd > 1e-9 * np.nan_to_num(level), sd, np.nan)
    dof = np.maximum(np.nan_to_num(kk - 1) * nb, 1)
    return sd, sd / np.sqrt(2.0 * dof), np.nan_to_num(kk).astype(int)


class _quiet:
    def __enter__(self):
        import warnings
        self._w = warnings.catch_warnings()
        self._w.__enter__()
        warnings.simplefilter("ignore", RuntimeWarning)

    def __exit__(self, *exc):
        self._w.__exit__(*exc)


# ---------------------------------------------------------------- the criterion
@dataclass
class SteadyResult:
    """What Steadiness found for one run, or for the scene of several (to_dict() for JSON,
    line() for one line)."""
    path: str
    status: str                 # "steady", "not steady", "too short", "too few frames"
    t_steady: float | None      # start of the first window after which every window is steady
    t_steady_range: tuple       # (t with |drift| - SE, t with |drift| + SE); None: not reached
    t_end: float
    window: float
    frame_spacing: float
    tolerance_source: str       # "seed scatter of k runs" or "defaults"
    last: list                  # per measure over the last window: name, kind, x, drift, se, tol, tol_se, ratio, ratio_se
    worst: dict | None          # the measure of the largest ratio over the last window
    windows: dict               # start times and, per window, the largest ratio and its measure
    message: str = ""
    fit_window: float = math.nan

    def line(self):
        return "%s: %s" % (self.path, self.message)

    def to_dict(self):
        d = asdict(self)
        return json.loads(json.dumps(d, default=json_default), parse_constant=lambda c: None)


def _clean(v):
    return None if v is None or (isinstance(v, float) and not math.isfinite(v)) else v


def _drifts(series, config):
    """(fit windows [(i0, i1)], their start times, drift D and its standard error S (windows, m),
    the measures' means over each fit window (windows, m)) of one run; a run too short or with too
    few frames gives (status, message) instead, the SteadyResult's."""
    cfg = config
    T, Wf = cfg.window, cfg.fit_span
    _, _, _, vals = series.columns()
    t = series.times
    n = t.size
    span = float(t[-1] - t[0]) if n else 0.0
    if n < 2 or span < Wf - 1e-9:
        return ("too short", "too short: the run spans %.3g s (%d frame%s), shorter than the fit window "
                "W = %g s (T = %g s)" % (span, n, "" if n == 1 else "s", Wf, T))
    wins = window_starts(t, Wf)
    few = min(i1 - i0 for i0, i1 in wins)
    if few < cfg.min_frames:
        spacing = float(np.median(np.diff(t)))
        return ("too few frames", "too few frames: %d frames in a W = %g s fit window (frames every %.3g s), "
                "need >= %d: a longer --fit-window or a finer export cadence" % (few, Wf, spacing, cfg.min_frames))
    omega = vibration_omega(t, series.vibration_hz, Wf) if cfg.vibration_terms else None
    m = vals.shape[1]
    D = np.full((len(wins), m), math.nan)
    S = np.full((len(wins), m), math.nan)
    MEAN = np.full((len(wins), m), math.nan)
    for w, (i0, i1) in enumerate(wins):
        tw, Y = t[i0:i1], vals[i0:i1]
        for j in range(m):
            D[w, j], S[w, j], _ = drift(tw, Y[:, j], T, omega)
        with _quiet():
            MEAN[w] = np.nanmean(Y, axis=0)
    return wins, t[[i0 for i0, _ in wins]], D, S, MEAN


def _at(starts, other_starts, other, spacing):
    """other's rows (windows of another run) at these window starts (nearest start within half
    a frame spacing; nan rows where none)."""
    out = np.full((len(starts), other.shape[1]), math.nan)
    if len(other_starts) == 0:
        return out
    k = np.clip(np.searchsorted(other_starts, starts), 1, len(other_starts) - 1) if len(other_starts) > 1 \
        else np.zeros(len(starts), int)
    if len(other_starts) > 1:
        k = np.where(np.abs(other_starts[k - 1] - starts) <= np.abs(other_starts[k] - starts), k - 1, k)
    ok = np.abs(other_starts[k] - starts) <= 0.5 * spacing + 1e-9
    out[ok] = other[k[ok]]
    return out


def _verdict(path, names, kinds, xs, starts, D, S, TOL, TOL_SE, base, source):
    """The SteadyResult of drifts D +- S against tolerances TOL (windows x measures)."""
    tested = np.isfinite(D)
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.where(TOL > 0, np.abs(D) / np.where(TOL > 0, TOL, 1.0),
                         np.where(np.abs(D) > 0, np.inf, 0.0))
        ratio_se = np.where(TOL > 0, S / np.where(TOL > 0, TOL, 1.0), np.where(S > 0, np.inf, 0.0))
    ratio = np.where(tested, ratio, 0.0)
    m = len(names)

    def first_steady(k):
        ok = np.all(~tested | (np.abs(np.nan_to_num(D)) + k * np.nan_to_num(S) <= TOL * (1 + 1e-12)), axis=1)
        if not ok[-1]:
            return None
        bad = np.nonzero(~ok)[0]
        return float(starts[0] if bad.size == 0 else starts[bad[-1] + 1])

    t_s, t_lo, t_hi = first_steady(0.0), first_steady(-1.0), first_steady(1.0)
    last = []
    for j in range(m):
        last.append(dict(name=names[j], kind=kinds[j], x=_clean(float(xs[j])),
                         drift=_clean(float(D[-1, j])), se=_clean(float(S[-1, j])),
                         tol=_clean(float(TOL[-1, j])), tol_se=_clean(float(TOL_SE[-1, j])),
                         ratio=_clean(float(ratio[-1, j])) if tested[-1, j] else None,
                         ratio_se=_clean(float(ratio_se[-1, j])) if tested[-1, j] else None))
    jw = int(np.argmax(ratio[-1]))
    worst = last[jw]
    jmax = np.argmax(ratio, axis=1)
    T, Wf, spacing = base["window"], base["fit_window"], base["frame_spacing"]
    base = dict(base, last=last, worst=worst, windows={
        "start": starts.tolist(), "max_ratio": [_clean(float(ratio[w, j])) for w, j in enumerate(jmax)],
        "measure": [names[j] for j in jmax]})
    unresolved = [q["name"] for q in last if q["ratio_se"] is not None and q["ratio_se"] > 1]
    note = ("; %d measure%s not resolved (drift SE > tolerance: %s%s)" % (
        len(unresolved), "" if len(unresolved) == 1 else "s", ", ".join(unresolved[:3]),
        ", ..." if len(unresolved) > 3 else "")) if unresolved else ""
    rng = lambda a, b: "%s-%s s" % ("%.3g" % a if a is not None else "?",  # noqa: E731
                                    "%.3g" % b if b is not None else "not by t_end")
    fr = lambda r: "-" if r is None else "%.2f" % r                        # noqa: E731
    per = "drift per T = %g s fitted over W = %g s" % (T, Wf)
    if t_s is not None:
        msg = ("steady from t = %.3g s (%s at -+1 SE of the drifts; windows every %.3g s), %s, "
               "tolerance: %s; largest drift over the last window %s +- %s x its tolerance (%s)%s" % (
                   t_s, rng(t_lo, t_hi), spacing, per, source, fr(worst["ratio"]), fr(worst["ratio_se"]),
                   worst["name"], note))
        status = "steady"
    else:
        msg = ("not steady by t_end = %.3g s: over the last window the largest drift is %s +- %s x "
               "its tolerance (%s: drift %.3g +- %.2g against %.3g), %s, tolerance: %s%s%s" % (
                   base["t_end"], fr(worst["ratio"]), fr(worst["ratio_se"]), worst["name"], worst["drift"],
                   worst["se"] if worst["se"] is not None else math.nan, worst["tol"], per, source,
                   "; within 1 SE it would be steady from t = %.3g s" % t_lo if t_lo is not None else "",
                   note))
        status = "not steady"
    return SteadyResult(status=status, t_steady=t_s, t_steady_range=(t_lo, t_hi), message=msg, **base)


class Steadiness(Compute):
    """When did a run become steady?  Configure, compute(series, replicas), read `result`.

        s = Steadiness(window=0.5).compute(deck_series(run), replicas=[deck_series(r2)])
        s.status, s.t_steady, s.result.line()

    With replicas (the same scene, other seeds) the tolerance is their seed scatter, each drift's
    standard error is at least the replicas' spread of that drift (a steady bed's slow wandering,
    which one run's residuals underrate), and `scene` (compute_scene) assesses the mean drift of
    all the runs: the drift the seeds share.
    """

    _results = "_result"

    def __init__(self, config=None, **settings):
        self.config = (config or DEFAULTS).replace(**settings)
        self._result = None
        self._drift_cache = {}      # id(series) -> (series, its _drifts): per instance
        self._seed_cache = {}       # (ids of the runs, window start) -> seed_tolerance

    def _prepare(self, runs):
        names, kinds, xs, _ = runs[0].columns()
        for r in runs[1:]:
            rn, _, _, _ = r.columns()
            if rn != names:
                raise ValueError("%s: not a replica of %s (measures %d against %d: another deck, "
                                 "species or window length)" % (r.path, runs[0].path, len(rn), len(names)))
        # one instance assessing the same runs again (each as the run, then the scene) fits each once
        for r in runs:
            if id(r) not in self._drift_cache:
                self._drift_cache[id(r)] = (r, _drifts(r, self.config))
        return names, kinds, xs, [self._drift_cache[id(r)][1] for r in runs]

    def _base(self, path, series, source):
        t = series.times
        return dict(path=path, t_end=float(t[-1]) if t.size else math.nan, window=self.config.window,
                    fit_window=self.config.fit_span,
                    frame_spacing=float(np.median(np.diff(t))) if t.size > 1 else math.nan,
                    tolerance_source=source, last=[], worst=None,
                    windows={"start": [], "max_ratio": [], "measure": []})

    def _tolerances(self, runs, starts, kinds, MEAN):
        """(TOL, TOL_SE) per window: the seed scatter over each fit window, else the defaults."""
        cfg = self.config
        TOL = np.full(MEAN.shape, math.nan)
        TOL_SE = np.zeros(MEAN.shape)
        inv = np.asarray(kinds) == "inventory"
        for w, a in enumerate(starts):
            tol = default_tolerance(kinds, MEAN[w], cfg)
            if len(runs) > 1:
                key = (frozenset(id(r) for r in runs), round(float(a), 9))
                if key not in self._seed_cache:
                    self._seed_cache[key] = seed_tolerance(runs, float(a), float(a) + cfg.fit_span, cfg)
                sd, sd_se, _ = self._seed_cache[key]
                use = np.isfinite(sd)                       # identical replicas: the defaults
                tol = np.where(use, sd, tol)
                tol = np.where(inv, np.maximum(tol, 1.0), tol)   # one bead
                TOL_SE[w] = np.where(use, sd_se, 0.0)
            TOL[w] = tol
        return TOL, TOL_SE

    def compute(self, series, replicas=()):
        runs = [series] + list(replicas)
        names, kinds, xs, dr = self._prepare(runs)
        source = ("seed scatter of %d runs" % len(runs)) if len(runs) > 1 else "defaults (SteadyConfig)"
        base = self._base(series.path, series, source)
        if isinstance(dr[0][0], str):
            self._result = SteadyResult(status=dr[0][0], t_steady=None, t_steady_range=(None, None),
                                        message=dr[0][1], **base)
            return self
        wins, starts, D, S, MEAN = dr[0]
        others = [d for d in dr[1:] if not isinstance(d[0], str)]
        if others:
            # the replicas' spread of the same window's drift: a floor of the standard error
            Ds = np.array([D] + [_at(starts, o[1], o[2], base["frame_spacing"]) for o in others])
            with _quiet():
                spread = np.nanstd(Ds, axis=0, ddof=1)
            S = np.fmax(S, spread)
        TOL, TOL_SE = self._tolerances(runs, starts, kinds, MEAN)
        self._result = _verdict(series.path, names, kinds, xs, starts, D, S, TOL, TOL_SE, base, source)
        return self

    def compute_scene(self, runs):
        """Assess the scene of several runs (replicas): the drift of each window is the mean of the
        runs' drifts, its standard error the larger of their spread / sqrt(k) and the runs'
        residual errors / sqrt(k); the tolerance is their seed scatter."""
        runs = list(runs)
        if len(runs) < 2:
            raise ValueError("a scene needs at least two runs (replicas), got %d" % len(runs))
        names, kinds, xs, dr = self._prepare(runs)
        source = "seed scatter of %d runs" % len(runs)
        path = "scene of %d runs" % len(runs)
        base = self._base(path, runs[0], source)
        short = [d for d in dr if isinstance(d[0], str)]
        if short:
            self._result = SteadyResult(status=short[0][0], t_steady=None, t_steady_range=(None, None),
                                        message=short[0][1], **base)
            return self
        # the windows all runs share: those of the shortest run
        i = int(np.argmin([len(d[1]) for d in dr]))
        starts = dr[i][1]
        base = self._base(path, runs[i], source)
        Ds = np.array([_at(starts, d[1], d[2], base["frame_spacing"]) for d in dr])
        Ss = np.array([_at(starts, d[1], d[3], base["frame_spacing"]) for d in dr])
        Ms = np.array([_at(starts, d[1], d[4], base["frame_spacing"]) for d in dr])
        with _quiet():
            k = np.sum(np.isfinite(Ds), axis=0)
            D = np.nanmean(Ds, axis=0)
            spread = np.where(k >= 2, np.nanstd(Ds, axis=0, ddof=1), np.nan)
            S = np.fmax(spread, np.sqrt(np.nanmean(Ss ** 2, axis=0))) / np.sqrt(np.maximum(k, 1))
            MEAN = np.nanmean(Ms, axis=0)
        TOL, TOL_SE = self._tolerances(runs, starts, kinds, MEAN)
        self._result = _verdict(path, names, kinds, xs, starts, D, S, TOL, TOL_SE, base, source)
        return self

    @computed_property
    def result(self) -> SteadyResult:
        return self._result

    @computed_property
    def status(self):
        return self._result.status

    @computed_property
    def t_steady(self):
        return self._result.t_steady


def _series(obj, config):
    if isinstance(obj, DeckSeries):
        return obj
    from . import io as pio
    if isinstance(obj, pio.Run):
        return deck_series(obj, config)
    with pio.open_run(obj) as run:
        return deck_series(run, config)


def steady_from(run, replicas=(), config=None, **settings):
    """The SteadyResult of a run (a path, an open postproc.io.Run or a DeckSeries), its
    tolerance the seed scatter of `replicas` (runs of the same scene, other seeds) if given."""
    s = Steadiness(config, **settings)
    return s.compute(_series(run, s.config), [_series(r, s.config) for r in replicas]).result


def assess(series, config=None, **settings):
    """(each run's SteadyResult, the others its replicas; the scene's, or None for one run) of a
    list of DeckSeries, every run's drifts and the seed scatter computed once."""
    s = Steadiness(config, **settings)
    series = list(series)
    results = [s.compute(x, series[:i] + series[i + 1:]).result for i, x in enumerate(series)]
    return results, (s.compute_scene(series).result if len(series) > 1 else None)


def scene_steady_from(runs, config=None, **settings):
    """The SteadyResult of the scene of several runs (replicas: the same scene, other seeds):
    the drift the seeds share against their seed scatter (Steadiness.compute_scene)."""
    s = Steadiness(config, **settings)
    return s.compute_scene([_series(r, s.config) for r in runs]).result


# ---------------------------------------------------------------- command
def table(result):
    """Rows (measure, x, drift +- SE, tolerance, ratio) over the last window: each inventory,
    and the x-window of the largest ratio for h and for <V>."""
    rows = []
    last = result.last
    for kind in ("inventory", "h", "V"):
        q = [r for r in last if r["kind"] == kind]
        if kind != "inventory":
            q = [r for r in q if r["ratio"] is not None]
            q = [max(q, key=lambda r: r["ratio"])] if q else []
        rows += q
    return rows


def _fmt_rows(rows):
    out = ["  %-22s %14s %12s %16s" % ("measure (last window)", "drift +- SE", "tolerance", "ratio +- SE")]
    for r in rows:
        f = (lambda v, fmt="%.3g": "-" if v is None else fmt % v)
        out.append("  %-22s %14s %12s %16s" % (
            r["name"], "%s +- %s" % (f(r["drift"]), f(r["se"], "%.2g")),
            f(r["tol"]) + ("" if not r["tol_se"] else " +- %.2g" % r["tol_se"]),
            "%s +- %s" % (f(r["ratio"], "%.2f"), f(r["ratio_se"], "%.2f"))))
    return out


def _add_args(ap):
    ap.add_argument("runs", nargs="+", metavar="RUN.h5",
                    help="run files; several: replicas of one scene (other seeds): the tolerance "
                         "is their seed scatter, each run is assessed and so is the scene (the "
                         "drift the runs share); the exit code is the scene's")
    for name, default, meta in SteadyConfig.cli_settings():
        ap.add_argument(meta.get("flag") or "--" + name.replace("_", "-"), dest="st_" + name,
                        type=type(default), default=default, metavar=name.split("_")[-1].upper(),
                        help="%s (default %s)" % (meta["help"], default))
    ap.add_argument("--no-vibration-terms", dest="st_vibration_terms", action="store_false",
                    help="fit the trend alone, without sin/cos at the vibration frequency")
    ap.add_argument("--json", default=None, metavar="OUT", help="also write the results to this JSON file")


def add_parser(sub):
    """`screenflow steady RUN.h5 [REPLICA.h5 ...]` (screenflow.cli's command table)."""
    q = sub.add_parser("steady", help="when did a run become steady (deck inventory, h(x), <V>(x))",
                       description=__doc__.splitlines()[0])
    _add_args(q)
    q.set_defaults(func=cmd_steady)


def cmd_steady(a):
    from . import io as pio
    try:
        cfg = DEFAULTS.replace(vibration_terms=getattr(a, "st_vibration_terms", True),
                               **{n: getattr(a, "st_" + n) for n, _, _ in SteadyConfig.cli_settings()})
        series = []
        for p in a.runs:
            with _quiet_schema():
                with pio.open_run(p) as run:
                    series.append(deck_series(run, cfg))
        results, scene = assess(series, cfg)
    except (ValueError, OSError, KeyError, pio.schema.SchemaError) as e:
        print("screenflow steady: error: %s" % e, file=sys.stderr)
        return 2
    shown = results + ([scene] if scene is not None else [])
    for r in shown:
        print(r.line())
    for r in shown:
        if r.last:
            print("%s:" % r.path)
            print("\n".join(_fmt_rows(table(r))))
    if a.json:
        with open(a.json, "w") as fh:
            json.dump([r.to_dict() for r in shown], fh, indent=1)
    # several runs are replicas of one scene: the scene's verdict is the answer
    return 0 if (scene.status == "steady" if scene is not None else results[0].status == "steady") else 1


class _quiet_schema:
    """Warnings of a cut-short file reach stderr once, as a line, not as a Python warning."""
    def __enter__(self):
        import warnings
        self._w = warnings.catch_warnings(record=True)
        self._rec = self._w.__enter__()
        warnings.simplefilter("always", RuntimeWarning)

    def __exit__(self, *exc):
        self._w.__exit__(*exc)
        for w in self._rec:
            print("screenflow steady: warning: %s" % w.message, file=sys.stderr)


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m postproc.steady", description=__doc__.splitlines()[0])
    _add_args(ap)
    return cmd_steady(ap.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
