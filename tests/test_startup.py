"""Start-up stays light and a normal run stays quiet (issue 20): building the `screenflow` parser
imports no scipy, pyvista or matplotlib; `screenflow --help` and `screenflow post profile --help`
not even numpy or h5py (a command line that names a command imports that command's module only,
`--help` none); `screenflow snapshot` on a machine without a display prints no VTK "bad X
server connection" warning."""
import json
import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
HEAVY = ("scipy", "pyvista", "matplotlib", "vtkmodules")
ARRAYS = ("numpy", "h5py")


def _env(**extra):
    env = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get("PYTHONPATH", ""), **extra)
    return env


def _loaded_after(code):
    """The top-level packages in sys.modules after running `code` in a fresh interpreter."""
    script = code + "\nimport json, sys\nprint(json.dumps(sorted({m.split('.')[0] for m in sys.modules})))"
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120, env=_env())
    assert r.returncode == 0, r.stderr
    return set(json.loads(r.stdout.strip().splitlines()[-1]))


def test_building_the_parser_imports_no_plotting_nor_scipy():
    loaded = _loaded_after("from screenflow.cli import build_parser\nbuild_parser()")
    assert not loaded & set(HEAVY), sorted(loaded & set(HEAVY))


@pytest.mark.parametrize("argv", [["--help"], ["post", "profile", "--help"], ["study", "--help"],
                                  ["snapshot", "--help"], ["batch", "--help"]])
def test_a_command_line_loads_only_its_command(argv):
    code = ("import contextlib, io\nfrom screenflow.cli import main\n"
            "with contextlib.redirect_stdout(io.StringIO()):\n"
            "    try:\n        main(%r)\n    except SystemExit:\n        pass" % argv)
    loaded = _loaded_after(code)
    assert not loaded & set(HEAVY + ARRAYS), sorted(loaded & set(HEAVY + ARRAYS))


def test_a_named_command_still_rejects_an_unknown_one(capsys):
    from screenflow import cli
    with pytest.raises(SystemExit):
        cli.main(["frobnicate"])
    err = capsys.readouterr().err
    assert "invalid choice" in err and all(row[0] in err for row in cli.COMMANDS)


def test_snapshot_without_a_display_prints_no_vtk_warning(tmp_path):
    from postproc import testing
    path = testing.make_run(tmp_path / "run.h5", "full")
    env = _env()
    for k in ("DISPLAY", "WAYLAND_DISPLAY", "VTK_DEFAULT_OPENGL_WINDOW"):
        env.pop(k, None)
    out = tmp_path / "s.png"
    for _ in range(2):                  # the second time over the first picture
        r = subprocess.run([sys.executable, "-m", "screenflow.cli", "snapshot", str(path), "--out", str(out)],
                           capture_output=True, text=True, timeout=300, env=env)
        assert r.returncode == 0, r.stderr
        assert "bad X server" not in r.stderr and "WARN" not in r.stderr, r.stderr
        assert r.stderr.strip() == "", r.stderr
        assert out.stat().st_size > 10_000


def test_a_profile_imports_no_pyvista_matplotlib_scipy_nor_tqdm(tmp_path):
    # `screenflow post profile RUN.h5` writes its grid with bare VTK: pyvista (~0.3 s) stays out
    from postproc import testing
    path = testing.make_run(tmp_path / "run.h5", "strip")
    code = ("import contextlib, io\nfrom screenflow.cli import main\n"
            "with contextlib.redirect_stderr(io.StringIO()):\n"
            "    assert main(['post', 'profile', %r, '--out', %r]) == 0" % (str(path), str(tmp_path / "o")))
    loaded = _loaded_after(code)
    assert {"numpy", "h5py", "vtkmodules"} <= loaded
    # nor scipy (the CG's erfc is numpy's, its pair sums np.bincount) nor tqdm (a plain line)
    heavy = {"pyvista", "matplotlib", "scipy", "tqdm"}
    assert not loaded & heavy, sorted(loaded & heavy)
    assert (tmp_path / "o" / "profile.vti").stat().st_size > 1000
