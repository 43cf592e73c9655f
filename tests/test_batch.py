"""Parameter tables (yade-batch format) and the batch runner's input checks."""
import os

import pytest
from hypothesis import given, settings, strategies as st

from screenflow import batch
from screenlib import config


@pytest.fixture
def base(tmp_path):
    p = tmp_path / "base.toml"
    p.write_text(config.dump_toml(config.RunConfig()))
    return p


def write(tmp_path, text, name="t.table"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_parse_with_comments_blank_lines_and_repeat(tmp_path):
    p = write(tmp_path, "# sweep\ndescription frequency_hz amplitude_m\n\nf4 4 1e-3  # base\nf6 6 =\n")
    rows = batch.parse_table(p)
    assert rows == [(4, {"description": "f4", "frequency_hz": "4", "amplitude_m": "1e-3"}),
                    (5, {"description": "f6", "frequency_hz": "6", "amplitude_m": "1e-3"})]


def test_jobs_carry_overrides_into_config(tmp_path, base):
    p = write(tmp_path, "description vibration.frequency_hz amplitude_m !THREADS\nf8 8 2e-3 2\n")
    (job,) = batch.jobs_from_table(p, base=str(base))
    assert job.config.vibration.frequency_hz == 8.0 and job.config.vibration.amplitude_m == 2e-3
    assert job.threads == 2 and job.name == "f8" and job.config.name == "f8"


@pytest.mark.parametrize("text, message", [
    ("description frequency_hz\nf4 4 5\n", "t.table:2: 3 values for 2 columns"),
    ("description frequency_hz\nf4 -4\n", "vibration.frequency_hz = -4.0"),
    ("description bogus\nf4 4\n", "unknown key 'bogus'"),
    ("description frequency_hz\n../../etc 4\n", "not a safe folder name"),
    ("description frequency_hz\na/b 4\n", "not a safe folder name"),
    ("description frequency_hz\nf4 =\n", "no previous row"),
    ("description frequency_hz\n", "no rows"),
    ("# nothing\n\n", "is empty"),
    ("description frequency_hz !THREADS\nf4 4 zero\n", "!THREADS = 'zero'"),
    ("description frequency_hz frequency_hz\nf4 4 4\n", "appears twice"),
])
def test_bad_tables_name_the_problem(tmp_path, base, text, message):
    p = write(tmp_path, text)
    with pytest.raises(batch.TableError) as e:
        batch.jobs_from_table(p, base=str(base))
    assert message in str(e.value)


def test_values_are_never_evaluated(tmp_path, base):
    p = write(tmp_path, "description frequency_hz\nx __import__('os').system('touch_pwned')\n")
    with pytest.raises(batch.TableError):
        batch.jobs_from_table(p, base=str(base))
    assert not os.path.exists("touch_pwned")


def test_job_dir_cannot_escape(tmp_path):
    with pytest.raises(batch.TableError):
        batch.safe_job_dir(tmp_path, "../x")
    assert batch.safe_job_dir(tmp_path, "ok").startswith(os.path.realpath(tmp_path))


def test_dry_run_validates_every_row(tmp_path, base):
    p = write(tmp_path, "description frequency_hz\nf4 4\nf6 6\n")
    res = batch.run_batch(p, tmp_path / "out", base=str(base), dry_run=True, log=lambda *a: None)
    assert sorted(res) == ["f4", "f6"] and all(v[0] == "would run" for v in res.values())


def test_shipped_sweep_tables_parse(project_root):
    d = os.path.join(project_root, "yade_scripts", "sweeps")
    for fn in sorted(os.listdir(d)):
        if fn.endswith(".table"):
            rows = batch.parse_table(os.path.join(d, fn))
            assert len(rows) >= 4


@settings(max_examples=200, deadline=None)
@given(st.text(alphabet=st.characters(codec="utf-8", exclude_categories=("Cs",)), max_size=300))
def test_fuzz_parse_table_only_raises_table_error(tmp_path_factory, text):
    p = tmp_path_factory.mktemp("fz") / "t.table"
    p.write_text(text, encoding="utf-8")
    try:
        rows = batch.parse_table(p)
    except batch.TableError:
        return
    assert all(isinstance(r, dict) for _, r in rows)


@pytest.mark.yade
def test_real_batch_failed_job_does_not_stop_the_other_and_rerun_skips(tmp_path, project_root):
    """Two real YADE jobs: one finishes, one is stopped by the run guard (forced unstable dt).
    The batch reports both; a rerun skips the finished one and retries the failed one."""
    from screenlib import schema
    base = os.path.join(project_root, "examples", "small_strip.toml")
    t = write(tmp_path, "description duration_s initial_particles dt_s force_dt rate_per_s\n"
                        "good 0.04 60 0 false 7000\n"
                        "bad 0.2 150 4e-5 true 0\n")
    out = tmp_path / "out"
    res = batch.run_batch(t, out, base=base, jobs=2, timeout=240, log=lambda *a: None)
    assert res["good"][0] == "ok" and res["good"][1] == 0
    assert res["bad"][0] == "FAILED" and res["bad"][1] == 3      # exit 3: the run guard
    assert schema.validate(out / "good" / "small_strip.h5")["status"] == "finished"
    assert "run guard" in (out / "bad" / "log.txt").read_text()
    res2 = batch.run_batch(t, out, base=base, jobs=2, timeout=240, log=lambda *a: None)
    assert res2["good"][0].startswith("skipped") and res2["bad"][0] == "FAILED"


def test_yade_batch_job_script_runs_its_row(tmp_path, base, monkeypatch):
    # yade_scripts/batch_job.py (run by yade-batch inside YADE) reads its row through
    # screenlib.batch_table and hands run_screen.main the row's settings; a missing row: exit 2
    here = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "yade_scripts")
    monkeypatch.syspath_prepend(here)
    import batch_job
    import run_screen
    seen = []
    monkeypatch.setattr(run_screen, "main", lambda args: seen.append(args) or 0)
    t = write(tmp_path, "description frequency_hz !THREADS\nf4 4 1\nf6 6 2\n")
    monkeypatch.setenv("SCREENFLOW_BASE", str(base))
    monkeypatch.setenv("SCREENFLOW_OUT", str(tmp_path / "out"))
    monkeypatch.setenv("YADE_BATCH", "%s:3" % t)
    assert batch_job.main() == 0
    assert seen == [[str(base), "--out", str(tmp_path / "out" / "f6"), "--set", "name=f6",
                     "--threads", "2", "--set", "frequency_hz=6"]]
    monkeypatch.setenv("YADE_BATCH", "%s:9" % t)
    assert batch_job.main() == 2
