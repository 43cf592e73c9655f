"""`screenflow batch TABLE`: every row of a parameter table (the format and its reader:
screenlib.batch_table) as a job.

`screenflow batch` runs the jobs in module-mode YADE (no TCP servers), in parallel up to the
cores, each in OUT/<description>/ with its log; a failed job does not stop the others;
rerunning skips jobs whose run file says "finished".  The same jobs run on a Dask cluster
(--scheduler ADDRESS, --cluster local:N or slurm; screenflow.backends) with the same semantics.
Unlike `yade-batch`, which opens YADE's
Python and XMLRPC servers on all interfaces for every job and an HTTP monitor on port 9080,
and which exits 0 even when a job fails.
"""
from __future__ import annotations

import argparse
import concurrent.futures as cf
import contextlib
import os
import sys
import time

from screenlib import config as cfgmod
from screenlib.batch_table import (SAFE_NAME, Job, TableError, jobs_from_table,  # noqa: F401
                                   parse_table, safe_job_dir)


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
    (screenflow.backends.dask_pool); it is entered only after every row has been validated."""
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
    from . import backends
    try:
        pool = backends.pool_from_args(a)      # None: the local pool
        if pool is not None and a.dry_run and a.cluster == "slurm":
            print(backends.slurm_job_script(backends.slurm_options_from_args(a)))
        res = run_batch(a.table, a.out, base=a.base, jobs=a.jobs, timeout=a.timeout,
                        dry_run=a.dry_run, pool=pool)
    except (TableError, cfgmod.ConfigError, backends.ClusterError) as e:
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
    from .backends import add_cluster_args
    add_cluster_args(b)
    b.set_defaults(func=cmd_batch)
