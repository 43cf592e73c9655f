"""Local rheology: inertial number, mu(I) and phi(I) laws and their fits.

Conventions (SI units throughout):

* Screen axes: x down-slope, y across, z normal to the deck.  ``z`` of a CG
  depth profile is the normal coordinate measured from the deck into the bed.
* Stresses are compressive-positive (as produced by the coarse-graining).
  By default the pressure is the normal stress ``P = sigma_zz`` and the shear
  stress ``tau = |sigma_xz|`` (``pressure="normal"``); ``pressure="mean"``
  uses ``P = tr(sigma)/3`` instead.
* The measured effective friction is ``mu = tau / P``.

Thesis inconsistency handled here: eq. 2.20 prints the Jop et al. law with
``I/I0`` in the denominator (a *decreasing* mu(I)); eq. 4.13 and Jop et al.
(2006) have ``I0/I``.  :func:`mu_jop` implements eq. 4.13 / Jop et al.; the
printed eq. 2.20 is available as ``mu_jop(..., variant="printed_2_20")``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import reference
from .fitting import (Law, _FitBase, check_finite, check_min_points, check_positive,
                      fit_curve)

__all__ = [
    "MU_S_GLASS", "MU_2_GLASS", "I0_GLASS",
    "inertial_number", "effective_friction", "shear_rate",
    "pressure_and_shear_stress", "volume_weighted_mean_diameter",
    "mu_jop", "mu_linear", "inertial_number_from_friction",
    "phi_linear", "phi_hatano", "phi_exponential",
    "inertial_number_from_volume_fraction", "pressure_from_inertial_number",
    "pressure_from_dilatancy",
    "RheologyProfile", "rheology_from_profile", "MuIFit", "PhiIFit",
]

# Jop, Forterre & Pouliquen (2006), glass beads
MU_S_GLASS = float(np.tan(np.radians(20.9)))
MU_2_GLASS = float(np.tan(np.radians(32.76)))
I0_GLASS = 0.279


# --------------------------------------------------------------------------
# basic fields
# --------------------------------------------------------------------------
def inertial_number(shear_rate, diameter, pressure, particle_density, invalid="raise"):
    """Inertial number I = |gamma_dot| d / sqrt(P / rho_p).

    ``invalid="raise"`` (default) rejects P <= 0 with a ValueError;
    ``invalid="nan"`` returns NaN there (useful near the free surface).
    """
    # eq. 2.15 (MiDi 2004, da Cruz et al. 2005)
    gd = check_finite("shear_rate", shear_rate)
    d = check_positive("diameter", diameter)
    rho_p = check_positive("particle_density", particle_density)
    P = check_finite("pressure", pressure)
    if invalid == "raise":
        check_positive("pressure", P)
        return np.abs(gd) * d / np.sqrt(P / rho_p)
    if invalid != "nan":
        raise ValueError(f"invalid must be 'raise' or 'nan', got {invalid!r}")
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.abs(gd) * d / np.sqrt(np.where(P > 0, P, np.nan) / rho_p)
    return out


def effective_friction(shear_stress, pressure, invalid="raise"):
    """Measured effective friction mu = |tau| / P."""
    # eq. 2.17 / sec. 4.2.2 (mu = tau / P)
    tau = check_finite("shear_stress", shear_stress)
    P = check_finite("pressure", pressure)
    if invalid == "raise":
        check_positive("pressure", P)
        return np.abs(tau) / P
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.abs(tau) / np.where(P > 0, P, np.nan)


def shear_rate(z, u):
    """Shear rate gamma_dot = d u_x / d z of a depth profile.

    ``u`` is either the down-slope velocity (n,) or the velocity field (n, 3)
    in screen axes (component 0 is used).  Second-order finite differences
    (``numpy.gradient``) on the possibly non-uniform grid ``z``.
    """
    # eq. 3.14 / 4.27 (gamma_dot = Du_1/Dx_2)
    z = check_finite("z", z)
    u = check_finite("u", u)
    ux = u[:, 0] if u.ndim == 2 else u
    check_min_points("z", len(z), 3)
    if len(ux) != len(z):
        raise ValueError(f"u and z must have the same length, got {len(ux)} and {len(z)}")
    return np.gradient(ux, z)


def pressure_and_shear_stress(stress, pressure="normal"):
    """Pressure and shear stress from a stress tensor field (..., 3, 3).

    ``pressure="normal"``: P = sigma_zz (the thesis's normal stress on the
    bed, Fig. 4.1); ``pressure="mean"``: P = tr(sigma) / 3.  The shear stress
    is tau = |sigma_xz| in both cases.  Stress is compressive-positive.
    """
    # sec. 4.2 (P and tau of Fig. 4.1); mean-stress variant: MiDi 2004
    s = check_finite("stress", stress)
    if s.shape[-2:] != (3, 3):
        raise ValueError(f"stress must have shape (..., 3, 3), got {s.shape}")
    if pressure == "normal":
        P = s[..., 2, 2]
    elif pressure == "mean":
        P = np.trace(s, axis1=-2, axis2=-1) / 3.0
    else:
        raise ValueError(f"pressure must be 'normal' or 'mean', got {pressure!r}")
    tau = np.abs(0.5 * (s[..., 0, 2] + s[..., 2, 0]))
    return P, tau


def volume_weighted_mean_diameter(volume_fractions, diameters):
    """Local volume-weighted mean diameter d = sum_s phi_s d_s / sum_s phi_s.

    ``volume_fractions`` has shape (n, n_species) (or (n_species,)),
    ``diameters`` (n_species,).
    """
    # eq. 3.6-3.8 (species volume fractions); volume-weighted mean, Tunuguntla et al. 2015
    phis = check_finite("volume_fractions", volume_fractions)
    ds = check_positive("diameters", diameters)
    if phis.shape[-1] != ds.shape[-1]:
        raise ValueError(f"volume_fractions last axis ({phis.shape[-1]}) must match "
                         f"diameters ({ds.shape[-1]})")
    tot = phis.sum(axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(tot > 0, (phis * ds).sum(axis=-1) / tot, np.nan)


# --------------------------------------------------------------------------
# laws
# --------------------------------------------------------------------------
def mu_jop(I, mu_s=MU_S_GLASS, mu_2=MU_2_GLASS, I0=I0_GLASS, variant="jop"):
    """Jop et al. friction law mu(I) = mu_s + (mu_2 - mu_s) / (I0/I + 1).

    ``variant="printed_2_20"`` evaluates eq. 2.20 exactly as printed,
    mu_s + (mu_2 - mu_s)/(I/I0 + 1), which *decreases* with I and contradicts
    eq. 4.13 and Jop et al.; it is provided only for transparency.
    """
    I = np.asarray(I, dtype=float)
    if variant == "jop":
        # eq. 4.13 / Jop et al. 2006 (written I/(I0 + I) to be finite at I = 0)
        return mu_s + (mu_2 - mu_s) * I / (I0 + I)
    if variant == "printed_2_20":
        # eq. 2.20 as printed
        return mu_s + (mu_2 - mu_s) / (I / I0 + 1.0)
    raise ValueError(f"variant must be 'jop' or 'printed_2_20', got {variant!r}")


def mu_linear(I, mu_min, b):
    """Linear friction law mu(I) = mu_min + b I."""
    # eq. 2.19
    return mu_min + b * np.asarray(I, dtype=float)


def inertial_number_from_friction(mu, mu_s=MU_S_GLASS, mu_2=MU_2_GLASS, I0=I0_GLASS):
    """Inverse of the Jop law, I = I0 (mu - mu_s) / (mu_2 - mu); needs mu_s < mu < mu_2."""
    # inverse of eq. 4.13 (Jop et al. 2006); used for I(theta) in eq. 3.17-3.19
    mu = check_finite("mu", mu)
    if np.any((mu <= mu_s) | (mu >= mu_2)):
        bad = mu[(mu <= mu_s) | (mu >= mu_2)].ravel()[0]
        raise ValueError(f"mu must lie strictly between mu_s={mu_s:.4g} and "
                         f"mu_2={mu_2:.4g} to invert the Jop law; got mu = {bad}")
    return I0 * (mu - mu_s) / (mu_2 - mu)


def phi_linear(I, phi_max=0.6, a=0.2):
    """Linear dilatancy phi(I) = phi_max - a I.

    Eq. 2.21 is the same law written phi_max + (phi_min - phi_max) I, i.e.
    a = phi_max - phi_min (defaults phi_max = 0.6, phi_min = 0.4).
    """
    # eq. 2.18 / 2.21 (da Cruz et al. 2005; Pouliquen et al. 2006)
    return phi_max - a * np.asarray(I, dtype=float)


def phi_hatano(I, phi_max, a, delta):
    """Hatano's power-law dilatancy phi(I) = phi_max - a I^delta."""
    # Hatano 2007 (sec. 4.2.1)
    return phi_max - a * np.power(np.asarray(I, dtype=float), delta)


def phi_exponential(I, phi_max=0.58, b=1.84, c=0.60):
    """Exponential dilatancy phi(I) = phi_max exp(-b I^c) (thesis: 0.58, 1.84, 0.60)."""
    # eq. 4.10 (Pathmathas 2015; values from ch. 6)
    return phi_max * np.exp(-b * np.power(np.asarray(I, dtype=float), c))


def _check_phi_below(phi, phi_max, name="phi"):
    phi = check_finite(name, phi)
    bad = (phi >= phi_max) | (phi <= 0)
    if np.any(bad):
        v = phi[bad].ravel()[0] if phi.ndim else float(phi)
        raise ValueError(f"{name} must satisfy 0 < {name} < phi_max = {phi_max} for the "
                         f"dilatancy inversion; got {name} = {v}")
    return phi


def inertial_number_from_volume_fraction(phi, law="exponential", **params):
    """Invert a dilatancy law phi(I) for I; refused where phi >= phi_max.

    law: "exponential" (eq. 4.10: phi_max, b, c), "hatano" (phi_max, a,
    delta) or "linear" (eq. 2.18: phi_max, a).
    """
    if law == "exponential":
        pm, b, c = params.get("phi_max", 0.58), params.get("b", 1.84), params.get("c", 0.60)
        phi = _check_phi_below(phi, pm)
        # inverse of eq. 4.10 (the I of eq. 4.11)
        return ((np.log(pm) - np.log(phi)) / b) ** (1.0 / c)
    if law == "hatano":
        pm, a, dl = params["phi_max"], params["a"], params["delta"]
        phi = _check_phi_below(phi, pm)
        # inverse of Hatano 2007
        return ((pm - phi) / a) ** (1.0 / dl)
    if law == "linear":
        pm, a = params.get("phi_max", 0.6), params.get("a", 0.2)
        phi = _check_phi_below(phi, pm)
        # inverse of eq. 2.18
        return (pm - phi) / a
    raise ValueError(f"law must be 'exponential', 'hatano' or 'linear', got {law!r}")


def pressure_from_inertial_number(shear_rate, diameter, I, particle_density):
    """Confining pressure P = rho_p (d gamma_dot / I)^2."""
    # eq. 4.7
    I = check_positive("I", I)
    d = check_positive("diameter", diameter)
    gd = check_finite("shear_rate", shear_rate)
    return particle_density * (d * gd / I) ** 2


def pressure_from_dilatancy(phi, shear_rate, diameter, particle_density,
                            phi_max=0.58, b=1.84, c=0.60):
    """Pressure from the exponential dilatancy inversion.

    P = rho_p [d gamma_dot / ((ln phi_max - ln phi)/b)^(1/c)]^2, refused
    (ValueError) where phi >= phi_max, since I -> 0 there and P diverges.
    """
    # eq. 4.11
    I = inertial_number_from_volume_fraction(phi, "exponential", phi_max=phi_max, b=b, c=c)
    return pressure_from_inertial_number(shear_rate, diameter, I, particle_density)


# --------------------------------------------------------------------------
# profiles
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class RheologyProfile:
    """Rheological fields of one CG depth profile (arrays over depth)."""

    z: np.ndarray
    volume_fraction: np.ndarray
    shear_rate: np.ndarray
    pressure: np.ndarray
    shear_stress: np.ndarray
    diameter: np.ndarray
    particle_density: float
    inertial_number: np.ndarray
    effective_friction: np.ndarray

    @property
    def valid(self) -> np.ndarray:
        """Points with finite, positive I and finite mu (P > 0, gamma_dot != 0)."""
        return (np.isfinite(self.inertial_number) & (self.inertial_number > 0)
                & np.isfinite(self.effective_friction))


def rheology_from_profile(profile, diameter=None, particle_density=None, pressure="normal",
                          min_pressure=0.0, min_phi=None):
    """I, mu and friends from a CG depth profile.

    ``profile``: a computed DepthProfile view (or its time average) as it is, or any dict or
    object with the CG fields' names (postproc.profiles): ``z`` (n,), ``volume_fraction``
    (n,), ``density`` (n,), ``velocity`` (n, 3), ``stress`` (n, 3, 3) in screen axes, and
    ``diameter``; the short names ``phi``, ``rho``, ``u``, ``d`` are accepted too.  A missing
    field is a ValueError naming it.
    ``diameter``: scalar or (n,) local volume-weighted mean diameter (see
    :func:`volume_weighted_mean_diameter`); if None, the profile's ``diameter`` (a view's: from
    its partial fields).  Points without solid (no diameter) get I = NaN.
    ``particle_density``: if None, estimated as median(rho / phi) (eq. 2.14).
    ``min_phi``: keep only the points with volume_fraction > min_phi (the bed); None: all.
    Points with P <= ``min_pressure`` get I = mu = NaN.
    """
    from . import profiles as F
    if F.is_view(profile):
        profile = F.as_profile(profile)
    z = check_finite("profile.z", F.field(profile, "z"))
    phi = check_finite("profile.volume_fraction", F.field(profile, "volume_fraction"))
    u = check_finite("profile.velocity", F.field(profile, "velocity"))
    stress = check_finite("profile.stress", F.field(profile, "stress"))
    if diameter is None:
        diameter = F.field(profile, "diameter")
    rho = F.field(profile, "density", required=particle_density is None)
    n = len(z)
    d = np.broadcast_to(np.asarray(diameter, float), (n,)).astype(float)
    if min_phi is not None:
        keep = phi > min_phi
        check_min_points("profile.z with volume_fraction > min_phi = %g" % min_phi, int(keep.sum()), 3)
        z, phi, u, stress, d = z[keep], phi[keep], u[keep], stress[keep], d[keep]
        rho = None if rho is None else np.asarray(rho, float)[keep]
        n = len(z)
    check_min_points("profile.z", n, 3)
    no_solid = ~np.isfinite(d) & (phi <= 0)          # above the bed: no diameter, no I
    d = check_positive("diameter", np.where(no_solid, 1.0, d))
    if particle_density is None:
        rho = check_finite("profile.density", rho)
        ok = phi > 1e-6
        if not np.any(ok):
            raise ValueError("cannot estimate particle_density: phi is zero everywhere")
        # eq. 2.14 rho = phi rho_p
        particle_density = float(np.median(rho[ok] / phi[ok]))
    check_positive("particle_density", particle_density)
    gd = np.abs(shear_rate(z, u))
    P, tau = pressure_and_shear_stress(stress, pressure)
    Pm = np.where((P > min_pressure) & ~no_solid, P, 0.0)   # P <= min_pressure -> I = mu = NaN below
    I = inertial_number(gd, d, Pm, particle_density, invalid="nan")
    mu = effective_friction(tau, Pm, invalid="nan")
    return RheologyProfile(z=z, volume_fraction=phi, shear_rate=gd, pressure=P,
                           shear_stress=tau, diameter=np.where(no_solid, np.nan, d),
                           particle_density=float(particle_density),
                           inertial_number=I, effective_friction=mu)


# --------------------------------------------------------------------------
# fits
# --------------------------------------------------------------------------
def _check_I(I):
    I = check_finite("I", I)
    if np.any(I <= 0):
        raise ValueError(f"I must be > 0; got I = {I[I <= 0].ravel()[0]}")
    return I


# The fitted laws (one entry each; docs/rheology.md "Extending").
MU_LAWS = {law.name: law for law in (
    Law("jop", lambda I, mu_s, mu_2, I0: mu_jop(I, mu_s, mu_2, I0), ("mu_s", "mu_2", "I0"),
        (MU_S_GLASS, MU_2_GLASS, I0_GLASS), ((0.0, 0.0, 1e-6), (5.0, 5.0, 100.0)),
        source="eq. 4.13, Jop et al. 2006", reference=reference.law_reference("mu_jop"),
        in_study=True),
    Law("linear", mu_linear, ("mu_min", "b"), (0.4, 0.5), ((-5.0, -100.0), (5.0, 100.0)),
        source="eq. 2.19"),
)}

PHI_LAWS = {law.name: law for law in (
    Law("exponential", phi_exponential, ("phi_max", "b", "c"), (0.58, 1.84, 0.6),
        ((0.0, 0.0, 0.01), (1.0, 100.0, 5.0)), source="eq. 4.10",
        reference=reference.law_reference("phi_exponential"), in_study=True),
    Law("hatano", phi_hatano, ("phi_max", "a", "delta"), (0.6, 0.3, 1.0),
        ((0.0, 0.0, 0.01), (1.0, 100.0, 5.0)), source="Hatano 2007"),
    Law("linear", phi_linear, ("phi_max", "a"), (0.6, 0.2), ((0.0, -100.0), (1.0, 100.0)),
        source="eq. 2.18"),
)}


class _LawFit(_FitBase):
    _laws: dict = {}
    _y_name = "y"

    def __init__(self, law, p0=None, bounds=None, n_boot=200, level=0.95, seed=0):
        if law not in self._laws:
            raise ValueError(f"law must be one of {sorted(self._laws)}, got {law!r}")
        self.law = law
        spec = self._laws[law]
        self._model, self.names = spec.model, spec.params
        self.p0 = tuple(p0) if p0 is not None else spec.p0
        self.bounds = bounds if bounds is not None else spec.bounds
        self.n_boot, self.level, self.seed = n_boot, level, seed

    def compute(self, I, y, frames=None, sigma=None):
        I = _check_I(I)
        self._result = fit_curve(self._model, I, y, self.p0, self.names, self.bounds,
                                 sigma=sigma, frames=frames, n_boot=self.n_boot,
                                 level=self.level, rng=self.seed, x_name="I",
                                 y_name=self._y_name)
        return self

    def predict(self, I):
        return self._model(np.asarray(I, float), *self._require().values)


class MuIFit(_LawFit):
    """Fit a friction law to (I, mu) data.

    ``MuIFit(law="jop").compute(I, mu, frames=None)`` -> ``.params``,
    ``.stderr``, ``.ci`` (bootstrap over frames if ``n_boot`` > 0),
    ``.r2``, ``.result`` (:class:`~postproc.fitting.FitResult`).
    Laws: "jop" (eq. 4.13: mu_s, mu_2, I0), "linear" (eq. 2.19: mu_min, b).
    """

    _laws = MU_LAWS
    _y_name = "mu"

    def __init__(self, law="jop", **kw):
        super().__init__(law, **kw)


class PhiIFit(_LawFit):
    """Fit a dilatancy law to (I, phi) data.

    Laws: "exponential" (eq. 4.10: phi_max, b, c), "hatano" (Hatano 2007:
    phi_max, a, delta), "linear" (eq. 2.18: phi_max, a).
    """

    _laws = PHI_LAWS
    _y_name = "phi"

    def __init__(self, law="exponential", **kw):
        super().__init__(law, **kw)
