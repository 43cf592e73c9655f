"""The LIGGGHTS engine, with the real LIGGGHTS (Debian libliggghts3) in a subprocess: the same
file as a YADE run, the whole pipeline on it, contact forces that balance a bed at rest, the
Table 3.1 restitution and the rolling resistance, resume after a kill, one-line errors."""
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
HAVE_LIGGGHTS = any(os.path.exists(os.path.join(d, "libliggghts.so.3"))
                    for d in ("/usr/lib/x86_64-linux-gnu", "/usr/lib/aarch64-linux-gnu", "/usr/lib"))
pytestmark = [pytest.mark.liggghts,
              pytest.mark.skipif(not HAVE_LIGGGHTS, reason="LIGGGHTS (libliggghts3) is not installed: run ./setup.sh")]
SYSTEM_PYTHON = "/usr/bin/python3"


def screenflow(*args, timeout=600, **kw):
    env = dict(os.environ, MPLBACKEND="Agg", PYVISTA_OFF_SCREEN="true")
    return subprocess.run([sys.executable, "-m", "screenflow.cli", *map(str, args)], capture_output=True,
                          text=True, timeout=timeout, cwd=ROOT, env=env, **kw)


@pytest.fixture(scope="module")
def strip_run(tmp_path_factory):
    """examples/small_strip.toml on LIGGGHTS (0.3 s: a bed, the feed, passage, discharge)."""
    out = tmp_path_factory.mktemp("lig_strip")
    p = screenflow("run", "examples/small_strip.toml", "--set", "engine=liggghts", "--out", out)
    assert p.returncode == 0, p.stderr[-2000:]
    assert "mass balance ok" in p.stdout
    return out / "small_strip.h5", p


def test_the_file_is_the_contract_and_says_its_engine(strip_run):
    h5, p = strip_run
    v = screenflow("validate", h5)
    assert v.returncode == 0 and ": ok (16 frames" in v.stdout, v.stdout + v.stderr
    import h5py
    from screenlib.schema import read_engine
    with h5py.File(h5, "r") as f:
        eng, ver = read_engine(f)
        assert eng == "liggghts" and "3.8" in ver
        assert json.loads(f.attrs["config"])["engine"] == "liggghts"
        last = f["frames"][sorted(f["frames"])[-1]]
        fed = last.attrs["fed"]
        n = len(last["particles"]["id"])
        kinds = f["passage"]["kind"][...]
        # fed = present + passed + discharged, from the file alone
        assert fed.sum() == n + len(kinds)
        ids = last["particles"]["id"][...]
        assert len(np.unique(ids)) == len(ids)
        assert not np.isin(f["passage"]["id"][...], ids).any()      # a removed bead is gone
        # the fines pass through, the large beads do not
        sp = f["passage"]["species"][...]
        assert np.all(sp[kinds == 0] == 0) and np.sum(kinds == 0) > 10


def test_every_post_processing_command_runs_on_a_liggghts_file(strip_run, tmp_path):
    h5, _ = strip_run
    for args in (["post", "profile", h5, "--out", tmp_path / "prof"],
                 ["post", "plane", h5, "--out", tmp_path / "plane"],
                 ["post", "particles", h5, "--out", tmp_path / "vtk"],
                 ["xdmf", h5],
                 ["study", h5, "--out", tmp_path / "study"]):
        p = screenflow(*args)
        assert p.returncode == 0, (args, p.stderr[-1500:])
    assert any((tmp_path / "prof").iterdir()) and (tmp_path / "study" / "report.md").exists()


def _run_child(code, timeout=300):
    """Python code on the engine side (Debian's /usr/bin/python3 with the project on its path)."""
    from screenflow.launcher import clean_env
    p = subprocess.run([SYSTEM_PYTHON, "-c", code], capture_output=True, text=True, timeout=timeout,
                       env=clean_env(1), cwd=ROOT)
    assert p.returncode == 0, p.stderr[-2000:]
    line = [ln for ln in p.stdout.splitlines() if ln.startswith("RESULT ")][-1]
    return json.loads(line[7:])


HAVE_MPIRUN = os.path.exists("/usr/bin/mpirun")
RANKS = [1, pytest.param(2, marks=pytest.mark.skipif(not HAVE_MPIRUN, reason="mpirun (openmpi-bin) is not installed"))]


_BEDS = {}
BED = ["--set", "engine=liggghts", "--set", "inclination_deg=0", "--set", "amplitude_m=0",
       "--set", "rate_per_s=0", "--set", "initial_particles=150", "--set", "small_volume_fraction=0",
       "--set", "periodic_flow=true", "--set", "duration_s=0.4", "--set", "back_wall=false",
       "--set", "every_s=0.1", "--set", "checkpoint_every_frames=4", "--set", "keep_checkpoints=true"]   # the 4th frame: 0.3 s


def _bed(ranks, tmp_path_factory):
    """A bed settling on a flat, still plate (no feed), run once per module: 150 large beads
    (none passes the holes) on the strip periodic along x too (none leaves), ~3 layers deep
    (~270 sphere-sphere contacts), 0.4 s on 1 rank.  ranks = 2: the same run resumed at its
    checkpoint of 0.3 s on 2 ranks (restart files are independent of the rank count), so that
    both end on the same bed (two runs from the start settle into different packings: LIGGGHTS's
    parallel round-off grows)."""
    if ranks not in _BEDS:
        import shutil
        out = tmp_path_factory.mktemp("bed%d" % ranks)
        if ranks == 1:
            p = screenflow("run", "examples/small_strip.toml", "--out", out, *BED)
        else:
            shutil.copytree(_bed(1, tmp_path_factory).parent, out, dirs_exist_ok=True)
            p = screenflow("run", "examples/small_strip.toml", "--out", out, *BED, "--ranks", ranks, "--resume")
            assert "resumed" in p.stdout and "2 rank(s)" in p.stdout, p.stdout[-1500:]
        assert p.returncode == 0, p.stdout[-1500:] + p.stderr[-1500:]
        _BEDS[ranks] = out / "small_strip.h5"
    return _BEDS[ranks]


@pytest.fixture(params=RANKS, ids=lambda r: "%d_rank" % r)
def bed_at_rest(request, tmp_path_factory):
    return request.param, _bed(request.param, tmp_path_factory)


def test_contact_forces_carry_the_weight_of_a_bed_at_rest(bed_at_rest):
    """The contact forces on the beads sum to minus their weight (sphere-sphere pairs cancel, the
    screen carries it all), every branch vector reaches from the centre to the surface, and the
    screen pushes (force along the branch's reverse); on 2 ranks as on 1 (every rank's rows
    gathered, each pair once)."""
    ranks, h5 = bed_at_rest
    import h5py
    with h5py.File(h5, "r") as f:
        fr = f["frames"][sorted(f["frames"])[-1]]
        P, C = fr["particles"], fr["contacts"]
        m, g = P["mass"][...], f.attrs["gravity"]
        r = dict(zip(P["id"][...].tolist(), P["radius"][...]))
        force = C["force"][...]
        wall = C["id2"][...] < 0
        assert np.max(np.abs(P["vel"][...])) < 2e-3                    # at rest
        assert wall.sum() > 10 and (~wall).sum() > 50
        total = force[wall].sum(axis=0)
        weight = m.sum() * g
        assert np.allclose(total, -weight, rtol=0, atol=0.02 * np.abs(weight).max())
        b1 = C["branch1"][...]
        radius = np.array([r[int(i)] for i in C["id1"][...]])
        assert np.allclose(np.linalg.norm(b1, axis=1), radius, rtol=0.01)
        assert np.all(np.sum(force[wall] * b1[wall], axis=1) < 0)      # the screen pushes
        # sphere-sphere: branch2 from the other centre, the two meet at the contact point (the
        # same point or its periodic image: the strip is periodic along x and y here)
        pos = dict(zip(P["id"][...].tolist(), P["pos"][...]))
        pp = ~wall
        c1 = np.array([pos[int(i)] for i in C["id1"][...][pp]]) + b1[pp]
        c2 = np.array([pos[int(i)] for i in C["id2"][...][pp]]) + C["branch2"][...][pp]
        cell = f.attrs["cell"]
        gap = c1 - c2
        per = cell > 0
        gap[:, per] -= np.round(gap[:, per] / cell[per]) * cell[per]
        assert np.allclose(gap, 0, atol=1e-9)
        assert np.any(np.abs(c1 - c2)[:, per] > 0.5 * cell[per].min())   # pairs across the cell were seen
        assert np.all(np.sum(force[pp] * b1[pp], axis=1) < 0)           # at rest: all repulsive


def _contact_counts(h5):
    import h5py
    with h5py.File(h5, "r") as f:
        out = []
        for k in sorted(f["frames"]):
            wall = f["frames"][k]["contacts"]["id2"][...] < 0
            out.append((int((~wall).sum()), int(wall.sum())))
    return np.array(out)


@pytest.mark.skipif(not HAVE_MPIRUN, reason="mpirun (openmpi-bin) is not installed")
def test_two_ranks_count_the_contacts_of_one_rank_on_a_settled_bed(tmp_path_factory):
    """The same settled bed on 1 and 2 ranks (0.3 -> 0.4 s on 2 ranks from the 1-rank run's
    checkpoint): the sphere-sphere and the screen contacts of the last frame agree within a few %
    (a pair lost or counted on both ranks at the sub-domain border would show)."""
    runs = {r: _bed(r, tmp_path_factory) for r in (1, 2)}
    one, two = _contact_counts(runs[1])[-1], _contact_counts(runs[2])[-1]
    assert np.all(np.abs(two - one) <= 0.05 * one + 1), (one, two)
    import h5py
    pairs = []
    for r in (1, 2):
        with h5py.File(runs[r], "r") as f:
            c = f["frames"][sorted(f["frames"])[-1]]["contacts"]
            a, b = c["id1"][...], c["id2"][...]
            pairs.append({(min(i, j), max(i, j)) for i, j in zip(a.tolist(), b.tolist()) if j >= 0})
    assert len(pairs[0] & pairs[1]) >= 0.95 * len(pairs[0])          # the same pairs, mostly


def test_restitution_and_rolling_resistance_on_liggghts():
    """Table 3.1's e (0.1 sphere-sphere, 0.2 sphere-plate) within the damping model's bias,
    on a bar, a cross bar and a crossing of the grid plate; a rolling bead stops where a torque
    mu_r R m g puts it: v0^2 / (2 (5/7) mu_r g), for both rolling models."""
    res = _run_child("from screenlib.liggghts import probes; probes.main(['--only', 'pp,bar,cross,crossing,rolling'])")
    assert 0.085 < res["pp"] < 0.105
    for where in ("bar", "cross", "crossing"):
        assert 0.18 < res[where] < 0.21, (where, res[where])
    assert 0.15 < res["crossing_1m_s"] < 0.2        # a crossing's second, weak contact at 1 m/s
    for model in ("cdt", "mindlin"):
        roll = res["rolling"][model]
        assert roll["stopped_s"] is not None
        assert roll["distance_m"] == pytest.approx(roll["theory_m"], rel=0.02)


def test_a_killed_liggghts_run_resumes_and_loses_at_most_one_export_period(tmp_path):
    out = tmp_path / "kill"
    cmd = [sys.executable, "-m", "screenflow.cli", "run", "examples/small_strip.toml", "--out", str(out),
           "--set", "engine=liggghts", "--set", "duration_s=0.4"]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    ck = out / "small_strip.ckpt.json"
    t0 = time.time()
    while time.time() - t0 < 240:
        if ck.exists() and json.load(open(ck))["time"] >= 0.1:
            break
        time.sleep(0.2)
    else:
        proc.kill()
        pytest.fail("no checkpoint after 240 s")
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    t_ck = json.load(open(ck))["time"]
    p = screenflow("run", "examples/small_strip.toml", "--out", out, "--set", "engine=liggghts",
                   "--set", "duration_s=0.4", "--resume")
    assert p.returncode == 0, p.stderr[-1500:]
    assert "resumed" in p.stdout and "mass balance ok" in p.stdout
    import h5py
    with h5py.File(out / "small_strip.h5", "r") as f:
        times = np.array([f["frames"][k].attrs["time"] for k in sorted(f["frames"])])
        assert f.attrs["status"] == "finished"
        assert np.allclose(np.diff(times), 0.02, atol=1e-4)              # no gap, no repeat
        assert times[-1] == pytest.approx(0.4, abs=1e-4)
        pt = f["passage"]["time"][...]
        assert len(np.unique(f["passage"]["id"][...])) == len(pt)        # no bead removed twice
    assert t_ck >= 0.1


def test_bad_engine_input_is_one_line(tmp_path):
    p = screenflow("run", "examples/small_strip.toml", "--out", tmp_path / "a", "--set", "engine=lammps")
    assert p.returncode == 2 and "engine" in p.stderr and "Traceback" not in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1
    p = screenflow("run", "examples/small_strip.toml", "--out", tmp_path / "b", "--set", "ranks=2")
    assert p.returncode == 2 and "time.ranks" in p.stderr and "Traceback" not in p.stderr
    p = screenflow("run", "examples/small_strip.toml", "--out", tmp_path / "c", "--set", "engine=liggghts",
                   "--set", "liggghts.library=libnot-liggghts.so.3")
    assert p.returncode == 2 and "libnot-liggghts" in p.stderr and "Traceback" not in p.stderr


def test_resume_refuses_another_engine(strip_run, tmp_path):
    """A checkpoint of one engine is not continued by the other (the configuration names it)."""
    from screenlib.scene_spec import config_difference
    from screenlib import config as C
    y = json.loads(C.RunConfig().to_json())
    lg = dict(y, engine="liggghts")
    assert config_difference(y, lg) == "engine"
    old = {k: v for k, v in y.items() if k not in ("engine", "liggghts")}    # written before engines
    assert config_difference(old, y) is None


def test_a_liggghts_run_listens_on_no_port(tmp_path):
    """LIGGGHTS's library initialises MPI even for one process; OpenMPI's singleton would start
    a daemon listening on every interface (launcher.MPI_ENV keeps it isolated).  The run's
    process tree holds no listening TCP socket at any time we look."""
    sys.path.insert(0, os.path.dirname(__file__))
    from netutil import ports_of_tree
    proc = subprocess.Popen([sys.executable, "-m", "screenflow.cli", "run", "examples/small_strip.toml",
                             "--out", str(tmp_path / "p"), "--set", "engine=liggghts", "--set", "duration_s=0.1"],
                            cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    seen, looks = set(), 0
    while proc.poll() is None:
        seen |= ports_of_tree(proc.pid)
        looks += 1
        time.sleep(0.1)
    assert proc.returncode == 0, proc.stderr.read()[-1000:]
    assert looks > 5 and seen == set()


@pytest.mark.skipif(not HAVE_MPIRUN, reason="mpirun (openmpi-bin) is not installed")
def test_two_ranks_give_a_valid_run_with_a_closed_mass_balance_and_each_contact_once(tmp_path):
    """--ranks 2: the engine child on two MPI ranks (each gathers the same global arrays, rank 0
    writes): a valid file, the mass balance closed, every bead once, and the contacts of every
    frame gathered from both ranks: each pair once, between particles of that frame."""
    p = screenflow("run", "examples/small_strip.toml", "--out", tmp_path / "r2", "--set", "engine=liggghts",
                   "--ranks", "2", "--set", "duration_s=0.1")
    assert p.returncode == 0, p.stdout[-1500:] + p.stderr[-1500:]
    assert "mass balance ok" in p.stdout and "2 rank(s)" in p.stdout
    v = screenflow("validate", tmp_path / "r2" / "small_strip.h5")
    assert v.returncode == 0 and ": ok (" in v.stdout, v.stdout + v.stderr
    import h5py
    with h5py.File(tmp_path / "r2" / "small_strip.h5", "r") as f:
        ids = f["frames"][sorted(f["frames"])[-1]]["particles"]["id"][...]
        assert len(ids) > 100 and len(np.unique(ids)) == len(ids)
        n_pairs = 0
        for k in sorted(f["frames"]):
            fr = f["frames"][k]
            ids = fr["particles"]["id"][...]
            a, b = fr["contacts"]["id1"][...], fr["contacts"]["id2"][...]
            wall = b < 0
            assert np.isin(a, ids).all() and np.isin(b[~wall], ids).all()
            key = np.minimum(a[~wall], b[~wall]) * (1 << 31) + np.maximum(a[~wall], b[~wall])
            assert len(np.unique(key)) == len(key)                      # no pair twice
            n_pairs += len(key)
        assert n_pairs > 30


def test_rows_gathered_from_two_ranks_keep_each_pair_once():
    """A pair listed by both ranks ((i, j) on one, (j, i) on the other) is kept once, the first
    row; distinct pairs (one bead with two others, tags beyond 2^30) all stay, in order."""
    from screenlib.liggghts.session import unique_pair_rows
    P = np.array([[7, 3, 0, 1.0, 0, 0], [3, 7, 0, -1.0, 0, 0], [3, 8, 0, 2.0, 0, 0], [8, 3, 0, -2.0, 0, 0],
                  [2**30, 5, 0, 1.0, 0, 0], [5, 2**30 + 1, 0, 1.0, 0, 0]])
    p = unique_pair_rows(P)
    assert p[:, :2].tolist() == [[7, 3], [3, 8], [2**30, 5], [5, 2**30 + 1]]
    assert p[:, 3].tolist() == [1.0, 2.0, 1.0, 1.0]
