"""Dask backends for `screenflow batch` and `screenflow study` (venv side; dask is imported lazily).

Three ways to run the same work:

* the local pool (no option): threads on this machine, one YADE subprocess each;
* `--scheduler ADDRESS`: a running Dask cluster (`dask scheduler` + `dask worker`s);
* `--cluster local:N`: a LocalCluster of N single-thread worker processes bound to 127.0.0.1,
  dashboard off (`--dashboard` puts it on 127.0.0.1:8787);
* `--cluster slurm`: dask-jobqueue's SLURMCluster; queue, account, cores, memory, walltime and
  the number of SLURM jobs from options or the `[slurm]` table of a TOML file (--slurm-config).

A batch job is the same function on every backend (screenflow.batch._run_job: the module-mode
YADE subprocess of screenflow.launcher), so failures, skip-finished and resume-killed behave the
same.  A job whose worker dies is rescheduled by the Dask scheduler on another worker (up to
distributed.scheduler.allowed-failures = 3 times, then reported FAILED with KilledWorker); its
YADE child dies with the worker (parent-death signal) and the retry resumes the run file from
its last checkpoint.  Ports: see docs/batch.md.
"""
from __future__ import annotations

import contextlib
import os
import re
import sys
from dataclasses import dataclass, field, fields


CONNECT_TIMEOUT = "20s"     # to reach a running scheduler (--scheduler)


class ClusterError(ValueError):
    """A bad cluster option or an unreachable cluster; the message names what is wrong."""


@dataclass
class SlurmOptions:
    """One SLURM job = one Dask worker with `cores` threads = `cores` single-thread YADE jobs."""
    queue: str | None = None          # partition (#SBATCH -p)
    account: str | None = None        # #SBATCH -A
    cores: int = 1                    # CPUs per SLURM job (= Dask worker threads)
    memory: str = "4GB"               # memory per SLURM job
    walltime: str = "01:00:00"        # per SLURM job; a job outliving it is resumed by the next
    jobs: int = 1                     # SLURM jobs to keep running (workers)
    interface: str | None = None      # network interface the scheduler and workers listen on
    local_directory: str | None = None  # node-local scratch for the workers
    job_extra: list = field(default_factory=list)   # extra #SBATCH directives, e.g. "--exclusive"
    python: str = sys.executable      # the venv's python on the nodes (shared file system)


_MEMORY = re.compile(r"^\d+(\.\d+)?\s*([KMGT]i?B)$", re.I)
_WALLTIME = re.compile(r"^(\d+-)?\d{1,3}(:\d{2}){0,2}$")


def slurm_options(path=None, **overrides):
    """SlurmOptions from the `[slurm]` table of a TOML file, then overrides (None = not given)."""
    vals = {}
    if path:
        import tomllib
        try:
            with open(path, "rb") as fh:
                doc = tomllib.load(fh)
        except FileNotFoundError:
            raise ClusterError("SLURM configuration %s does not exist" % path) from None
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
            raise ClusterError("%s: not valid TOML: %s" % (path, e)) from None
        vals = doc.get("slurm", doc)
        if not isinstance(vals, dict):
            raise ClusterError("%s: [slurm] must be a table" % path)
    known = {f.name for f in fields(SlurmOptions)}
    bad = sorted(set(vals) - known)
    if bad:
        raise ClusterError("%s: unknown SLURM option %r (known: %s)" % (path, bad[0], ", ".join(sorted(known))))
    vals.update({k: v for k, v in overrides.items() if v is not None})
    o = SlurmOptions(**vals)
    where = path or "--cluster slurm"
    for k in ("cores", "jobs"):
        v = getattr(o, k)
        if not isinstance(v, int) or isinstance(v, bool) or v < 1:
            raise ClusterError("%s: %s = %r must be an integer >= 1" % (where, k, v))
    if not isinstance(o.memory, str) or not _MEMORY.match(o.memory.strip()):
        raise ClusterError("%s: memory = %r must be like '4GB' or '3.5GiB'" % (where, o.memory))
    if not isinstance(o.walltime, str) or not _WALLTIME.match(o.walltime.strip()):
        raise ClusterError("%s: walltime = %r must be like '01:00:00' or '1-12:00:00'" % (where, o.walltime))
    if not isinstance(o.job_extra, list) or not all(isinstance(x, str) for x in o.job_extra):
        raise ClusterError("%s: job_extra must be a list of strings (#SBATCH directives)" % where)
    return o


def _slurm_kwargs(o):
    return dict(queue=o.queue, account=o.account, cores=o.cores, processes=1, memory=o.memory.strip(),
                walltime=o.walltime.strip(), interface=o.interface, local_directory=o.local_directory,
                job_extra_directives=list(o.job_extra), python=o.python,
                worker_extra_args=["--no-dashboard"])


def slurm_job_script(o, scheduler="tcp://SCHEDULER:8786"):
    """The sbatch script one SLURM job (one Dask worker) would run; nothing is submitted."""
    _need_dask()
    from dask_jobqueue.slurm import SLURMJob
    return SLURMJob(scheduler=scheduler, name="screenflow-worker", **_slurm_kwargs(o)).job_script()


def parse_cluster(spec):
    """'local:N' -> ('local', N); 'local' -> ('local', cores); 'slurm' -> ('slurm', None)."""
    s = (spec or "").strip()
    if s == "slurm":
        return "slurm", None
    m = re.fullmatch(r"local(?::(\d+))?", s)
    if m:
        n = int(m.group(1)) if m.group(1) else (os.cpu_count() or 1)
        if n < 1:
            raise ClusterError("--cluster local:N needs N >= 1, got %r" % spec)
        return "local", n
    raise ClusterError("--cluster expects local:N or slurm, got %r" % spec)


def _need_dask():
    try:
        import distributed  # noqa: F401
    except ImportError:
        raise ClusterError("the Dask backend needs dask[distributed] and dask-jobqueue in the "
                           "venv (./setup.sh installs them)") from None


@contextlib.contextmanager
def dask_client(scheduler=None, cluster=None, slurm=None, dashboard=False, log=print):
    """A distributed.Client on the chosen backend; the cluster it started is closed on exit."""
    _need_dask()
    import logging
    from distributed import Client
    if scheduler and cluster:
        raise ClusterError("give --scheduler or --cluster, not both")
    owned = None
    if scheduler:
        try:
            client = Client(scheduler, timeout=CONNECT_TIMEOUT)
        except (OSError, TimeoutError, ValueError) as e:
            raise ClusterError("cannot reach the Dask scheduler %s: %s" % (scheduler, e)) from None
        desc = "Dask scheduler %s" % scheduler
    else:
        kind, n = parse_cluster(cluster)
        if kind == "local":
            from distributed import LocalCluster
            owned = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                                 dashboard_address="127.0.0.1:8787" if dashboard else None,
                                 worker_dashboard_address=None, silence_logs=logging.ERROR)
            desc = "LocalCluster on 127.0.0.1, %d workers" % n
        else:
            from dask_jobqueue import SLURMCluster
            o = slurm or SlurmOptions()
            # the scheduler's HTTP server (/health, /metrics, the dashboard with --dashboard)
            # stays on the login node's loopback: reach it with ssh -L 8787:127.0.0.1:8787
            owned = SLURMCluster(scheduler_options={"dashboard_address": "127.0.0.1:8787"},
                                 **_slurm_kwargs(o))
            owned.scale(jobs=o.jobs)
            desc = "SLURMCluster (%d jobs x %d cores, queue %s)" % (o.jobs, o.cores, o.queue or "default")
        client = Client(owned)
    client.description = desc
    try:
        yield client
    finally:
        client.close()
        if owned is not None:
            owned.close()


def slots(client, expected=None):
    """Worker threads the cluster has now (or `expected` while a SLURM cluster is starting)."""
    n = sum(client.nthreads().values())
    return n or (expected or 0)


def dask_pool(scheduler=None, cluster=None, slurm=None, dashboard=False):
    """For screenflow.batch.run_batch(pool=...): a callable yielding (executor, job slots)."""
    @contextlib.contextmanager
    def pool():
        with dask_client(scheduler, cluster, slurm, dashboard) as client:
            ex = client.get_executor(pure=False)
            ex.description = client.description
            expected = slurm.jobs * slurm.cores if slurm is not None else None
            with ex:
                yield ex, slots(client, expected)
    return pool


def add_cluster_args(p):
    """--scheduler / --cluster and the SLURM options (shared by batch and study)."""
    g = p.add_argument_group("Dask cluster (default: a local pool on this machine)")
    g.add_argument("--scheduler", metavar="ADDRESS", help="a running Dask scheduler, e.g. tcp://host:8786")
    g.add_argument("--cluster", metavar="local:N|slurm", help="start a Dask LocalCluster of N workers "
                   "(127.0.0.1 only) or a SLURMCluster")
    g.add_argument("--dashboard", action="store_true", help="start the scheduler's dashboard (port 8787)")
    g.add_argument("--slurm-config", metavar="TOML", help="file with a [slurm] table (queue, cores, ...)")
    for k, typ, h in (("queue", str, "SLURM partition"), ("account", str, "SLURM account"),
                      ("cores", int, "CPUs per SLURM job (= jobs it runs at a time)"),
                      ("memory", str, "memory per SLURM job, e.g. 8GB"),
                      ("walltime", str, "per SLURM job, e.g. 04:00:00"),
                      ("slurm-jobs", int, "SLURM jobs (Dask workers) to keep running")):
        g.add_argument("--" + k, type=typ, default=None, help=h)


def slurm_options_from_args(a):
    return slurm_options(getattr(a, "slurm_config", None), queue=a.queue, account=a.account,
                         cores=a.cores, memory=a.memory, walltime=a.walltime, jobs=a.slurm_jobs)


def backend_from_args(a):
    """None (no Dask option given) or the dask_client keyword arguments from the command line."""
    scheduler, spec = getattr(a, "scheduler", None), getattr(a, "cluster", None)
    if scheduler and spec:
        raise ClusterError("give --scheduler or --cluster, not both")
    kind = parse_cluster(spec)[0] if spec else None
    slurm_only = [k for k in ("slurm_config", "queue", "account", "cores", "memory", "walltime",
                              "slurm_jobs") if getattr(a, k, None) is not None]
    if slurm_only and kind != "slurm":
        raise ClusterError("--%s needs --cluster slurm" % slurm_only[0].replace("_", "-"))
    if not (scheduler or spec):
        return None
    slurm = slurm_options_from_args(a) if kind == "slurm" else None
    _need_dask()
    return dict(scheduler=scheduler, cluster=spec, slurm=slurm, dashboard=a.dashboard)


def pool_from_args(a):
    """None for the local pool, else dask_pool(...) from the parsed command line."""
    kw = backend_from_args(a)
    return None if kw is None else dask_pool(**kw)
