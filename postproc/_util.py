"""Generic helpers of postproc, in one place: atomic file writes, a report cell's number format,
JSON of numpy values, a markdown table.  No physics here.  The atomic write itself is
screenlib.xdmf.atomic_write (its stdlib twin on the engine side, which the child imports too);
postproc.vtkio and postproc.report write through it."""
from __future__ import annotations

import csv
import json
import math

import numpy as np

from screenlib.xdmf import atomic_write  # noqa: F401  (re-exported: the one atomic write)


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


def write_json(path, obj, default=json_default):
    """obj as indented JSON (indent 1), atomically."""
    return write_text(path, json.dumps(obj, indent=1, default=default))


def write_csv(path, cols, spec="%.6g"):
    """Columns {name: (M,) array} as a CSV with a header row, atomically."""
    def w(tmp):
        with open(tmp, "w", newline="") as fh:
            wr = csv.writer(fh)
            wr.writerow(list(cols))
            for row in zip(*cols.values()):
                wr.writerow([spec % v for v in row])
    return atomic_write(path, w)


def markdown_table(headers, rows):
    """A markdown table: the header line, the rule, one line per row (rows: lists of cell
    strings, as many as headers; None: a blank cell)."""
    out = [table_line(headers), "|" + "---|" * len(headers)]
    for r in rows:
        if len(r) != len(headers):
            raise ValueError("markdown_table: a row of %d cells for %d columns" % (len(r), len(headers)))
        out.append(table_line(r))
    return out


def table_line(cells):
    """One markdown table line; a None cell is blank."""
    return "|" + "".join(" |" if c is None else " %s |" % c for c in cells)
