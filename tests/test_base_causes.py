"""benchmarks/base_causes.py: the single-run-against-replicas test (the statistics, on numbers
whose answer is known)."""
import math

from conftest import load_benchmark

B = load_benchmark("base_causes")


def test_a_run_at_the_replicas_mean_is_not_flagged():
    z, flag = B.prediction_flag(1.0, [0.9, 1.0, 1.1])
    assert z == 0.0 and not flag


def test_the_prediction_bound_is_two_sigma_widened_for_n_replicas():
    g = [0.9, 1.0, 1.1]                        # mean 1, s = 0.1, bound 2 sqrt(1 + 1/3) = 2.309
    assert not B.prediction_flag(1.0 + 0.2309 - 1e-3, g)[1]
    z, flag = B.prediction_flag(1.0 + 0.2309 + 1e-3, g)
    assert flag and math.isclose(z, 2.319, rel_tol=1e-3)


def test_too_few_or_missing_values_give_no_verdict():
    assert math.isnan(B.prediction_flag(1.0, [1.0])[0])
    assert math.isnan(B.prediction_flag(None, [1.0, 2.0])[0])
    assert math.isnan(B.prediction_flag(1.0, [None, 2.0, float("nan")])[0])
