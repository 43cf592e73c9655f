"""Tests for postproc.partition: components of eq. 4.12-4.26, eq. 4.31, regimes."""
import numpy as np
import pytest

from postproc import partition as pt
from postproc.rheology import mu_jop

P0 = pt.PartitionParameters()


def test_radial_distribution_hand_value():
    # phi = phi_c / 8 -> (phi/phi_c)^(1/3) = 1/2 -> g0 = 2, lambda = 1
    assert pt.radial_distribution(0.08, 0.64) == pytest.approx(2.0)
    assert pt.linear_grain_density(0.08, 0.64) == pytest.approx(1.0)


def test_lambda_equals_bagnold_linear_concentration():
    # Bagnold 1954: lambda = 1 / ((phi_c/phi)^(1/3) - 1)
    phi = np.array([0.1, 0.3, 0.55])
    np.testing.assert_allclose(pt.linear_grain_density(phi, 0.64),
                               1.0 / ((0.64 / phi) ** (1 / 3) - 1.0), rtol=1e-12)


def test_radial_distribution_refuses_phi_at_packing():
    with pytest.raises(ValueError, match=r"phi = 0.64"):
        pt.radial_distribution([0.3, 0.64], 0.64)


def test_collisional_components_hand_values():
    # k = 1, rho_p = 2678, lambda = 1, d = 4 mm, gd = 10: tau_c = 2678 * 1.6e-5 * 100
    tau_c = pt.collisional_shear_stress(10.0, 0.08, d=0.004, rho_p=2678.0, phi_c=0.64)
    assert tau_c == pytest.approx(4.2848)
    assert pt.collisional_pressure(10.0, 0.08, d=0.004, rho_p=2678.0, phi_c=0.64) == pytest.approx(4.2848 / 3)


def test_turbulent_components_hand_values():
    # phi = 0.5: phi^(1/3) (1-phi)^(2/3) = 0.5; 2.2 * 2678 * 1.6e-5 * 100 * 0.5 = 4.71328
    tau_t = pt.turbulent_shear_stress(10.0, 0.5, d=0.004, rho_p=2678.0, k_t=2.2)
    assert tau_t == pytest.approx(4.71328)
    assert pt.turbulent_pressure(10.0, 0.5, d=0.004, rho_p=2678.0, k_t=2.2) == tau_t


def test_consistent_mixing_length_reproduces_eq_4_24():
    # eq. 4.22: tau_t = rho l^2 gd^2 with rho = phi rho_p must equal eq. 4.24
    phi = np.array([0.2, 0.45, 0.57])
    ell = pt.mixing_length(phi, d=0.004, k_t=2.2, variant="consistent")
    np.testing.assert_allclose(phi * 2678.0 * ell ** 2 * 7.0 ** 2,
                               pt.turbulent_shear_stress(7.0, phi, 0.004, 2678.0, 2.2), rtol=1e-12)
    printed = pt.mixing_length(phi, d=0.004, k_t=2.2, rho_p=2678.0, variant="printed")
    assert not np.allclose(phi * 2678.0 * printed ** 2 * 49.0,
                           pt.turbulent_shear_stress(7.0, phi, 0.004, 2678.0, 2.2))


def test_friction_components():
    # eq. 4.15: mu_w h / w = 0.7 * 0.025 / 0.48
    assert pt.wall_shear_stress(100.0) == pytest.approx(100 * 0.7 * 0.025 / 0.48)
    assert pt.internal_shear_stress(0.279, 10.0) == pytest.approx(
        10 * 0.5 * (np.tan(np.radians(20.9)) + np.tan(np.radians(32.8))))
    assert pt.static_pressure(10.0, 3.0, 9.0) == -2.0
    assert pt.static_pressure(10.0, 3.0, 9.0, clip=True) == 0.0


def _components_mu(I, params):
    """tau/P assembled from the component formulas with P from eq. 4.7."""
    d, rho = params.d, params.rho_p
    phi = 0.58 * np.exp(-1.84 * I ** 0.6)
    gd = 20.0
    P = rho * (d * gd / I) ** 2
    tau_c = pt.collisional_shear_stress(gd, phi, d, rho, params.phi_c)
    p_c = tau_c / 3
    tau_t = pt.turbulent_shear_stress(gd, phi, d, rho, params.k_t)
    p_s = P - p_c - tau_t
    tau = (pt.internal_shear_stress(I, p_s, params.mu_1, params.mu_2, params.I0)
           + pt.wall_shear_stress(p_s, params.h, params.w, params.mu_w) + tau_c + tau_t)
    return tau / P


def test_consistent_eq_4_31_equals_sum_of_components():
    I = np.logspace(-3, -0.3, 25)
    np.testing.assert_allclose(pt.effective_friction_model(I, variant="consistent"),
                               _components_mu(I, P0), rtol=1e-10)
    assert not np.allclose(pt.effective_friction_model(I, variant="printed"),
                           _components_mu(I, P0), rtol=1e-3)


def test_printed_minus_consistent_is_the_8_3_lambda2_I2_term():
    I = np.array([0.01, 0.1, 0.4])
    phi = 0.58 * np.exp(-1.84 * I ** 0.6)
    lam = pt.linear_grain_density(phi, P0.phi_c)
    mu_s = mu_jop(I, P0.mu_1, P0.mu_2, P0.I0) + P0.mu_w * P0.h / P0.w
    diff = pt.effective_friction_model(I, variant="consistent") - pt.effective_friction_model(I)
    np.testing.assert_allclose(diff, mu_s * (3 - 1 / 3) * lam ** 2 * I ** 2, rtol=1e-10)


def test_model_quasi_static_limit():
    # I -> 0: collisional and turbulent terms vanish, mu -> mu_1 + mu_w h/w
    for v in ("printed", "consistent"):
        assert pt.effective_friction_model(1e-9, variant=v) == pytest.approx(
            np.tan(np.radians(20.9)) + 0.7 * 0.025 / 0.48, abs=1e-4)


def test_model_bad_input():
    with pytest.raises(ValueError, match="I must be > 0"):
        pt.effective_friction_model([0.1, 0.0])
    with pytest.raises(ValueError, match="variant"):
        pt.effective_friction_model(0.1, variant="other")


def test_transitions_on_analytic_curve():
    # Gaussian in ln I: maximum at x0, next inflection at x0 + s
    I = np.logspace(-4, 1, 3001)
    x0, s = np.log(0.02), 1.5
    mu = 0.3 + 0.1 * np.exp(-(np.log(I) - x0) ** 2 / (2 * s ** 2))
    tr = pt.transition_inertial_numbers(I, mu)
    assert tr.quasi_static_to_dense == pytest.approx(0.02, rel=1e-3)
    assert tr.dense_to_inertial == pytest.approx(0.02 * np.exp(s), rel=1e-3)
    assert tr.mu_at_maximum == pytest.approx(0.4, abs=1e-6)


def test_transitions_monotone_curve_gives_nan():
    I = np.logspace(-3, 0, 100)
    tr = pt.transition_inertial_numbers(I, mu_jop(I))
    assert np.isnan(tr.quasi_static_to_dense) and np.isnan(tr.dense_to_inertial)


def test_printed_model_transitions_near_thesis_base_case():
    # Table 5.1 / sec. 4.2.2, base case: I = 0.018 and 0.49-0.5
    tr = pt.model_transitions(variant="printed")
    assert 0.012 < tr.quasi_static_to_dense < 0.024
    assert 0.43 < tr.dense_to_inertial < 0.55


def test_regimes():
    np.testing.assert_array_equal(pt.regime_by_volume_fraction([0.6, 0.58, 0.5, 0.4, 0.2]),
                                  [0, 0, 1, 2, 2])
    np.testing.assert_array_equal(pt.regime_by_inertial_number([0.001, 0.018, 0.1, 0.6]),
                                  [0, 0, 1, 2])
    assert pt.Regime(1).name == "DENSE"


def _synthetic_profile(k_t=2.2, n=40, noise=0.0, seed=0):
    rng = np.random.default_rng(seed)
    z = np.linspace(0.0, 0.02, n)
    phi = np.linspace(0.57, 0.25, n)
    gd = np.linspace(0.5, 40.0, n)
    P = 2678 * 0.55 * 9.81 * np.cos(np.radians(25)) * (0.021 - z)
    part = pt.partition_stress(z, gd, phi, P, P0.with_(k_t=k_t))
    tau = part.shear_stress * (1 + noise * rng.normal(size=n))
    return z, gd, phi, P, tau, part


def test_partition_shares_and_dominance():
    z, gd, phi, P, tau, part = _synthetic_profile()
    tot = sum(part.shear_shares.values())
    np.testing.assert_allclose(tot, 1.0)
    np.testing.assert_allclose(sum(part.normal_shares.values()), 1.0)
    # deep, slow, dense: static friction dominates; the top is turbulent
    assert part.dominant_shear[0] == "tau_i"
    assert part.dominant_normal[0] == "p_s"
    assert part.dominant_shear[-1] in ("tau_t", "tau_c")
    ranges = part.dominance_ranges("shear")
    assert ranges["tau_i"][0][0] == pytest.approx(0.0)


def test_partition_fit_recovers_k_t():
    z, gd, phi, P, tau, _ = _synthetic_profile(k_t=3.0, noise=0.02, seed=4)
    fit = pt.PartitionFit(free=("k_t",), level=0.99).compute(z, tau, P, gd, phi)
    lo, hi = fit.ci["k_t"]
    assert lo <= 3.0 <= hi
    assert hi - lo < 1.0
    assert fit.fitted_parameters.k_t == pytest.approx(fit.params["k_t"])
    assert fit.r2 > 0.95


def test_partition_fit_two_constants():
    z, gd, phi, P, tau, _ = _synthetic_profile(k_t=2.2, noise=0.01, seed=9)
    fit = pt.PartitionFit(free=("k_t", "mu_w"), params=P0.with_(mu_w=0.3), level=0.99).compute(
        z, tau, P, gd, phi)
    assert fit.ci["k_t"][0] <= 2.2 <= fit.ci["k_t"][1]
    assert fit.ci["mu_w"][0] <= 0.7 <= fit.ci["mu_w"][1]


def test_partition_fit_bad_input():
    with pytest.raises(ValueError, match="free"):
        pt.PartitionFit(free=("g",))
    with pytest.raises(ValueError, match="too few points"):
        pt.PartitionFit().compute([0, 1], [1, 2], [1, 1], [1, 1], [0.5, 0.5])
