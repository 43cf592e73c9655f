"""Parameter tables in yade-batch's format: the one reader, shared by `screenflow batch` (the
application, screenflow.batch) and yade-batch's job script (yade_scripts/batch_job.py, which
runs inside YADE on the system Python: this module imports the standard library and
screenlib.config only).

Table format (as YADE's TableParamReader): blank-separated columns, the first non-empty line
holds the column titles, `#` starts a comment, blank lines are skipped (but counted: a job is
named by its line number), `=` repeats the value of the previous row, a `description` column
names the job, columns starting with `!` are yade-batch's own (`!THREADS`/`!OMP_NUM_THREADS`
is honoured, the others ignored), a `base` column names the TOML configuration the row
modifies (relative to the table's folder; default: the --base option).  Every other column
is a configuration key (leaf name or section.key).  Values are parsed by the field's type,
never evaluated as Python.
"""
from __future__ import annotations

import os
import re
from dataclasses import dataclass, field

from . import config as cfgmod

SAFE_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.,=+-]{0,120}$")


class TableError(ValueError):
    """A malformed parameter table; the message names the file, line and column."""


@dataclass
class Job:
    line: int
    name: str
    params: dict
    base: str | None = None
    threads: int | None = None         # None: time.threads of the configuration
    config: object = field(default=None, repr=False)


def parse_table(path):
    """Rows of a yade-batch table: list of (line number, {column: text})."""
    try:
        with open(path, encoding="utf-8") as fh:
            text = fh.read()
    except FileNotFoundError:
        raise TableError("table %s does not exist" % path) from None
    except UnicodeDecodeError:
        raise TableError("table %s is not UTF-8 text" % path) from None
    head = None
    rows = []
    prev = None
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        cells = line.split()
        if head is None:
            head = cells
            dup = [h for h in head if head.count(h) > 1]
            if dup:
                raise TableError("%s:%d: column %r appears twice" % (path, lineno, dup[0]))
            continue
        if len(cells) != len(head):
            raise TableError("%s:%d: %d values for %d columns" % (path, lineno, len(cells), len(head)))
        row = {}
        for h, v in zip(head, cells):
            if v == "=":
                if prev is None:
                    raise TableError("%s:%d: '=' in column %r but there is no previous row" % (path, lineno, h))
                v = prev[h]
            row[h] = v
        rows.append((lineno, row))
        prev = row
    if head is None:
        raise TableError("table %s is empty" % path)
    if not rows:
        raise TableError("table %s has column titles but no rows" % path)
    return rows


def jobs_from_table(path, base=None):
    """Validate every row of the table into a Job (all rows are checked before any runs)."""
    tdir = os.path.dirname(os.path.abspath(path))
    jobs, names = [], set()
    for lineno, row in parse_table(path):
        where = "%s:%d" % (path, lineno)
        params, threads, rbase = {}, None, base
        name = None
        for col, val in row.items():
            h = col.rstrip("!")
            if h == "description":
                name = val
            elif h.startswith("!"):
                if h in ("!THREADS", "!OMP_NUM_THREADS"):
                    try:
                        threads = int(val)
                    except ValueError:
                        raise TableError("%s: %s = %r is not an integer" % (where, h, val)) from None
                    if threads < 1:
                        raise TableError("%s: %s = %r must be >= 1" % (where, h, val))
            elif h == "base":
                rbase = val if os.path.isabs(val) else os.path.join(tdir, val)
            else:
                params[h] = val
        if name is None:
            name = ",".join("%s=%s" % kv for kv in params.items()) or "line%d" % lineno
        if not SAFE_NAME.match(name) or ".." in name:
            raise TableError("%s: job name %r is not a safe folder name (letters, digits, _.,=+- "
                             "only, no '..', no '/'): it must stay inside the output folder" % (where, name))
        if name in names:
            name = "%s__line%d" % (name, lineno)
        names.add(name)
        if rbase is None:
            raise TableError("%s: no base configuration (give --base or a 'base' column)" % where)
        try:
            cfg = cfgmod.with_ranks(cfgmod.load(rbase, overrides=params or None))
        except cfgmod.ConfigError as e:
            raise TableError("%s: %s" % (where, e)) from None
        cfg.name = name
        jobs.append(Job(lineno, name, params, rbase, threads, cfg))
    return jobs


def safe_job_dir(out, name):
    """OUT/name, refusing anything that resolves outside OUT."""
    root = os.path.realpath(out)
    d = os.path.realpath(os.path.join(root, name))
    if os.path.commonpath([root, d]) != root or d == root:
        raise TableError("job folder %r escapes the output folder %s" % (name, out))
    return d
