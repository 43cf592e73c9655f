"""Parameter tables in yade-batch's format, and `screenflow batch TABLE`.

Table format (as YADE's TableParamReader): blank-separated columns, the first non-empty line
holds the column titles, `#` starts a comment, blank lines are skipped (but counted: a job is
named by its line number), `=` repeats the value of the previous row, a `description` column
names the job, columns starting with `!` are yade-batch's own (`!THREADS`/`!OMP_NUM_THREADS`
is honoured, the others ignored), a `base` column names the TOML configuration the row
modifies (relative to the table's folder; default: the --base option).  Every other column
is a configuration key (leaf name or section.key).  Values are parsed by the field's type,
never evaluated as Python.

`screenflow batch` runs the jobs in module-mode YADE (no TCP servers), in parallel up to the
cores, each in OUT/<description>/ with its log; a failed job does not stop the others;
rerunning skips jobs whose run file says "finished".  The same jobs run on a Dask cluster
(--scheduler ADDRESS, --cluster local:N or slurm; screenlib.cluster) with the same semantics.
Unlike `yade-batch`, which opens YADE's
Python and XMLRPC servers on all interfaces for every job and an HTTP monitor on port 9080,
and which exits 0 even when a job fails.
"""
from __future__ import annotations

import argparse
import concurrent.futures as cf
import contextlib
import os
import re
import sys
import time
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
            cfg = cfgmod.load(rbase, overrides=params or None)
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


def job_finished(jobdir, file_name="run.h5"):
    path = os.path.join(jobdir, file_name)
    if not os.path.exists(path):
        return False
    try:
        import h5py
        with h5py.File(path, "r", locking=False) as f:
            st = f.attrs.get("status", "")
        st = st.decode() if isinstance(st, bytes) else str(st)
        return st == "finished"
    except Exception:
        return False


@contextlib.contextmanager
def _job_lock(jobdir, wait_s=60.0):
    """Hold OUT/<job>/.lock (flock) while the job runs: a job retried elsewhere (a Dask worker
    presumed dead) waits for the first runner to end instead of writing the same run file."""
    import fcntl
    fh = open(os.path.join(jobdir, ".lock"), "w")
    try:
        t_end = time.time() + wait_s
        while True:
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except OSError:
                if time.time() > t_end:
                    raise RuntimeError("job folder %s is locked by another runner for %.0f s" % (
                        jobdir, wait_s)) from None
                time.sleep(0.5)
        yield
    finally:
        fh.close()


def _run_job(job, out, timeout):
    jobdir = safe_job_dir(out, job.name)
    os.makedirs(jobdir, exist_ok=True)
    with _job_lock(jobdir):
        return _run_job_locked(job, jobdir, timeout)


def _run_job_locked(job, jobdir, timeout):
    from .launcher import run_config
    cfgpath = os.path.join(jobdir, "config.toml")
    tmp = cfgpath + ".tmp"
    with open(tmp, "w") as fh:
        fh.write(cfgmod.dump_toml(job.config))
    os.replace(tmp, cfgpath)
    resume = os.path.exists(os.path.join(jobdir, job.config.export.file_name))
    t0 = time.time()
    r = run_config(cfgpath, jobdir, threads=job.threads, resume=resume, stream=False,
                   timeout=timeout, die_with_parent=True)
    with open(os.path.join(jobdir, "log.txt"), "a") as fh:
        fh.write(r.stdout)
        fh.write(r.stderr)
    return r.returncode, time.time() - t0, (r.stderr.strip().splitlines() or [""])[-1]


@contextlib.contextmanager
def _local_pool(jobs):
    with cf.ThreadPoolExecutor(max_workers=jobs) as ex:
        yield ex, jobs


def run_batch(table, out, base=None, jobs=None, timeout=None, dry_run=False, log=print,
              pool=None):
    """Run every job of a table; returns {name: (status, exit code, seconds, last message)}.

    pool: None (a local pool of `jobs` threads) or a callable returning a context manager
    that yields (concurrent.futures executor, slots), e.g. a Dask cluster's
    (screenlib.cluster.dask_pool); it is entered only after every row has been validated."""
    todo = jobs_from_table(table, base=base)
    out = os.path.abspath(out)      # workers of a cluster may start in another folder
    os.makedirs(out, exist_ok=True)
    if not os.access(out, os.W_OK):
        raise TableError("output folder %s is not writable" % out)
    ncores = os.cpu_count() or 1
    jobs = max(1, min(jobs or ncores, ncores))
    results = {}
    pending = []
    for j in todo:
        d = safe_job_dir(out, j.name)
        if job_finished(d, j.config.export.file_name):
            results[j.name] = ("skipped (finished)", 0, 0.0, "")
        else:
            pending.append(j)
    log("screenflow batch: %d jobs (%d already finished)%s" % (
        len(todo), len(todo) - len(pending), ", %d at a time" % jobs if pool is None else ""))
    if dry_run:
        for j in pending:
            results[j.name] = ("would run", 0, 0.0, "")
        return results
    with (pool() if pool is not None else _local_pool(jobs)) as (ex, slots):
        if pool is not None:
            log("  on %s: %d job slots" % (getattr(ex, "description", type(ex).__name__), slots))
        futs = {ex.submit(_run_job, j, out, timeout): j for j in pending}
        for fut in cf.as_completed(futs):
            j = futs[fut]
            try:
                code, secs, msg = fut.result()
            except Exception as e:  # a launcher failure (or a job's worker lost) must not stop the others
                code, secs, msg = -1, 0.0, "%s: %s" % (type(e).__name__, e)
            results[j.name] = ("ok" if code == 0 else "FAILED", code, secs, msg)
            log("  %-40s %s (exit %d, %.0f s)%s" % (j.name, results[j.name][0], code, secs,
                                                   "" if code == 0 else ": " + msg))
    return results


def summary(results):
    lines = ["| job | status | exit | wall [s] |", "|---|---|---|---|"]
    for name, (st, code, secs, _) in sorted(results.items()):
        lines.append("| %s | %s | %d | %.0f |" % (name, st, code, secs))
    return "\n".join(lines)


def cmd_batch(a):
    from . import cluster
    try:
        pool = cluster.pool_from_args(a)      # None: the local pool
        if pool is not None and a.dry_run and a.cluster == "slurm":
            print(cluster.slurm_job_script(cluster.slurm_options_from_args(a)))
        res = run_batch(a.table, a.out, base=a.base, jobs=a.jobs, timeout=a.timeout,
                        dry_run=a.dry_run, pool=pool)
    except (TableError, cfgmod.ConfigError, cluster.ClusterError) as e:
        print("screenflow: error: %s" % e, file=sys.stderr)
        return 2
    print(summary(res))
    tmp = os.path.join(a.out, "batch-summary.md.tmp")
    with open(tmp, "w") as fh:
        fh.write(summary(res) + "\n")
    os.replace(tmp, os.path.join(a.out, "batch-summary.md"))
    return 1 if any(st == "FAILED" for st, *_ in res.values()) else 0


def add_parser(sub):
    b = sub.add_parser("batch", help="run a yade-batch parameter table (module-mode YADE, no servers)")
    b.add_argument("table")
    b.add_argument("--base", help="TOML configuration the rows modify (or a 'base' column)")
    b.add_argument("--out", default="runs/batch", help="output folder (one subfolder per job)")
    b.add_argument("--jobs", type=int, default=None, help="jobs at a time (default: cores)")
    b.add_argument("--timeout", type=float, default=None, help="seconds per job")
    b.add_argument("--dry-run", action="store_true", help="validate the table, run nothing "
                   "(with --cluster slurm: print the SLURM job script)")
    from .cluster import add_cluster_args
    add_cluster_args(b)
    b.set_defaults(func=cmd_batch)
