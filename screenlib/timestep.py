"""Time step: estimates, the measured stability limit, the default, and the refusal message.

Pure Python (no YADE).  Definitions:

* P-wave time step (YADE's ``utils.PWaveTimeStep``): min over spheres of r / sqrt(E / rho),
  E = 2 G (1 + nu).  3 mm beads of Table 3.1: 1.004e-5 s.
* Rayleigh time (EDEM's critical step): pi r sqrt(rho / G) / (0.1631 nu + 0.8766);
  3 mm beads: 5.49e-5 s, so PWave = 0.183 Rayleigh.

Measured with YADE 2023.02a on this scene (a bed of 3/5 mm beads on the facet screen,
Hertz-Mindlin with restitution damping): with e = 0.1 the probes saw a bed stable up to 1.2 x
PWave; benchmarks/stability_map.py (docs/stability.md, a poured bed run 0.3 s) and the
periodic study strip (docs/speed-accuracy.md) blew up at 1.2 x and were stable at 1.0 x, so
1.0 x is the measured limit; with e = 0.3 4 x, with e >= 0.5 6 x PWave is stable.  The viscous damping of low restitution is what shrinks the limit: for
an explicit integrator with damping ratio z the limit scales as sqrt(1 + z^2) - z.  The limit
used here is that scaling calibrated on the measured 1.0 x at e = 0.1 (conservative at high e:
2.0 x at e = 0.9 where 4 x was measured stable).  The common "20-40 % of the Rayleigh time"
rule (1.1-2.2 x PWave) is therefore unsafe for e = 0.1.

Softened particles (issue 18's stiffness lever): the limit above was measured at Table 3.1's
G = 23 MPa.  The P-wave step scales as G^-1/2, but a Hertz impact's duration only as E*^-2/5
(t_c = 2.87 (m*^2 / (R* E*^2 v))^(1/5), Johnson 1985, eq. 11.24), so dt / t_c at a fixed dt / PWave
grows as G^-1/10 when G is lowered: the limit in PWave units shrinks by (G / 23 MPa)^(1/10),
0.79 at G / 10, 0.63 at G / 100.  Measured (docs/stiffness.md): YADE at G / 100 with
dt = 0.7 PWave tripped the run guard in 2 of 3 seeds (a bead launched above the guard at t =
0.45 and 1.25 s) and ran the same seeds to 3 s at 0.55; at G / 10, 0.7 ran on every seed of
both engines.  Stiffer particles than the calibration keep its factor (not measured above it).
"""
from __future__ import annotations

import math

from .config import ConfigError

MEASURED = {  # restitution -> (largest stable factor, smallest unstable factor) of PWave
    0.1: (1.0, 1.2),      # docs/stability.md, docs/speed-accuracy.md
    0.3: (4.0, 5.0),
    0.9: (6.0, None),
}
_CAL_E, _CAL_FACTOR = 0.1, 1.0
_CAL_G = 23e6          # Pa: the particle shear modulus the limit was measured at (Table 3.1)


def young(shear_modulus, poisson):
    return 2.0 * shear_modulus * (1.0 + poisson)


def pwave_dt(radius, shear_modulus, poisson, density):
    """YADE's P-wave estimate for one sphere: r / sqrt(E / rho)."""
    return radius / math.sqrt(young(shear_modulus, poisson) / density)


def rayleigh_dt(radius, shear_modulus, poisson, density):
    """Rayleigh time: pi r sqrt(rho / G) / (0.1631 nu + 0.8766)."""
    return math.pi * radius * math.sqrt(density / shear_modulus) / (0.1631 * poisson + 0.8766)


def damping_ratio(restitution):
    """Damping ratio z of the restitution-based viscous damping: -ln e / sqrt(ln^2 e + pi^2)."""
    if not 0 < restitution <= 1:
        raise ValueError("restitution must be in (0, 1], got %r" % (restitution,))
    le = math.log(restitution)
    return -le / math.sqrt(le * le + math.pi ** 2)


def _scale(restitution):
    z = damping_ratio(restitution)
    return math.sqrt(1.0 + z * z) - z


def softening_factor(shear_modulus):
    """(G / G_cal)^(1/10), at most 1: the limit's shrinkage in PWave units for particles softer
    than the calibration (Hertz impact time ~ E*^-2/5 against PWave ~ E^-1/2; module doc)."""
    return min(1.0, (float(shear_modulus) / _CAL_G) ** 0.1)


def stability_factor(restitution, shear_modulus=_CAL_G):
    """Largest safe dt / PWave for the smallest restitution in the scene and the particles'
    shear modulus (see module doc)."""
    return _CAL_FACTOR * _scale(restitution) / _scale(_CAL_E) * softening_factor(shear_modulus)


def scene_estimates(cfg):
    """PWave, Rayleigh, the limit and the default dt (s) for a RunConfig, as a dict."""
    m, fd = cfg.material, cfg.feed
    r = fd.d_small_m / 2.0
    pw = pwave_dt(r, m.particle_shear_modulus_pa, m.particle_poisson, m.particle_density_kg_m3)
    ry = rayleigh_dt(r, m.particle_shear_modulus_pa, m.particle_poisson, m.particle_density_kg_m3)
    e_min = min(m.restitution_pp, m.restitution_ps)
    fac = stability_factor(e_min, m.particle_shear_modulus_pa)
    return {"pwave_dt": pw, "rayleigh_dt": ry, "restitution_min": e_min,
            "limit_factor": fac, "limit_dt": fac * pw, "default_dt": cfg.time.dt_safety * pw}


def _softened_words(cfg):
    G = cfg.material.particle_shear_modulus_pa
    return "" if G >= _CAL_G else " and particles softened to G = %.3g Pa (limit x %.2f)" % (G, softening_factor(G))


def refusal_message(dt, est, key="time.dt_s"):
    return ("%s = %.4g s is above the stability limit %.4g s (%.2f x the P-wave time step "
            "%.4g s for restitution %g; allowed: 0 < dt <= %.4g s); use a smaller dt or set "
            "time.force_dt = true to run anyway" % (
                key, dt, est["limit_dt"], est["limit_factor"], est["pwave_dt"],
                est["restitution_min"], est["limit_dt"]))


def choose_dt(cfg):
    """The time step for a run: time.dt_s if set (refused above the limit unless
    time.force_dt), else time.dt_safety x PWave (refused likewise).  Returns (dt, estimates);
    raises ConfigError with refusal_message otherwise."""
    est = scene_estimates(cfg)
    t = cfg.time
    if t.dt_s > 0:
        dt, key = t.dt_s, "time.dt_s"
    else:
        dt, key = est["default_dt"], "time.dt_safety"
    if not (math.isfinite(dt) and dt > 0):
        raise ConfigError("%s gives dt = %r: allowed a finite dt > 0" % (key, dt))
    if dt > est["limit_dt"] * (1 + 1e-12) and not t.force_dt:
        if key == "time.dt_safety":
            raise ConfigError(
                "time.dt_safety = %g gives dt = %.4g s, above the stability limit %.4g s "
                "(allowed: dt_safety <= %.2f for restitution %g%s); lower it or set "
                "time.force_dt = true" % (t.dt_safety, dt, est["limit_dt"], est["limit_factor"],
                                          est["restitution_min"], _softened_words(cfg)))
        raise ConfigError(refusal_message(dt, est, key))
    est["dt"] = dt
    est["forced"] = bool(dt > est["limit_dt"] * (1 + 1e-12))
    return dt, est
