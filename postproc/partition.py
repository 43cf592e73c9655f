"""The stress partition of thesis chapter 4 (eq. 4.4-4.31) and flow regimes.

tau = tau_i + tau_w + tau_c + tau_t   (eq. 4.5)
P   = p_s + p_c + p_t                 (eq. 4.6)

* tau_i = mu_i(I) p_s                 internal friction, Jop law (eq. 4.13-4.14)
* tau_w = mu_w (h/w) p_s              side-wall friction (eq. 4.15)
* tau_c = k rho_p (lambda d)^2 gd^2   collisional (Bagnold, eq. 4.17-4.19)
* p_c   = tau_c / 3                   (eq. 4.20)
* tau_t = p_t = k_t rho_p d^2 phi^(1/3) (1-phi)^(2/3) gd^2   turbulent (eq. 4.24-4.25)
* p_s   = P - p_c - p_t               (eq. 4.26)

Printed vs consistent (eq. 4.29 / 4.31): the thesis subtracts
``3 lambda^2 I^2`` from the static factor although p_c = tau_c/3 (eq. 4.20)
gives ``lambda^2 I^2 / 3``.  ``variant="printed"`` evaluates eq. 4.31 as
printed; ``variant="consistent"`` uses 1/3, i.e. it is exactly
(sum of the components)/P.  The component functions always follow
eq. 4.17-4.26 (they are consistent by construction).

Mixing length (eq. 4.23): as printed, l = k_t rho d^2 ((1-phi)/phi)^(2/3)
carries a stray rho (not a length).  Moreover, inserting it into eq. 4.22
does *not* give eq. 4.24; eq. 4.24 follows from eq. 4.22 with
l^2 = k_t d^2 ((1-phi)/phi)^(2/3).  :func:`mixing_length` offers both; the
stresses use eq. 4.24/4.25, which is also what eq. 4.31 uses.

Defaults follow Table 4.1 (d = 4 mm, h = 25 mm, w = 0.480 m, mu_1 = tan 20.9,
mu_2 = tan 32.8, mu_w = 0.7) with I0 = 0.279 (eq. 4.13), k = 1 (eq. 4.17),
k_t = 2.2 (sec. 4.2.2), and phi(I) from eq. 4.10 (0.58, 1.84, 0.60).  The
maximum packing phi_c of eq. 4.19 is not given in the thesis; the default
0.64 (random close packing) is our choice -- with it the printed eq. 4.31
has its maximum at I = 0.017 and the following inflection at I = 0.47,
close to the thesis's 0.018 and 0.49 (Table 5.1, base case).
Table 4.1 calls w "the length of the screen"; eq. 4.15 (Holyoake 2012)
needs the width.  We keep the printed 0.480 m as default and call it w.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from enum import IntEnum

import numpy as np

from .fitting import _FitBase, check_finite, check_min_points, check_positive, fit_curve
from .rheology import inertial_number, mu_jop, phi_exponential

__all__ = [
    "PartitionParameters", "radial_distribution", "linear_grain_density",
    "internal_shear_stress", "wall_shear_stress", "collisional_shear_stress",
    "collisional_pressure", "mixing_length", "turbulent_shear_stress",
    "turbulent_pressure", "static_pressure", "effective_friction_model",
    "StressPartition", "partition_stress", "PartitionFit",
    "Regime", "regime_by_volume_fraction", "regime_by_inertial_number",
    "Transitions", "transition_inertial_numbers", "model_transitions",
]


@dataclass(frozen=True)
class PartitionParameters:
    """Constants of the chapter-4 model (defaults: Table 4.1 and sec. 4.2)."""

    d: float = 0.004                            # Table 4.1 average diameter (m)
    h: float = 0.025                            # Table 4.1 average bed depth (m)
    w: float = 0.480                            # Table 4.1 (printed as "length"), eq. 4.15 width (m)
    mu_1: float = float(np.tan(np.radians(20.9)))   # Table 4.1
    mu_2: float = float(np.tan(np.radians(32.8)))   # Table 4.1
    I0: float = 0.279                           # eq. 4.13
    mu_w: float = 0.7                           # Table 4.1
    k: float = 1.0                              # eq. 4.17 (k ~ 1)
    k_t: float = 2.2                            # sec. 4.2.2
    phi_c: float = 0.64                         # eq. 4.19 max packing: NOT in thesis, our choice
    rho_p: float = 2678.0                       # Table 3.1 particle density (kg/m^3)
    phi_max: float = 0.58                       # eq. 4.10 / ch. 6
    b: float = 1.84                             # eq. 4.10 / ch. 6
    c: float = 0.60                             # eq. 4.10 / ch. 6

    def with_(self, **kw) -> "PartitionParameters":
        return replace(self, **kw)


DEFAULTS = PartitionParameters()


# --------------------------------------------------------------------------
# components
# --------------------------------------------------------------------------
def radial_distribution(phi, phi_c=DEFAULTS.phi_c):
    """Radial distribution at contact g0 = [1 - (phi/phi_c)^(1/3)]^-1; needs 0 <= phi < phi_c."""
    phi = check_finite("phi", phi)
    bad = (phi >= phi_c) | (phi < 0)
    if np.any(bad):
        v = phi[bad].ravel()[0] if phi.ndim else float(phi)
        raise ValueError(f"phi must satisfy 0 <= phi < phi_c = {phi_c}; got phi = {v}")
    # eq. 4.19 (Bagnold 1954; Savage & Hutter 1998)
    return 1.0 / (1.0 - np.cbrt(phi / phi_c))


def linear_grain_density(phi, phi_c=DEFAULTS.phi_c):
    """Bagnold's linear concentration lambda = g0 - 1."""
    # eq. 4.18
    return radial_distribution(phi, phi_c) - 1.0


def internal_shear_stress(I, p_s, mu_1=DEFAULTS.mu_1, mu_2=DEFAULTS.mu_2, I0=DEFAULTS.I0):
    """tau_i = mu_i(I) p_s with the Jop law mu_i."""
    # eq. 4.13-4.14
    return mu_jop(I, mu_1, mu_2, I0) * np.asarray(p_s, float)


def wall_shear_stress(p_s, h=DEFAULTS.h, w=DEFAULTS.w, mu_w=DEFAULTS.mu_w):
    """tau_w = mu_w (h / w) p_s."""
    # eq. 4.15 (Holyoake 2012)
    return mu_w * (np.asarray(h, float) / w) * np.asarray(p_s, float)


def collisional_shear_stress(shear_rate, phi, d=DEFAULTS.d, rho_p=DEFAULTS.rho_p,
                             phi_c=DEFAULTS.phi_c, k=DEFAULTS.k):
    """Bagnold collisional stress tau_c = k rho_p (lambda d)^2 gamma_dot^2."""
    # eq. 4.17-4.19
    lam = linear_grain_density(phi, phi_c)
    return k * rho_p * (lam * d) ** 2 * np.asarray(shear_rate, float) ** 2


def collisional_pressure(shear_rate, phi, d=DEFAULTS.d, rho_p=DEFAULTS.rho_p,
                         phi_c=DEFAULTS.phi_c, k=DEFAULTS.k):
    """p_c = tau_c / 3 (Bagnold's normal/shear ratio)."""
    # eq. 4.20
    return collisional_shear_stress(shear_rate, phi, d, rho_p, phi_c, k) / 3.0


def mixing_length(phi, d=DEFAULTS.d, k_t=DEFAULTS.k_t, rho_p=DEFAULTS.rho_p, variant="consistent"):
    """Mixing length l.

    "printed": l = k_t rho d^2 ((1-phi)/phi)^(2/3), rho = phi rho_p (eq. 4.23
    as printed; the stray rho makes it not a length).
    "consistent": l = sqrt(k_t) d ((1-phi)/phi)^(1/3), the l for which
    eq. 4.22 reproduces eq. 4.24.
    """
    phi = check_finite("phi", phi)
    if np.any((phi <= 0) | (phi >= 1)):
        raise ValueError(f"phi must be in (0, 1); got phi = {phi[(phi <= 0) | (phi >= 1)].ravel()[0]}")
    r = (1.0 - phi) / phi
    if variant == "printed":
        # eq. 4.23 as printed (Ashida et al. 1985; Hotta 2012)
        return k_t * phi * rho_p * d ** 2 * r ** (2.0 / 3.0)
    if variant == "consistent":
        # eq. 4.22 + 4.24 => l^2 = k_t d^2 ((1-phi)/phi)^(2/3)
        return np.sqrt(k_t) * d * r ** (1.0 / 3.0)
    raise ValueError(f"variant must be 'printed' or 'consistent', got {variant!r}")


def turbulent_shear_stress(shear_rate, phi, d=DEFAULTS.d, rho_p=DEFAULTS.rho_p, k_t=DEFAULTS.k_t):
    """tau_t = k_t rho_p d^2 phi^(1/3) (1-phi)^(2/3) gamma_dot^2."""
    phi = check_finite("phi", phi)
    # eq. 4.24
    return (k_t * rho_p * d ** 2 * np.cbrt(phi) * np.cbrt(1.0 - phi) ** 2
            * np.asarray(shear_rate, float) ** 2)


def turbulent_pressure(shear_rate, phi, d=DEFAULTS.d, rho_p=DEFAULTS.rho_p, k_t=DEFAULTS.k_t):
    """p_t, identical to tau_t (Hotta 2012)."""
    # eq. 4.25
    return turbulent_shear_stress(shear_rate, phi, d, rho_p, k_t)


def static_pressure(pressure, p_c, p_t, clip=False):
    """p_s = P - p_c - p_t; ``clip=True`` sets negative values to 0 (sec. 4.2.1)."""
    # eq. 4.26 (= eq. 4.9)
    ps = np.asarray(pressure, float) - np.asarray(p_c, float) - np.asarray(p_t, float)
    return np.maximum(ps, 0.0) if clip else ps


def effective_friction_model(I, phi=None, params: PartitionParameters = DEFAULTS,
                             variant="printed", h=None):
    """Model effective friction mu(I) of eq. 4.31.

    mu = [mu_i(I) + mu_w h/w] [1 - f lambda^2 I^2 - T] + lambda^2 I^2 + T,
    T = k_t phi^(1/3) (1-phi)^(2/3) I^2, with f = 3 for ``variant="printed"``
    (eq. 4.31 as printed) and f = 1/3 for ``variant="consistent"`` (the value
    implied by p_c = tau_c/3, eq. 4.20).  ``phi`` defaults to the dilatancy
    law eq. 4.10 with the parameters' phi_max, b, c.  The collisional terms
    carry k (eq. 4.17; k = 1 reproduces eq. 4.31).
    """
    I = check_positive("I", I)
    if phi is None:
        phi = phi_exponential(I, params.phi_max, params.b, params.c)
    phi = np.broadcast_to(check_finite("phi", phi), I.shape)
    hh = params.h if h is None else h
    if variant == "printed":
        f = 3.0
    elif variant == "consistent":
        f = 1.0 / 3.0
    else:
        raise ValueError(f"variant must be 'printed' or 'consistent', got {variant!r}")
    lam = linear_grain_density(phi, params.phi_c)
    col = params.k * lam ** 2 * I ** 2
    turb = params.k_t * np.cbrt(phi) * np.cbrt(1.0 - phi) ** 2 * I ** 2
    mu_s = mu_jop(I, params.mu_1, params.mu_2, params.I0) + params.mu_w * hh / params.w
    # eq. 4.31 (printed: f = 3; consistent: f = 1/3 from eq. 4.20)
    return mu_s * (1.0 - f * col - turb) + col + turb


# --------------------------------------------------------------------------
# partition of a measured profile
# --------------------------------------------------------------------------
_SHEAR = ("tau_i", "tau_w", "tau_c", "tau_t")
_NORMAL = ("p_s", "p_c", "p_t")


@dataclass(frozen=True)
class StressPartition:
    """Stress components against depth (Figs 5.1-5.3).

    Shares are each component divided by the sum of its family (shear:
    tau_i, tau_w, tau_c, tau_t; normal: p_s, p_c, p_t).  ``dominant_shear``
    and ``dominant_normal`` hold the name of the largest component per depth.
    """

    z: np.ndarray
    inertial_number: np.ndarray
    pressure: np.ndarray
    tau_i: np.ndarray
    tau_w: np.ndarray
    tau_c: np.ndarray
    tau_t: np.ndarray
    p_s: np.ndarray
    p_c: np.ndarray
    p_t: np.ndarray
    params: PartitionParameters = field(default=DEFAULTS)

    @property
    def tau_s(self):
        # eq. 4.12
        return self.tau_i + self.tau_w

    @property
    def shear_stress(self):
        # eq. 4.5 / 4.27
        return self.tau_i + self.tau_w + self.tau_c + self.tau_t

    @property
    def shear_shares(self) -> dict:
        tot = self.shear_stress
        with np.errstate(divide="ignore", invalid="ignore"):
            return {k: getattr(self, k) / tot for k in _SHEAR}

    @property
    def normal_shares(self) -> dict:
        tot = self.p_s + self.p_c + self.p_t
        with np.errstate(divide="ignore", invalid="ignore"):
            return {k: getattr(self, k) / tot for k in _NORMAL}

    @property
    def dominant_shear(self) -> np.ndarray:
        stack = np.vstack([getattr(self, k) for k in _SHEAR])
        return np.asarray(_SHEAR)[np.argmax(stack, axis=0)]

    @property
    def dominant_normal(self) -> np.ndarray:
        stack = np.vstack([getattr(self, k) for k in _NORMAL])
        return np.asarray(_NORMAL)[np.argmax(stack, axis=0)]

    @property
    def effective_friction(self):
        with np.errstate(divide="ignore", invalid="ignore"):
            return self.shear_stress / (self.p_s + self.p_c + self.p_t)

    def dominance_ranges(self, family="shear") -> dict:
        """{component: list of (z_start, z_end)} where that component dominates."""
        dom = self.dominant_shear if family == "shear" else self.dominant_normal
        out: dict = {}
        start = 0
        for i in range(1, len(dom) + 1):
            if i == len(dom) or dom[i] != dom[start]:
                out.setdefault(str(dom[start]), []).append((float(self.z[start]), float(self.z[i - 1])))
                start = i
        return out


def partition_stress(z, shear_rate, phi, pressure, params: PartitionParameters = DEFAULTS,
                     d=None, h=None, clip_static=True):
    """Split a measured profile into the components of eq. 4.12-4.26.

    ``pressure`` is the measured total P (e.g. sigma_zz); ``d`` may be an
    array (local mean diameter), default ``params.d``; ``h`` the bed depth
    for eq. 4.15, default ``params.h``.  I is computed from the measured P
    (eq. 2.15).  p_s is clipped at 0 (``clip_static``), as the thesis
    notes negative p_s is not physical (sec. 4.2.1).
    """
    z = check_finite("z", z)
    gd = np.abs(check_finite("shear_rate", shear_rate))
    phi = check_finite("phi", phi)
    P = check_finite("pressure", pressure)
    dd = params.d if d is None else d
    hh = params.h if h is None else h
    p = params
    tau_c = collisional_shear_stress(gd, phi, dd, p.rho_p, p.phi_c, p.k)
    p_c = tau_c / 3.0                                         # eq. 4.20
    tau_t = turbulent_shear_stress(gd, phi, dd, p.rho_p, p.k_t)
    p_t = tau_t                                               # eq. 4.25
    p_s = static_pressure(P, p_c, p_t, clip=clip_static)      # eq. 4.26
    I = inertial_number(gd, dd, np.where(P > 0, P, np.nan), p.rho_p, invalid="nan")
    Iq = np.where(np.isfinite(I), I, 0.0)
    tau_i = internal_shear_stress(Iq, p_s, p.mu_1, p.mu_2, p.I0)
    tau_w = wall_shear_stress(p_s, hh, p.w, p.mu_w)
    return StressPartition(z=z, inertial_number=I, pressure=P, tau_i=tau_i, tau_w=tau_w,
                           tau_c=tau_c, tau_t=tau_t, p_s=p_s, p_c=p_c, p_t=p_t, params=p)


_FREE = ("k_t", "mu_1", "mu_2", "I0", "mu_w", "k")
_FREE_BOUNDS = {"k_t": (0.0, 1e4), "mu_1": (0.0, 3.0), "mu_2": (0.0, 3.0),
                "I0": (1e-5, 10.0), "mu_w": (0.0, 10.0), "k": (0.0, 100.0)}


class PartitionFit(_FitBase):
    """Fit the free constants of the chapter-4 model to measured profiles.

    ``PartitionFit(free=("k_t",)).compute(z, tau, pressure, shear_rate, phi)``
    minimises sum (tau_model - tau)^2 with tau_model the sum of the
    components of :func:`partition_stress` evaluated with the measured P,
    gamma_dot and phi.  ``free`` may contain any of k_t, mu_1, mu_2, I0,
    mu_w, k; the others stay at ``params``.  ``frames`` labels points for the
    bootstrap.  Results: ``.params``, ``.stderr``, ``.ci``, ``.r2``,
    ``.partition`` (a :class:`StressPartition` at the fitted constants) and
    ``.fitted_parameters`` (a :class:`PartitionParameters`).
    """

    def __init__(self, free=("k_t",), params: PartitionParameters = DEFAULTS,
                 n_boot=0, level=0.95, seed=0):
        bad = [f for f in free if f not in _FREE]
        if bad or not free:
            raise ValueError(f"free must be a non-empty subset of {_FREE}, got {free!r}")
        self.free, self.base, self.n_boot, self.level, self.seed = tuple(free), params, n_boot, level, seed

    def compute(self, z, tau, pressure, shear_rate, phi, d=None, h=None, frames=None):
        z = check_finite("z", z)
        tau = check_finite("tau", tau)
        n = len(z)
        check_min_points("tau", n, len(self.free) + 2)
        arrays = [np.broadcast_to(check_finite(nm, a), (n,)).astype(float)
                  for nm, a in (("pressure", pressure), ("shear_rate", shear_rate), ("phi", phi))]
        dd = self.base.d if d is None else np.broadcast_to(check_positive("d", d), (n,)).astype(float)
        dd = np.broadcast_to(dd, (n,)).astype(float)
        X = np.vstack(arrays + [dd, np.arange(n, dtype=float)])
        free, base, hh = self.free, self.base, h

        def model(Xs, *vals):
            prm = base.with_(**dict(zip(free, vals)))
            part = partition_stress(Xs[4], Xs[1], Xs[2], Xs[0], prm, d=Xs[3], h=hh)
            return part.shear_stress

        p0 = [getattr(base, f) for f in free]
        bounds = ([_FREE_BOUNDS[f][0] for f in free], [_FREE_BOUNDS[f][1] for f in free])
        self._result = fit_curve(model, X, tau, p0, free, bounds, frames=frames,
                                 n_boot=self.n_boot, level=self.level, rng=self.seed,
                                 x_name="profile", y_name="tau")
        self.fitted_parameters = base.with_(**self._result.params)
        self.partition = partition_stress(z, arrays[1], arrays[2], arrays[0],
                                          self.fitted_parameters, d=dd, h=h)
        return self

    def compute_profile(self, rheology, h=None, frames=None):
        """Fit to a rheology.RheologyProfile (e.g. rheology_from_profile(view)): its points with
        a valid I, sheared (gamma_dot > 0) and below phi_c, with their local diameter; h the
        bed depth for the turbulent length (None: params.h).  ValueError if fewer than
        len(free) + 2 such points."""
        r = rheology
        ok = r.valid & (r.volume_fraction < self.base.phi_c) & (r.shear_rate > 0)
        check_min_points("sheared profile points below phi_c = %g" % self.base.phi_c, int(ok.sum()),
                         len(self.free) + 2)
        return self.compute(r.z[ok], r.shear_stress[ok], r.pressure[ok], r.shear_rate[ok],
                            r.volume_fraction[ok], d=r.diameter[ok], h=h,
                            frames=None if frames is None else np.asarray(frames)[ok])


# --------------------------------------------------------------------------
# regimes
# --------------------------------------------------------------------------
class Regime(IntEnum):
    """Flow regimes of sec. 4.2.1 / 5.3 (quasi-static, dense liquid-like, inertial)."""

    QUASI_STATIC = 0
    DENSE = 1
    INERTIAL = 2


def regime_by_volume_fraction(phi, quasi_static_min=0.58, dense_min=0.4):
    """Regime codes from phi: quasi-static phi >= 0.58, dense 0.4 < phi < 0.58, inertial phi <= 0.4."""
    # sec. 4.2.1 (phi_max = 0.58, phi_min ~ 0.4, Bagnold 1954)
    phi = check_finite("phi", phi)
    out = np.full(phi.shape, int(Regime.DENSE))
    out[phi >= quasi_static_min] = int(Regime.QUASI_STATIC)
    out[phi <= dense_min] = int(Regime.INERTIAL)
    return out


def regime_by_inertial_number(I, quasi_static_max=0.018, dense_max=0.5):
    """Regime codes from I: quasi-static I <= 0.018, dense up to 0.5, inertial above.

    Defaults are the base case (sec. 4.2.2 / Table 5.1); pass the values from
    :func:`transition_inertial_numbers` for other cases.
    """
    # sec. 4.2.2 / 5.3.1-5.3.2 (I <= 0.018; 0.018 < I < 0.5)
    I = check_finite("I", I)
    out = np.full(I.shape, int(Regime.DENSE))
    out[I <= quasi_static_max] = int(Regime.QUASI_STATIC)
    out[I >= dense_max] = int(Regime.INERTIAL)
    return out


@dataclass(frozen=True)
class Transitions:
    """Transition inertial numbers on a mu(I) curve (NaN if absent).

    quasi_static_to_dense: the first interior maximum of mu(I);
    dense_to_inertial: the first inflection point after it (on ``axis``).
    The thesis reports I = 0 where the quasi-static regime vanishes
    (Tables 5.1-5.2); here that case gives NaN.
    """

    quasi_static_to_dense: float
    dense_to_inertial: float
    mu_at_maximum: float


def _crossing(x, y, i):
    """Linear-interpolated zero of y between samples i and i+1."""
    y0, y1 = y[i], y[i + 1]
    if y1 == y0:
        return x[i]
    return x[i] + (x[i + 1] - x[i]) * y0 / (y0 - y1)


def transition_inertial_numbers(I, mu, axis="log"):
    """Regime transitions from a sampled mu(I) curve (as in Fig. 4.5).

    The quasi-static -> dense transition is the turning point (maximum) of
    mu(I); the dense -> inertial transition is the inflection point that
    follows.  Derivatives are taken against ln I (``axis="log"``, the axis
    of Fig. 4.5) or I (``axis="linear"``).  ``I`` must be increasing and
    ``mu`` smooth (e.g. a model curve or a smoothed fit).
    """
    # sec. 4.2.2 / Fig. 4.5, Tables 5.1-5.2
    I = check_positive("I", I)
    mu = check_finite("mu", mu)
    check_min_points("I", len(I), 5)
    if len(mu) != len(I):
        raise ValueError(f"I and mu must have the same length, got {len(I)} and {len(mu)}")
    if np.any(np.diff(I) <= 0):
        raise ValueError("I must be strictly increasing")
    if axis == "log":
        x = np.log(I)
    elif axis == "linear":
        x = I
    else:
        raise ValueError(f"axis must be 'log' or 'linear', got {axis!r}")
    d1 = np.gradient(mu, x)
    d2 = np.gradient(d1, x)
    imax = np.flatnonzero((d1[:-1] > 0) & (d1[1:] <= 0))
    if len(imax) == 0:
        return Transitions(np.nan, np.nan, np.nan)
    i = imax[0]
    xm = _crossing(x, d1, i)
    after = np.flatnonzero((d2[:-1] < 0) & (d2[1:] >= 0) & (np.arange(len(d2) - 1) >= i))
    xi = _crossing(x, d2, after[0]) if len(after) else np.nan
    conv = np.exp if axis == "log" else (lambda v: v)
    mu_max = float(np.interp(xm, x, mu))
    return Transitions(float(conv(xm)), float(conv(xi)) if np.isfinite(xi) else np.nan, mu_max)


def model_transitions(params: PartitionParameters = DEFAULTS, variant="printed",
                      I_range=(1e-4, 3.0), n=4000, axis="log"):
    """Transitions of the model curve eq. 4.31 (phi from eq. 4.10)."""
    I = np.logspace(np.log10(I_range[0]), np.log10(I_range[1]), n)
    mu = effective_friction_model(I, params=params, variant=variant)
    return transition_inertial_numbers(I, mu, axis=axis)
