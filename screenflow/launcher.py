"""Start the engine side (YADE, or LIGGGHTS through its library) as a subprocess of the system Python with a clean environment.

The venv's variables and site-packages never reach YADE (numpy 2 from the venv breaks
Debian's h5py/scipy under YADE): the child gets PATH, HOME, LANG, TMPDIR, OMP_NUM_THREADS and
a PYTHONPATH holding only this project's folder (screenlib + yade_scripts).
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

from screenlib.yadeenv import SYSTEM_PYTHON

PROJECT_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RUN_SCRIPT = os.path.join(PROJECT_ROOT, "yade_scripts", "run_screen.py")
KEEP_VARS = ("HOME", "LANG", "LC_ALL", "TMPDIR", "USER", "LOGNAME", "TERM", "SCREENFLOW_MIN_FREE_MB")


# OpenMPI (LIGGGHTS's library initialises MPI even for one process): no daemon and no TCP
# listener for a single process (singleton isolated), shared memory between the ranks of one
# machine, and mpirun's own out-of-band channel on the loopback only.  Without these a one-process
# LIGGGHTS run started an `orted` listening on 0.0.0.0 and opened TCP 1025 on all interfaces.
MPI_ENV = {"OMPI_MCA_ess_singleton_isolated": "1", "OMPI_MCA_btl": "self,vader",
           "OMPI_MCA_oob_tcp_if_include": "lo", "OMPI_MCA_btl_tcp_if_include": "lo"}


def clean_env(threads=1, extra=None):
    """The environment for a YADE child: nothing of the venv, PYTHONPATH = the project."""
    env = {"PATH": "/usr/local/bin:/usr/bin:/bin"}
    for k in KEEP_VARS:
        if k in os.environ:
            env[k] = os.environ[k]
    env.setdefault("HOME", __import__("tempfile").gettempdir())  # yade.config needs $HOME
    env["PYTHONPATH"] = PROJECT_ROOT
    env["PYTHONNOUSERSITE"] = "1"
    env["PYTHONUNBUFFERED"] = "1"
    env["OMP_NUM_THREADS"] = str(int(threads))
    env["HDF5_USE_FILE_LOCKING"] = "FALSE"
    env.update(MPI_ENV)
    if extra:
        env.update(extra)
    return env


SETPRIV = "/usr/bin/setpriv"   # util-linux: sets the parent-death signal, then execs the command


def mpi_launch(ranks, launcher="mpirun"):
    """The launch prefix of an N-rank LIGGGHTS run: every rank runs the same engine child
    (screenlib.liggghts.session), which opens LIGGGHTS on MPI_COMM_WORLD.  `launcher`: "mpirun"
    (OpenMPI, this machine), or "srun" inside a SLURM allocation."""
    if ranks <= 1:
        return []
    if launcher == "srun":
        return ["srun", "--ntasks", str(int(ranks))]
    pre = ["mpirun", "--quiet", "-np", str(int(ranks))]
    if os.geteuid() == 0:
        pre.append("--allow-run-as-root")     # OpenMPI refuses root without it
    return pre + ["-x", "PYTHONPATH", "-x", "PYTHONNOUSERSITE", "-x", "PYTHONUNBUFFERED",
                  "-x", "OMP_NUM_THREADS", "-x", "HDF5_USE_FILE_LOCKING"]


def yade_command(script, args=(), die_with_parent=False, ranks=1, launcher="mpirun"):
    """The command line; die_with_parent: the child gets SIGKILL when the thread that started
    it dies (prctl PR_SET_PDEATHSIG via setpriv), so a killed batch or Dask worker leaves no
    orphan YADE writing to a run file that a retried job resumes.  ranks > 1: the LIGGGHTS
    child under mpirun (mpi_launch)."""
    pre = [SETPRIV, "--pdeathsig", "KILL"] if die_with_parent and os.path.exists(SETPRIV) else []
    return [*pre, *mpi_launch(ranks, launcher), SYSTEM_PYTHON, "-s", script, *map(str, args)]


def run_yade_script(script, args=(), threads=1, stream=True, timeout=None, extra_env=None,
                    cwd=None, die_with_parent=False, ranks=1):
    """Run `script` under /usr/bin/python3 (YADE in module mode); stream its output.

    Returns the exit code (stream=True) or a CompletedProcess (stream=False, output
    captured).  Ctrl-C is passed on to the child, which then stops cleanly."""
    if not os.path.exists(SYSTEM_PYTHON):
        raise RuntimeError("%s not found: YADE needs Debian's system Python" % SYSTEM_PYTHON)
    cmd = yade_command(script, args, die_with_parent=die_with_parent, ranks=ranks)
    env = clean_env(threads, extra_env)
    if not stream:
        return subprocess.run(cmd, env=env, cwd=cwd, capture_output=True, text=True,
                              timeout=timeout)
    proc = subprocess.Popen(cmd, env=env, cwd=cwd)
    try:
        return proc.wait(timeout=timeout)
    except KeyboardInterrupt:
        proc.send_signal(signal.SIGINT)
        try:
            return proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            return proc.wait()
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        print("screenflow: the run exceeded its timeout of %s s and was killed" % timeout,
              file=sys.stderr)
        return 124


def _wait_copier(path, timeout=2.0):
    """LIGGGHTS's screen reaches its file through a copier (screenlib.liggghts.lib.tty_screen)
    that writes `path`.done when it has all of it: wait for that, briefly."""
    end = time.monotonic() + timeout
    while os.path.exists(path) and not os.path.exists(path + ".done") and time.monotonic() < end:
        time.sleep(0.02)


def liggghts_error(out, cfg):
    """The last ERROR line LIGGGHTS wrote for a run in `out` (its screen file), or None."""
    stem = os.path.splitext(cfg.export.file_name)[0]
    path = os.path.join(out, stem + ".liggghts", "screen.txt")
    _wait_copier(path)
    try:
        with open(path, errors="replace") as fh:
            errs = [ln.strip() for ln in fh if ln.strip().startswith("ERROR")]
    except OSError:
        return None
    return errs[-1] if errs else None


def run_config(config, out, threads=None, resume=False, overrides=(), timeout=None, stream=True,
               die_with_parent=False, ranks=None):
    """`screenflow run`: the scene entry script on a configuration.

    `config` is a RunConfig already resolved, or a TOML path resolved here (with `overrides`,
    `--set` strings, and `threads`, None = time.threads of the file) through config.resolve,
    the one reader.  The child gets the resolved configuration as JSON (a temporary file) and
    does not parse the TOML again.  A configuration error gives exit code 2 and one line
    (stderr, or the CompletedProcess's stderr with stream=False), as the child's would."""
    import tempfile
    from screenlib import config as cfgmod
    try:
        cfg = config if isinstance(config, cfgmod.RunConfig) else cfgmod.resolve(config, overrides, threads, ranks)
    except cfgmod.ConfigError as e:       # as the child would report it: one line, exit 2
        msg = "screenflow: error: %s" % e
        if not stream:
            return subprocess.CompletedProcess([RUN_SCRIPT], 2, "", msg + "\n")
        print(msg, file=sys.stderr)
        return 2
    fd, resolved = tempfile.mkstemp(prefix="screenflow-%s-" % cfg.name, suffix=".resolved.json")
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(cfg.to_json())
        args = [resolved, "--out", os.path.abspath(out)]
        if resume:
            args.append("--resume")
        rc = run_yade_script(RUN_SCRIPT, args, threads=cfg.time.threads, stream=stream,
                             timeout=timeout, die_with_parent=die_with_parent,
                             ranks=cfg.time.ranks if cfg.engine == "liggghts" else 1)
        code = rc if isinstance(rc, int) else rc.returncode
        if cfg.engine == "liggghts" and code not in (0, 2, 3, 124, 130):
            why = liggghts_error(out, cfg)
            if why:          # LIGGGHTS stops the process on an input error: say what it said
                msg = "screenflow: error: LIGGGHTS stopped the run: %s" % why
                if stream:
                    print(msg, file=sys.stderr)
                else:
                    rc = subprocess.CompletedProcess(rc.args, rc.returncode, rc.stdout,
                                                     (rc.stderr or "") + msg + "\n")
        return rc
    finally:
        try:
            os.remove(resolved)
        except OSError:
            pass
