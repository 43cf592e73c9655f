"""One row of a parameter table, for users who run sweeps with yade-batch:

    SCREENFLOW_OUT=runs/frequency yade-batch yade_scripts/sweeps/frequency.table yade_scripts/batch_job.py

WARNING: yade-batch starts every job with plain `yade`, which opens a Python prompt (TCP 9000)
and an XMLRPC server (21000) on all interfaces, and serves its own HTTP monitor on 9080;
it also exits 0 when a job fails.  `screenflow batch TABLE` runs the same table with no open
port, in parallel, and reports failures.

yade-batch passes the row as YADE_BATCH=<table>:<line>.  The row is parsed by screenlib.batch_table
(values are parsed by type, never evaluated) and run by run_screen.main in
$SCREENFLOW_OUT/<description>/ (default runs/yade-batch).  The table's `base` column (or
$SCREENFLOW_BASE) names the TOML configuration the row modifies.
"""
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))
sys.path.insert(0, HERE)

from screenlib import batch_table  # noqa: E402


def main():
    spec = os.environ.get("YADE_BATCH", "")
    if ":" not in spec:
        print("batch_job.py: run me through yade-batch (YADE_BATCH=<table>:<line> is not set)",
              file=sys.stderr)
        return 2
    table, line = spec.rsplit(":", 1)
    try:
        jobs = batch_table.jobs_from_table(table, base=os.environ.get("SCREENFLOW_BASE"))
    except batch_table.TableError as e:
        print("batch_job.py: %s" % e, file=sys.stderr)
        return 2
    job = [j for j in jobs if str(j.line) == line.strip()]
    if not job:
        print("batch_job.py: %s has no row at line %s" % (table, line), file=sys.stderr)
        return 2
    job = job[0]
    out = batch_table.safe_job_dir(os.environ.get("SCREENFLOW_OUT", os.path.join("runs", "yade-batch")), job.name)
    args = [job.base, "--out", out, "--set", "name=%s" % job.name]
    if job.threads is not None:
        args += ["--threads", str(job.threads)]
    for k, v in job.params.items():
        args += ["--set", "%s=%s" % (k, v)]
    if os.path.exists(os.path.join(out, job.config.export.file_name)):
        args.append("--resume")
    import run_screen
    return run_screen.main(args)


if __name__ == "__main__":
    code = main()
    sys.exit(code)
