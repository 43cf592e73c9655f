"""Resilience (issue 7): kill and resume, cut and corrupt files, live reading, start-up checks,
bad input, closed ports, confined output paths, atomic outputs.  See docs/resilience.md.

The YADE runs are few and small (examples/small_strip.toml, 0.14 s of simulated time): one run
killed with SIGKILL after a checkpoint and resumed through `screenflow run --resume` (read
live and watched for listening sockets throughout), one killed before its first checkpoint.
"""
import ast
import glob
import json
import os
import re
import shutil
import signal
import subprocess
import time
import warnings

import h5py
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from screenflow import batch, cli, launcher
from screenflow.launcher import RUN_SCRIPT, clean_env
from screenlib import config, result, schema
from postproc import io as pio
from postproc import testing

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SMALL = os.path.join(ROOT, "examples", "small_strip.toml")
K = 2                 # checkpoint every K frames
PERIOD = 0.02         # small_strip export.every_s
DURATION = 0.14       # 8 frames: 0, 0.02 ... 0.14
SETS = ["duration_s=%g" % DURATION, "checkpoint_every_frames=%d" % K]


# ---------------------------------------------------------------- helpers
from netutil import listening_ports  # noqa: E402


def frames_of(path):
    """{rounded time: dict(iteration, id, pos, fed, disp)} of the complete frames, + passage."""
    out = {}
    with h5py.File(path, "r", locking=False) as f:
        for name in sorted(f["frames"]):
            g = f["frames"][name]
            if not g.attrs["complete"]:
                continue
            out[round(float(g.attrs["time"]), 9)] = {
                "name": name, "time": float(g.attrs["time"]), "iteration": int(g.attrs["iteration"]),
                "id": g["particles/id"][...], "pos": g["particles/pos"][...],
                "fed": g.attrs["fed"][...], "disp": g["screen/displacement"][...]}
        passage = {k: f["passage"][k][...] for k in f["passage"]}
        cell = f.attrs["cell"][...]
    return out, passage, cell


class LiveReader:
    """Opens the run file with postproc.io.open_run again and again while it is written."""

    def __init__(self, path):
        self.path = path
        self.ok = []          # (n_frames, last time, particles in the last frame)
        self.errors = []      # messages of SchemaErrors (a file caught mid-flush, or not there yet)

    def poll(self):
        if not os.path.exists(self.path):
            return
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                with pio.open_run(self.path) as run:
                    if run.n_frames:
                        fr = run.frame(-1)
                        assert np.all(np.isfinite(fr.particles["pos"]))
                        self.ok.append((run.n_frames, fr.time, fr.n_particles))
        except schema.SchemaError as e:
            self.errors.append(str(e))


def watch(proc, until=None, path=None, timeout=150):
    """Poll a running process: listening ports, live reads of `path`; kill it with SIGKILL as
    soon as until() is true.  Returns (ports seen, LiveReader, killed?)."""
    seen, reader = set(), LiveReader(path) if path else None
    t0 = time.time()
    killed = False
    while proc.poll() is None:
        seen |= listening_ports()
        if reader:
            reader.poll()
        if until is not None and until():
            proc.send_signal(signal.SIGKILL)
            killed = True
            break
        if time.time() - t0 > timeout:
            proc.kill()
            pytest.fail("the run did not finish within %d s" % timeout)
        time.sleep(0.15)
    proc.wait(timeout=60)
    return seen, reader, killed


def run_screen_popen(out, *sets, log=None, extra=()):
    args = [SMALL, "--out", out, "--quiet"]
    for s in sets:
        args += ["--set", s]
    return subprocess.Popen(launcher.yade_command(RUN_SCRIPT, args + list(extra)), env=clean_env(1),
                            stdout=log or subprocess.DEVNULL, stderr=subprocess.STDOUT, cwd=ROOT)


def one_clean_error(r, *words, code=2):
    err = r.stderr + r.stdout
    assert r.returncode == code, (r.returncode, err[-2000:])
    assert "Traceback" not in err, err[-2000:]
    for w in words:
        assert w in err, (w, err[-2000:])


# ================================================================ 1. kill and resume (YADE)
@pytest.fixture(scope="module")
def killed_and_resumed(tmp_path_factory, screenflow):
    out = str(tmp_path_factory.mktemp("kill"))
    h5 = os.path.join(out, "small_strip.h5")
    ck = os.path.join(out, "small_strip.ckpt.json")
    ports_before = listening_ports()

    def after_checkpoint():          # a checkpoint at >= 0.06 s and a frame written after it
        try:
            with open(ck) as fh:
                t_ck = json.load(fh)["time"]
            with h5py.File(h5, "r", locking=False) as f:
                n = len(f["frames"])
        except (OSError, ValueError, KeyError):
            return False
        return t_ck > 0.05 and n >= 5

    log1 = open(os.path.join(out, "killed.log"), "w")
    p = run_screen_popen(out, *SETS, log=log1)
    seen1, live1, killed = watch(p, until=after_checkpoint, path=h5)
    log1.close()
    assert killed, "the run finished before it could be killed:\n" + open(log1.name).read()[-2000:]
    assert p.returncode == -signal.SIGKILL
    shutil.copy(h5, h5 + ".killed")
    with open(ck) as fh:
        ckd = json.load(fh)
    keep = str(tmp_path_factory.mktemp("ckscene"))      # the resumed run replaces it later
    scene_copy = shutil.copy(os.path.join(out, ckd["scene"]), keep)
    leftovers = sorted(os.listdir(out))
    # resume through the user's command (venv -> launcher -> YADE)
    log2 = open(os.path.join(out, "resume.log"), "w")
    cmd = screenflow.cmd("run", SMALL, "--out", out, "--resume")
    for s in SETS:
        cmd += ["--set", s]
    q = subprocess.Popen(cmd, stdout=log2, stderr=subprocess.STDOUT, cwd=ROOT)
    seen2, live2, _ = watch(q, path=h5)
    log2.close()
    resume_log = open(log2.name).read()
    assert q.returncode == 0, resume_log[-3000:]
    return {"out": out, "h5": h5, "ck": ckd, "scene_copy": scene_copy, "ports": (seen1 | seen2) - ports_before,
            "live": (live1, live2), "resume_log": resume_log, "leftovers": leftovers}


@pytest.mark.yade
def test_resume_after_sigkill_validates_times_strictly_increasing_uniform(killed_and_resumed):
    r = killed_and_resumed
    s = schema.validate(r["h5"])
    assert s["status"] == "finished" and not s["incomplete"]
    fr, _, _ = frames_of(r["h5"])
    t = np.array(sorted(fr))
    assert np.all(np.diff(t) > 0)
    assert np.allclose(np.diff(t), PERIOD, atol=1e-4), t          # none lost, none doubled
    assert len(t) == round(DURATION / PERIOD) + 1 and t[-1] == pytest.approx(DURATION, abs=1e-4)
    it = np.array([fr[k]["iteration"] for k in sorted(fr)])
    assert np.all(np.diff(it) > 0)
    assert "resumed" in r["resume_log"]


@pytest.mark.yade
def test_frames_up_to_checkpoint_kept_verbatim(killed_and_resumed):
    r = killed_and_resumed
    before, _, _ = frames_of(r["h5"] + ".killed")
    after, _, _ = frames_of(r["h5"])
    t_ck = r["ck"]["time"]
    kept = [t for t in before if t <= t_ck + 1e-9]
    assert any(abs(t - t_ck) < 1e-9 for t in kept), "no frame at the checkpoint time"
    for t in kept:
        assert before[t]["name"] == after[t]["name"]
        assert before[t]["iteration"] == after[t]["iteration"]
        assert np.array_equal(before[t]["id"], after[t]["id"])
        assert np.array_equal(before[t]["pos"], after[t]["pos"])


@pytest.mark.yade
def test_at_most_k_periods_recomputed_and_recomputation_matches(killed_and_resumed):
    """The frames the killed run wrote after its checkpoint are recomputed by the resumed run:
    at most K = checkpoint_every_frames of them, and (one thread, deterministic) the same
    states: the checkpoint continues the run exactly, it does not integrate a step twice."""
    r = killed_and_resumed
    before, _, _ = frames_of(r["h5"] + ".killed")
    after, _, _ = frames_of(r["h5"])
    t_ck = r["ck"]["time"]
    redo = [t for t in before if t > t_ck + 1e-9]
    assert 1 <= len(redo) <= K, redo
    dev = []
    for t in redo:
        a, b = before[t], after[t]
        assert a["iteration"] == b["iteration"]
        assert np.array_equal(a["id"], b["id"])
        dev.append(float(np.max(np.abs(a["pos"] - b["pos"]))))
        assert dev[-1] < 1e-9
    print("checkpoint t = %.4f s; killed file had %d frames; recomputed %d frame(s) %s, "
          "max |dx| = %s m" % (t_ck, len(before), len(redo), redo, dev))


@pytest.mark.yade
def test_checkpoint_scene_equals_frame_at_checkpoint(killed_and_resumed, tmp_path):
    """Load the saved scene in YADE and compare its spheres with the frame written then."""
    r = killed_and_resumed
    scene = r["scene_copy"]
    drv = tmp_path / "load.py"
    drv.write_text(
        "import json, sys\nfrom screenlib.yadeenv import import_yade\nyade = import_yade(threads=1)\n"
        "O = yade.wrapper.Omega()\nO.load(sys.argv[1])\n"
        "rows = [(b.id, tuple(b.state.pos)) for b in O.bodies if isinstance(b.shape, yade.wrapper.Sphere)]\n"
        "from screenlib import result\nresult.emit({'time': O.time, 'iter': O.iter, 'rows': rows})\n")
    p = launcher.run_yade_script(str(drv), [scene], stream=False, timeout=120)
    assert p.returncode == 0, p.stderr[-2000:]
    res = result.parse(p.stdout)
    before, _, cell = frames_of(r["h5"] + ".killed")
    fr = min(before.values(), key=lambda x: abs(x["time"] - res["time"]))
    assert fr["time"] == pytest.approx(res["time"], abs=1e-12) and fr["iteration"] == res["iter"]
    ids = np.array([row[0] for row in res["rows"]])
    raw = np.array([row[1] for row in res["rows"]])
    order = np.argsort(ids)
    assert np.array_equal(ids[order], np.sort(fr["id"]))
    pos = fr["pos"][np.argsort(fr["id"])]
    d = pos - raw[order]
    for k in range(3):                      # the file wraps positions into the periodic cell
        if cell[k] > 0:
            d[:, k] -= np.round(d[:, k] / cell[k]) * cell[k]
    assert np.max(np.abs(d)) < 1e-12


@pytest.mark.yade
def test_mass_balance_every_frame_and_passage_not_doubled(killed_and_resumed):
    r = killed_and_resumed
    fr, passage, _ = frames_of(r["h5"])
    for t, x in fr.items():
        gone = int(np.sum(passage["time"] <= x["time"] + 1e-12))
        assert int(x["fed"].sum()) == len(x["id"]) + gone, t
    assert len(np.unique(passage["id"])) == len(passage["id"]), "a particle left twice"
    assert np.all(np.diff(passage["time"]) >= 0)


@pytest.mark.yade
def test_checkpoints_leave_no_temporaries(killed_and_resumed):
    r = killed_and_resumed
    names = r["leftovers"]                  # the folder of the killed run
    assert not [n for n in names if ".tmp" in n], names
    scenes = [n for n in names if n.endswith(".yade.bin") and ".tmp" not in n]
    assert len(scenes) == 1, names          # the previous scene is removed once replaced
    assert r["ck"]["scene"] == scenes[0]
    # once the resumed run has finished, its checkpoints are gone too
    assert not [n for n in os.listdir(r["out"]) if ".ckpt" in n], os.listdir(r["out"])


@pytest.mark.yade
def test_live_read_while_yade_writes(killed_and_resumed):
    """open_run (no file locking) on the file being written, again and again, reading the
    last frame: it succeeds, and the number of frames only grows within a run."""
    r = killed_and_resumed
    n_ck = r["ck"]["state"]["frames"]               # frames up to the checkpoint
    for k, live in enumerate(r["live"]):
        assert len(live.ok) >= 3, (live.ok, live.errors[:3])
        n = [x[0] for x in live.ok]
        if k == 1:      # the resume first drops the frames after the checkpoint, once
            while n and n[0] > n_ck:
                n.pop(0)
            assert n and min(n) >= n_ck
        assert n == sorted(n), n
        assert all(x[2] > 0 for x in live.ok)
        # a read that catches the writer mid-flush fails with one SchemaError, never worse
        assert len(live.errors) <= len(live.ok), live.errors[:5]
        print("live read, %s run: %d good opens (frames %d..%d), %d failed opens %s" % (
            ("killed", "resumed")[k], len(live.ok), live.ok[0][0], live.ok[-1][0], len(live.errors),
            live.errors[:1]))


@pytest.mark.yade
def test_no_tcp_port_opened_by_screenflow_run(killed_and_resumed):
    assert killed_and_resumed["ports"] == set()


@pytest.mark.yade
def test_resume_before_any_checkpoint_restarts_cleanly(tmp_path):
    """Killed before its first checkpoint: --resume says so and starts again from t = 0."""
    out = str(tmp_path)
    h5 = os.path.join(out, "small_strip.h5")

    def first_frame():
        try:
            with h5py.File(h5, "r", locking=False) as f:
                return len(f["frames"]) >= 1
        except (OSError, KeyError):
            return False

    sets = ["duration_s=0.04", "checkpoint_every_frames=50"]
    p = run_screen_popen(out, *sets)
    _, _, killed = watch(p, until=first_frame)
    assert killed and not os.path.exists(os.path.join(out, "small_strip.ckpt.json"))
    args = [SMALL, "--out", out, "--quiet", "--resume"] + sum((["--set", s] for s in sets), [])
    r = launcher.run_yade_script(RUN_SCRIPT, args, stream=False, timeout=150)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "no checkpoint yet" in r.stderr and "restarting the run from t = 0" in r.stderr
    fr, _, _ = frames_of(h5)
    assert np.allclose(sorted(fr), [0.0, 0.02, 0.04], atol=1e-4)
    assert schema.validate(h5)["status"] == "finished"
    # a resume with another configuration is refused, not silently restarted
    assert not os.path.exists(os.path.join(out, "small_strip.ckpt.json"))
    r = launcher.run_yade_script(RUN_SCRIPT, args + ["--set", "frequency_hz=7"], stream=False, timeout=60)
    assert r.returncode == 2 and "frequency_hz" in r.stderr and "Traceback" not in r.stderr
    assert os.path.exists(h5)


# ================================================================ 2. cut and corrupt files
SPECIES = [{"name": "small", "radius": 1e-3, "density": 2500.0}]


def make_run(path):
    """6 frames (t = 0 ... 0.5 s) of 300 spheres, a passage row flushed before frame 1 as in a
    run (postproc.testing)."""
    return testing.make_run(path, "strip", bed=(10, 6, 5), times=0.1 * np.arange(6), config={"a": 1},
                            species=SPECIES, fed=(300,), passage=[(0.05, None, None, 1, 0)], dt=1e-5)


def last_frame_offset(path):
    """Byte offset where the last frame's particle data starts."""
    with h5py.File(path, "r") as f:
        g = f["frames"][sorted(f["frames"])[-1]]["particles"]
        return min(g[k].id.get_offset() for k in g if g[k].id.get_offset() is not None)


def test_incomplete_last_frame_opens_up_to_previous_frame_with_its_name(tmp_path, screenflow):
    path = make_run(tmp_path / "r.h5")
    with h5py.File(path, "a") as f:
        f["frames/000005"].attrs["complete"] = 0
    with pytest.warns(RuntimeWarning, match=r"frame 000005 is incomplete.*up to frame 000004"):
        run = pio.open_run(path)
    assert run.n_frames == 5 and run.frame(-1).time == pytest.approx(0.4)
    run.close()
    with pytest.raises(schema.SchemaError, match=r"frames/000005: incomplete.*last complete frame is 000004"):
        schema.validate(path)
    r = screenflow("validate", path)
    one_clean_error(r, "INVALID", "000005", "000004", "--allow-incomplete", code=1)
    r = screenflow("validate", "--allow-incomplete", path)
    one_clean_error(r, "ok (5 frames", "000005 incomplete", "up to frame 000004", code=0)


@pytest.mark.parametrize("cut", ["into_last_frame", "tail_bytes"])
def test_file_cut_short_opens_up_to_last_complete_frame(tmp_path, cut, screenflow):
    path = make_run(tmp_path / "r.h5")
    ref = pio.open_run(path)
    ref_pos = [ref.frame(i).particles["pos"] for i in range(ref.n_frames)]
    ref.close()
    size = os.path.getsize(path)
    new = last_frame_offset(path) + 100 if cut == "into_last_frame" else size - 1000
    with open(path, "r+b") as fh:
        fh.truncate(new)
    with pytest.warns(RuntimeWarning, match=r"cut short \(%d of %d bytes\), frames 000005 lost; "
                      r"reading its 5 complete frames up to 000004" % (new, size)):
        run = pio.open_run(path)
    assert run.n_frames == 5 and run.lost_frames == ["000005"]
    for i in range(5):
        assert np.array_equal(run.frame(i).particles["pos"], ref_pos[i])
    assert len(run.passage["time"]) == 1
    run.close()
    with pytest.raises(schema.SchemaError, match="000005.*last complete frame is 000004.*cut short"):
        schema.validate(path)
    one_clean_error(screenflow("validate", path), "INVALID", "000005", "cut short", code=1)
    one_clean_error(screenflow("validate", "--allow-incomplete", path), "ok (5 frames",
                    "up to frame 000004", "cut short", code=0)


def test_file_cut_to_its_first_bytes_gives_one_clear_error(tmp_path, screenflow):
    path = make_run(tmp_path / "r.h5")
    with open(path, "r+b") as fh:
        fh.truncate(3000)
    with pytest.raises(schema.SchemaError, match="r.h5"):
        pio.open_run(path)
    one_clean_error(screenflow("validate", path), "INVALID", "r.h5", code=1)


def test_garbage_and_appended_garbage(tmp_path, screenflow):
    g = tmp_path / "garbage.h5"
    g.write_bytes(os.urandom(20000))
    with pytest.raises(schema.SchemaError, match="not a readable HDF5 file"):
        pio.open_run(g)
    one_clean_error(screenflow("validate", g), "garbage.h5: INVALID: ", "not a readable HDF5", code=1)
    empty = tmp_path / "empty.h5"
    empty.write_bytes(b"")
    one_clean_error(screenflow("validate", empty, tmp_path / "missing.h5", tmp_path),
                    "empty.h5: INVALID", "missing.h5: INVALID: ", "no such file", "is a folder", code=1)
    # junk after the end of a good file (a writer killed while extending it): still readable
    path = make_run(tmp_path / "r.h5")
    with open(path, "ab") as fh:
        fh.write(os.urandom(5000))
    assert schema.validate(path)["n_frames"] == 6
    # garbage over the last frame's header region makes that frame unreadable, not the file
    path2 = make_run(tmp_path / "r2.h5")
    with open(path2, "r+b") as fh:
        fh.seek(last_frame_offset(path2) - 2000)
        fh.write(b"\xff" * 1500)
    try:
        s = schema.validate(path2, allow_incomplete_last=True)
    except schema.SchemaError as e:              # one clean error naming the item is fine too
        assert "frames/" in str(e) or "unreadable" in str(e)
    else:
        assert s["n_frames"] >= 5


@pytest.mark.parametrize("damage, words", [
    ("schema", "root attribute 'schema' is 'other/2'"),
    ("dataset", "frames/000002/particles: missing dataset 'vel'"),
    ("group", "group /passage is missing"),
    ("attr", "root attribute 'dt' is missing"),
    ("dtype", "frames/000001/particles/pos: dtype"),
    ("foreign", "root attribute 'schema' is missing"),
])
def test_hdf5_written_by_someone_else(tmp_path, damage, words, screenflow):
    path = make_run(tmp_path / "r.h5")
    if damage == "foreign":
        os.remove(path)
        with h5py.File(path, "w") as f:
            f["data"] = np.arange(3)
    else:
        with h5py.File(path, "a") as f:
            if damage == "schema":
                f.attrs["schema"] = "other/2"
            elif damage == "dataset":
                del f["frames/000002/particles/vel"]
            elif damage == "group":
                del f["passage"]
            elif damage == "attr":
                del f.attrs["dt"]
            elif damage == "dtype":
                del f["frames/000001/particles/pos"]
                f["frames/000001/particles/pos"] = np.array([[b"a", b"b", b"c"]] * 300)
    if damage in ("dataset", "dtype"):
        # a frame's tables are checked when the frame is read (open_run checks the header and
        # each frame's marks: a long run opens in a fraction of a full validate)
        with pio.open_run(path) as run, pytest.raises(schema.SchemaError, match=re.escape(words)):
            for i in range(run.n_frames):
                run.frame(i)
        one_clean_error(screenflow("post", "profile", path, "--out", tmp_path / "cg", "--t0", "0",
                                   "--width", "2e-3"), words)
        assert not (tmp_path / "cg").exists() or not any((tmp_path / "cg").iterdir())
    else:
        with pytest.raises(schema.SchemaError, match=re.escape(words)):
            pio.open_run(path)
    one_clean_error(screenflow("validate", path), "INVALID", words, code=1)


def test_open_run_checks_marks_but_reads_tables_lazily(tmp_path):
    """open_run refuses a frame whose marks break the contract (time not increasing) at once,
    and a frame whose tables do only when that frame is read; the other frames stay readable."""
    path = make_run(tmp_path / "r.h5")
    with h5py.File(path, "a") as f:
        f["frames/000002"].attrs["time"] = 0.0
    with pytest.raises(schema.SchemaError, match="does not increase"):
        pio.open_run(path)
    path = make_run(tmp_path / "s.h5")
    with h5py.File(path, "a") as f:
        del f["frames/000001/contacts/force"]
    with pio.open_run(path) as run:
        n = run.n_frames
        assert n >= 3 and len(run.times) == n and np.all(np.diff(run.times) > 0)
        run.frame(0), run.frame(n - 1)
        with pytest.raises(schema.SchemaError, match="s.h5: frames/000001/contacts: missing dataset 'force'"):
            run.frame(1)


# ================================================================ 3 (docs) / 4. start-up checks
def test_unwritable_output_folder_fails_at_start(tmp_path, screenflow):
    f = tmp_path / "a_file"
    f.write_text("x")
    r = screenflow("run", SMALL, "--out", f / "sub")
    one_clean_error(r, "cannot create the output folder", "a_file")
    r = screenflow("run", SMALL, "--out", "/proc/screenflow_out")
    one_clean_error(r, "/proc/screenflow_out")
    r = screenflow("run", SMALL, "--out", f)
    one_clean_error(r, "is not a folder")


def test_low_free_space_fails_at_start(tmp_path, screenflow):
    env = {"SCREENFLOW_MIN_FREE_MB": "1e12"}
    r = screenflow("run", SMALL, "--out", tmp_path / "o", env=env)
    one_clean_error(r, "MB free in", "SCREENFLOW_MIN_FREE_MB")
    one_clean_error(screenflow("run", SMALL, "--out", tmp_path / "o", env={"SCREENFLOW_MIN_FREE_MB": "lots"}),
                    "SCREENFLOW_MIN_FREE_MB", "megabytes")
    # refused at the start: before the output folder (let alone a run file) was made
    assert not os.path.exists(tmp_path / "o")


@pytest.mark.yade
def test_low_free_space_fails_at_start_in_run_screen(tmp_path):
    """The YADE-side entry script checks too (the variable passes the clean environment),
    before YADE is imported."""
    args = [SMALL, "--out", tmp_path / "o"]
    r = launcher.run_yade_script(RUN_SCRIPT, args, stream=False, timeout=60,
                                 extra_env={"SCREENFLOW_MIN_FREE_MB": "1e12"})
    one_clean_error(r, "MB free in", "SCREENFLOW_MIN_FREE_MB")
    assert "SCREENFLOW_MIN_FREE_MB" in launcher.KEEP_VARS
    f = tmp_path / "file"
    f.write_text("")
    r = launcher.run_yade_script(RUN_SCRIPT, [SMALL, "--out", f / "x"], stream=False, timeout=60)
    one_clean_error(r, "cannot create the output folder")


def test_check_output_dir_low_space_real_path(tmp_path, monkeypatch):
    assert cli.check_output_dir(str(tmp_path / "ok")) is None
    monkeypatch.setenv("SCREENFLOW_MIN_FREE_MB", str(shutil.disk_usage(tmp_path).free / 2**20 + 10))
    assert "MB free" in cli.check_output_dir(str(tmp_path / "ok"))
    monkeypatch.setenv("SCREENFLOW_MIN_FREE_MB", "0")
    assert cli.check_output_dir(str(tmp_path / "ok")) is None


# ================================================================ 5. bad input
BAD_CONFIGS = {
    "syntax": ("[feed\nrate_per_s = 1\n", "not valid TOML"),
    "unknown_key": ("[feed]\nrate_per_sec = 1.0\n", "feed.rate_per_sec"),
    "unknown_section": ("[feeder]\nx = 1\n", "'feeder'"),
    "wrong_type": ("[feed]\nrate_per_s = \"fast\"\n", "feed.rate_per_s"),
    "out_of_range": ("[vibration]\nfrequency_hz = -4.0\n", "vibration.frequency_hz"),
    "not_a_table": ("feed = 3\n", "[feed] must be a table"),
}


@pytest.mark.parametrize("kind", sorted(BAD_CONFIGS))
def test_bad_config_one_clear_error(tmp_path, kind, capsys):
    text, words = BAD_CONFIGS[kind]
    cfg = tmp_path / "bad.toml"
    cfg.write_text(text)
    code = cli.main(["run", str(cfg), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2 and words in err and err.count("\n") == 1, err


def test_bad_config_files_and_arguments(tmp_path, capsys):
    latin = tmp_path / "latin1.toml"
    latin.write_bytes("name = \"caf\xe9\"\n".encode("latin-1"))
    cases = [
        (["run", str(latin)], "not UTF-8"),
        (["run", str(tmp_path / "nope.toml")], "does not exist"),
        (["run", str(tmp_path)], "does not exist"),
        (["run", SMALL, "--threads", "0"], "--threads must be >= 1"),
        (["run", SMALL, "--set", "frequency_hz"], "--set expects key=value"),
        (["run", SMALL, "--set", "frequency=4"], "unknown key 'frequency'"),
        (["run", SMALL, "--set", "frequency_hz=fast"], "vibration.frequency_hz"),
    ]
    for argv, words in cases:
        code = cli.main(argv + ["--out", str(tmp_path / "o")])
        err = capsys.readouterr().err
        assert code == 2 and words in err and "Traceback" not in err, (argv, err)
    for argv in (["run", SMALL, "--threads", "abc"], ["frobnicate"], ["run"]):
        with pytest.raises(SystemExit) as e:      # argparse: usage line + message, exit 2
            cli.main(argv)
        assert e.value.code == 2
        assert "error:" in capsys.readouterr().err


def test_bad_config_via_the_real_command(tmp_path, screenflow):
    cfg = tmp_path / "bad.toml"
    cfg.write_text("[feed]\nrate_per_s = [1, 2]\n")
    one_clean_error(screenflow("run", cfg, "--out", tmp_path / "o"), "feed.rate_per_s")
    one_clean_error(screenflow("run", SMALL, "--threads", "0"), "--threads")


BAD_TABLES = {
    "columns": ("description frequency_hz\nf4 4 5\n", ":2: 3 values for 2 columns"),
    "unknown": ("description freq\nf4 4\n", ":2: unknown key 'freq'"),
    "value": ("description frequency_hz\nf4 four\n", ":2: vibration.frequency_hz"),
    "escape": ("description frequency_hz\n../evil 4\n", "not a safe folder name"),
    "absolute": ("description frequency_hz\n/tmp/evil 4\n", "not a safe folder name"),
    "repeat_first": ("description frequency_hz\nf4 =\n", "no previous row"),
    "empty": ("# nothing\n", "is empty"),
}


@pytest.mark.parametrize("kind", sorted(BAD_TABLES))
def test_bad_table_one_clear_error(tmp_path, kind, capsys):
    text, words = BAD_TABLES[kind]
    t = tmp_path / "t.table"
    t.write_text(text)
    code = cli.main(["batch", str(t), "--base", SMALL, "--out", str(tmp_path / "o"), "--dry-run"])
    err = capsys.readouterr().err
    assert code == 2 and words in err and "Traceback" not in err, err
    assert not (tmp_path / "o" / ".." / "evil").exists() and not os.path.exists("/tmp/evil")


def test_batch_output_folder_under_a_file(tmp_path, capsys):
    t = tmp_path / "t.table"
    t.write_text("description frequency_hz\nf4 4\n")
    (tmp_path / "f").write_text("")
    code = cli.main(["batch", str(t), "--base", SMALL, "--out", str(tmp_path / "f" / "o"), "--dry-run"])
    err = capsys.readouterr().err
    assert code == 2 and "Not a directory" in err and "Traceback" not in err


ARG = st.one_of(st.sampled_from(["run", "validate", "batch", "--out", "--threads", "--set", "--resume",
                                 "--allow-incomplete", "--base", "--jobs", "--dry-run", "0", "-1", "abc",
                                 "frequency_hz=", "=", "frequency_hz=4", "x=y", SMALL, "/nonexistent",
                                 "/proc", ""]),
                st.text(min_size=0, max_size=12))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(argv=st.lists(ARG, max_size=6))
def test_cli_fuzz_never_tracebacks(argv, monkeypatch, tmp_path_factory):
    """Random command lines: an exit code or argparse's SystemExit(2), nothing else.  The
    launcher is stubbed (no YADE), the output goes to a scratch folder."""
    monkeypatch.setattr(launcher, "run_config", lambda *a, **k: 0)
    monkeypatch.chdir(tmp_path_factory.mktemp("fuzz"))
    try:
        code = cli.main(list(argv))
    except SystemExit as e:
        assert e.code in (0, 2), argv
    else:
        assert isinstance(code, int), argv


# ================================================================ 6. security
def test_job_paths_cannot_escape_output_folder(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (tmp_path / "elsewhere").mkdir()
    os.symlink(tmp_path / "elsewhere", out / "link")
    for name in ("../x", "..", "a/../../x", "/etc", "link", "link/inner"):
        with pytest.raises(batch.TableError, match="escapes the output folder"):
            batch.safe_job_dir(str(out), name)
    assert batch.safe_job_dir(str(out), "ok").startswith(os.path.realpath(out))
    # a table row named like the symlink passes the name check; the folder check stops it
    t = tmp_path / "t.table"
    t.write_text("description frequency_hz\nlink 4\n")
    jobs = batch.jobs_from_table(t, base=SMALL)
    with pytest.raises(batch.TableError, match="escapes"):
        batch.run_batch(t, str(out), base=SMALL, jobs=1)
    assert jobs[0].name == "link" and os.listdir(tmp_path / "elsewhere") == []


def _python_files():
    for d in ("screenlib", "yade_scripts", "postproc"):
        yield from glob.glob(os.path.join(ROOT, d, "**", "*.py"), recursive=True)


def test_nothing_evaluates_text_as_python():
    bad = []
    for fn in _python_files():
        tree = ast.parse(open(fn).read(), fn)
        for node in ast.walk(tree):
            if isinstance(node, ast.Call):
                f = node.func
                name = f.id if isinstance(f, ast.Name) else f.attr if isinstance(f, ast.Attribute) else ""
                if isinstance(f, ast.Attribute) and isinstance(f.value, ast.Name) and f.value.id == "re":
                    continue                        # re.compile: a regular expression
                if name in ("eval", "exec", "compile", "literal_eval", "execfile", "runpy", "run_path"):
                    bad.append("%s:%d %s" % (os.path.relpath(fn, ROOT), node.lineno, name))
                if name in ("load", "loads") and isinstance(f, ast.Attribute) and \
                        isinstance(f.value, ast.Name) and f.value.id in ("pickle", "marshal", "yaml"):
                    bad.append("%s:%d %s.%s" % (os.path.relpath(fn, ROOT), node.lineno, f.value.id, name))
    assert bad == []


def test_pyrunner_commands_are_constants():
    """The only Python text YADE executes is the PyRunner commands: constant strings."""
    fn = os.path.join(ROOT, "screenlib", "scene.py")
    tree = ast.parse(open(fn).read())
    consts = {t.id: n.value.value for n in tree.body if isinstance(n, ast.Assign)
              for t in n.targets if isinstance(t, ast.Name) and isinstance(n.value, ast.Constant)}
    calls = [n for n in ast.walk(tree) if isinstance(n, ast.Call) and getattr(n.func, "attr", "") == "PyRunner"]
    assert len(calls) >= 3
    for c in calls:
        cmd = [k.value for k in c.keywords if k.arg == "command"]
        assert len(cmd) == 1 and isinstance(cmd[0], ast.Name) and cmd[0].id in consts, ast.dump(c)
        assert re.fullmatch(r"import screenlib\.scene as _s; _s\.HOOKS\.\w+\(\)", consts[cmd[0].id])
    for fn in _python_files():
        if "PyRunner(" in open(fn).read():
            assert fn.endswith(os.path.join("screenlib", "scene.py")), fn


# ================================================================ 7. atomic outputs
class Boom(RuntimeError):
    pass


def _fail_rename(monkeypatch, module):
    def boom(*a, **k):
        raise Boom("disk full (simulated)")
    monkeypatch.setattr(module.os, "replace", boom)


def test_vtk_outputs_are_atomic(tmp_path, monkeypatch):
    from postproc import vtkio
    pvd = tmp_path / "s.pvd"
    vtkio.write_pvd(pvd, [(0.0, tmp_path / "a.vti")])
    old = pvd.read_bytes()
    # the writer fails half-way: the old file stays, no temporary is left
    real_open = open

    def half_open(path, mode="r", *a, **k):
        fh = real_open(path, mode, *a, **k)
        if "w" in mode:
            fh.write("<partial")
            raise Boom("killed mid-write")
        return fh
    monkeypatch.setattr("builtins.open", half_open)
    with pytest.raises(Boom):
        vtkio.write_pvd(pvd, [(1.0, tmp_path / "b.vti")])
    monkeypatch.undo()
    assert pvd.read_bytes() == old
    assert sorted(os.listdir(tmp_path)) == ["s.pvd"]
    # a table and a grid: the final name is only ever reached by the rename
    tab = tmp_path / "t.csv"
    vtkio.write_table(tab, {"z": np.arange(3.0)})
    old = tab.read_bytes()
    _fail_rename(monkeypatch, vtkio)
    with pytest.raises(Boom):
        vtkio.write_table(tab, {"z": np.arange(5.0)})
    monkeypatch.undo()
    assert tab.read_bytes() == old
    pytest.importorskip("pyvista")
    vti = tmp_path / "g.vti"
    x = np.linspace(0, 1, 3)
    vtkio.write_grid(vti, x, x, x, {"phi": np.zeros((3, 3, 3))})
    old = vti.read_bytes()
    _fail_rename(monkeypatch, vtkio)
    with pytest.raises(Boom):
        vtkio.write_grid(vti, x, x, x, {"phi": np.ones((3, 3, 3))})
    monkeypatch.undo()
    assert vti.read_bytes() == old


def test_report_writer_is_atomic(tmp_path, monkeypatch):
    from postproc import report       # the study and positions reports' one writer
    p = str(tmp_path / "report.md")
    report.write_text(p, "old report\n")
    _fail_rename(monkeypatch, report)
    with pytest.raises(Boom):
        report.write_text(p, "new report\n")
    monkeypatch.undo()
    assert open(p).read() == "old report\n"


def test_batch_summary_and_job_config_are_atomic(tmp_path, monkeypatch):
    out = tmp_path / "o"
    out.mkdir()
    (out / "batch-summary.md").write_text("old summary\n")
    monkeypatch.setattr(batch, "run_batch", lambda *a, **k: {"j": ("ok", 0, 1.0, "")})
    _fail_rename(monkeypatch, batch)
    a = batch.argparse.Namespace(table="t", out=str(out), base=None, jobs=1, timeout=None, dry_run=False)
    with pytest.raises(Boom):
        batch.cmd_batch(a)
    monkeypatch.undo()
    assert (out / "batch-summary.md").read_text() == "old summary\n"
    # config.toml of a job folder: a failing writer leaves the previous one
    job = batch.Job(2, "j", {}, SMALL, 1, config.load(SMALL))
    jd = out / "j"
    jd.mkdir()
    (jd / "config.toml").write_text("old = 1\n")
    monkeypatch.setattr(batch.cfgmod, "dump_toml", lambda cfg: (_ for _ in ()).throw(Boom("mid-write")))
    with pytest.raises(Boom):
        batch._run_job(job, str(out), timeout=1)
    assert (jd / "config.toml").read_text() == "old = 1\n"


def test_checkpoint_is_atomic(tmp_path, monkeypatch):
    """Session.checkpoint with a stand-in for YADE's Omega: the scene goes to a temporary name
    then is renamed; the JSON sidecar too; a failure while writing either keeps the previous
    checkpoint usable (the JSON still names a scene that exists)."""
    from screenlib import scene

    class FakeO:
        time, iter = 0.5, 1000

        def save(self, path):
            assert ".tmp" in os.path.basename(path)
            with open(path, "w") as fh:
                fh.write("scene at %d" % self.iter)

    class FakeYade:
        class wrapper:
            _o = FakeO()

            @staticmethod
            def Omega():
                return FakeYade.wrapper._o

    cfg = config.load(SMALL)
    out = str(tmp_path / "small_strip.h5")
    sess = scene.Session(cfg, out, FakeYade, 1e-5, {"pwave_dt": 1e-5}, quiet=True)
    sess.checkpoint()
    jpath = scene.checkpoint_json(out)
    first = json.load(open(jpath))
    assert os.path.exists(tmp_path / first["scene"])
    FakeYade.wrapper._o.iter = 2000

    real_dump = json.dump

    def dump_then_die(obj, fh, *a, **k):
        fh.write('{"scene": "half')
        raise Boom("killed while writing the sidecar")
    monkeypatch.setattr(scene.json, "dump", dump_then_die)
    with pytest.raises(Boom):
        sess.checkpoint()
    monkeypatch.setattr(scene.json, "dump", real_dump)
    assert json.load(open(jpath)) == first                   # the old sidecar, intact
    assert os.path.exists(tmp_path / first["scene"])         # and its scene
    # the scene save itself fails: nothing changes either
    FakeYade.wrapper._o.iter = 3000
    monkeypatch.setattr(FakeO, "save", lambda self, p: (_ for _ in ()).throw(Boom("O.save failed")))
    with pytest.raises(Boom):
        sess.checkpoint()
    assert json.load(open(jpath)) == first
    monkeypatch.undo()
    FakeYade.wrapper._o.iter = 4000
    sess.checkpoint()                                         # next good one replaces both
    new = json.load(open(jpath))
    assert new["iteration"] == 4000 and os.path.exists(tmp_path / new["scene"])
    assert not os.path.exists(tmp_path / first["scene"])
