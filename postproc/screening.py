"""Screening performance from the passage log, and the models of thesis sec. 2.4.

Passage log (one row per particle leaving the screen): ``time`` (s), ``id``,
``species`` (0 small / undersize, 1 large / oversize), ``radius`` (m), ``pos``
(n, 3) global coordinates, ``kind`` (0 through the apertures, 1 over the
discharge end).  The screen frame is ``origin`` (3,) and ``axes`` (3 x 3, rows
down-slope, across, normal); the position along the screen is
``(pos - origin) . axes[0]``.

Convention for the models: they return the fraction of size x *retained*
(reporting to the oversize) unless named ``*_passage``.  Notes on the thesis:

* eq. 2.3 (Miwa) is said to be "the same as P(x)" (a passage probability),
  but exp(-n_L L (x_a - x)^2 / x_a^2) is the retained fraction, 1 at x = x_a
  and small for fine particles, i.e. the analogue of P'(x) (eq. 2.2).
* eq. 2.4 (Whiten) as printed, exp[+n_t ((x_a - x)/(x_a - x_w))^2], exceeds 1
  for every x < x_a.  ``variant="consistent"`` uses
  exp[-n_t ((x_a - x)/(x_a + x_w))^2], the many-attempt (Poisson) limit of
  Gaudin's (1 - P)^n with P from eq. 2.1.
* eq. 2.5 (Batterham) is the retained fraction (-> 1 for x >> x_50).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .fitting import (_FitBase, as_float_array, check_finite, check_min_points,
                      check_positive, fit_curve)

__all__ = [
    "PassageLog", "along_screen_position", "undersize_passed_vs_length",
    "undersize_passed_vs_time", "partition_curve", "ScreeningSummary",
    "screening_summary", "gaudin_passage_probability", "gaudin_retention",
    "miwa_retention", "whiten_retention", "batterham_retention",
    "ferrara_crowded_retention", "ferrara_first_order_retention", "ScreeningFit",
    "FirstOrderRate", "first_order_rate_from_log",
]

SMALL, LARGE = 0, 1
THROUGH, OVER = 0, 1


# --------------------------------------------------------------------------
# passage log
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class PassageLog:
    """Validated passage log (see module doc)."""

    time: np.ndarray
    id: np.ndarray
    species: np.ndarray
    radius: np.ndarray
    pos: np.ndarray
    kind: np.ndarray

    def __post_init__(self):
        t = check_finite("time", self.time)
        n = len(t)
        fields = {"id": self.id, "species": self.species, "radius": self.radius, "kind": self.kind}
        for name, arr in fields.items():
            a = check_finite(name, arr)
            if a.shape != (n,):
                raise ValueError(f"{name} must have shape ({n},) like time, got {a.shape}")
        pos = check_finite("pos", self.pos)
        if pos.shape != (n, 3):
            raise ValueError(f"pos must have shape ({n}, 3), got {pos.shape}")
        check_positive("radius", self.radius) if n else None
        for name, allowed in (("species", (0, 1)), ("kind", (0, 1))):
            vals = np.unique(np.asarray(getattr(self, name)))
            if not np.all(np.isin(vals, allowed)):
                raise ValueError(f"{name} must be 0 or 1, got values {vals[~np.isin(vals, allowed)]}")
        object.__setattr__(self, "time", t)
        object.__setattr__(self, "pos", pos)
        object.__setattr__(self, "radius", np.asarray(self.radius, float))
        object.__setattr__(self, "species", np.asarray(self.species).astype(int))
        object.__setattr__(self, "kind", np.asarray(self.kind).astype(int))
        object.__setattr__(self, "id", np.asarray(self.id))

    @classmethod
    def from_mapping(cls, m) -> "PassageLog":
        return cls(**{k: m[k] for k in ("time", "id", "species", "radius", "pos", "kind")})

    @property
    def diameter(self):
        return 2.0 * self.radius


def _as_log(log) -> PassageLog:
    return log if isinstance(log, PassageLog) else PassageLog.from_mapping(log)


def along_screen_position(pos, origin, axes):
    """Position along the screen, (pos - origin) . axes[0] (m)."""
    pos = check_finite("pos", pos)
    origin = check_finite("origin", origin)
    axes = check_finite("axes", axes)
    if origin.shape != (3,):
        raise ValueError(f"origin must have shape (3,), got {origin.shape}")
    if axes.shape != (3, 3):
        raise ValueError(f"axes must have shape (3, 3), got {axes.shape}")
    nrm = np.linalg.norm(axes[0])
    if not np.isclose(nrm, 1.0, atol=1e-6):
        raise ValueError(f"axes[0] (down-slope) must be a unit vector, |axes[0]| = {nrm}")
    return (np.atleast_2d(pos) - origin) @ axes[0]


def _fed(fed, species):
    try:
        n = fed[species]
    except (KeyError, IndexError, TypeError) as exc:
        raise ValueError(f"fed must give the fed count of species {species}, got {fed!r}") from exc
    if not np.isfinite(n) or n <= 0:
        raise ValueError(f"fed[{species}] must be > 0, got {n}")
    return float(n)


def undersize_passed_vs_length(log, fed, origin, axes, lengths=None, species=SMALL):
    """Cumulative fraction of the fed undersize passed through the apertures
    within screen length L: N_through(x_along <= L) / N_fed.

    Returns (lengths, fraction).  ``lengths`` defaults to 50 points over the
    observed range.  ``fed`` maps species -> fed count (dict or sequence).
    """
    log = _as_log(log)
    nfed = _fed(fed, species)
    sel = (log.species == species) & (log.kind == THROUGH)
    x = along_screen_position(log.pos[sel], origin, axes) if sel.any() else np.empty(0)
    if lengths is None:
        hi = float(x.max()) if x.size else 1.0
        lengths = np.linspace(0.0, hi, 50)
    lengths = check_finite("lengths", lengths)
    xs = np.sort(x)
    return lengths, np.searchsorted(xs, lengths, side="right") / nfed


def undersize_passed_vs_time(log, fed, times=None, species=SMALL):
    """Cumulative fraction of the fed undersize passed through by time t."""
    log = _as_log(log)
    nfed = _fed(fed, species)
    sel = (log.species == species) & (log.kind == THROUGH)
    t = np.sort(log.time[sel])
    if times is None:
        times = np.linspace(0.0, float(t.max()) if t.size else 1.0, 50)
    times = check_finite("times", times)
    return times, np.searchsorted(t, times, side="right") / nfed


def partition_curve(log, edges=None):
    """Partition (efficiency) curve by size: fraction of each size class that
    reported to the undersize, E(x) = N_through / (N_through + N_over).

    Particles still on the screen are not in the log and are not counted.
    ``edges``: diameter bin edges (m); default one class per distinct
    diameter.  Returns (size, fraction_passed, n_total) with size the mean
    diameter of each class.
    """
    log = _as_log(log)
    dia = log.diameter
    check_min_points("log", len(dia), 1)
    if edges is None:
        keys = np.round(dia, 12)
        classes = np.unique(keys)
        idx = np.searchsorted(classes, keys)
    else:
        edges = check_finite("edges", edges)
        idx = np.digitize(dia, edges) - 1
        classes = 0.5 * (edges[:-1] + edges[1:])
    m = len(classes)
    ok = (idx >= 0) & (idx < m)
    tot = np.bincount(idx[ok], minlength=m).astype(float)
    thr = np.bincount(idx[ok], weights=(log.kind[ok] == THROUGH).astype(float), minlength=m)
    sz = np.bincount(idx[ok], weights=dia[ok], minlength=m)
    with np.errstate(divide="ignore", invalid="ignore"):
        size = np.where(tot > 0, sz / tot, classes)
        frac = np.where(tot > 0, thr / tot, np.nan)
    return size, frac, tot


@dataclass(frozen=True)
class ScreeningSummary:
    """Recoveries per species and Newton's efficiency."""

    undersize_recovery: float      # small passed through / small fed
    oversize_misplacement: float   # large passed through / large fed
    newton_efficiency: float       # recovery - misplacement


def screening_summary(log, fed, until=None):
    """Undersize recovery, oversize misplacement and Newton's efficiency
    E_N = R_fines_to_underflow - R_coarse_to_underflow (Wills & Finch 2016).
    until: count only the passages up to this time [s], the time at which `fed` was counted (a
    window that ends before the run does: passed and fed over the same span)."""
    log = _as_log(log)
    thr = log.kind == THROUGH
    if until is not None:
        thr &= log.time <= float(until)
    r = np.sum(thr & (log.species == SMALL)) / _fed(fed, SMALL)
    m = np.sum(thr & (log.species == LARGE)) / _fed(fed, LARGE)
    # Newton efficiency (Wills' Mineral Processing Technology)
    return ScreeningSummary(float(r), float(m), float(r - m))


# --------------------------------------------------------------------------
# models (retained fraction unless stated)
# --------------------------------------------------------------------------
def gaudin_passage_probability(x, aperture, wire):
    """Single-attempt passage probability P(x) = ((x_a - x)/(x_a + x_w))^2, 0 for x >= x_a."""
    x = as_float_array("x", x)
    # eq. 2.1 (Gaudin 1939)
    return np.where(x < aperture, ((aperture - x) / (aperture + wire)) ** 2, 0.0)


def gaudin_retention(x, aperture, wire, n):
    """Probability of not passing in n attempts, P'(x) = (1 - P(x))^n."""
    # eq. 2.2
    return (1.0 - gaudin_passage_probability(x, aperture, wire)) ** n


def miwa_retention(x, aperture, n_per_length, length):
    """Miwa: E(x) = exp[-n_L L (x_a - x)^2 / x_a^2] (retained), 1 for x >= x_a."""
    x = as_float_array("x", x)
    # eq. 2.3 (Miwa 1960)
    r = np.where(x < aperture, (aperture - x) / aperture, 0.0)
    return np.exp(-n_per_length * np.asarray(length, float) * r ** 2)


def whiten_retention(x, aperture, wire, n_t, variant="consistent"):
    """Whiten model.

    "printed": exp[n_t ((x_a - x)/(x_a - x_w))^2] (eq. 2.4 as printed; > 1).
    "consistent": exp[-n_t ((x_a - x)/(x_a + x_w))^2], 1 for x >= x_a.
    """
    x = as_float_array("x", x)
    if variant == "printed":
        # eq. 2.4 as printed
        return np.exp(n_t * ((aperture - x) / (aperture - wire)) ** 2)
    if variant == "consistent":
        # eq. 2.4 with the sign and Gaudin's (x_a + x_w) (limit of eq. 2.1-2.2)
        r = np.where(x < aperture, (aperture - x) / (aperture + wire), 0.0)
        return np.exp(-n_t * r ** 2)
    raise ValueError(f"variant must be 'printed' or 'consistent', got {variant!r}")


def batterham_retention(x, x50, k):
    """Batterham: E(x) = 1 / (1 + exp[(x_50^3 - x^3)/k]) (retained); E(x_50) = 1/2."""
    x = as_float_array("x", x)
    # eq. 2.5 (Batterham et al. 1980)
    arg = np.clip((x50 ** 3 - x ** 3) / k, -700, 700)
    return 1.0 / (1.0 + np.exp(arg))


def ferrara_crowded_retention(length, k, feed_rate):
    """Ferrara zero-order (crowded) kinetics, E = exp[-k int_0^L dL / F].

    ``length`` increasing (L values, starting at 0 or the first L) and
    ``feed_rate`` F (per unit width) scalar or sampled at ``length``.
    """
    L = check_finite("length", length)
    F = np.broadcast_to(check_positive("feed_rate", feed_rate), L.shape).astype(float)
    if L.ndim != 1:
        raise ValueError("length must be 1-D")
    inv = 1.0 / F
    integral = np.concatenate([[L[0] * inv[0]],
                               L[0] * inv[0] + np.cumsum(0.5 * (inv[1:] + inv[:-1]) * np.diff(L))])
    # eq. 2.6 (Ferrara & Preti 1975)
    return np.exp(-k * integral)


def ferrara_first_order_retention(length, s):
    """Ferrara first-order (thin bed) kinetics, E = exp(-s L)."""
    # eq. 2.7 (Ferrara et al. 1988)
    return np.exp(-s * np.asarray(length, float))


# --------------------------------------------------------------------------
# fits
# --------------------------------------------------------------------------
_MODELS = {
    # name: (x meaning, params, required known, builder(known) -> model, p0(known, x), bounds)
    "ferrara_first_order": ("length", ("s",), (),
                            lambda kn: (lambda L, s: ferrara_first_order_retention(L, s)),
                            lambda kn, x: (1.0 / max(np.ptp(x), 1e-9),), ((0.0,), (np.inf,))),
    "ferrara_crowded": ("length", ("k",), ("feed_rate",),
                        lambda kn: (lambda L, k: ferrara_crowded_retention(L, k, kn["feed_rate"])),
                        lambda kn, x: (float(np.mean(kn["feed_rate"])) / max(np.ptp(x), 1e-9),),
                        ((0.0,), (np.inf,))),
    "miwa": ("length", ("n_per_length",), ("size", "aperture"),
             lambda kn: (lambda L, nl: miwa_retention(kn["size"], kn["aperture"], nl, L)),
             lambda kn, x: (10.0,), ((0.0,), (np.inf,))),
    "gaudin": ("size", ("n",), ("aperture", "wire"),
               lambda kn: (lambda x, n: gaudin_retention(x, kn["aperture"], kn["wire"], n)),
               lambda kn, x: (10.0,), ((0.0,), (1e6,))),
    "whiten": ("size", ("n_t",), ("aperture", "wire"),
               lambda kn: (lambda x, n: whiten_retention(x, kn["aperture"], kn["wire"], n)),
               lambda kn, x: (10.0,), ((0.0,), (1e6,))),
    "batterham": ("size", ("x50", "k"), (),
                  lambda kn: (lambda x, x50, k: batterham_retention(x, x50, k)),
                  lambda kn, x: (float(np.median(x)), float(np.median(x)) ** 3 / 5.0),
                  ((0.0, 1e-30), (np.inf, np.inf))),
}


class ScreeningFit(_FitBase):
    """Fit a screening model to retained fractions.

    ``ScreeningFit("ferrara_first_order").compute(L, retained)`` -> ``.params``
    {"s"}; ``ScreeningFit("miwa", size=3e-3, aperture=3.5e-3).compute(L, retained)``;
    ``ScreeningFit("batterham").compute(x, retained)``; ``ScreeningFit("gaudin",
    aperture=..., wire=...)``; ``ScreeningFit("whiten", aperture=..., wire=...)``
    (consistent variant); ``ScreeningFit("ferrara_crowded", feed_rate=F)``.
    The retained fraction vs L is 1 - :func:`undersize_passed_vs_length`.

    Caution: points of a cumulative curve are strongly correlated, so the
    least-squares interval of such a fit is too narrow; for the first-order
    rate from a passage log prefer :func:`first_order_rate_from_log`.
    """

    def __init__(self, model, n_boot=0, level=0.95, seed=0, **known):
        if model not in _MODELS:
            raise ValueError(f"model must be one of {sorted(_MODELS)}, got {model!r}")
        self.model = model
        self.x_meaning, self.names, req, build, self._p0, self.bounds = _MODELS[model]
        missing = [r for r in req if r not in known]
        if missing:
            raise ValueError(f"model {model!r} needs {missing}")
        self.known = known
        self._f = build(known)
        self.n_boot, self.level, self.seed = n_boot, level, seed

    def compute(self, x, retained, frames=None):
        x = check_finite(self.x_meaning, x)
        if self.x_meaning == "size":
            check_positive("size", x)
        r = check_finite("retained", retained)
        if np.any((r < 0) | (r > 1)):
            raise ValueError(f"retained must be in [0, 1]; got {r[(r < 0) | (r > 1)][0]}")
        self._result = fit_curve(self._f, x, r, self._p0(self.known, x), self.names,
                                 self.bounds, frames=frames, n_boot=self.n_boot,
                                 level=self.level, rng=self.seed, x_name=self.x_meaning,
                                 y_name="retained")
        return self

    def predict(self, x):
        return self._f(np.asarray(x, float), *self._require().values)


@dataclass(frozen=True)
class FirstOrderRate:
    """Maximum-likelihood first-order passage rate s (1/m) of eq. 2.7."""

    s: float
    stderr: float
    ci: tuple
    n_passed: int
    n_fed: int
    level: float = 0.95

    @property
    def estimate(self):
        """s with its interval and status (postproc.fitting.parameter_status)."""
        from .fitting import Estimate, parameter_status
        return Estimate("s", self.s, self.stderr, self.ci,
                        parameter_status(self.s, self.stderr, self.ci, 0.0, np.inf), self.level)

    @property
    def status(self):
        return self.estimate.status


def first_order_rate_from_log(log, fed, origin, axes, screen_length, species=SMALL, level=0.95):
    """MLE of s in E = exp(-s L) (eq. 2.7) from individual passage positions.

    Each fed particle of ``species`` either passed at along-screen position
    x_i (kind 0) or travelled the whole ``screen_length`` without passing
    (right-censored exponential): s = n_passed / (sum x_i + (n_fed -
    n_passed) L).  Standard error s / sqrt(n_passed) (Fisher information);
    the interval is the exact chi-square interval for a Poisson count.
    """
    from scipy import stats
    log = _as_log(log)
    nfed = _fed(fed, species)
    check_positive("screen_length", screen_length)
    sel = (log.species == species) & (log.kind == THROUGH)
    x = along_screen_position(log.pos[sel], origin, axes) if sel.any() else np.empty(0)
    x = np.clip(x, 0.0, screen_length)
    n = int(sel.sum())
    if n < 1:
        raise ValueError(f"no particles of species {species} passed; cannot estimate s")
    if n > nfed:
        raise ValueError(f"fed[{species}] = {nfed} is smaller than the {n} particles that passed")
    exposure = float(np.sum(x) + (nfed - n) * screen_length)
    # censored exponential MLE (eq. 2.7 kinetics)
    s = n / exposure
    a = 1 - level
    lo = stats.chi2.ppf(a / 2, 2 * n) / (2 * exposure)
    hi = stats.chi2.ppf(1 - a / 2, 2 * n + 2) / (2 * exposure)
    return FirstOrderRate(float(s), float(s / np.sqrt(n)), (float(lo), float(hi)), n, int(nfed), level)
