"""Tests for postproc.fitting (the shared curve_fit wrapper)."""
import numpy as np
import pytest

from postproc.fitting import check_finite, check_positive, fit_curve


def line(x, a, b):
    return a * x + b


def test_linear_fit_matches_ordinary_least_squares_formulas():
    rng = np.random.default_rng(1)
    x = np.linspace(0, 1, 40)
    y = 2.0 * x + 1.0 + rng.normal(0, 0.1, x.size)
    r = fit_curve(line, x, y, (1.0, 0.0), ("a", "b"))
    # closed-form OLS: slope = Sxy/Sxx, stderr^2 = s^2 / Sxx
    xm, ym = x.mean(), y.mean()
    sxx = np.sum((x - xm) ** 2)
    slope = np.sum((x - xm) * (y - ym)) / sxx
    resid = y - (slope * x + (ym - slope * xm))
    s2 = np.sum(resid ** 2) / (x.size - 2)
    assert r.params["a"] == pytest.approx(slope, rel=1e-6)
    assert r.stderr["a"] == pytest.approx(np.sqrt(s2 / sxx), rel=1e-4)
    assert r.contains("a", 2.0) and r.contains("b", 1.0)
    assert 0.95 < r.r2 <= 1.0


def test_exact_data_gives_r2_one():
    x = np.linspace(1, 5, 10)
    r = fit_curve(line, x, 3 * x - 2, (1.0, 1.0), ("a", "b"))
    assert r.r2 == pytest.approx(1.0)
    assert r.params["a"] == pytest.approx(3.0)


def test_bootstrap_over_frames_covers_truth():
    rng = np.random.default_rng(7)
    frames = np.repeat(np.arange(12), 8)
    x = np.tile(np.linspace(0, 1, 8), 12)
    offset = rng.normal(0, 0.05, 12)[frames]      # frame-correlated error
    y = 0.5 * x + 0.2 + offset + rng.normal(0, 0.02, x.size)
    r = fit_curve(line, x, y, (1, 0), ("a", "b"), frames=frames, n_boot=200, rng=3)
    assert r.ci_bootstrap is not None and r.n_boot >= 150
    lo, hi = r.ci["b"]
    assert lo <= 0.2 <= hi
    # frame-correlated noise: the bootstrap interval of the intercept must be
    # wider than the naive t-interval that treats points as independent
    assert hi - lo > r.ci_t["b"][1] - r.ci_t["b"][0]


def test_bounds_are_respected():
    x = np.linspace(0, 1, 20)
    r = fit_curve(line, x, -x, (0.5, 0.0), ("a", "b"), bounds=([0, -1], [1, 1]))
    assert r.params["a"] >= 0


def test_too_few_points():
    with pytest.raises(ValueError, match="too few points"):
        fit_curve(line, [0.0, 1.0], [1.0, 2.0], (1, 0), ("a", "b"))


def test_nan_rejected_with_name():
    with pytest.raises(ValueError, match="y contains non-finite"):
        fit_curve(line, [0, 1, 2, 3], [0, np.nan, 2, 3], (1, 0), ("a", "b"))
    with pytest.raises(ValueError, match="speed"):
        check_finite("speed", [1.0, np.inf])


def test_check_positive_reports_value():
    with pytest.raises(ValueError, match=r"pressure = -3"):
        check_positive("pressure", [1.0, -3.0])


def test_length_mismatch():
    with pytest.raises(ValueError, match="same length"):
        fit_curve(line, [0, 1, 2, 3], [0, 1, 2], (1, 0), ("a", "b"))
