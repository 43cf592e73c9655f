"""Find and import YADE as a Python module (no TCP/XMLRPC servers start in module mode).

`yade` and `yade-batch` open a Python prompt on TCP port 9000 and an XMLRPC server on 21000,
bound to all interfaces and guarded only by a short cookie.  Imported as a module from
/usr/bin/python3, YADE starts neither: screenflow runs always use this.
"""
from __future__ import annotations

import glob
import os
import sys

SYSTEM_PYTHON = "/usr/bin/python3"


def yade_module_dirs():
    """Candidate folders holding YADE's `yade` package, best first (double precision)."""
    env = os.environ.get("SCREENFLOW_YADE_PY")
    cands = [env] if env else []
    for pattern in ("/usr/lib/*-linux-gnu/yade-double/py", "/usr/lib/*-linux-gnu/yade/py",
                    "/usr/lib/yade*/py", "/usr/local/lib/*-linux-gnu/yade*/py"):
        cands += sorted(glob.glob(pattern))
    return [c for c in cands if c and os.path.isfile(os.path.join(c, "yade", "__init__.py"))]


def find_yade_module_dir():
    dirs = yade_module_dirs()
    if not dirs:
        raise RuntimeError("YADE's Python modules were not found (looked for "
                           "/usr/lib/<arch>/yade-double/py/yade); install Debian's package "
                           "'yade' (./setup.sh does) or set SCREENFLOW_YADE_PY")
    return dirs[0]


def import_yade(threads=1):
    """Import yade in module mode with `threads` OpenMP threads; returns the module.

    OMP_NUM_THREADS is read when YADE loads, so it is set here before the import."""
    if "yade" in sys.modules:
        return sys.modules["yade"]
    os.environ["OMP_NUM_THREADS"] = str(int(threads))
    # yade.config reads $HOME (KeyError without it, e.g. under `env -i`)
    os.environ.setdefault("HOME", __import__("tempfile").gettempdir())
    d = find_yade_module_dir()
    if d not in sys.path:
        sys.path.insert(0, d)
    import contextlib
    import io
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):   # yade/__init__.py prints "Using python version: ..."
        import yade  # noqa: E402
    rest = "".join(l for l in buf.getvalue().splitlines(True)
                   if not l.startswith("Using python version"))
    if rest:
        sys.stdout.write(rest)
    return yade
