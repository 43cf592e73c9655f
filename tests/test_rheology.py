"""Tests for postproc.rheology: laws, inversions, profile reduction, fits."""
import numpy as np
import pytest

from postproc import rheology as rh


# --- laws against published / hand-computed values ------------------------
@pytest.mark.parametrize("I, expected", [(0.01, 0.3909), (0.279, 0.5127), (1.0, 0.5864)])
def test_jop_published_values(I, expected):
    # Jop et al. 2006 glass beads: mu_s = tan 20.9, mu_2 = tan 32.76, I0 = 0.279
    assert rh.mu_jop(I) == pytest.approx(expected, abs=1e-4)


def test_jop_limits_and_midpoint():
    mu_s, mu_2 = np.tan(np.radians(20.9)), np.tan(np.radians(32.76))
    assert rh.mu_jop(1e-12) == pytest.approx(mu_s)
    assert rh.mu_jop(1e9) == pytest.approx(mu_2, rel=1e-6)
    # at I = I0 the law is halfway between its bounds
    assert rh.mu_jop(0.279) == pytest.approx(0.5 * (mu_s + mu_2))


def test_printed_eq_2_20_decreases():
    # eq. 2.20 as printed (I/I0) decreases with I, unlike eq. 4.13
    I = np.array([0.01, 0.1, 1.0])
    assert np.all(np.diff(rh.mu_jop(I, variant="printed_2_20")) < 0)
    assert np.all(np.diff(rh.mu_jop(I)) > 0)


def test_laws_are_vectorised():
    I = np.logspace(-3, 0, 12).reshape(3, 4)
    for out in (rh.mu_jop(I), rh.mu_linear(I, 0.38, 0.5), rh.phi_linear(I),
                rh.phi_hatano(I, 0.6, 0.3, 0.5), rh.phi_exponential(I)):
        assert out.shape == (3, 4)


def test_dilatancy_values():
    # eq. 4.10 with 0.58, 1.84, 0.60: phi(1) = 0.58 e^-1.84 = 0.09212
    assert rh.phi_exponential(1.0) == pytest.approx(0.58 * np.exp(-1.84))
    assert rh.phi_exponential(1.0) == pytest.approx(0.09212, abs=1e-5)
    # eq. 2.21 with phi_max 0.6, phi_min 0.4: phi(0.5) = 0.5
    assert rh.phi_linear(0.5, 0.6, 0.6 - 0.4) == pytest.approx(0.5)
    assert rh.phi_hatano(0.25, 0.6, 0.2, 0.5) == pytest.approx(0.5)


def test_inertial_number_hand_value():
    # I = 10 * 0.004 / sqrt(100 / 2678) = 0.20700
    assert rh.inertial_number(10.0, 0.004, 100.0, 2678.0) == pytest.approx(0.20700, abs=1e-5)


def test_inertial_number_rejects_nonpositive_pressure():
    with pytest.raises(ValueError, match="pressure"):
        rh.inertial_number(1.0, 0.004, [10.0, 0.0], 2678.0)
    out = rh.inertial_number(1.0, 0.004, [10.0, 0.0], 2678.0, invalid="nan")
    assert np.isfinite(out[0]) and np.isnan(out[1])


def test_dilatancy_pressure_roundtrip_eq_4_7():
    # eq. 4.11 evaluated at phi(I) of eq. 4.10 must give P = rho_p (d gd / I)^2 (eq. 4.7)
    I = np.array([0.005, 0.05, 0.3, 0.9])
    phi = rh.phi_exponential(I)
    gd, d, rho = 12.0, 0.004, 2678.0
    P = rh.pressure_from_dilatancy(phi, gd, d, rho)
    np.testing.assert_allclose(P, rho * (d * gd / I) ** 2, rtol=1e-9)


@pytest.mark.parametrize("law, params", [("exponential", {}), ("linear", {}),
                                         ("hatano", dict(phi_max=0.6, a=0.3, delta=0.7))])
def test_inversion_roundtrip(law, params):
    I = np.array([0.01, 0.1, 0.5])
    f = {"exponential": rh.phi_exponential, "linear": rh.phi_linear,
         "hatano": lambda x, **p: rh.phi_hatano(x, **p)}[law]
    np.testing.assert_allclose(rh.inertial_number_from_volume_fraction(f(I, **params), law, **params),
                               I, rtol=1e-9)


def test_dilatancy_inversion_refuses_phi_at_or_above_max():
    with pytest.raises(ValueError, match=r"phi = 0.58"):
        rh.pressure_from_dilatancy([0.5, 0.58], 10.0, 0.004, 2678.0)
    with pytest.raises(ValueError, match=r"phi = 0.7"):
        rh.inertial_number_from_volume_fraction(0.7)


def test_jop_inverse():
    mu = rh.mu_jop(np.array([0.02, 0.2, 2.0]))
    np.testing.assert_allclose(rh.inertial_number_from_friction(mu), [0.02, 0.2, 2.0], rtol=1e-9)
    with pytest.raises(ValueError, match="mu"):
        rh.inertial_number_from_friction(0.7)


def test_volume_weighted_mean_diameter():
    # (0.3*3 mm + 0.1*5 mm) / 0.4 = 3.5 mm
    d = rh.volume_weighted_mean_diameter([[0.3, 0.1], [0.0, 0.5]], [0.003, 0.005])
    np.testing.assert_allclose(d, [0.0035, 0.005])


# --- profile reduction on an analytic steady inclined flow ---------------
def _inclined_profile(theta=np.radians(25), n=40, h=0.02, rho_p=2600.0, phi=0.55, gd=15.0):
    z = np.linspace(0, h, n + 1)[:-1]
    P = phi * rho_p * 9.81 * np.cos(theta) * (h - z)           # eq. 3.15
    tau = np.tan(theta) * P                                     # eq. 3.16
    stress = np.zeros((n, 3, 3))
    stress[:, 2, 2] = P
    stress[:, 0, 0] = stress[:, 1, 1] = 0.7 * P
    stress[:, 0, 2] = stress[:, 2, 0] = -tau                    # sign must not matter
    u = np.zeros((n, 3))
    u[:, 0] = gd * z
    return dict(z=z, phi=np.full(n, phi), rho=np.full(n, phi * rho_p), u=u, stress=stress), P


def test_rheology_from_profile_inclined_plane():
    prof, P = _inclined_profile()
    r = rh.rheology_from_profile(prof, diameter=0.003)
    assert r.particle_density == pytest.approx(2600.0)
    np.testing.assert_allclose(r.effective_friction, np.tan(np.radians(25)), rtol=1e-12)
    np.testing.assert_allclose(r.shear_rate, 15.0, rtol=1e-9)
    np.testing.assert_allclose(r.inertial_number, 15.0 * 0.003 / np.sqrt(P / 2600.0), rtol=1e-9)
    m = rh.rheology_from_profile(prof, diameter=0.003, pressure="mean")
    # mean stress = (0.7 + 0.7 + 1) P / 3 = 0.8 P -> mu larger by 1/0.8
    np.testing.assert_allclose(m.effective_friction, np.tan(np.radians(25)) / 0.8, rtol=1e-12)


def test_profile_bad_input():
    prof, _ = _inclined_profile()
    prof["phi"] = prof["phi"].copy()
    prof["phi"][3] = np.nan
    with pytest.raises(ValueError, match="profile.volume_fraction"):
        rh.rheology_from_profile(prof, diameter=0.003)
    with pytest.raises(ValueError, match="pressure must be"):
        rh.pressure_and_shear_stress(np.eye(3), pressure="max")


# --- fits ------------------------------------------------------------------
def test_muifit_recovers_jop_parameters():
    rng = np.random.default_rng(11)
    I = np.logspace(-3, 0.3, 80)
    truth = dict(mu_s=0.38, mu_2=0.64, I0=0.28)
    mu = rh.mu_jop(I, **truth) + rng.normal(0, 0.005, I.size)
    fit = rh.MuIFit(law="jop", n_boot=100, level=0.99).compute(I, mu)
    for k, v in truth.items():
        lo, hi = fit.ci[k]
        assert lo <= v <= hi, (k, fit.ci[k])
        assert fit.stderr[k] > 0
    assert fit.r2 > 0.98
    assert fit.predict([0.28])[0] == pytest.approx(0.51, abs=0.01)


def test_muifit_linear_and_bootstrap_over_frames():
    rng = np.random.default_rng(2)
    I = np.tile(np.linspace(0.01, 0.3, 10), 12)
    frames = np.repeat(np.arange(12), 10)
    mu = 0.4 + 0.5 * I + rng.normal(0, 0.003, I.size)
    fit = rh.MuIFit(law="linear", n_boot=200, level=0.99).compute(I, mu, frames=frames)
    assert fit.result.ci_bootstrap is not None
    assert fit.ci["mu_min"][0] <= 0.4 <= fit.ci["mu_min"][1]
    assert fit.ci["b"][0] <= 0.5 <= fit.ci["b"][1]


@pytest.mark.parametrize("law, truth", [
    ("exponential", dict(phi_max=0.58, b=1.84, c=0.60)),
    ("hatano", dict(phi_max=0.60, a=0.35, delta=0.8)),
])
def test_phiifit_recovers_parameters(law, truth):
    rng = np.random.default_rng(3)
    I = np.logspace(-3, 0, 60)
    f = rh.phi_exponential if law == "exponential" else rh.phi_hatano
    phi = f(I, **truth) + rng.normal(0, 0.003, I.size)
    fit = rh.PhiIFit(law=law, n_boot=0, level=0.99).compute(I, phi)
    for k, v in truth.items():
        assert fit.ci[k][0] <= v <= fit.ci[k][1], (k, fit.ci[k])


def test_muifit_interval_coverage():
    # the 95 % intervals must cover the truth in roughly 95 % of replicas
    I = np.logspace(-3, 0.3, 40)
    hits = 0
    for seed in range(60):
        mu = rh.mu_jop(I) + np.random.default_rng(seed).normal(0, 0.01, I.size)
        fit = rh.MuIFit(n_boot=0).compute(I, mu)
        hits += fit.ci["mu_s"][0] <= rh.MU_S_GLASS <= fit.ci["mu_s"][1]
    assert 0.85 <= hits / 60 <= 1.0


def test_fit_bad_input():
    with pytest.raises(ValueError, match="I must be > 0"):
        rh.MuIFit().compute([0.0, 0.1, 0.2, 0.3, 0.4], [0.4] * 5)
    with pytest.raises(ValueError, match="I contains non-finite"):
        rh.MuIFit().compute([np.nan, 0.1, 0.2, 0.3, 0.4], [0.4] * 5)
    with pytest.raises(ValueError, match="too few points"):
        rh.MuIFit().compute([0.1, 0.2, 0.3], [0.4, 0.45, 0.5])
    with pytest.raises(ValueError, match="law must be"):
        rh.MuIFit(law="bogus")
    with pytest.raises(RuntimeError, match="compute"):
        rh.MuIFit().params
