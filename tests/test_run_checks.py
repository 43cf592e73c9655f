"""Issue 14, the run side: the configuration resolved once (CLI flags never override the file
silently), a finished file cut short still opens, failed runs do not validate as ok, refused
runs leave nothing behind, post commands check their output before computing."""
import glob
import json
import os
import warnings

import numpy as np
import pytest

from screenflow import cli, launcher
from screenlib import config, schema
from postproc import io as pio

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SMALL = os.path.join(ROOT, "examples", "small_strip.toml")




def one_line_error(r, *words, code=2):
    err = r.stderr + r.stdout
    assert r.returncode == code, (r.returncode, err[-2000:])
    assert "Traceback" not in err and "Errno" not in err, err[-2000:]
    for w in words:
        assert w in err, (w, err[-2000:])


# ---------------------------------------------------------------- bug 2: flags vs the file
def _capture_child(monkeypatch):
    seen = {}

    def fake(script, args, threads=1, stream=True, timeout=None, extra_env=None, cwd=None, **kw):
        seen["threads"], seen["args"] = threads, list(args)
        with open(args[0]) as fh:          # the resolved configuration the child would read
            seen["config"] = json.load(fh)
        return 0
    monkeypatch.setattr(launcher, "run_yade_script", fake)
    return seen


def test_threads_from_the_toml_reach_the_child(tmp_path, monkeypatch):
    toml = tmp_path / "c.toml"
    toml.write_text(open(SMALL).read().replace("[time]\n", "[time]\nthreads = 2\n"))
    seen = _capture_child(monkeypatch)
    assert cli.main(["run", str(toml), "--out", str(tmp_path / "o")]) == 0
    assert seen["threads"] == 2 and seen["config"]["time"]["threads"] == 2
    assert seen["args"][0].endswith(".json") and "--threads" not in seen["args"]
    assert not os.path.exists(seen["args"][0]), "the resolved JSON is a temporary"
    # an explicit flag wins, and so does --set; the flag after --set
    assert cli.main(["run", str(toml), "--out", str(tmp_path / "o"), "--threads", "3"]) == 0
    assert seen["threads"] == 3 and seen["config"]["time"]["threads"] == 3
    # the child reads the resolved configuration, with the overrides applied once
    assert cli.main(["run", str(toml), "--out", str(tmp_path / "o"), "--set", "frequency_hz=7"]) == 0
    assert seen["config"]["vibration"]["frequency_hz"] == 7.0 and seen["threads"] == 2
    assert config.from_dict(seen["config"]).to_json() == config.resolve(
        str(toml), ["frequency_hz=7"]).to_json()


def test_no_flag_has_a_default_that_could_override_the_file():
    """Every value flag of `run`, and every flag of any command named like a configuration
    key, defaults to None: "use the configured value" (MDAnalysis style)."""
    import argparse
    subs = cli.build_parser()._subparsers._group_actions[0].choices
    for name, sub in subs.items():
        for act in sub._actions:
            if type(act) is not argparse._StoreAction or not act.option_strings:
                continue
            if name == "run" or act.dest in config.LEAVES:
                assert act.default is None, (name, act.dest)


# ---------------------------------------------------------------- bug 4: finished file cut short
WRITER = """
import sys, numpy as np
from screenlib import schema
rng = np.random.default_rng(0)
sp = [{"name": "small", "radius": 1.5e-3, "density": 2500.0}]
with schema.RunWriter(sys.argv[1], config={"a": 1}, species=sp, dt=1e-5) as w:
    for i in range(6):
        p = schema.empty_particles(300)
        p["id"][:] = np.arange(300)
        p["pos"][:] = rng.random((300, 3))
        w.write_frame(0.1 * i, 100 * i, p, schema.empty_contacts(0), fed=[300])
    w.set_status("finished")
"""


def system_python_run(path):
    """A finished run file written as the YADE side writes it (Debian's h5py): there the final
    status lands at the end of the file."""
    script = os.path.join(os.path.dirname(path), "writer.py")
    with open(script, "w") as fh:
        fh.write(WRITER)
    r = launcher.run_yade_script(script, [path], stream=False, timeout=60)
    assert r.returncode == 0, r.stderr[-2000:]
    return path


@pytest.mark.skipif(not os.path.exists(launcher.SYSTEM_PYTHON), reason="needs Debian's python3")
def test_finished_file_cut_short_opens_up_to_its_last_complete_frame(tmp_path, screenflow):
    path = system_python_run(str(tmp_path / "r.h5"))
    with pio.open_run(path) as ref:
        assert ref.status == "finished"
        pos = [ref.frame(i).particles["pos"] for i in range(ref.n_frames)]
    size = os.path.getsize(path)
    with open(path, "r+b") as fh:
        fh.truncate(size - 1000)
    with pytest.warns(RuntimeWarning, match=r"cut short.*its status lost; reading its 5 complete frames up to 000004"):
        run = pio.open_run(path)
    assert run.n_frames == 5 and run.status == schema.STATUS_LOST
    for i in range(5):
        assert np.array_equal(run.frame(i).particles["pos"], pos[i])
    run.close()
    r = screenflow("validate", "--allow-incomplete", path)
    one_line_error(r, "ok (5 frames", "status unknown", "up to frame 000004", "cut short", code=0)
    one_line_error(screenflow("validate", path), "INVALID", "000005", "--allow-incomplete", code=1)


def test_passage_rows_in_the_lost_part_are_dropped_not_read_as_zeros(tmp_path):
    path = str(tmp_path / "p.h5")
    sp = [{"name": "small", "radius": 1.5e-3, "density": 2500.0}]
    with schema.RunWriter(path, config={}, species=sp, dt=1e-5) as w:
        for i in range(4):
            p = schema.empty_particles(50)
            p["id"][:] = np.arange(50)
            w.write_frame(0.1 * i, i, p, schema.empty_contacts(0), fed=[50])
        w.append_passage({"time": np.array([0.35]), "id": np.array([3]), "species": np.array([0]),
                          "radius": np.array([1.5e-3]), "pos": np.ones((1, 3)), "kind": np.array([0])})
        w.set_status("finished")
    with schema.open_readonly(path)[0] as f:
        chunk_end = max(f["passage"][k].id.get_chunk_info(0).byte_offset for k in f["passage"])
    with open(path, "r+b") as fh:
        fh.truncate(chunk_end + 10)              # inside the last passage chunk written
    with pytest.raises(schema.SchemaError, match="passage: rows 0..0 lie in the lost part"):
        schema.validate(path)
    s = schema.validate(path, allow_incomplete_last=True, details=True)
    assert s["n_passage"] == 0 and s["passage_lost"] == 1 and s["incomplete"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        with pio.open_run(path) as run:
            assert len(run.passage["time"]) == 0 and run.passage_lost == 1


# ---------------------------------------------------------------- bug 5
def test_validate_fails_for_a_run_the_guard_stopped(tmp_path, screenflow):
    path = str(tmp_path / "g.h5")
    sp = [{"name": "small", "radius": 1.5e-3, "density": 2500.0}]
    with schema.RunWriter(path, config={}, species=sp, dt=1e-5) as w:
        w.write_frame(0.0, 0, schema.empty_particles(0), schema.empty_contacts(0))
        w.set_status("failed: run guard: max speed 31 m/s > guard.max_speed_m_s = 20 at t = 0.01 s")
    r = screenflow("validate", path)
    one_line_error(r, "RUN FAILED", "run guard: max speed 31 m/s", "1 frames readable", code=1)
    assert schema.validate(path)["status"].startswith("failed")    # the file itself conforms


@pytest.mark.parametrize("why, sets, env, words", [
    ("unstable dt", ["dt_s=4e-5"], {}, "time.dt_s"),
    ("bad value", ["frequency_hz=-1"], {}, "vibration.frequency_hz"),
    ("no space", [], {"SCREENFLOW_MIN_FREE_MB": "1e12"}, "MB free"),
])
def test_a_refused_run_leaves_no_output_folder(tmp_path, why, sets, env, words, screenflow):
    out = tmp_path / "new" / "run"
    argv = ["run", SMALL, "--out", out]
    for s in sets:
        argv += ["--set", s]
    one_line_error(screenflow(*argv, env=env), words)
    assert not (tmp_path / "new").exists(), why


def test_run_refuses_an_existing_run_file_before_yade(tmp_path, screenflow):
    (tmp_path / "small_strip.h5").write_text("keep me")
    one_line_error(screenflow("run", SMALL, "--out", tmp_path), "already exists", "--resume")
    assert (tmp_path / "small_strip.h5").read_text() == "keep me"


@pytest.mark.yade
def test_finished_run_leaves_no_checkpoint_prints_no_python_version_and_resume_is_refused(tmp_path, screenflow):
    r = screenflow("run", SMALL, "--out", tmp_path, "--set", "duration_s=0.04", "--set",
                   "initial_particles=40", "--set", "threads=1")
    assert r.returncode == 0, (r.stdout + r.stderr)[-2000:]
    assert "Using python version" not in r.stdout + r.stderr
    assert glob.glob(str(tmp_path / "*.ckpt*")) == [], os.listdir(tmp_path)
    h5 = tmp_path / "small_strip.h5"
    assert schema.validate(h5)["status"] == "finished"
    before = h5.read_bytes()
    r = screenflow("run", SMALL, "--out", tmp_path, "--set", "duration_s=0.06", "--set",
                   "initial_particles=40", "--resume")
    one_line_error(r, "finished run", "nothing to continue")
    assert h5.read_bytes() == before, "a finished run file must never be replaced"


def _run_file(path, radius=1.5e-3):
    sp = [{"name": "small", "radius": radius, "density": 2500.0}]
    rng = np.random.default_rng(1)
    with schema.RunWriter(path, config={}, species=sp, dt=1e-5) as w:
        for i in range(3):
            p = schema.empty_particles(40)
            p["id"][:] = np.arange(40)
            p["radius"][:] = radius
            p["mass"][:] = 2500 * 4 / 3 * np.pi * radius ** 3
            p["pos"][:] = rng.random((40, 3)) * 0.02
            w.write_frame(0.1 * i, i, p, schema.empty_contacts(0), fed=[40])
        w.set_status("finished")
    return str(path)


def test_post_checks_out_before_computing(tmp_path, monkeypatch, capsys):
    from postproc import cli as pcli
    run = _run_file(tmp_path / "r.h5")
    target = tmp_path / "existing.txt"
    target.write_text("x")
    called = []
    monkeypatch.setattr(pcli, "cmd_profile", lambda a: called.append(1) or 0)
    assert cli.main(["post", "profile", run, "--out", str(target)]) == 2
    err = capsys.readouterr().err
    assert "existing.txt" in err and "not a folder" in err and "Errno" not in err
    assert called == [], "nothing may be computed for an output that cannot be written"
    assert target.read_text() == "x"


def test_post_refuses_a_width_far_below_a_bead(tmp_path, capsys):
    run = _run_file(tmp_path / "r.h5")
    assert cli.main(["post", "profile", run, "--out", str(tmp_path / "cg"), "--width", "1e-4"]) == 2
    err = capsys.readouterr().err
    assert "--width 0.0001" in err and "d = 0.003" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "cg").exists()
    assert cli.main(["post", "profile", run, "--out", str(tmp_path / "cg"), "--width", "2e-3",
                     "--t0", "0"]) == 0
    assert (tmp_path / "cg" / "profile.csv").exists()


def test_study_flags_left_out_keep_the_probe_defaults(monkeypatch, tmp_path):
    from postproc import cli as pcli, study
    seen = {}

    class FakeStudy:
        def __init__(self, layout=None, probe=None, cg=None):
            seen["probe"] = probe
            self.failed, self.runs, self.profiles = [], [], []

        def compute(self, runs, progress=True, mapper=None):
            return self

        def write_report(self, out):
            return out
    monkeypatch.setattr(study, "Study", FakeStudy)
    run = _run_file(tmp_path / "r.h5")
    assert cli.main(["study", run, "--out", str(tmp_path / "rep")]) == 0
    assert seen["probe"] == study.ProbeConfig()
    assert cli.main(["study", run, "--out", str(tmp_path / "rep"), "--stride", "2"]) == 0
    assert seen["probe"].stride == 2 and seen["probe"].n_x_windows == study.ProbeConfig().n_x_windows


def test_batch_job_without_a_threads_column_keeps_the_base_threads(tmp_path, monkeypatch):
    from screenflow import batch
    base = tmp_path / "base.toml"
    cfg = config.RunConfig()
    cfg.time.threads = 2
    base.write_text(config.dump_toml(cfg))
    table = tmp_path / "t.table"
    table.write_text("description frequency_hz\nf8 8\n")
    (job,) = batch.jobs_from_table(str(table), base=str(base))
    assert job.threads is None and job.config.time.threads == 2
    seen = _capture_child(monkeypatch)
    cfgpath = tmp_path / "job.toml"
    cfgpath.write_text(config.dump_toml(job.config))
    assert launcher.run_config(str(cfgpath), tmp_path / "o", threads=job.threads) == 0
    assert seen["threads"] == 2 and seen["config"]["time"]["threads"] == 2
