"""The Dask backend of `screenflow batch` (screenflow.backends): the same jobs, files and summary
as the local pool on a LocalCluster of 2 workers, a worker killed mid-job, the SLURM job script
(rendered, never submitted) and the option checks."""
import os
import signal
import threading
import time

import h5py
import numpy as np
import psutil
import pytest

from screenflow import backends, batch, cli
from screenlib import schema

# ~50 s on a quiet 2-core machine; starting worker processes at `nice 15` on a machine at load
# 15 took 2 min here, so the per-test limit is raised above the suite's 300 s
pytestmark = pytest.mark.timeout(900)
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SMALL = os.path.join(ROOT, "examples", "small_strip.toml")
# two tiny real-YADE rows: "short" (3 frames) and "long" (9 frames, one checkpoint per frame)
TABLE = ("description duration_s initial_particles rate_per_s export.every_s\n"
         "short 0.04 60 7000 0.02\n"
         "long 0.16 100 7000 0.02\n")


def quiet(*a):
    pass


def frames(path):
    """{frame name: (time, ids, positions, velocities)} of the complete frames, + passage arrays."""
    out = {}
    with h5py.File(path, "r", locking=False) as f:
        for name in sorted(f["frames"]):
            g = f["frames"][name]
            if g.attrs["complete"]:
                out[name] = (float(g.attrs["time"]), g["particles/id"][...], g["particles/pos"][...],
                             g["particles/vel"][...])
        passage = {k: f["passage"][k][...] for k in f["passage"]}
    return out, passage


def layout(out):
    return sorted(os.path.relpath(os.path.join(d, f), out) for d, _, fs in os.walk(out) for f in fs)


def table_rows(res):
    return sorted((name, st, code) for name, (st, code, _, _) in res.items())


@pytest.fixture(scope="module")
def table(tmp_path_factory):
    d = tmp_path_factory.mktemp("table")
    p = d / "two.table"
    p.write_text(TABLE)
    return p


@pytest.fixture(scope="module")
def local2():
    """A LocalCluster of 2 workers shared by the tests that reach it by address (--scheduler)."""
    with backends.dask_client(cluster="local:2") as c:
        c.wait_for_workers(2, timeout=60)
        yield c


@pytest.fixture(scope="module")
def local_pool_run(table, tmp_path_factory):
    out = tmp_path_factory.mktemp("pool") / "out"
    res = batch.run_batch(table, out, base=SMALL, jobs=2, timeout=240, log=quiet)
    return out, res


@pytest.mark.yade
def test_local_cluster_gives_the_same_files_and_summary_as_the_local_pool(table, local_pool_run,
                                                                           tmp_path_factory, local2):
    out_a, res_a = local_pool_run
    out_b = tmp_path_factory.mktemp("dask") / "out"
    res_b = batch.run_batch(table, out_b, base=SMALL, timeout=240, log=quiet,
                            pool=backends.dask_pool(cluster="local:2"))
    assert table_rows(res_a) == table_rows(res_b) == [("long", "ok", 0), ("short", "ok", 0)]
    assert layout(out_a) == layout(out_b)
    for job in ("short", "long"):
        fa, pa = frames(out_a / job / "small_strip.h5")
        fb, pb = frames(out_b / job / "small_strip.h5")
        assert list(fa) == list(fb) and len(fa) == (3 if job == "short" else 9)
        for k in fa:        # one thread, seeded feed: the same trajectory on either backend
            assert fa[k][0] == fb[k][0]
            assert np.array_equal(fa[k][1], fb[k][1]) and np.array_equal(fa[k][2], fb[k][2])
            assert np.array_equal(fa[k][3], fb[k][3])
        assert all(np.array_equal(pa[c], pb[c]) for c in pa)
        assert (out_a / job / "config.toml").read_text() == (out_b / job / "config.toml").read_text()
    # a rerun on a running cluster (--scheduler) skips both finished jobs, as the local pool does
    res_c = batch.run_batch(table, out_b, base=SMALL, log=quiet,
                            pool=backends.dask_pool(scheduler=local2.scheduler.address))
    assert all(v[0] == "skipped (finished)" for v in res_c.values())


def test_local_cluster_listens_on_loopback_only(local2):
    """LocalCluster: scheduler, nannies and workers bind 127.0.0.1; no dashboard."""
    c = local2
    c.wait_for_workers(2, timeout=120)
    info = c.scheduler_info()
    addrs = [info["address"]] + list(info["workers"]) + [w["nanny"] for w in info["workers"].values()]
    assert len(info["workers"]) == 2
    assert all(a.startswith("tcp://127.0.0.1:") for a in addrs), addrs
    assert not c.dashboard_link or "127.0.0.1" in c.dashboard_link
    # the scheduler and the nannies live in this process, the workers in child processes
    me = psutil.Process(os.getpid())
    for p in [me] + me.children(recursive=True):
        try:
            conns = p.net_connections(kind="inet")
        except (psutil.NoSuchProcess, psutil.ZombieProcess):   # a child that just ended
            continue
        for conn in conns:
            if conn.status == psutil.CONN_LISTEN:
                assert conn.laddr.ip in ("127.0.0.1", "::1"), (p.pid, conn)


def _yade_child(jobdir):
    """The YADE process running the job in jobdir (a child of a Dask worker), or None."""
    for p in psutil.process_iter(["cmdline"]):
        cmd = p.info["cmdline"] or []
        if any(c.endswith("run_screen.py") for c in cmd) and os.fspath(jobdir) in cmd:
            return p
    return None


@pytest.mark.yade
def test_killed_worker_job_is_resumed_elsewhere_nothing_lost(table, local_pool_run, tmp_path_factory,
                                                             local2):
    """SIGKILL the worker process running "long" once a checkpoint after t = 0.06 s and a frame
    after it exist: its YADE child dies with it, the scheduler gives the job to a live worker,
    which resumes the run file from the checkpoint.  Both jobs end ok; the run files validate,
    and hold the same frames as the uninterrupted local-pool run."""
    import json
    out_ref, _ = local_pool_run
    out = tmp_path_factory.mktemp("kill") / "out"
    jobdir = out / "long"
    result = {}
    th = threading.Thread(target=lambda: result.update(batch.run_batch(
        table, out, base=SMALL, timeout=240, log=quiet,
        pool=backends.dask_pool(scheduler=local2.scheduler.address))))
    th.start()
    killed = None
    t_end = time.time() + 120
    while th.is_alive() and time.time() < t_end and killed is None:
        time.sleep(0.05)
        try:
            t_ck = json.loads((jobdir / "small_strip.ckpt.json").read_text())["time"]
            with h5py.File(jobdir / "small_strip.h5", "r", locking=False) as f:
                n = len(f["frames"])
        except (OSError, ValueError, KeyError):
            continue
        if t_ck > 0.05 and n >= 5:
            child = _yade_child(jobdir)
            if child is None:
                continue
            worker = child.parent()
            worker.send_signal(signal.SIGKILL)
            killed = (t_ck, child)
    assert killed is not None, "the long job finished before its worker could be killed"
    t_ck, child = killed
    gone, alive = psutil.wait_procs([child], timeout=10)
    assert not alive, "the YADE child outlived its killed worker (an orphan writing the run file)"
    th.join(180)
    assert not th.is_alive()
    assert table_rows(result) == [("long", "ok", 0), ("short", "ok", 0)]
    assert "resumed" in (jobdir / "log.txt").read_text()
    for job in ("short", "long"):
        s = schema.validate(out / job / "small_strip.h5")
        assert s["status"] == "finished" and not s["incomplete"]
        fa, pa = frames(out_ref / job / "small_strip.h5")
        fb, pb = frames(out / job / "small_strip.h5")
        assert list(fa) == list(fb)               # no frame lost or doubled
        t_cut = t_ck if job == "long" else np.inf
        for k in fa:
            assert fa[k][0] == pytest.approx(fb[k][0], abs=1e-12)
            if fa[k][0] <= t_cut + 1e-9:          # written before the kill: kept verbatim
                assert np.array_equal(fa[k][1], fb[k][1]) and np.array_equal(fa[k][2], fb[k][2])
        if job == "long":   # the first recomputed frame continues the run (later ones drift
            # apart chaotically from round-off, as in any resumed run: docs/resilience.md)
            k = min(k for k in fa if fa[k][0] > t_cut + 1e-9)
            assert np.array_equal(fa[k][1], fb[k][1])
            assert np.max(np.abs(fa[k][2] - fb[k][2]), initial=0.0) < 1e-9
        for c in pa:
            assert np.array_equal(pa[c][pa["time"] <= t_cut], pb[c][pb["time"] <= t_cut])
    assert not [f for f in os.listdir(jobdir) if ".tmp" in f]


def test_slurm_job_script_renders_the_options(tmp_path):
    cfg = tmp_path / "slurm.toml"
    cfg.write_text('[slurm]\nqueue = "short"\naccount = "dem"\ncores = 8\nmemory = "16GB"\n'
                   'walltime = "04:00:00"\njobs = 3\njob_extra = ["--exclusive"]\n')
    o = backends.slurm_options(cfg, walltime="02:00:00")            # an option beats the file
    assert (o.queue, o.cores, o.jobs, o.walltime) == ("short", 8, 3, "02:00:00")
    s = backends.slurm_job_script(o, scheduler="tcp://10.1.2.3:8786")
    for line in ("#SBATCH -p short", "#SBATCH -A dem", "#SBATCH --cpus-per-task=8", "#SBATCH --mem=15G",
                 "#SBATCH -t 02:00:00", "#SBATCH --exclusive"):
        assert line in s, s
    assert "distributed.cli.dask_worker tcp://10.1.2.3:8786" in s and "--nthreads 8" in s
    assert "--no-dashboard" in s
    assert o.python + " -m distributed.cli.dask_worker" in s     # the venv's python on the nodes


def test_slurm_dry_run_prints_the_job_script(tmp_path, capsys):
    t = tmp_path / "t.table"
    t.write_text("description frequency_hz\nf4 4\n")
    code = cli.main(["batch", str(t), "--base", SMALL, "--out", str(tmp_path / "o"), "--cluster", "slurm",
                     "--queue", "q", "--cores", "4", "--memory", "8GB", "--dry-run"])
    out = capsys.readouterr().out
    assert code == 0 and "#SBATCH -p q" in out and "#SBATCH --cpus-per-task=4" in out and "would run" in out


@pytest.mark.parametrize("args, message", [
    (["--cluster", "local:0"], "local:N needs N >= 1"),
    (["--cluster", "kubernetes"], "expects local:N or slurm"),
    (["--cluster", "local:2", "--scheduler", "tcp://127.0.0.1:1"], "not both"),
    (["--cores", "4"], "--cores needs --cluster slurm"),
    (["--cluster", "local:2", "--queue", "q"], "--queue needs --cluster slurm"),
    (["--cluster", "slurm", "--memory", "lots"], "memory = 'lots'"),
    (["--cluster", "slurm", "--walltime", "soon"], "walltime = 'soon'"),
    (["--cluster", "slurm", "--cores", "0"], "cores = 0"),
    (["--cluster", "slurm", "--slurm-config", "/nonexistent.toml"], "does not exist"),
])
def test_bad_cluster_options_one_line(tmp_path, capsys, args, message):
    t = tmp_path / "t.table"
    t.write_text("description frequency_hz\nf4 4\n")
    code = cli.main(["batch", str(t), "--base", SMALL, "--out", str(tmp_path / "o"), *args])
    err = capsys.readouterr().err
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1, err


def test_slurm_config_rejects_unknown_keys(tmp_path):
    cfg = tmp_path / "s.toml"
    cfg.write_text('[slurm]\nqueu = "x"\n')
    with pytest.raises(backends.ClusterError, match="unknown SLURM option 'queu'"):
        backends.slurm_options(cfg)


def test_unreachable_scheduler_is_one_line(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(backends, "CONNECT_TIMEOUT", "2s")
    t = tmp_path / "t.table"
    t.write_text("description frequency_hz\nf4 4\n")
    import socket
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()                                   # a free port nobody listens on
    code = cli.main(["batch", str(t), "--base", SMALL, "--out", str(tmp_path / "o"),
                     "--scheduler", "tcp://127.0.0.1:%d" % port])
    err = capsys.readouterr().err
    assert code == 2 and "cannot reach the Dask scheduler" in err and len(err.strip().splitlines()) == 1


def _assert_same(a, b, where=""):
    """Equal numbers (to 1e-12 relative), recursively through dicts, tuples and arrays."""
    if isinstance(a, dict):
        assert sorted(a) == sorted(b), where
        for k in a:
            _assert_same(a[k], b[k], "%s.%s" % (where, k))
    elif isinstance(a, (list, tuple)) and not (a and isinstance(a[0], (int, float))):
        assert len(a) == len(b), where
        for k, (x, y) in enumerate(zip(a, b)):
            _assert_same(x, y, "%s[%d]" % (where, k))
    elif isinstance(a, str) or a is None:
        assert a == b, where
    else:
        x, y = np.asarray(a, float), np.asarray(b, float)
        assert x.shape == y.shape, where
        np.testing.assert_allclose(x, y, rtol=1e-12, atol=0, equal_nan=True, err_msg=where)


@pytest.mark.yade
def test_study_on_the_cluster_equals_the_serial_study(local_pool_run, local2, tmp_path):
    """The two batch runs (and a missing one), studied serially and on the LocalCluster with
    each run's frames cut into tasks of 2 frames: the same profiles, fits and report numbers
    (1e-12), the same failure."""
    from postproc.parallel import DaskMap
    from postproc.cg.config import CGConfig
    from postproc.study import ProbeConfig, Study
    out, _ = local_pool_run
    runs = [out / "long" / "small_strip.h5", out / "short" / "small_strip.h5", tmp_path / "missing.h5"]
    probe = ProbeConfig(t_start_s=0.0, dz_m=2e-3, fit_partition=False, cg=CGConfig.for_rheology(width=3e-3))
    serial = Study(probe=probe).compute(runs, progress=False)
    mapper = DaskMap(local2, frames_per_task=2)
    assert len(mapper._chunks(range(9))) == 5
    dist = Study(probe=probe).compute(runs, progress=False, mapper=mapper)
    assert [ra.meta["name"] for ra in serial.profiles] == [ra.meta["name"] for ra in dist.profiles]
    assert len(serial.profiles) == 2 and serial.failed == dist.failed and len(serial.failed) == 1
    assert serial.profiles[0].meta["n_frames"] == 9 and serial.profiles[0].rheology is not None
    for ra, rb in zip(serial.profiles, dist.profiles):
        _assert_same(ra.profile, rb.profile, "profile")
        _assert_same(ra.row(), rb.row(), "row")
    assert sorted(serial.fits) == sorted(dist.fits)
    for k, f in serial.fits.items():
        g = dist.fits[k]
        if isinstance(f, Exception):
            assert type(f) is type(g) and str(f) == str(g)
        else:
            _assert_same(dict(f.params), dict(g.params), k)


def test_study_cluster_options_are_checked_one_line(tmp_path, capsys):
    from postproc.cli import add_study_parser  # noqa: F401  (the study command carries the options)
    run = tmp_path / "r.h5"
    run.write_bytes(b"")
    code = cli.main(["study", str(run), "--out", str(tmp_path / "o"), "--cluster", "local:0"])
    err = capsys.readouterr().err
    assert code == 2 and "local:N needs N >= 1" in err and len(err.strip().splitlines()) == 1
