"""Shared least-squares fitting helper for the model side of screenflow.

One wrapper around :func:`scipy.optimize.curve_fit` used by the rheology,
partition, scaling and screening fits, so that every fit reports the same
things: best-fit parameters, their standard errors from the covariance
matrix, a confidence interval (Student-t from the covariance, and optionally
a bootstrap over frames), and goodness of fit (R^2, RMSE, reduced chi^2).

Input checks are shared too: every array is checked for NaN/inf and for
enough points, and a failing check raises a ValueError naming the argument
and the offending value.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np
from scipy import optimize, stats

from .compute import Compute

__all__ = [
    "DETERMINED", "AT_BOUND", "NOT_IDENTIFIABLE", "Estimate", "parameter_status", "Law",
    "FitResult",
    "fit_curve",
    "as_float_array",
    "check_finite",
    "check_positive",
    "check_min_points",
    "check_same_length",
]


# --------------------------------------------------------------------------
# input validation
# --------------------------------------------------------------------------
def as_float_array(name: str, value, ndim: int | None = None) -> np.ndarray:
    """Convert ``value`` to a float ndarray; ValueError names ``name`` on failure."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be numeric, got {value!r}") from exc
    if ndim is not None and arr.ndim != ndim:
        raise ValueError(f"{name} must be {ndim}-D, got shape {arr.shape}")
    return arr


def check_finite(name: str, arr) -> np.ndarray:
    """Raise ValueError if ``arr`` holds NaN or inf (reports the first bad value)."""
    arr = as_float_array(name, arr)
    bad = ~np.isfinite(arr)
    if np.any(bad):
        idx = np.argwhere(bad)[0]
        raise ValueError(
            f"{name} contains non-finite values ({int(bad.sum())} of {arr.size}); "
            f"first at index {tuple(int(i) for i in idx)}: {arr[tuple(idx)]}"
        )
    return arr


def check_positive(name: str, arr, strict: bool = True) -> np.ndarray:
    """Raise ValueError unless every element is > 0 (or >= 0 if not ``strict``)."""
    arr = check_finite(name, arr)
    bad = arr <= 0 if strict else arr < 0
    if np.any(bad):
        idx = np.argwhere(bad)[0] if arr.ndim else ()
        val = arr[tuple(idx)] if arr.ndim else float(arr)
        rel = "> 0" if strict else ">= 0"
        raise ValueError(f"{name} must be {rel}; got {name} = {val} "
                         f"({int(np.sum(bad))} offending values)")
    return arr


def check_min_points(name: str, n: int, n_min: int) -> None:
    """Raise ValueError when fewer than ``n_min`` points are supplied."""
    if n < n_min:
        raise ValueError(f"too few points in {name}: got {n}, need at least {n_min}")


def check_same_length(**arrays) -> int:
    """All arrays must share their first dimension; returns it."""
    lengths = {k: len(np.atleast_1d(v)) for k, v in arrays.items()}
    if len(set(lengths.values())) > 1:
        raise ValueError(f"arrays must have the same length, got {lengths}")
    return next(iter(lengths.values()))


# --------------------------------------------------------------------------
# how far to trust a fitted number: the one status mechanism
# --------------------------------------------------------------------------
DETERMINED = "determined"              # finite interval that excludes zero, inside the bounds
AT_BOUND = "at a bound"                # the fit stopped on a bound: the number is a limit
NOT_IDENTIFIABLE = "not identifiable"  # the data do not fix it (no finite interval, or one
                                       # wider than the value itself, e.g. 6e-18 +- 4.8)
BOUND_RTOL = 1e-6                      # "on a bound": within this fraction of the bounds' range


def parameter_status(value, stderr, ci, lower=-np.inf, upper=np.inf, ci_t=None) -> str:
    """Status of one fitted parameter (DETERMINED / AT_BOUND / NOT_IDENTIFIABLE).

    Not identifiable: no finite standard error or interval; at a bound: within BOUND_RTOL of
    the bounds' range (or of the bound's size when the other side is open) of a finite bound;
    else not identifiable if the interval's half-width reaches |value| (the data cannot tell
    the value from zero), else determined.  ci_t: the Student-t interval from the covariance
    when `ci` is a bootstrap interval; its half-width reaching |value| also means not
    identifiable (the local curvature does not fix the parameter, e.g. I0 = 4.9 +- 1480 with a
    bootstrap interval 0.0004..9.6 that a bound keeps positive)."""
    lo, hi = float(ci[0]), float(ci[1])
    if not (np.isfinite(value) and np.isfinite(stderr) and np.isfinite(lo) and np.isfinite(hi)):
        return NOT_IDENTIFIABLE
    span = upper - lower if np.isfinite(lower) and np.isfinite(upper) else None
    for b in (lower, upper):
        if np.isfinite(b):
            tol = BOUND_RTOL * (span if span else max(abs(b), abs(value), 1e-300))
            if abs(value - b) <= tol:
                return AT_BOUND
    if 0.5 * (hi - lo) >= abs(value):
        return NOT_IDENTIFIABLE
    if ci_t is not None and not 0.5 * (float(ci_t[1]) - float(ci_t[0])) < abs(value):
        return NOT_IDENTIFIABLE
    return DETERMINED


@dataclass(frozen=True)
class Estimate:
    """One fitted parameter with its interval and status; `value` is None unless determined,
    so that an undetermined number cannot be used as a result by accident (`fit_value` keeps
    the optimiser's number for diagnostics)."""
    name: str
    fit_value: float
    stderr: float
    ci: tuple
    status: str
    level: float = 0.95

    @property
    def determined(self) -> bool:
        return self.status == DETERMINED

    @property
    def value(self):
        return self.fit_value if self.determined else None

    def text(self, spec=".3g") -> str:
        """Report text: "0.382 [0.35, 0.41]" or the status in words, never a bare number."""
        lo, hi = self.ci
        if self.determined:
            return "%s [%s, %s]" % (format(self.fit_value, spec), format(lo, spec), format(hi, spec))
        if self.status == AT_BOUND:
            return "at a bound (%s)" % format(self.fit_value, spec)
        return "not identifiable"

    def as_dict(self) -> dict:
        """For JSON: value (None unless determined), fit_value, stderr, ci, level, status."""
        f = lambda v: float(v) if np.isfinite(v) else None   # noqa: E731
        return {"value": self.value, "fit_value": f(self.fit_value), "stderr": f(self.stderr),
                "ci": [f(self.ci[0]), f(self.ci[1])], "level": self.level, "status": self.status}


# --------------------------------------------------------------------------
# a fitted law: one table entry
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class Law:
    """A law fitted to data.  Adding one is a single entry in its table (rheology.MU_LAWS,
    rheology.PHI_LAWS): the fit class, the study's fits across runs (in_study), its report
    row with the published values and summary.json, and the figure line all come from it."""
    name: str
    model: Callable                   # model(x, *params), vectorised
    params: tuple                     # parameter names, in the model's order
    p0: tuple                         # start values
    bounds: tuple                     # ((lower, ...), (upper, ...))
    source: str                       # where the law comes from (thesis eq. / paper)
    reference: str = ""               # published values, for the report's comparison column
    in_study: bool = False            # fitted across the runs of a study


# --------------------------------------------------------------------------
# result container
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class FitResult:
    """Result of :func:`fit_curve`.

    ``params``, ``stderr`` and ``ci`` are dicts keyed by parameter name;
    ``ci`` holds (low, high) at confidence ``level`` -- the bootstrap
    percentile interval if a bootstrap was run, else the Student-t interval
    from the covariance (``ci_t`` always holds the latter).
    """

    names: tuple
    values: np.ndarray
    covariance: np.ndarray
    stderr_values: np.ndarray
    ci_t_values: np.ndarray
    ci_boot_values: np.ndarray | None
    r2: float
    rmse: float
    chi2_reduced: float
    n_points: int
    dof: int
    level: float
    n_boot: int = 0
    boot_samples: np.ndarray | None = field(default=None, repr=False)
    lower: np.ndarray | None = None        # the fit's bounds (None: unbounded)
    upper: np.ndarray | None = None

    @property
    def estimates(self) -> dict:
        """{name: Estimate}: value, interval (self.ci) and status of each parameter."""
        k = len(self.names)
        lo = np.full(k, -np.inf) if self.lower is None else np.asarray(self.lower, float)
        hi = np.full(k, np.inf) if self.upper is None else np.asarray(self.upper, float)
        ci = self.ci
        ci_t = self.ci_t if self.ci_boot_values is not None else {}
        return {n: Estimate(n, float(v), float(se), tuple(ci[n]),
                            parameter_status(v, se, ci[n], lo[i], hi[i], ci_t.get(n)), self.level)
                for i, (n, v, se) in enumerate(zip(self.names, self.values, self.stderr_values))}

    @property
    def status(self) -> dict:
        return {n: e.status for n, e in self.estimates.items()}

    @property
    def determined(self) -> bool:
        """True if every parameter is determined."""
        return all(e.determined for e in self.estimates.values())

    def as_dict(self) -> dict:
        """For JSON: each parameter's Estimate.as_dict, plus R^2, points, bootstrap size."""
        return {"parameters": {n: e.as_dict() for n, e in self.estimates.items()},
                "r2": float(self.r2), "n_points": int(self.n_points), "n_boot": int(self.n_boot),
                "interval": "bootstrap" if self.ci_boot_values is not None else "student-t"}

    @property
    def params(self) -> dict:
        return dict(zip(self.names, self.values.tolist()))

    @property
    def stderr(self) -> dict:
        return dict(zip(self.names, self.stderr_values.tolist()))

    @property
    def ci_t(self) -> dict:
        return {k: tuple(v) for k, v in zip(self.names, self.ci_t_values.tolist())}

    @property
    def ci_bootstrap(self) -> dict | None:
        if self.ci_boot_values is None:
            return None
        return {k: tuple(v) for k, v in zip(self.names, self.ci_boot_values.tolist())}

    @property
    def ci(self) -> dict:
        return self.ci_bootstrap if self.ci_boot_values is not None else self.ci_t

    def contains(self, name: str, value: float) -> bool:
        lo, hi = self.ci[name]
        return lo <= value <= hi


# --------------------------------------------------------------------------
# the fit
# --------------------------------------------------------------------------
def _r2(y, yhat) -> float:
    ss_res = float(np.sum((y - yhat) ** 2))
    ss_tot = float(np.sum((y - np.mean(y)) ** 2))
    return 1.0 - ss_res / ss_tot if ss_tot > 0 else (1.0 if ss_res == 0 else 0.0)


def _covariance_by_svd(model, x, p, s2, sigma, rcond=1e-10):
    """Covariance s2 (J^T J)^+ from a central-difference Jacobian at p, with infinite variance
    for every parameter that has a component in J's null space (unconstrained by the data)."""
    p = np.asarray(p, float)
    cols = []
    for j in range(p.size):
        h = 1e-6 * max(abs(p[j]), 1e-3)
        dp = np.zeros_like(p)
        dp[j] = h
        cols.append((np.asarray(model(x, *(p + dp)), float) - np.asarray(model(x, *(p - dp)), float)) / (2 * h))
    J = np.column_stack(cols)
    if sigma is not None:
        J = J / np.asarray(sigma, float)[:, None]
    _, S, Vt = np.linalg.svd(J, full_matrices=True)
    S = np.r_[S, np.zeros(p.size - S.size)]
    keep = S > rcond * (S[0] if S.size and S[0] > 0 else 1.0)
    V = Vt[keep]
    cov = (V.T / S[keep] ** 2) @ V * s2
    null = Vt[~keep]
    if null.size:
        free = np.sum(null ** 2, axis=0) > 1e-8
        cov[free, :] = np.inf
        cov[:, free] = np.inf
    return cov


def fit_curve(
    model: Callable,
    x,
    y,
    p0: Sequence[float],
    names: Sequence[str],
    bounds: tuple | None = None,
    sigma=None,
    frames=None,
    n_boot: int = 0,
    level: float = 0.95,
    rng=None,
    x_name: str = "x",
    y_name: str = "y",
    min_points: int | None = None,
    maxfev: int = 20000,
) -> FitResult:
    """Bounded nonlinear least squares ``y ~ model(x, *p)`` with uncertainties.

    Parameters
    ----------
    model : callable ``model(x, *params)`` (vectorised over x).
    x, y : data; x may be (n,) or (k, n) (passed through to ``model``).
    p0, names : initial guess and parameter names.
    bounds : (lower, upper) sequences as for ``curve_fit``; default unbounded.
    sigma : optional 1-sigma uncertainties of y (absolute).
    frames : optional per-point frame labels; the bootstrap resamples whole
        frames with replacement (so correlated points within a frame stay
        together). Without labels single points are resampled.
    n_boot : number of bootstrap resamples (0: no bootstrap).
    level : confidence level of the intervals.
    min_points : minimum number of points (default: number of parameters + 1).

    Standard errors are ``sqrt(diag(cov))`` with the covariance scaled by the
    residual variance (``absolute_sigma=False``) unless ``sigma`` is given.
    """
    x = check_finite(x_name, x)
    y = check_finite(y_name, y)
    n = y.shape[-1] if y.ndim else 1
    if y.ndim != 1:
        raise ValueError(f"{y_name} must be 1-D, got shape {y.shape}")
    if x.shape[-1] != n:
        raise ValueError(f"{x_name} and {y_name} must have the same length, "
                         f"got {x.shape[-1]} and {n}")
    k = len(p0)
    check_min_points(y_name, n, min_points if min_points is not None else k + 1)
    if sigma is not None:
        sigma = check_positive("sigma", np.broadcast_to(np.asarray(sigma, float), y.shape).copy())
    if bounds is None:
        bounds = (-np.inf, np.inf)
    p0 = np.asarray(p0, dtype=float)
    lo = np.broadcast_to(np.asarray(bounds[0], float), (k,))
    hi = np.broadcast_to(np.asarray(bounds[1], float), (k,))
    # keep the start strictly inside finite bounds (curve_fit requires it)
    eps_lo = 1e-9 * (1 + np.abs(np.where(np.isfinite(lo), lo, 0.0)))
    eps_hi = 1e-9 * (1 + np.abs(np.where(np.isfinite(hi), hi, 0.0)))
    p0 = np.clip(p0, lo + eps_lo, hi - eps_hi)

    def _fit(xx, yy, ss, start):
        popt, pcov = optimize.curve_fit(model, xx, yy, p0=start, sigma=ss,
                                        absolute_sigma=ss is not None,
                                        bounds=(lo, hi), maxfev=maxfev)
        return popt, pcov

    try:
        popt, pcov = _fit(x, y, sigma, p0)
    except (RuntimeError, optimize.OptimizeWarning) as exc:  # pragma: no cover
        raise RuntimeError(f"fit did not converge: {exc}") from exc
    yhat = model(x, *popt)
    resid = y - yhat
    dof = max(n - k, 1)
    if sigma is None:
        chi2 = float(np.sum(resid ** 2)) / dof
    else:
        chi2 = float(np.sum((resid / sigma) ** 2)) / dof
    pcov = np.atleast_2d(pcov)
    if not np.all(np.isfinite(pcov)):
        # curve_fit gives up on the whole covariance when one direction is unconstrained;
        # keep the parameters the data do fix, mark the others infinite (not identifiable)
        pcov = _covariance_by_svd(model, x, popt, chi2 if sigma is None else 1.0,
                                  None if sigma is None else sigma)
    stderr = np.sqrt(np.clip(np.diag(pcov), 0, np.inf))
    tq = stats.t.ppf(0.5 + level / 2, dof)
    ci_t = np.column_stack([popt - tq * stderr, popt + tq * stderr])

    ci_boot = None
    samples = None
    if n_boot and n_boot > 0:
        rng = np.random.default_rng(rng)
        if frames is None:
            labels = np.arange(n)
        else:
            labels = np.asarray(frames)
            if labels.shape != (n,):
                raise ValueError(f"frames must have one label per point ({n}), "
                                 f"got shape {labels.shape}")
        uniq = np.unique(labels)
        members = [np.flatnonzero(labels == u) for u in uniq]
        draws = []
        for _ in range(int(n_boot)):
            pick = rng.integers(0, len(uniq), len(uniq))
            idx = np.concatenate([members[i] for i in pick])
            if len(np.unique(x[..., idx])) < k:
                continue
            try:
                pb, _ = _fit(x[..., idx], y[idx], None if sigma is None else sigma[idx], popt)
            except (RuntimeError, ValueError):
                continue
            draws.append(pb)
        if len(draws) >= 10:
            samples = np.asarray(draws)
            a = (1 - level) / 2
            ci_boot = np.column_stack([np.quantile(samples, a, axis=0),
                                       np.quantile(samples, 1 - a, axis=0)])
    return FitResult(
        names=tuple(names), values=np.asarray(popt, float), covariance=pcov,
        stderr_values=stderr, ci_t_values=ci_t, ci_boot_values=ci_boot,
        r2=_r2(y, yhat), rmse=float(np.sqrt(np.mean(resid ** 2))),
        chi2_reduced=chi2, n_points=n, dof=dof, level=level,
        n_boot=0 if samples is None else len(samples), boot_samples=samples,
        lower=np.array(lo, float), upper=np.array(hi, float),
    )


class _FitBase(Compute):
    """freud-like base: configure at construction, ``compute`` returns self (the one
    compute-first mechanism of postproc.compute; compute() sets ``_result``)."""

    _result: FitResult | None = None

    @property
    def result(self) -> FitResult:
        return self._require()

    @property
    def params(self) -> dict:
        return self._require().params

    @property
    def stderr(self) -> dict:
        return self._require().stderr

    @property
    def ci(self) -> dict:
        return self._require().ci

    @property
    def r2(self) -> float:
        return self._require().r2

    @property
    def estimates(self) -> dict:
        return self._require().estimates

    @property
    def status(self) -> dict:
        return self._require().status
