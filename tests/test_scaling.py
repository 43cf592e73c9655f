"""Tests for postproc.scaling: h, <V>, Q, Q*, power laws, Bagnold, groups."""
import numpy as np
import pytest

from postproc import scaling as sc
from postproc.rheology import inertial_number_from_friction

Z = np.linspace(0.0, 0.03, 301)


def _ramp_phi(h0=0.02, width=0.004, pm=0.58):
    # plateau pm up to h0, then linear decrease to 0 over `width`
    return np.clip(pm * (1 - (Z - h0) / width), 0, pm)


def test_bed_depth_threshold_on_ramp():
    # phi falls through pm/2 halfway down the ramp: h = h0 + width/2
    assert sc.bed_depth(Z, _ramp_phi()) == pytest.approx(0.022, abs=1e-9)
    assert sc.bed_depth(Z, _ramp_phi(), fraction=0.25) == pytest.approx(0.023, abs=1e-9)


def test_bed_depth_integral_on_ramp():
    # int phi dz / pm = h0 + width / 2 for a linear ramp
    assert sc.bed_depth(Z, _ramp_phi(), method="integral") == pytest.approx(0.022, rel=1e-4)


def test_bed_depth_bad_input():
    with pytest.raises(ValueError, match="method"):
        sc.bed_depth(Z, _ramp_phi(), method="top")
    with pytest.raises(ValueError, match="phi contains non-finite"):
        sc.bed_depth(Z, np.full(Z.size, np.nan))
    with pytest.raises(ValueError, match="too few points"):
        sc.bed_depth([0.0], [0.5])


def test_linear_profile_average_and_flux():
    gd, h = 20.0, 0.02
    u = np.zeros((Z.size, 3))
    u[:, 0] = gd * Z
    # <V> = gd h / 2, Q = gd h^2 / 2 (eq. 3.13)
    assert sc.depth_averaged_velocity(Z, u, h) == pytest.approx(gd * h / 2, rel=1e-9)
    assert sc.flow_rate(Z, u, h) == pytest.approx(gd * h ** 2 / 2, rel=1e-6)
    phi = np.full(Z.size, 0.5)
    assert sc.flow_rate(Z, u, h, phi=phi, solid=True) == pytest.approx(0.5 * gd * h ** 2 / 2, rel=1e-6)
    assert sc.depth_averaged_velocity(Z, u, h, phi=phi, weight="mass") == pytest.approx(gd * h / 2)


def test_scaled_flow_rate_variants_hand_values():
    d, V, Q = 0.004, 0.2, 0.004
    sgd = np.sqrt(9.81 * d)
    assert sc.scaled_flow_rate(d, mean_velocity=V) == pytest.approx(np.sqrt(V / (d * sgd)))
    assert sc.scaled_flow_rate(d, flow=Q, variant="consistent") == pytest.approx(Q / (d * sgd))
    assert sc.scaled_velocity(V, d) == pytest.approx(V / sgd)
    with pytest.raises(ValueError, match="needs flow"):
        sc.scaled_flow_rate(d, mean_velocity=V, variant="consistent")


@pytest.mark.parametrize("space", ["log", "linear"])
def test_power_law_fit_recovers_thesis_exponent(space):
    rng = np.random.default_rng(8)
    hd = np.linspace(2, 12, 40)
    y = 0.9 * hd ** 0.40 * np.exp(rng.normal(0, 0.03, hd.size))
    fit = sc.PowerLawFit(space=space, n_boot=200, level=0.99).compute(hd, y)
    assert fit.ci["n"][0] <= 0.40 <= fit.ci["n"][1]
    assert fit.ci["a"][0] <= 0.9 <= fit.ci["a"][1]
    assert fit.predict(1.0) == pytest.approx(fit.params["a"])


def test_power_law_bad_input():
    with pytest.raises(ValueError, match="x must be > 0"):
        sc.PowerLawFit().compute([0.0, 1, 2, 3], [1, 2, 3, 4])
    with pytest.raises(ValueError, match="too few points"):
        sc.PowerLawFit().compute([1.0, 2.0], [1.0, 2.0])


def test_shear_rate_scale():
    rng = np.random.default_rng(3)
    d = 0.004
    gd = 1.7 * np.sqrt(9.81 / d) * (1 + rng.normal(0, 0.05, 50))
    s = sc.ShearRateScale(level=0.99).compute(gd, d)
    assert s.ci["k"][0] <= 1.7 <= s.ci["k"][1]


def test_bagnold_consistent_is_integral_of_eq_3_17():
    theta, d, h, phi = np.radians(25), 0.003, 0.03, 0.58
    I = inertial_number_from_friction(np.tan(theta))
    y = np.linspace(0, h, 2001)
    V = sc.bagnold_velocity_profile(y, h, d, theta, volume_fraction=phi, variant="consistent")
    # dV/dy = gamma_dot(y) = (I/d) sqrt(phi g (h-y) cos theta), eq. 3.17 with P/rho_p
    dVdy = np.gradient(V * np.sqrt(9.81 * d), y)
    expect = I / d * np.sqrt(phi * 9.81 * (h - y) * np.cos(theta))
    np.testing.assert_allclose(dVdy[5:-5], expect[5:-5], rtol=2e-3)
    # its depth average is MiDi's (2/5) I sqrt(phi cos theta) (h/d)^1.5
    mean = np.trapezoid(V, y) / h
    assert mean == pytest.approx(0.4 * I * np.sqrt(phi * np.cos(theta)) * (h / d) ** 1.5, rel=1e-5)
    assert sc.bagnold_mean_velocity(h, d, theta, volume_fraction=phi, variant="consistent") == \
        pytest.approx(mean, rel=1e-5)


def test_bagnold_printed_eq_3_18_to_3_20():
    theta, d, h = np.radians(25), 0.003, 0.03
    A = sc.bagnold_coefficient(theta)
    I = inertial_number_from_friction(np.tan(theta))
    assert A == pytest.approx(2 / 3 * I * np.sqrt(np.cos(theta)))
    # the printed 3.20 (9/10 A) is the depth average of the printed 3.18
    y = np.linspace(0, h, 4001)
    V = sc.bagnold_velocity_profile(y, h, d, theta)
    assert np.trapezoid(V, y) / h == pytest.approx(0.9 * A * (h / d) ** 1.5, rel=1e-5)
    assert sc.bagnold_mean_velocity(h, d, theta) == pytest.approx(0.9 * A * (h / d) ** 1.5)
    # and it is 3/2 times the consistent profile at phi = 1
    Vc = sc.bagnold_velocity_profile(y, h, d, theta, volume_fraction=1.0, variant="consistent")
    np.testing.assert_allclose(V, 1.5 * Vc)


def test_dimensionless_groups_hand_values():
    # a = 1 mm, f = 4 Hz: Gamma = 1e-3 (8 pi)^2 / 9.81 = 0.06439
    assert sc.vibration_intensity(1e-3, 4.0) == pytest.approx(0.064389, rel=1e-4)
    assert sc.froude_vibration(1e-3, 4.0) == sc.vibration_intensity(1e-3, 4.0)
    # Omega = a^2 omega^2 / (g d), d = 4 mm -> 0.016097
    assert sc.energy_input_parameter(1e-3, 4.0, 0.004) == pytest.approx(0.016097, rel=1e-4)
    assert sc.dissipation_parameter(10, 0.1) == pytest.approx(9.0)
    assert sc.froude_velocity(0.099, 1e-3) == pytest.approx(0.099 / np.sqrt(9.81e-3))
    g = sc.vibration_intensity(np.array([1e-3, 2.5e-3]), np.array([[4.0], [12.0]]))
    assert g.shape == (2, 2)


def test_scaling_from_profile():
    phi = _ramp_phi()
    u = np.zeros((Z.size, 3))
    u[:, 0] = 10.0 * Z
    p = sc.scaling_from_profile(dict(z=Z, phi=phi, u=u), d=0.004)
    assert p.h == pytest.approx(0.022)
    assert p.mean_velocity == pytest.approx(10.0 * 0.022 / 2, rel=1e-6)
    assert p.h_over_d == pytest.approx(5.5)
    assert p.q_star_consistent == pytest.approx(10 * 0.022 ** 2 / 2 / (0.004 * np.sqrt(9.81 * 0.004)),
                                                rel=1e-5)
