"""What runs where (docs/architecture.md): the engine child (Debian's /usr/bin/python3, clean
environment) imports only the standard library, numpy, h5py, yade and screenlib; nothing of
the application (screenflow/), of postproc/, nor the venv's packages (scipy, pyvista, Dask).

Two checks: the child's import closure, measured in a real system-Python child started with
the launcher's clean environment; and every import statement of screenlib/ and yade_scripts/
(lazy ones inside functions included, which the closure cannot see), read from the source."""
import ast
import json
import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CHILD_SIDE = ("screenlib", "yade_scripts")
# the child's third-party imports (yade: the engine; numpy/h5py: Debian's), and the child's own
ALLOWED = {"numpy", "h5py", "yade", "screenlib", "run_screen", "batch_job"}
# every module the engine child may load: each engine session, the shared scene description,
# the run-file writer, the batch-table reader of yade-batch's job script, both entry scripts
CHILD_MODULES = ("screenlib.config", "screenlib.scene_spec", "screenlib.scene", "screenlib.geometry",
                 "screenlib.timestep", "screenlib.schema", "screenlib.rundir", "screenlib.xdmf",
                 "screenlib.result", "screenlib.yadeenv", "screenlib.batch_table",
                 "screenlib.liggghts.lib", "screenlib.liggghts.session", "screenlib.liggghts.mesh",
                 "screenlib.liggghts.probes", "run_screen", "batch_job", "h5py")


def _top_modules_of_child(code):
    from screenflow.launcher import SYSTEM_PYTHON, clean_env
    if not os.path.exists(SYSTEM_PYTHON):
        pytest.skip("%s (the engine child's Python) is not installed" % SYSTEM_PYTHON)
    script = ("import sys\nsys.path.insert(0, %r)\n%s\nimport json\n"
              "print(json.dumps([sorted({m.split('.')[0] for m in sys.modules}), "
              "sorted(sys.stdlib_module_names)]))" % (os.path.join(ROOT, "yade_scripts"), code))
    r = subprocess.run([SYSTEM_PYTHON, "-s", "-c", script], capture_output=True, text=True, timeout=120,
                       env=clean_env(1), cwd=ROOT)
    assert r.returncode == 0, r.stderr
    loaded, stdlib = json.loads(r.stdout.strip().splitlines()[-1])
    return set(loaded), set(stdlib)


def test_the_engine_childs_import_closure_stays_inside_the_allowed_modules():
    bare, stdlib = _top_modules_of_child("")     # what the interpreter loads by itself (site, .pth)
    loaded, _ = _top_modules_of_child("\n".join("import %s" % m for m in CHILD_MODULES))
    new = loaded - bare - stdlib
    assert {"screenlib", "numpy", "h5py", "run_screen"} <= new         # the imports did happen
    foreign = {m for m in new - ALLOWED if not m.startswith(("_cython", "cython_runtime"))}
    assert not foreign, sorted(foreign)
    assert not new & {"screenflow", "postproc", "scipy", "pyvista", "vtkmodules", "matplotlib", "dask",
                      "distributed", "tqdm"}


def _imports(path):
    """(line, top-level module) of every import statement in a file; relative ones as None."""
    tree = ast.parse(open(path, encoding="utf-8").read(), path)
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield node.lineno, a.name.split(".")[0]
        elif isinstance(node, ast.ImportFrom):
            yield node.lineno, None if node.level else node.module.split(".")[0]


def test_no_child_side_source_imports_the_app_postproc_or_the_venv():
    files = [os.path.join(d, f) for side in CHILD_SIDE for d, _, fs in os.walk(os.path.join(ROOT, side))
             for f in fs if f.endswith(".py")]
    assert len(files) > 15
    bad = ["%s:%d imports %s" % (os.path.relpath(p, ROOT), line, mod)
           for p in files for line, mod in _imports(p)
           if mod is not None and mod not in ALLOWED and mod not in sys.stdlib_module_names]
    assert not bad, bad


def test_the_app_modules_left_screenlib():
    # the application lives in screenflow/ (cli, launcher, batch, backends); screenlib keeps the child's
    for name in ("cli", "launcher", "batch", "cluster", "backends"):
        assert not os.path.exists(os.path.join(ROOT, "screenlib", name + ".py")), name
        assert name == "cluster" or os.path.exists(os.path.join(ROOT, "screenflow", name + ".py")), name
