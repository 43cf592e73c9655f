"""The study reports' one writer: tables from column specs, the "## Figures" section, the
fits table with the thesis's values, the run-configuration lookup.  A report declares its
columns (`Column(header, cell)`, cell(row) -> str), not format strings; the generic helpers
(fmt, atomic text/JSON/CSV files) are postproc._util's.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Callable

from ._util import fmt, json_default, jsonable, markdown_table, write_csv, write_json, write_text  # noqa: F401


@dataclass(frozen=True)
class Column:
    """One column of a report table: its header and cell(row) -> the cell's text."""
    header: str
    cell: Callable


def col(header, key, spec=".3g", scale=1.0):
    """A column of one number of a row dict: fmt(row[key] * scale, spec) ("-" if missing)."""
    def cell(r):
        v = r.get(key)
        return fmt(v * scale if isinstance(v, (int, float)) and scale != 1.0 else v, spec)
    return Column(header, cell)


def table(columns, rows):
    """The markdown lines of a table of rows under column specs."""
    return markdown_table([c.header for c in columns], [[c.cell(r) for c in columns] for r in rows])


def cfg_get(cfg, *path, default=None):
    """cfg[path[0]][path[1]]... of a run's stored configuration dict, or default."""
    c = cfg
    for p in path:
        if not isinstance(c, dict) or p not in c:
            return default
        c = c[p]
    return c


def figure_section(figs):
    """The report's "## Figures" lines of [(title, path)] (images referenced beside report.md)."""
    L = ["", "## Figures", ""]
    for title, fn in figs:
        L += ["### " + title, "", "![%s](%s)" % (title, os.path.basename(fn)), ""]
    return L
