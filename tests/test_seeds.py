"""postproc.seeds (the seed-group statistics and the two-sample test of benchmarks/engine_parity.py
compare and benchmarks/stiffness.py) on synthetic numbers whose answer is known, and the pure
helpers of benchmarks/stiffness.py."""
import math

import numpy as np
import pytest
from scipy import stats as sps

from postproc import seeds
from conftest import load_benchmark  # noqa: E402


def test_group_stats_by_hand_and_with_a_missing_value():
    g = seeds.group_stats([[1.0, 2.0], [3.0, 4.0], [5.0, np.nan]])
    assert np.allclose(g.mean, [3.0, 3.0])
    assert np.allclose(g.sd, [2.0, math.sqrt(2.0)])          # ddof 1: (4 + 0 + 4) / 2, (1 + 1) / 1
    assert list(g.n) == [3, 2] and g.n_runs == 3
    one = seeds.group_stats([[7.0, 8.0]])
    assert np.allclose(one.mean, [7.0, 8.0]) and np.all(np.isnan(one.sd))
    with pytest.raises(ValueError, match="no run"):
        seeds.group_stats([])


def _draw(rng, n, mean, sd, trials, width=1):
    return rng.normal(mean, sd, size=(trials, n, width))


@pytest.mark.parametrize("n, expected", [
    (3, 2 * sps.t.sf(2.0, 4)),      # equal n and scatter: the statistic is Student's t, 2n - 2 = 4 dof
    (50, 2 * sps.t.sf(2.0, 98)),    # many seeds: the ~95 % bound (4.8 % false alarms)
])
def test_the_false_alarm_rate_of_two_groups_with_the_same_mean(n, expected):
    rng = np.random.default_rng(3)
    trials = 6000
    a, b = _draw(rng, n, 1.0, 0.2, trials), _draw(rng, n, 1.0, 0.2, trials)
    flagged = np.array([seeds.two_sample(seeds.group_stats(a[k]), seeds.group_stats(b[k])).flagged[0]
                        for k in range(trials)])
    se = math.sqrt(expected * (1 - expected) / trials)
    assert abs(flagged.mean() - expected) < 4 * se


def test_groups_drawn_with_different_means_are_flagged_and_the_difference_is_theirs():
    rng = np.random.default_rng(5)
    n, sd, delta = 40, 0.1, 0.2           # the difference is 0.2 / (0.1 sqrt(2 / 40)) = 8.9 standard errors
    a = rng.normal(0.5 + delta, sd, size=(n, 30))
    b = rng.normal(0.5, sd, size=(n, 30))
    d = seeds.two_sample(seeds.group_stats(a), seeds.group_stats(b))
    assert d.n_flagged == 30 and d.n_tested == 30 and not d.assumed.any()
    assert np.allclose(d.diff, delta, atol=5 * sd * math.sqrt(2 / n))
    assert np.allclose(d.bound, 2 * sd * math.sqrt(2 / n), rtol=0.35)
    assert np.all(d.ratio > 1)


def test_a_single_run_takes_the_other_groups_scatter_and_none_means_no_test():
    ref = seeds.group_stats([[1.0], [2.0], [3.0]])          # mean 2, s = 1, n = 3
    one = seeds.group_stats([[5.0]])
    d = seeds.two_sample(one, ref)
    assert d.diff[0] == pytest.approx(3.0)
    assert d.bound[0] == pytest.approx(2 * math.sqrt(1.0 + 1.0 / 3.0))
    assert d.flagged[0] and d.assumed[0] and d.tested[0]
    near = seeds.two_sample(seeds.group_stats([[3.0]]), ref)   # 1 < 2.31: within
    assert not near.flagged[0] and near.assumed[0]
    none = seeds.two_sample(one, seeds.group_stats([[2.0]]))
    assert not none.tested[0] and not none.flagged[0] and math.isnan(none.bound[0])


def test_largest_picks_the_worst_tested_window_inside_the_mask():
    a = seeds.group_stats([[0.0, 0.0, 0.0], [2.0, 2.0, 2.0]])     # s = sqrt(2)
    b = seeds.group_stats([[1.0, 5.0, 9.0], [3.0, 7.0, 11.0]])
    d = seeds.two_sample(a, b)                                     # diffs -1, -5, -9; bound 2 sqrt(2)
    i, diff, bound = seeds.largest(d)
    assert i == 2 and diff == pytest.approx(-9.0) and bound == pytest.approx(2 * math.sqrt(2.0))
    i, diff, _ = seeds.largest(d, mask=[True, True, False])
    assert i == 1 and diff == pytest.approx(-5.0)
    assert seeds.largest(d, mask=[False] * 3)[0] is None


def test_intervals_overlap():
    assert seeds.intervals_overlap((0.0, 1.0), (0.5, 2.0)) is True
    assert seeds.intervals_overlap((0.0, 1.0), (1.0, 2.0)) is True         # a shared end point
    assert seeds.intervals_overlap((0.0, 1.0), (1.5, 2.0)) is False
    assert seeds.intervals_overlap(None, (0.0, 1.0)) is None
    assert seeds.intervals_overlap((0.0, None), (0.0, 1.0)) is None
    assert seeds.intervals_overlap((0.0, float("nan")), (0.0, 1.0)) is None


# ------------------------------------------------------------------ benchmarks/stiffness.py
def _stiffness():
    return load_benchmark("stiffness")


def test_stiffness_windows_and_one_line_errors():
    st = _stiffness()
    assert st.parse_windows("1.5:3, 5:10:2") == [(1.5, 3.0, 1), (5.0, 10.0, 2)]
    for bad in ("1.5-3", "3:1.5", "a:b", "", "1:2:0", "1:2:3:4"):
        with pytest.raises(SystemExit, match="stiffness: error: --windows"):
            st.parse_windows(bad)
    run = {"t_last": 3.0, "frame_dt": 0.01}
    assert st.reaches(run, (1.5, 3.0)) and st.reaches(run, (1.5, 3.004)) and not st.reaches(run, (5.0, 10.0))


def test_stiffness_prints_no_undetermined_number():
    st = _stiffness()
    det = {"value": 0.38, "fit_value": 0.38, "ci": [0.35, 0.41], "status": "determined"}
    bound = {"value": None, "fit_value": 1.2345, "ci": [1.0, 1.5], "status": "at a bound"}
    assert st.est_text(det) == "0.38 [0.35, 0.41]"
    assert "1.23" not in st.est_text(bound) and st.est_text(bound) == "at a bound"
    assert st.est_text({"error": "RuntimeError: no fit"}) == "no fit"


def _synthetic_group(root, label, G, dt, u0, seeds_, n=(45, 10, 6)):
    """Runs of one stiffness group: the same lattice bed, u_x = u0(seed) + shear z, dt, G."""
    from postproc.testing import A, RHO, make_run
    L, W = n[0] * A, n[1] * A
    for s in seeds_:
        cfg = {"name": "synth", "engine": "yade", "vibration": {"frequency_hz": 4.0, "amplitude_m": 1e-3},
               "material": {"particle_density_kg_m3": RHO, "particle_shear_modulus_pa": G},
               "feed": {"seed": s}, "time": {"dt_safety": 0.7, "duration_s": 1.8},
               "guard": {"check_every_steps": 2000, "speed_check_steps": 50},
               "scene": {"kind": "full", "strip_length_m": 0.0, "strip_width_m": W},
               "screen": {"length_m": L, "width_m": W, "side_walls": True}}
        d = root / label / "yade" / ("strip7k_s%d" % s)
        d.mkdir(parents=True)
        make_run(d / "run.h5", kind="full", bed=n, config=cfg, dt=dt, u0=u0(s), shear=5.0, split="alternate",
                 slow_wall=None)


def test_stiffness_end_to_end_on_synthetic_groups(tmp_path, monkeypatch):
    """Two groups of two seeds: the same bed (h equal everywhere: nothing flagged), the softened
    one 0.2 m/s faster than a 0.01 m/s seed scatter (<V> and u_x flagged wherever tested), its
    dt sqrt(10) times larger (the step speed-up, exact); a window after the runs' end skipped."""
    import json
    st = _stiffness()
    monkeypatch.setattr(st.ep, "XS", (0.015, 0.045, 0.075))     # positions on the 90 mm deck
    monkeypatch.setattr(st.ep, "DX", 0.03)
    _synthetic_group(tmp_path, "G", 2.3e7, 1e-6, lambda s: 0.1 + 0.01 * s, (1, 2))
    _synthetic_group(tmp_path, "G10", 2.3e6, 1e-6 * math.sqrt(10), lambda s: 0.3 + 0.01 * s, (1, 2))
    page = tmp_path / "stiffness.md"
    assert st.main(["--root", str(tmp_path), "--windows", "1.5:1.8,2:3", "--add", "G=" + str(tmp_path / "none.h5"),
                    "--page", str(page)]) == 0
    res = json.load(open(tmp_path / "stiffness.json"))
    e = res["engines"]["yade"]
    assert e["speed"]["G10"]["speedup_steps"] == pytest.approx(math.sqrt(10), rel=1e-6)
    w = e["windows"]["1.5:1.8"]
    c = w["vs_reference"]["G10"]
    assert c["h_over_d"]["flagged"] == 0 and c["h_over_d"]["tested"] == 3
    assert c["V"]["flagged"] == c["V"]["tested"] == 3
    assert c["V"]["diff"] == pytest.approx(0.2, abs=1e-6)
    assert c["u_x@%.4f" % st.ep.XS[0]]["diff"] == pytest.approx(0.2, abs=1e-3)
    assert all(c["u_x@%.4f" % x]["flagged"] == c["u_x@%.4f" % x]["tested"] > 0 for x in st.ep.XS)
    assert [g for g in w["groups"]] == ["G", "G10"] and w["groups"]["G"]["seeds"] == [1, 2]
    assert e["windows"]["2:3"]["skipped"] and "Not reached by" in page.read_text()
    text = page.read_text()
    assert "## Current answer" in text and "### YADE, t = 1.5-1.8 s" in text and str(tmp_path) not in text
    assert "| YADE | 1.5-1.8 | G10 | 2 (2) | 3.16x | - | 0 / 3 | 3 / 3 |" in text       # the summary line
    assert "| G10 | 2.3e+06 | 3.16e-06 | 1,2 | 1.80, 1.80 | 1, 1 | 569210, 569210 |" in text     # 1.8 s / dt
    # a second call keeps the hand-written answer
    page.write_text(text.replace("(By hand, from the tables below.)", "G / 10 is fine."))
    st.main(["--root", str(tmp_path), "--windows", "1.5:1.8", "--add", "G=" + str(tmp_path / "none.h5"),
             "--page", str(page)])
    assert "G / 10 is fine." in page.read_text()
