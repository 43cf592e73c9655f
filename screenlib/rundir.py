"""The output folder of a run: the one check (can it take the run?) and the one place it is
created.  Used by `screenflow run` (before YADE starts) and by yade_scripts/run_screen.py
(when started directly).  Nothing is created by a check: a refused run leaves no folder.

Pure standard library: imported by both Pythons.
"""
from __future__ import annotations

import os
import shutil

MIN_FREE_BYTES = 200 * 2**20   # default; the environment variable SCREENFLOW_MIN_FREE_MB overrides


def min_free_bytes():
    """The free space a run needs at start-up: SCREENFLOW_MIN_FREE_MB [MB] or 200 MB.  Raises
    ValueError (message names the variable) for a value that is not a number >= 0."""
    v = os.environ.get("SCREENFLOW_MIN_FREE_MB", "")
    if not v.strip():
        return MIN_FREE_BYTES
    try:
        mb = float(v)
    except ValueError:
        mb = float("nan")
    if not mb >= 0:
        raise ValueError("SCREENFLOW_MIN_FREE_MB = %r must be a number of megabytes >= 0" % v)
    return mb * 2**20


def _existing_ancestor(path):
    p = os.path.abspath(path)
    while not os.path.exists(p):
        parent = os.path.dirname(p)
        if parent == p:
            break
        p = parent
    return p


def check_output_dir(out, min_free=None, file_name=None, resume=False):
    """A one-line message if `out` cannot take a run, else None: not creatable (a file on the
    way), not writable, too little free space; with `file_name`, also a run file that exists
    without `resume` (never overwritten) or is missing with `resume`.  Creates nothing."""
    if min_free is None:
        try:
            min_free = min_free_bytes()
        except ValueError as e:
            return str(e)
    if os.path.exists(out) and not os.path.isdir(out):
        return "output path %s exists and is not a folder" % out
    base = _existing_ancestor(out)
    if not os.path.isdir(base):
        return "cannot create the output folder %s: %s is not a folder" % (out, base)
    if not os.access(base, os.W_OK | os.X_OK):
        verb = "is not writable" if base == os.path.abspath(out) else "cannot be created in %s" % base
        return "the output folder %s %s: permission denied" % (out, verb)
    free = shutil.disk_usage(base).free
    if free < min_free:
        return ("only %.0f MB free in %s; a run needs at least %.0f MB (SCREENFLOW_MIN_FREE_MB)" % (
            free / 2**20, out, min_free / 2**20))
    if file_name is not None:
        path = os.path.join(out, file_name)
        if os.path.exists(path) and not resume:
            return ("%s already exists; refusing to overwrite it (use --resume to continue that "
                    "run, or remove the file / choose another --out)" % path)
        if resume and not os.path.exists(path):
            return "--resume: %s does not exist" % path
    return None


def make_output_dir(out):
    """Create `out` (after check_output_dir passed and the run is about to write); a message
    if that fails (a race, or a file system that refuses), else None."""
    try:
        os.makedirs(out, exist_ok=True)
    except (OSError, ValueError) as e:
        return "cannot create the output folder %s: %s" % (out, getattr(e, "strerror", None) or e)
    probe = os.path.join(out, ".screenflow-write-test-%d" % os.getpid())
    try:
        with open(probe, "w") as fh:
            fh.write("x")
        os.remove(probe)
    except OSError as e:
        return "the output folder %s is not writable: %s" % (out, e.strerror or e)
    return None
