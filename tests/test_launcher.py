"""The safe YADE launcher: module mode under /usr/bin/python3, clean env, no TCP ports."""
import json
import os
import subprocess
import time

import pytest

from screenflow import launcher
from screenlib import schema

pytestmark = pytest.mark.yade
DRIVER = os.path.join(os.path.dirname(__file__), "yade_drivers", "tiny_plate.py")


from netutil import listening_ports  # noqa: E402


def test_clean_env_has_no_venv():
    env = launcher.clean_env(threads=2)
    assert env["PYTHONPATH"] == launcher.PROJECT_ROOT
    assert "VIRTUAL_ENV" not in env and ".venv" not in env["PATH"]
    assert env["OMP_NUM_THREADS"] == "2"


def test_tiny_scene_runs_writes_valid_file_and_opens_no_port(tmp_path):
    out = tmp_path / "tiny.h5"
    before = listening_ports()
    cmd = launcher.yade_command(DRIVER, [out, "--sleep", "2"])
    proc = subprocess.Popen(cmd, env=launcher.clean_env(), stdout=subprocess.PIPE, text=True)
    seen = set()
    t0 = time.time()
    while proc.poll() is None and time.time() - t0 < 120:
        seen |= listening_ports()
        time.sleep(0.2)
    stdout, _ = proc.communicate(timeout=60)
    assert proc.returncode == 0
    assert seen - before == set(), "the YADE run opened TCP ports %s" % (seen - before)
    res = json.loads(stdout.strip().splitlines()[-1])
    assert res["iter"] == 300
    # spheres rest on the facet plate: centre height = radius (within the Hertz overlap)
    assert all(abs(z - 1.5e-3) < 2e-5 for z in res["z"])
    summary = schema.validate(out)
    assert summary["n_frames"] == 3 and summary["status"] == "finished"


def test_error_in_run_exits_nonzero_with_traceback(tmp_path):
    r = launcher.run_yade_script(DRIVER, [tmp_path / "x.h5", "--fail"], stream=False, timeout=120)
    assert r.returncode != 0
    assert "deliberate failure inside the YADE run" in r.stderr
    assert "Traceback" in r.stderr


def test_child_does_not_see_venv_numpy(tmp_path):
    script = tmp_path / "probe.py"
    script.write_text("import numpy, sys, os; print(numpy.__version__, sys.executable, os.environ.get('VIRTUAL_ENV'))")
    r = launcher.run_yade_script(str(script), stream=False, timeout=60)
    ver, exe, venv = r.stdout.split()
    assert exe == "/usr/bin/python3" and venv == "None"
    assert int(ver.split(".")[0]) == 1, "YADE side must use Debian's numpy 1.x, got %s" % ver


def test_cli_refuses_bad_config_before_yade(tmp_path, screenflow):
    cfg = tmp_path / "bad.toml"
    cfg.write_text("[vibration]\namplitude_m = -1.0\n")
    r = screenflow("run", cfg, "--out", tmp_path, timeout=60)
    assert r.returncode == 2
    assert "vibration.amplitude_m" in r.stderr and "Traceback" not in r.stderr


def test_screenflow_run_small_strip_smoke(tmp_path, project_root, screenflow):
    """`screenflow run` end to end on a real (tiny) scene: exit 0 and a file validate accepts."""
    cfg = os.path.join(project_root, "examples", "small_strip.toml")
    before = listening_ports()
    proc = subprocess.Popen(screenflow.cmd("run", cfg, "--out", tmp_path, "--set", "duration_s=0.04",
                                           "--set", "initial_particles=60"),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    seen = set()
    t0 = time.time()
    while proc.poll() is None and time.time() - t0 < 180:
        seen |= listening_ports()
        time.sleep(0.2)
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 0, out[-2000:]
    assert seen - before == set()
    s = schema.validate(tmp_path / "small_strip.h5")
    assert s["status"] == "finished" and s["n_frames"] >= 2


def test_screenflow_run_error_inside_yade_is_reported(tmp_path, project_root, screenflow):
    """A failure inside the YADE process (a forced unstable dt trips the run guard) gives a
    non-zero exit code and the message."""
    cfg = os.path.join(project_root, "examples", "small_strip.toml")
    r = screenflow("run", cfg, "--out", tmp_path, "--set", "dt_s=4e-5", "--set", "force_dt=true",
                   "--set", "rate_per_s=0", timeout=180)
    assert r.returncode == 3, r.stderr[-2000:]
    assert "run guard" in r.stderr and "dt = 4e-05" in r.stderr
