"""benchmarks/base_causes.py: the single-run-against-replicas test (the statistics, on numbers
whose answer is known)."""
import math

from conftest import load_benchmark

B = load_benchmark("base_causes")


def test_a_run_at_the_replicas_mean_is_not_flagged():
    z, flag = B.prediction_flag(1.0, [0.9, 1.0, 1.1])
    assert z == 0.0 and not flag


def test_the_prediction_bound_is_students_t_widened_for_n_replicas():
    # one new run against n replicas: t_{n-1, 0.975} sqrt(1 + 1/n), the tabulated quantiles
    # t_{2, 0.975} = 4.3027 and t_{9, 0.975} = 2.2622
    assert math.isclose(B.prediction_bound(3), 4.3027 * math.sqrt(4 / 3), rel_tol=1e-4)     # 4.968
    assert math.isclose(B.prediction_bound(10), 2.2622 * math.sqrt(1.1), rel_tol=1e-4)      # 2.373
    g = [0.9, 1.0, 1.1]                        # mean 1, s = 0.1, bound 0.4968
    assert not B.prediction_flag(1.0 + 0.4968 - 1e-3, g)[1]
    z, flag = B.prediction_flag(1.0 + 0.4968 + 1e-3, g)
    assert flag and math.isclose(z, 4.978, rel_tol=1e-3)
    assert B.prediction_flag(1.5, [1.0, 1.0, 1.0]) == (math.inf, True)       # replicas that agree exactly
    assert B.prediction_flag(1.0, [1.0, 1.0, 1.0]) == (0.0, False)


def test_too_few_or_missing_values_give_no_verdict():
    assert math.isnan(B.prediction_flag(1.0, [1.0])[0])
    assert math.isnan(B.prediction_flag(None, [1.0, 2.0])[0])
    assert math.isnan(B.prediction_flag(1.0, [None, 2.0, float("nan")])[0])
