"""screenlib.timestep: estimates vs YADE's numbers, the limit vs restitution, the refusal."""
import math

import pytest

from screenlib import config as C
from screenlib import timestep as ts


def test_estimates_table31():
    est = ts.scene_estimates(C.RunConfig())
    assert est["pwave_dt"] == pytest.approx(1.004e-5, rel=1e-3)      # YADE PWaveTimeStep
    assert est["rayleigh_dt"] == pytest.approx(5.494e-5, rel=1e-3)
    assert est["pwave_dt"] / est["rayleigh_dt"] == pytest.approx(0.183, abs=0.002)
    assert est["limit_factor"] == pytest.approx(1.0)      # docs/stability.md: 1.2x blew up at e = 0.1
    assert est["default_dt"] == pytest.approx(C.RunConfig().time.dt_safety * est["pwave_dt"])


def test_limit_matches_measurements():
    for e, (stable, unstable) in ts.MEASURED.items():
        f = ts.stability_factor(e)
        assert f <= stable + 1e-12            # never above a factor measured stable
        if unstable:
            assert f < unstable
    # monotonic in e, and the 20-40 % Rayleigh rule is above the e = 0.1 limit
    fs = [ts.stability_factor(e) for e in (0.05, 0.1, 0.2, 0.5, 0.9, 1.0)]
    assert fs == sorted(fs)
    est = ts.scene_estimates(C.RunConfig())
    assert 0.4 * est["rayleigh_dt"] > est["limit_dt"]


def test_damping_ratio():
    assert ts.damping_ratio(1.0) == 0.0
    assert ts.damping_ratio(0.1) == pytest.approx(0.591, abs=1e-3)
    with pytest.raises(ValueError):
        ts.damping_ratio(0.0)


def test_default_dt_accepted():
    dt, est = ts.choose_dt(C.RunConfig())
    assert dt == pytest.approx(C.RunConfig().time.dt_safety * 1.004e-5, rel=1e-3) and not est["forced"]


def test_unstable_dt_refused_with_message():
    cfg = C.from_flat({"dt_s": 2e-5})
    with pytest.raises(C.ConfigError) as ei:
        ts.choose_dt(cfg)
    msg = str(ei.value)
    assert "time.dt_s" in msg and "2e-05" in msg and "force_dt" in msg and "limit" in msg


def test_unstable_safety_refused():
    cfg = C.from_flat({"dt_safety": 2.0})
    with pytest.raises(C.ConfigError, match="time.dt_safety"):
        ts.choose_dt(cfg)


def test_force_overrides():
    cfg = C.from_flat({"dt_s": 4e-5, "force_dt": True})
    dt, est = ts.choose_dt(cfg)
    assert dt == 4e-5 and est["forced"]


def test_high_restitution_allows_larger_dt():
    cfg = C.from_flat({"restitution_pp": 0.9, "restitution_ps": 0.9, "dt_s": 1.6e-5})
    dt, _ = ts.choose_dt(cfg)
    assert dt == 1.6e-5
    assert math.isclose(ts.scene_estimates(cfg)["limit_factor"], ts.stability_factor(0.9))


def test_softened_particles_shrink_the_limit_as_the_hertz_impact_time():
    """Hertz: t_c ~ E*^-2/5 (Johnson 1985), PWave ~ E^-1/2, so the limit in PWave units goes as
    (G / G_cal)^(1/10): G / 100 refuses the 0.7 x PWave that made YADE's G / 100 runs blow up
    (docs/stiffness.md) and takes the 0.55 that ran; G / 10 still takes 0.7."""
    def cfg(G, safety):
        return C.from_flat({"particle_shear_modulus_pa": repr(G), "dt_safety": repr(safety)}, validate_now=False)
    # the scaling itself, from the two power laws: dt_pwave / t_c at fixed dt / PWave ~ G^(-1/2 + 2/5)
    for G in (2.3e6, 2.3e5, 2.3e4):
        assert ts.softening_factor(G) == pytest.approx((G / 23e6) ** (0.5 - 0.4))
    assert ts.softening_factor(23e6) == 1.0 and ts.softening_factor(1e9) == 1.0   # not above the calibration
    with pytest.raises(C.ConfigError, match="dt_safety <= 0.63 .*softened to G = 2.3e\\+05 Pa"):
        ts.choose_dt(cfg(2.3e5, 0.7))
    ts.choose_dt(cfg(2.3e5, 0.55))
    ts.choose_dt(cfg(2.3e6, 0.7))
    est = ts.scene_estimates(cfg(2.3e5, 0.55))
    assert est["limit_factor"] == pytest.approx(0.631, abs=1e-3)
