"""The study reports' writing helpers, shared by postproc.study and postproc.positions: number
formatting, atomic text/JSON/CSV files, the "## Figures" section, the run-configuration lookup.
"""
from __future__ import annotations

import csv
import json
import math
import os

import numpy as np

from screenlib.xdmf import atomic_write


def cfg_get(cfg, *path, default=None):
    """cfg[path[0]][path[1]]... of a run's stored configuration dict, or default."""
    c = cfg
    for p in path:
        if not isinstance(c, dict) or p not in c:
            return default
        c = c[p]
    return c


def fmt(v, spec=".3g"):
    """A report cell: "-" for None or a non-finite float, integers as they are."""
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    if isinstance(v, (int, np.integer)):
        return str(v)
    if isinstance(v, (float, np.floating)):
        return format(float(v), spec)
    return str(v)


def write_text(path, text):
    """Write text atomically (temp file beside it + os.replace; nothing left on error)."""
    def w(tmp):
        with open(tmp, "w") as fh:
            fh.write(text)
    return atomic_write(path, w)


def json_default(o):
    """json.dumps default for numpy scalars and arrays (anything else: str)."""
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


def jsonable(d):
    """d with numpy values made plain (as written to JSON)."""
    return json.loads(json.dumps(d, default=json_default))


def write_csv(path, cols, spec="%.6g"):
    """Columns {name: (M,) array} as a CSV with a header row, atomically."""
    def w(tmp):
        with open(tmp, "w", newline="") as fh:
            wr = csv.writer(fh)
            wr.writerow(list(cols))
            for row in zip(*cols.values()):
                wr.writerow([spec % v for v in row])
    return atomic_write(path, w)


def figure_section(figs):
    """The report's "## Figures" lines of [(title, path)] (images referenced beside report.md)."""
    L = ["", "## Figures", ""]
    for title, fn in figs:
        L += ["### " + title, "", "![%s](%s)" % (title, os.path.basename(fn)), ""]
    return L
