"""benchmarks/case_seeds.py: a case against the base case's seeds, on summaries whose expected
flags follow from the prediction bound of three replicas (t_{2, 0.975} sqrt(4/3) = 4.968 s)."""
import json
import math

from conftest import load_benchmark

C = load_benchmark("case_seeds")


def _summary(path, runs):
    """A study summary.json with one steady centre profile per run and position."""
    prof = []
    for name, by_x in runs.items():
        for x, (h, v, qs) in by_x.items():
            prof.append({"run": name, "kind": "centre", "when": "steady", "x_m": x, "h_m": h,
                         "mean_velocity_m_s": v, "mu_median": 0.5, "phi_max_measured": 0.55,
                         "thickness_by_I_m": {"quasi-static": qs}})
        prof.append({"run": name, "kind": "wall", "when": "steady", "x_m": 0.025, "h_m": 9.0})   # not a centre
    path.write_text(json.dumps({"profiles": prof}))
    return str(path)


def test_cases_are_flagged_beyond_the_bound_of_three_seeds(tmp_path):
    # seeds: h 0.030, 0.031, 0.032 at x = 25 mm (s = 1 mm); <V> agrees exactly (no scatter)
    seeds = {"s%d" % k: {0.025: (0.030 + 0.001 * k, 0.1, 0.004)} for k in range(3)}
    cases = {"inside": {0.025: (0.031 + 0.00496, 0.1, 0.004)},          # 4.96 s: inside
             "beyond": {0.025: (0.031 + 0.00498, 0.1, 0.004)},          # 4.98 s: beyond
             "faster": {0.025: (0.031, 0.11, 0.004)}}                     # differs where the seeds agree
    base, _ = C.profiles(_summary(tmp_path / "b.json", seeds))
    got, _ = C.profiles(_summary(tmp_path / "c.json", cases))
    assert set(base) == {"s0", "s1", "s2"} and list(base["s0"]) == ["25"]  # the wall profile is left out
    xs, rows = C.compare(base, got)
    cell = {r["case"]: r["cells"] for r in rows}
    assert not cell["inside"]["h_m"]["flag"] and math.isclose(cell["inside"]["h_m"]["z"], 4.96, rel_tol=1e-6)
    assert cell["beyond"]["h_m"]["flag"]
    assert cell["faster"]["mean_velocity_m_s"]["flag"] and cell["faster"]["mean_velocity_m_s"]["z"] is None
    assert not cell["faster"]["h_m"]["flag"] and not cell["inside"]["qs_m"]["flag"]
    text, n_flag, n_test = C.page(type("A", (), {"base": "b.json", "cases": "c.json", "exclude": []}),
                                  base, xs, rows, C.seed_rows(base, xs))
    assert n_flag == 2 and "4.97 s" in text and "| beyond | 1 / " in text


def test_the_command_needs_two_seeds(tmp_path, capsys):
    import pytest
    one = _summary(tmp_path / "one.json", {"s0": {0.025: (0.03, 0.1, 0.0)}})
    with pytest.raises(SystemExit, match="at least two"):
        C.main(["--base", one, "--cases", one, "--out", str(tmp_path / "o.md")])
