"""Scaling laws of thesis sec. 3.2.2-3.2.3 and the dimensionless groups of ch. 5.

Depth profiles: ``z`` is the coordinate normal to the deck measured from the
deck (z = 0) into the bed, ``phi`` the volume fraction, ``u`` the velocity
((n,) down-slope component or (n, 3) in screen axes).

Bed depth h (configurable, see :func:`bed_depth`):
* ``method="threshold"`` (default): the highest z where phi falls through
  ``fraction * max(phi)`` (default fraction = 0.5), linearly interpolated,
  minus the base z.
* ``method="integral"``: h = int phi dz / max(phi), the depth the bed would
  have at its own maximum packing (mass-equivalent depth).

Printed vs consistent:
* eq. 3.21 prints Q* = sqrt(<V> / (d sqrt(g d))), which has units m^-1/2.
  ``variant="consistent"`` gives the dimensionless flux Q* = Q / (d sqrt(g d))
  (MiDi 2004, Jop et al. 2006), with Q from eq. 3.13.
* eq. 3.18 carries a factor 3/2 that the integral of eq. 3.17 does not give
  (eq. 3.20's 9/10 follows from it); and eq. 3.17 divides P by the bulk
  density while I (eq. 2.15) uses rho_p.  ``variant="consistent"`` uses
  V/sqrt(gd) = (2/3) I sqrt(phi cos theta) [h^1.5 - (h-y)^1.5]/d^1.5 and
  <V>/sqrt(gd) = (2/5) I sqrt(phi cos theta) (h/d)^1.5 (MiDi 2004).
* The thesis writes the scaled velocity as <V>/sqrt(gd) (Table 3.2),
  <V>/(d sqrt(gd)) (sec. 3.2.3) and sqrt(<V>/(gd)) (Fig. 3.7 caption); we use
  the dimensionless <V>/sqrt(gd).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .fitting import (_FitBase, check_finite, check_min_points, check_positive,
                      fit_curve)
from .rheology import I0_GLASS, MU_2_GLASS, MU_S_GLASS, inertial_number_from_friction

__all__ = [
    "G", "bed_depth", "depth_averaged_velocity", "flow_rate", "scaled_velocity",
    "scaled_flow_rate", "PowerLawFit", "ShearRateScale", "bagnold_velocity_profile",
    "bagnold_mean_velocity", "bagnold_coefficient", "angular_frequency",
    "vibration_intensity", "energy_input_parameter", "dissipation_parameter",
    "froude_velocity", "froude_vibration", "ScalingPoint", "scaling_from_profile",
]

G = 9.81  # m/s^2


def _ux(u):
    u = check_finite("u", u)
    return u[:, 0] if u.ndim == 2 else u


def _profile(z, phi=None):
    z = check_finite("z", z)
    check_min_points("z", len(z), 2)
    if np.any(np.diff(z) <= 0):
        raise ValueError("z must be strictly increasing (measured from the deck)")
    if phi is not None:
        phi = check_finite("phi", phi)
        if len(phi) != len(z):
            raise ValueError(f"phi and z must have the same length, got {len(phi)} and {len(z)}")
    return z, phi


def _integrate(y, z, top):
    """int_{z[0]}^{top} y dz with linear interpolation at ``top``."""
    top = min(max(top, z[0]), z[-1])
    m = z < top
    zz = np.append(z[m], top)
    yy = np.append(y[m], np.interp(top, z, y))
    return float(np.trapezoid(yy, zz))


def bed_depth(z, phi, method="threshold", fraction=0.5, base=None):
    """Bed depth h from a volume-fraction profile (definition in the module doc)."""
    # definition: this module (the thesis reads h off Fig. 4.3 without defining it)
    z, phi = _profile(z, phi)
    z0 = z[0] if base is None else float(base)
    pm = float(np.max(phi))
    if pm <= 0:
        raise ValueError("phi is zero everywhere; no bed")
    if method == "integral":
        # mass-equivalent depth at the bed's maximum packing
        return float(np.trapezoid(phi[z >= z0], z[z >= z0])) / pm
    if method != "threshold":
        raise ValueError(f"method must be 'threshold' or 'integral', got {method!r}")
    if not 0 < fraction < 1:
        raise ValueError(f"fraction must be in (0, 1), got {fraction}")
    thr = fraction * pm
    above = np.flatnonzero(phi >= thr)
    i = above[-1]
    if i == len(z) - 1:
        return float(z[-1] - z0)
    # phi[i] >= thr > phi[i+1]
    zt = z[i] + (z[i + 1] - z[i]) * (phi[i] - thr) / (phi[i] - phi[i + 1])
    return float(zt - z0)


def depth_averaged_velocity(z, u, h=None, phi=None, weight="uniform", base=None):
    """Depth-averaged down-slope velocity <V>.

    weight="uniform": <V> = (1/h) int_0^h u_x dz (eq. 3.20's average);
    weight="mass": <V> = int phi u_x dz / int phi dz over the same range.
    h defaults to :func:`bed_depth` (threshold definition) when phi is given.
    """
    z, phi = _profile(z, phi)
    ux = _ux(u)
    z0 = z[0] if base is None else float(base)
    if h is None:
        if phi is None:
            raise ValueError("give h or phi")
        h = bed_depth(z, phi, base=z0)
    check_positive("h", h)
    zz = z - z0
    if weight == "uniform":
        # eq. 3.20 (<V> = (1/h) int_0^h V dy)
        return _integrate(ux, zz, h) / h
    if weight == "mass":
        if phi is None:
            raise ValueError("weight='mass' needs phi")
        return _integrate(phi * ux, zz, h) / _integrate(phi, zz, h)
    raise ValueError(f"weight must be 'uniform' or 'mass', got {weight!r}")


def flow_rate(z, u, h=None, phi=None, solid=False, base=None):
    """Flow rate per unit width Q = int_0^h u_x dz (m^2/s).

    ``solid=True`` returns the solid volume flux int_0^h phi u_x dz instead.
    """
    # eq. 3.13 (Q = int <v> d<h>)
    z, phi = _profile(z, phi)
    ux = _ux(u)
    z0 = z[0] if base is None else float(base)
    if h is None:
        if phi is None:
            raise ValueError("give h or phi")
        h = bed_depth(z, phi, base=z0)
    if solid:
        if phi is None:
            raise ValueError("solid=True needs phi")
        return _integrate(phi * ux, z - z0, h)
    return _integrate(ux, z - z0, h)


def scaled_velocity(mean_velocity, d, g=G):
    """<V> / sqrt(g d)."""
    # eq. 3.20 / Table 3.2 scaling
    return np.asarray(mean_velocity, float) / np.sqrt(g * check_positive("d", d))


def scaled_flow_rate(d, mean_velocity=None, flow=None, g=G, variant="printed"):
    """Rescaled flow rate Q*.

    "printed": Q* = sqrt(<V> / (d sqrt(g d))) (eq. 3.21 as printed; units m^-1/2).
    "consistent": Q* = Q / (d sqrt(g d)), Q the flux per width (eq. 3.13).
    """
    d = check_positive("d", d)
    if variant == "printed":
        if mean_velocity is None:
            raise ValueError("variant='printed' needs mean_velocity")
        # eq. 3.21 as printed
        return np.sqrt(np.asarray(mean_velocity, float) / (d * np.sqrt(g * d)))
    if variant == "consistent":
        if flow is None:
            raise ValueError("variant='consistent' needs flow (Q per unit width)")
        # MiDi 2004 / Jop et al. 2006 dimensionless flux
        return np.asarray(flow, float) / (d * np.sqrt(g * d))
    raise ValueError(f"variant must be 'printed' or 'consistent', got {variant!r}")


def _power(x, a, n):
    return a * np.power(x, n)


def _logpower(x, loga, n):
    return loga + n * np.log(x)


class PowerLawFit(_FitBase):
    """Fit y = a x^n (e.g. <V>/sqrt(gd) or sqrt(Q*) against h/d; sec. 3.2.3).

    ``space="log"`` (default) fits ln y = ln a + n ln x (multiplicative
    scatter); ``space="linear"`` fits y directly.  ``.params`` = {a, n};
    thesis (postproc.reference): n = 0.4017 +- 0.03 (velocity), 0.239 +- 0.03 (sqrt(Q*)).
    """

    def __init__(self, space="log", n_boot=200, level=0.95, seed=0):
        if space not in ("log", "linear"):
            raise ValueError(f"space must be 'log' or 'linear', got {space!r}")
        self.space, self.n_boot, self.level, self.seed = space, n_boot, level, seed

    def compute(self, x, y, frames=None):
        x = check_positive("x", x)
        y = check_finite("y", y)
        if self.space == "log":
            y = check_positive("y", y)
            r = fit_curve(_logpower, x, np.log(y), (0.0, 1.0), ("ln_a", "n"),
                          frames=frames, n_boot=self.n_boot, level=self.level,
                          rng=self.seed, x_name="x", y_name="y")
            self._log = r
            # a = exp(ln a); stderr by the delta method, CI by transforming the ends
            vals = np.array([np.exp(r.values[0]), r.values[1]])
            se = np.array([vals[0] * r.stderr_values[0], r.stderr_values[1]])
            ci_t = r.ci_t_values.copy()
            ci_t[0] = np.exp(ci_t[0])
            ci_b = None
            if r.ci_boot_values is not None:
                ci_b = r.ci_boot_values.copy()
                ci_b[0] = np.exp(ci_b[0])
            from dataclasses import replace
            self._result = replace(r, names=("a", "n"), values=vals, stderr_values=se,
                                   ci_t_values=ci_t, ci_boot_values=ci_b)
        else:
            self._result = fit_curve(_power, x, y, (float(np.median(y)), 0.5), ("a", "n"),
                                     frames=frames, n_boot=self.n_boot, level=self.level,
                                     rng=self.seed)
        return self

    def predict(self, x):
        a, n = self._require().values
        return _power(np.asarray(x, float), a, n)


def _const(x, k):
    return np.full(np.shape(x), k, dtype=float)


class ShearRateScale(_FitBase):
    """Shear-rate scale gamma_dot ~ k sqrt(g / d) (Table 3.2, sec. 5.5; thesis k ~ 1.7).

    ``compute(shear_rate, d)`` fits the constant k = gamma_dot / sqrt(g/d).
    """

    def __init__(self, g=G, n_boot=200, level=0.95, seed=0):
        self.g, self.n_boot, self.level, self.seed = g, n_boot, level, seed

    def compute(self, shear_rate, d, frames=None):
        gd = np.abs(check_finite("shear_rate", shear_rate))
        d = np.broadcast_to(check_positive("d", d), gd.shape)
        # Table 3.2 (gamma_dot = k sqrt(g/<d>))
        y = gd / np.sqrt(self.g / d)
        self._result = fit_curve(_const, np.zeros_like(y), y, (float(np.mean(y)),), ("k",),
                                 frames=frames, n_boot=self.n_boot, level=self.level,
                                 rng=self.seed, x_name="shear_rate", y_name="shear_rate",
                                 min_points=2)
        return self

    @property
    def k(self) -> float:
        return self.params["k"]


# --------------------------------------------------------------------------
# Bagnold profile
# --------------------------------------------------------------------------
def bagnold_coefficient(theta, I_theta=None, mu_s=MU_S_GLASS, mu_2=MU_2_GLASS, I0=I0_GLASS,
                        volume_fraction=None, variant="printed"):
    """A(theta) = (2/3) I(theta) sqrt(cos theta) (eq. 3.19).

    I(theta) = mu^-1(tan theta) from the Jop law unless ``I_theta`` is given.
    ``variant="consistent"`` includes sqrt(phi) (needs ``volume_fraction``).
    """
    if I_theta is None:
        I_theta = inertial_number_from_friction(np.tan(theta), mu_s, mu_2, I0)
    if variant == "printed":
        # eq. 3.19
        return (2.0 / 3.0) * I_theta * np.sqrt(np.cos(theta))
    if variant == "consistent":
        if volume_fraction is None:
            raise ValueError("variant='consistent' needs volume_fraction")
        # MiDi 2004 (P = phi rho_p g (h - y) cos theta)
        return (2.0 / 3.0) * I_theta * np.sqrt(volume_fraction * np.cos(theta))
    raise ValueError(f"variant must be 'printed' or 'consistent', got {variant!r}")


def bagnold_velocity_profile(y, h, d, theta, I_theta=None, volume_fraction=None,
                             variant="printed", **law):
    """Bagnold velocity profile V(y)/sqrt(g d), y measured from the base.

    "printed": A (3/2) [h^1.5 - (h-y)^1.5] / d^1.5 (eq. 3.18);
    "consistent": A [h^1.5 - (h-y)^1.5] / d^1.5 with A including sqrt(phi),
    the integral of eq. 3.17 (MiDi 2004).
    """
    y = check_finite("y", y)
    check_positive("h", h)
    if np.any((y < 0) | (y > h)):
        raise ValueError(f"y must lie in [0, h={h}]")
    A = bagnold_coefficient(theta, I_theta, volume_fraction=volume_fraction, variant=variant, **law)
    shape = (h ** 1.5 - (h - y) ** 1.5) / d ** 1.5
    # eq. 3.18 (printed) / integral of eq. 3.17 (consistent)
    return A * (1.5 if variant == "printed" else 1.0) * shape


def bagnold_mean_velocity(h, d, theta, I_theta=None, volume_fraction=None,
                          variant="printed", **law):
    """Depth-averaged Bagnold velocity <V>/sqrt(g d).

    "printed": (9/10) A (h/d)^1.5 (eq. 3.20); "consistent": (3/5) A (h/d)^1.5
    = (2/5) I sqrt(phi cos theta) (h/d)^1.5 (MiDi 2004).
    """
    A = bagnold_coefficient(theta, I_theta, volume_fraction=volume_fraction, variant=variant, **law)
    ratio = np.asarray(h, float) / d
    # eq. 3.20 (printed) / MiDi 2004 (consistent)
    return (0.9 if variant == "printed" else 0.6) * A * ratio ** 1.5


# --------------------------------------------------------------------------
# dimensionless groups
# --------------------------------------------------------------------------
def angular_frequency(f):
    """omega = 2 pi f."""
    # eq. 5.2
    return 2.0 * np.pi * np.asarray(f, float)


def vibration_intensity(amplitude, frequency, g=G):
    """Gamma = a omega^2 / g (peak acceleration / g)."""
    # eq. 5.1 (= eq. 3.12)
    return np.asarray(amplitude, float) * angular_frequency(frequency) ** 2 / g


def energy_input_parameter(amplitude, frequency, d, g=G):
    """Omega = a^2 omega^2 / (g d)."""
    # eq. 5.4
    return np.asarray(amplitude, float) ** 2 * angular_frequency(frequency) ** 2 / (g * d)


def dissipation_parameter(n_layers, restitution):
    """Theta = N_l (1 - e)."""
    # eq. 5.5
    return np.asarray(n_layers, float) * (1.0 - np.asarray(restitution, float))


def froude_velocity(mean_velocity, length, g=G):
    """Fr = <v> / sqrt(g R); R the vibration amplitude (or h, or d)."""
    # eq. 3.11
    return np.asarray(mean_velocity, float) / np.sqrt(g * check_positive("length", length))


def froude_vibration(amplitude, frequency, g=G):
    """Fr(vibration) = (R omega)^2 / (g R) = R omega^2 / g = Gamma."""
    # eq. 3.12
    return vibration_intensity(amplitude, frequency, g)


@dataclass(frozen=True)
class ScalingPoint:
    """Scaling quantities of one profile."""

    h: float
    d: float
    mean_velocity: float
    flow_rate: float
    h_over_d: float
    scaled_velocity: float
    q_star_printed: float
    q_star_consistent: float


def scaling_from_profile(profile, d=None, method="threshold", fraction=0.5, g=G):
    """h, <V>, Q and the scaled groups of one CG profile: a computed DepthProfile view, or a
    dict/object with z, volume_fraction (phi) and velocity (u) (postproc.profiles).  d: the
    mean diameter [m]; None: the profile's volume-weighted mean diameter (a view's from its
    partial fields, profiles.bed_mean_diameter)."""
    from . import profiles as F
    if F.is_view(profile):
        profile = F.as_profile(profile)
    z, phi, u = (F.field(profile, k) for k in ("z", "volume_fraction", "velocity"))
    if d is None:
        d = F.bed_mean_diameter(profile)
    h = bed_depth(z, phi, method, fraction)
    V = depth_averaged_velocity(z, u, h)
    Q = flow_rate(z, u, h)
    return ScalingPoint(h=h, d=float(d), mean_velocity=V, flow_rate=Q, h_over_d=h / d,
                        scaled_velocity=float(scaled_velocity(V, d, g)),
                        q_star_printed=float(scaled_flow_rate(d, mean_velocity=V, g=g)),
                        q_star_consistent=float(scaled_flow_rate(d, flow=Q, g=g,
                                                                 variant="consistent")))
