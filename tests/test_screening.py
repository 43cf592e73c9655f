"""Tests for postproc.screening: passage log reductions and sec. 2.4 models."""
import numpy as np
import pytest

from postproc import screening as sc

TH = np.radians(25)
# screen frame: down-slope axis tilted 25 deg below the global x axis
AXES = np.array([[np.cos(TH), 0.0, -np.sin(TH)], [0.0, 1.0, 0.0], [np.sin(TH), 0.0, np.cos(TH)]])
ORIGIN = np.array([0.1, 0.0, 0.5])


def _log(along, species, kind, radius=None, t=None):
    along = np.asarray(along, float)
    n = along.size
    pos = ORIGIN + along[:, None] * AXES[0] + 0.01 * AXES[1]
    radius = np.where(np.asarray(species) == 0, 1.5e-3, 2.5e-3) if radius is None else radius
    return dict(time=np.arange(n, dtype=float) if t is None else t, id=np.arange(n),
                species=np.asarray(species), radius=radius, pos=pos, kind=np.asarray(kind))


def test_along_screen_position_in_tilted_frame():
    log = _log([0.0, 0.1, 0.3], [0, 0, 0], [0, 0, 0])
    np.testing.assert_allclose(sc.along_screen_position(log["pos"], ORIGIN, AXES), [0, 0.1, 0.3],
                               atol=1e-12)
    with pytest.raises(ValueError, match="unit vector"):
        sc.along_screen_position(log["pos"], ORIGIN, 2 * AXES)


def test_undersize_passed_vs_length_hand_count():
    # 3 small through at 0.05, 0.10, 0.30; 1 small over the end; 1 large through
    log = _log([0.05, 0.10, 0.30, 0.45, 0.2], [0, 0, 0, 0, 1], [0, 0, 0, 1, 0])
    L, f = sc.undersize_passed_vs_length(log, {0: 10, 1: 10}, ORIGIN, AXES, lengths=[0.0, 0.1, 0.2, 0.5])
    np.testing.assert_allclose(f, [0.0, 0.2, 0.2, 0.3])
    t, ft = sc.undersize_passed_vs_time(log, [10, 10], times=[0.5, 1.0, 5.0])
    np.testing.assert_allclose(ft, [0.1, 0.2, 0.3])


def test_screening_summary_newton_efficiency():
    log = _log([0.05, 0.10, 0.30, 0.45, 0.2], [0, 0, 0, 0, 1], [0, 0, 0, 1, 0])
    s = sc.screening_summary(log, {0: 4, 1: 5})
    assert s.undersize_recovery == pytest.approx(0.75)
    assert s.oversize_misplacement == pytest.approx(0.2)
    assert s.newton_efficiency == pytest.approx(0.55)


def test_screening_summary_counts_passages_up_to_the_time_fed_was_counted():
    # ten fines through at t = 0..9 s, one large at t = 9 s; by t = 4 s, 8 fines and 5 large fed:
    # a window ending at 4 s passed 5 of its 8 fines (the later passages belong to later feed)
    log = _log([0.1] * 11, [0] * 10 + [1], [0] * 11, t=np.r_[np.arange(10.0), 9.0])
    s = sc.screening_summary(log, {0: 8, 1: 5}, until=4.0)
    assert s.undersize_recovery == pytest.approx(5 / 8) and s.oversize_misplacement == 0.0
    assert sc.screening_summary(log, {0: 20, 1: 5}).undersize_recovery == pytest.approx(0.5)   # the whole log


def test_partition_curve_by_class_and_bins():
    log = _log([0.1] * 6, [0, 0, 0, 1, 1, 1], [0, 0, 1, 1, 1, 0])
    size, frac, n = sc.partition_curve(log)
    np.testing.assert_allclose(size, [3e-3, 5e-3])
    np.testing.assert_allclose(frac, [2 / 3, 1 / 3])
    size, frac, n = sc.partition_curve(log, edges=[0, 4e-3, 6e-3])
    np.testing.assert_allclose(n, [3, 3])


def test_log_validation():
    log = _log([0.1, 0.2], [0, 1], [0, 0])
    log["pos"] = log["pos"].copy()
    log["pos"][1, 2] = np.nan
    with pytest.raises(ValueError, match="pos contains non-finite"):
        sc.PassageLog.from_mapping(log)
    bad = _log([0.1, 0.2], [0, 2], [0, 0])
    with pytest.raises(ValueError, match="species must be 0 or 1"):
        sc.PassageLog.from_mapping(bad)
    short = _log([0.1, 0.2], [0, 1], [0, 0])
    short["kind"] = np.array([0])
    with pytest.raises(ValueError, match="kind must have shape"):
        sc.PassageLog.from_mapping(short)
    with pytest.raises(ValueError, match="fed"):
        sc.undersize_passed_vs_time(_log([0.1], [0], [0]), {1: 3})


def test_gaudin_hand_values():
    # x = 3 mm, aperture 3.5 mm, wire 1 mm: ((0.5)/(4.5))^2 = 0.0123457
    P = sc.gaudin_passage_probability(3e-3, 3.5e-3, 1e-3)
    assert P == pytest.approx(1 / 81)
    assert sc.gaudin_retention(3e-3, 3.5e-3, 1e-3, 20) == pytest.approx((1 - 1 / 81) ** 20)
    assert sc.gaudin_passage_probability(5e-3, 3.5e-3, 1e-3) == 0.0


def test_miwa_whiten_batterham_ferrara_values():
    a = 3.5e-3
    assert sc.miwa_retention(a, a, 50.0, 0.45) == pytest.approx(1.0)
    # x = a/2: exp(-n_L L / 4)
    assert sc.miwa_retention(a / 2, a, 40.0, 0.5) == pytest.approx(np.exp(-5.0))
    # Whiten consistent is the Poisson limit of Gaudin: exp(-n P) ~ (1 - P)^n for small P
    x = np.linspace(2e-3, 3.4e-3, 5)
    np.testing.assert_allclose(sc.whiten_retention(x, a, 1e-3, 30.0),
                               np.exp(-30 * sc.gaudin_passage_probability(x, a, 1e-3)))
    # printed eq. 2.4 is not a probability
    assert np.all(sc.whiten_retention(x, a, 1e-3, 30.0, variant="printed") > 1.0)
    assert sc.batterham_retention(3.2e-3, 3.2e-3, 1e-9) == pytest.approx(0.5)
    assert sc.batterham_retention(6e-3, 3.2e-3, 1e-9) == pytest.approx(1.0, abs=1e-6)
    assert sc.ferrara_first_order_retention(0.3, 4.0) == pytest.approx(np.exp(-1.2))
    # constant feed rate: zero-order reduces to exp(-k L / F)
    L = np.linspace(0, 0.45, 10)
    np.testing.assert_allclose(sc.ferrara_crowded_retention(L, 2.0, 0.5), np.exp(-2.0 * L / 0.5))
    # vectorised
    assert sc.batterham_retention(np.ones((2, 3)) * 3e-3, 3.2e-3, 1e-9).shape == (2, 3)


def test_first_order_fit_from_simulated_passage_log():
    # exponential passage positions: retained fraction exp(-s L) with s = 6 /m
    rng = np.random.default_rng(12)
    s_true, n_fed = 6.0, 4000
    along = rng.exponential(1 / s_true, n_fed)
    through = along < 0.45
    log = _log(np.where(through, along, 0.45), np.zeros(n_fed, int), np.where(through, 0, 1))
    L, passed = sc.undersize_passed_vs_length(log, {0: n_fed}, ORIGIN, AXES,
                                              lengths=np.linspace(0.02, 0.44, 22))
    mle = sc.first_order_rate_from_log(log, {0: n_fed}, ORIGIN, AXES, 0.45)
    assert mle.ci[0] <= s_true <= mle.ci[1]
    assert mle.stderr == pytest.approx(mle.s / np.sqrt(mle.n_passed))
    # least squares on the cumulative curve agrees with the MLE (its own
    # interval is too narrow: cumulative points are correlated)
    fit = sc.ScreeningFit("ferrara_first_order").compute(L, 1 - passed)
    assert fit.params["s"] == pytest.approx(mle.s, rel=0.05)
    assert fit.params["s"] == pytest.approx(s_true, rel=0.05)
    # Miwa with known size and aperture: n_L = s / ((a - x)/a)^2
    a, x = 3.5e-3, 1.5e-3
    m = sc.ScreeningFit("miwa", size=x, aperture=a).compute(L, 1 - passed)
    assert m.params["n_per_length"] == pytest.approx(fit.params["s"] / ((a - x) / a) ** 2, rel=1e-4)


def test_size_model_fits_recover_parameters():
    rng = np.random.default_rng(4)
    x = np.linspace(1e-3, 5e-3, 30)
    x50, k = 3.0e-3, 4e-9
    r = np.clip(sc.batterham_retention(x, x50, k) + rng.normal(0, 0.01, x.size), 0, 1)
    fit = sc.ScreeningFit("batterham", level=0.99).compute(x, r)
    assert fit.ci["x50"][0] <= x50 <= fit.ci["x50"][1]
    assert fit.ci["k"][0] <= k <= fit.ci["k"][1]
    a, w = 3.5e-3, 1e-3
    xs = np.linspace(1e-3, 3.4e-3, 25)
    rg = np.clip(sc.gaudin_retention(xs, a, w, 15.0) + rng.normal(0, 0.005, xs.size), 0, 1)
    g = sc.ScreeningFit("gaudin", aperture=a, wire=w, level=0.99).compute(xs, rg)
    assert g.ci["n"][0] <= 15.0 <= g.ci["n"][1]


def test_screening_fit_bad_input():
    with pytest.raises(ValueError, match="needs"):
        sc.ScreeningFit("miwa", size=1e-3)
    with pytest.raises(ValueError, match="retained must be in"):
        sc.ScreeningFit("ferrara_first_order").compute([0.1, 0.2, 0.3], [0.5, 1.5, 0.2])
    with pytest.raises(ValueError, match="too few points"):
        sc.ScreeningFit("batterham").compute([1e-3, 2e-3], [0.1, 0.5])


def test_first_order_rate_bad_input():
    log = _log([0.1], [1], [0])
    with pytest.raises(ValueError, match="no particles"):
        sc.first_order_rate_from_log(log, {0: 5}, ORIGIN, AXES, 0.45)
    with pytest.raises(ValueError, match="screen_length"):
        sc.first_order_rate_from_log(_log([0.1], [0], [0]), {0: 5}, ORIGIN, AXES, -1.0)
