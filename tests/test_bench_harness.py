"""benchmarks/_harness.py and benchmarks/micro.py: the page sections, rel_l2's NaN rule, the
RESULT protocol, and the micro-benchmark running end to end (its ratios are printed, never
asserted: timings on a shared machine are not pass/fail material)."""
import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "benchmarks"))   # benchmarks/ is a folder of scripts, not a package
import _harness as H  # noqa: E402

from screenlib import result  # noqa: E402


def test_write_page_replaces_its_section_and_keeps_the_notes(tmp_path):
    doc = tmp_path / "page.md"
    doc.write_text("# Page\n\nintro by hand\n")
    H.write_page(str(doc), "table", "| a |\n|---|\n| 1 |")
    H.write_page(str(doc), "other", "x = 2")
    text = doc.read_text()
    assert text.startswith("# Page\n\nintro by hand\n") and "| 1 |" in text and "x = 2" in text
    H.write_page(str(doc), "table", "| a |\n|---|\n| 3 |")
    text2 = doc.read_text()
    assert "| 1 |" not in text2 and "| 3 |" in text2 and "x = 2" in text2 and "intro by hand" in text2
    assert H.replace_section(text2, "other", "x = 2") == text2          # idempotent


def test_rel_l2_leaves_nans_out_and_is_nan_without_a_reference():
    assert H.rel_l2([1.0, 2.0, np.nan], [1.0, 1.0, 1.0]) == pytest.approx(math.sqrt(1 / 2))
    assert H.rel_l2([1.0, 5.0], [1.0, 1.0], mask=[True, False]) == 0.0
    assert math.isnan(H.rel_l2([1.0], [0.0])) and math.isnan(H.rel_l2([np.nan], [1.0]))


def test_result_protocol_takes_the_last_line_and_says_when_there_is_none(capsys):
    result.emit({"a": 1})
    result.emit([2, 3])
    out = "log line\n" + capsys.readouterr().out + "RESULTS are not this\n"
    assert result.parse(out) == [2, 3]
    with pytest.raises(ValueError, match="no 'RESULT' line"):
        result.parse("only a log\n")


def test_micro_benchmark_runs_and_writes_a_baseline(tmp_path):
    base = tmp_path / "base.json"
    cmd = [sys.executable, os.path.join(ROOT, "benchmarks", "micro.py"), "--repeats", "1", "--baseline", str(base)]
    env = dict(os.environ, PYTHONPATH=ROOT)
    r = subprocess.run(cmd + ["--save"], capture_output=True, text=True, timeout=300, env=env)
    assert r.returncode == 0, r.stderr[-2000:]
    cases = json.load(open(base))["cases"]
    assert set(cases) == {"gauss_sum_1d", "grid_sum", "grid_taps", "pair_sum", "profile"} and all(v > 0 for v in cases.values())
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=env)
    assert r.returncode == 0 and "ratio" in r.stdout
    # the stored baseline names the cases micro.py runs
    assert set(json.load(open(os.path.join(ROOT, "docs", "micro-baseline.json")))["cases"]) == set(cases)


def test_performance_page_is_generated_from_the_json():
    """docs/performance.md's generated sections are what the benchmark JSON in docs/ give."""
    r = subprocess.run([sys.executable, os.path.join(ROOT, "benchmarks", "performance_page.py"), "--check"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr + " (run benchmarks/performance_page.py)"
