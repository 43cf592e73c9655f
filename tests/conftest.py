"""Shared fixtures: the ways a test starts the program.

    screenflow(*argv, env=None, timeout=300)     `screenflow ...` as the user types it (the venv's
                                                 Python, cwd = the project); a CompletedProcess;
                                                 screenflow.cmd(*argv) is the command line
    run_screen(config, out, *sets, timeout, extra)
                                                 yade_scripts/run_screen.py in the engine child's
                                                 Python and clean environment (real YADE)
    yade_driver(name, *args, timeout)            a script of tests/yade_drivers/ in that child;
                                                 returns its RESULT object (screenlib.result)
    small_strip_run(path, n_frames, ...)         the outputs' synthetic run on the small strip's
                                                 real plate: (path, screen origin)
    project_root                                 the project folder

Synthetic frames, run files and hypothesis strategies are in postproc.testing.
"""
import glob
import os
import subprocess
import sys

import pytest

HAVE_YADE = os.path.exists("/usr/bin/python3") and bool(
    glob.glob("/usr/lib/*-linux-gnu/yade-double/py/yade/__init__.py"))
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SMALL_STRIP = os.path.join(ROOT, "examples", "small_strip.toml")


def pytest_collection_modifyitems(config, items):
    if HAVE_YADE:
        return
    skip = pytest.mark.skip(reason="YADE is not installed (run ./setup.sh)")
    for it in items:
        if "yade" in it.keywords:
            it.add_marker(skip)


@pytest.fixture
def project_root():
    return ROOT


def _screenflow_cmd(*argv):
    return [sys.executable, "-m", "screenflow.cli", *map(str, argv)]


def _screenflow(*argv, env=None, timeout=300):
    e = dict(os.environ)
    e.update(env or {})
    return subprocess.run(_screenflow_cmd(*argv), capture_output=True, text=True, timeout=timeout, cwd=ROOT, env=e)


_screenflow.cmd = _screenflow_cmd      # the command line, for a Popen the test watches


def _run_screen(config, out, *sets, timeout=120, extra=()):
    from screenflow.launcher import RUN_SCRIPT, SYSTEM_PYTHON, clean_env
    args = [SYSTEM_PYTHON, "-s", RUN_SCRIPT, str(config), "--out", str(out), "--quiet"]
    for s in sets:
        args += ["--set", s]
    return subprocess.run(args + [str(x) for x in extra], env=clean_env(1), capture_output=True, text=True,
                          timeout=timeout, cwd=ROOT)


def _yade_driver(name, *args, timeout=120):
    from screenlib import result
    from screenflow.launcher import SYSTEM_PYTHON, clean_env
    p = subprocess.run([SYSTEM_PYTHON, "-s", os.path.join(ROOT, "tests", "yade_drivers", name), *map(str, args)],
                       env=clean_env(1), capture_output=True, text=True, timeout=timeout, cwd=ROOT)
    assert p.returncode == 0, p.stderr[-3000:]
    return result.parse(p.stdout)


def _small_strip_run(path, n_frames=3, empty_first=False, contacts=True):
    """A simple-cubic bed (phi = pi/6, 20 x 8 x 10 spheres from x = 10 mm) sheared with
    u_x = GAMMA z on examples/small_strip.toml's screen, stored with that layout's screen origin
    and the screen lifted by testing.SCREEN_LIFT in every frame, as the YADE side writes it
    (XDMF index included).  Returns (path, screen origin)."""
    import numpy as np
    from postproc import testing
    from screenlib import config as C
    from screenlib import scene
    cfg = C.load(SMALL_STRIP)
    lay = scene.layout(cfg)
    origin = np.array([lay.ox, 0.0, lay.oz])
    path = testing.make_run(path, "strip", config=cfg.to_json(), species=scene.species_table(cfg),
                            screen_origin=origin, displacement=testing.SCREEN_LIFT, bed=(20, 8, 10),
                            bed_offset=(0.01, 0.002, 0.0), density=2500.0, split="alternate",
                            periodic=(False, False), passage=[], fed=None, n_frames=n_frames,
                            wall_contacts=4 if contacts else 0, empty_first=empty_first, xdmf=True)
    return path, origin


def load_benchmark(name):
    """A script of benchmarks/ (a folder of scripts, not a package) as a module, loaded once."""
    import importlib.util
    import sys
    if "bench_" + name not in sys.modules:
        root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
        spec = importlib.util.spec_from_file_location("bench_" + name, os.path.join(root, "benchmarks", name + ".py"))
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        sys.modules["bench_" + name] = mod
    return sys.modules["bench_" + name]


@pytest.fixture(scope="session")
def screenflow():
    return _screenflow


@pytest.fixture(scope="session")
def run_screen():
    return _run_screen


@pytest.fixture(scope="session")
def yade_driver():
    return _yade_driver


@pytest.fixture(scope="session")
def small_strip_run():
    return _small_strip_run
