"""The YADE scene, for real: YADE runs in /usr/bin/python3 subprocesses (clean environment,
every one with a timeout); this side (the venv) reads their JSON output and the run files."""
import json
import math
import os

import h5py
import numpy as np
import pytest

from screenlib import schema

pytestmark = pytest.mark.yade
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SMALL = os.path.join(ROOT, "examples", "small_strip.toml")


from conftest import _run_screen as run_screen  # noqa: E402,F401  (tests/test_positions.py imports it from here)


def frames(path):
    with h5py.File(path, "r") as f:
        out = []
        for name in sorted(f["frames"]):
            g = f["frames"][name]
            d = {"time": g.attrs["time"], "fed": g.attrs["fed"][...]}
            for grp in ("particles", "contacts", "screen"):
                d[grp] = {k: g[grp][k][...] for k in g[grp]}
            out.append(d)
        passage = {k: f["passage"][k][...] for k in f["passage"]}
        attrs = dict(f.attrs)
    return out, passage, attrs


def assert_large_above_plate(fr, x0, x1, oz=0.03):
    """Every large bead over the plate (x0 + r < x < x1 - r) has its centre above the plate's
    top face (strip: z = oz, moved by the screen displacement) by more than half its radius
    (a bead resting in a hole: 0.71 r): none sank into or fell through a bar."""
    for x in fr:
        P = x["particles"]
        r = P["radius"]
        big = (P["species"] == 1) & (P["pos"][:, 0] > x0 + r) & (P["pos"][:, 0] < x1 - r)
        z = P["pos"][big, 2] - oz - x["screen"]["displacement"][2]
        assert big.sum() > 0 and np.all(z > 0.5 * r[big]), (x["time"], z.min())


# ---------------------------------------------------------------- restitution
@pytest.fixture(scope="module")
def restitution(yade_driver):
    return yade_driver("restitution.py", "0.5")


def test_restitution_sphere_on_bar(restitution):
    assert restitution["wall_bar_contacts"] == 1
    assert restitution["wall_bar"] == pytest.approx(0.2, rel=0.10)


def test_restitution_head_on(restitution):
    assert restitution["pp"] == pytest.approx(0.1, rel=0.10)


def test_facet_edge_artefact_is_visible(restitution):
    # an impact on the diagonal shared by two facets makes two contacts and less rebound
    assert restitution["wall_diagonal_contacts"] == 2
    assert restitution["wall_diagonal"] < 0.8 * restitution["wall_bar"]
    f = restitution["surfaces"]["facets"]
    assert f["diagonal"]["e"] == restitution["wall_diagonal"] and f["bar"]["e"] == restitution["wall_bar"]


def test_boxes_remove_the_diagonal_artefact(restitution):
    # screen.surface = "boxes": one contact and the target restitution on the bar and on the
    # point that is the facets' shared diagonal (inside one bar-row box)
    bx = restitution["surfaces"]["boxes"]
    for point in ("bar", "diagonal"):
        assert bx[point]["contacts"] == 1, point
        assert bx[point]["e"] == pytest.approx(0.2, rel=0.10), point


def test_boxes_residual_seam_artefact(restitution):
    # documented residual: where two boxes meet (the piece between two holes and a bar row)
    # the sphere still gets two contacts; 0.3 mm away it is gone
    bx = restitution["surfaces"]["boxes"]
    assert bx["seam"]["contacts"] == 2
    assert bx["seam"]["e"] < 0.8 * bx["bar"]["e"]
    assert restitution["boxes_seam_offset_mm"]["0.3"] == pytest.approx(bx["bar"]["e"], rel=0.02)


def test_grid_plate_contacts_and_restitution(restitution):
    # screen.box_layout = "grid": a crossing lies under a row's top (the cross bar's top is
    # grid_step_m = 0.02 mm lower).  On a row and on a cross bar: one contact and the bar's
    # restitution.  A gentle impact (0.2 m/s, overlap ~1e-5 m) on a crossing: one contact, the
    # bar's e.  At 1 m/s the overlap (~4.5e-5 m) passes the step, so the crossing and the point
    # where a cross bar meets a row's edge get a second, weak contact: e stays within 10 % of the
    # bar's, far above the pieces layout's coplanar seam (two full contacts)
    gr, bx = restitution["surfaces"]["grid"], restitution["surfaces"]["boxes"]
    for point in ("bar", "cross"):
        assert gr[point]["contacts"] == 1, point
        assert gr[point]["e"] == pytest.approx(bx["bar"]["e"], rel=0.02), point
    assert gr["crossing_slow"]["contacts"] == 1
    assert gr["crossing_slow"]["e"] == pytest.approx(gr["bar_slow"]["e"], rel=0.02)
    for point in ("crossing", "edge"):
        assert gr[point]["contacts"] <= 2, point
        assert gr[point]["e"] == pytest.approx(bx["bar"]["e"], rel=0.10), point
        assert gr[point]["e"] > 1.3 * bx["seam"]["e"], point


# ---------------------------------------------------------------- screen contacts in the export
@pytest.fixture(scope="module")
def resting(tmp_path_factory, yade_driver):
    return yade_driver("resting_sphere.py", str(tmp_path_factory.mktemp("resting")), timeout=150)


@pytest.mark.parametrize("surface", ["facets", "boxes"])
@pytest.mark.parametrize("point", ["bar", "seam"])
def test_screen_contacts_balance_the_weight(resting, surface, point):
    r = resting[surface][point]
    assert r["speed"] < 1e-6                                         # at rest
    assert r["n_contacts"] == (1 if point == "bar" else 2)
    # exported force on the particle from the screen (id2 = -1) balances m g
    assert np.allclose(np.array(r["force_sum"]) + np.array(r["weight"]), 0.0,
                       atol=1e-6 * np.linalg.norm(r["weight"]))
    # YADE puts the screen body first (Facet/Box, Sphere); the export reports the particle as id1
    assert r["raw_order"] == [["Box" if surface == "boxes" else "Facet", "Sphere"]]
    assert np.allclose(r["branch_norm_over_r"], 1.0, atol=1e-3)
    assert r["point_minus_pos_minus_branch"] < 1e-12


def test_box_and_facet_contact_parameters_differ(resting):
    # not only the double contact: YADE's Ig2_Facet_Sphere_ScGeom sets refR1 = 2 r, refR2 = r,
    # Ig2_Box_Sphere_ScGeom refR1 = refR2 = r, so Ip2_FrictMat_FrictMat_MindlinPhys derives
    # R = refR1 refR2 / (refR1 + refR2) = 2r/3 vs r/2 (kno ~ sqrt(R): boxes 0.866 x facets) and
    # the rolling limit maxBendPl = eta (refR1 + refR2) / 2 = 1.5 eta r vs eta r (docs/scene.md)
    f, b = resting["facets"]["bar"], resting["boxes"]["bar"]
    r, eta = f["radius"], f["eta"]
    assert np.allclose(f["refR"], [[2 * r, r]]) and np.allclose(b["refR"], [[r, r]])
    assert b["kno"][0] / f["kno"][0] == pytest.approx(math.sqrt(0.5 / (2 / 3)), rel=1e-6)
    assert f["maxBendPl"][0] == pytest.approx(1.5 * eta * r, rel=1e-9)
    assert b["maxBendPl"][0] == pytest.approx(eta * r, rel=1e-9)


def test_boxes_make_fewer_screen_bodies(resting):
    assert resting["boxes"]["bar"]["screen_bodies"] < 0.4 * resting["facets"]["bar"]["screen_bodies"]


# ---------------------------------------------------------------- vibration
def test_screen_displacement_is_a_sine(tmp_path, run_screen):
    cfg = tmp_path / "vib.toml"
    f, a = 10.0, 2e-3
    cfg.write_text('[scene]\nkind = "strip"\nstrip_length_m = 0.03\n'
                   '[feed]\nrate_per_s = 0.0\ninitial_particles = 0\n'
                   '[vibration]\nfrequency_hz = %r\namplitude_m = %r\ndirection = "vertical"\n'
                   '[time]\nduration_s = 0.3\n[export]\nevery_s = 0.001\n' % (f, a))
    p = run_screen(cfg, tmp_path / "out", timeout=120)
    assert p.returncode == 0, p.stderr
    fr, _, attrs = frames(tmp_path / "out" / "run.h5")
    t = np.array([x["time"] for x in fr])
    d = np.array([x["screen"]["displacement"] for x in fr])
    v = np.array([x["screen"]["velocity"] for x in fr])
    up = np.array([-math.sin(math.radians(25)), 0, math.cos(math.radians(25))])
    s = d @ up
    assert np.allclose(d - np.outer(s, up), 0, atol=1e-9)        # along the vertical only
    # least squares s = A sin(wt) + B cos(wt) at the nominal f, then the period from zero crossings
    w = 2 * math.pi * f
    M = np.c_[np.sin(w * t), np.cos(w * t)]
    (A, B), *_ = np.linalg.lstsq(M, s, rcond=None)
    assert A == pytest.approx(a, rel=0.01)
    assert abs(B) < 0.01 * a
    assert np.max(np.abs(s - a * np.sin(w * t))) < 0.01 * a
    up_cross = [t[i] - s[i] * (t[i + 1] - t[i]) / (s[i + 1] - s[i])
                for i in range(len(s) - 1) if s[i] < 0 <= s[i + 1]]
    period = np.mean(np.diff(up_cross))
    assert period == pytest.approx(1 / f, rel=0.01)
    assert np.max(np.abs(v @ up - a * w * np.cos(w * t))) < 0.02 * a * w


# ---------------------------------------------------------------- a short strip run
@pytest.fixture(scope="module")
def strip_run(tmp_path_factory, run_screen):
    # facets here (boxes, the default, have their own run below): both surfaces run for real
    out = tmp_path_factory.mktemp("strip")
    p = run_screen(SMALL, out, "duration_s=0.2", "surface=facets", timeout=150)
    return p, out / "small_strip.h5"


def assert_small_pass_large_never(passage):
    through = passage["kind"] == schema.PASSAGE_THROUGH
    assert np.sum(through & (passage["species"] == 0)) > 5
    assert np.sum(through & (passage["species"] == 1)) == 0
    assert np.all(passage["radius"][through] < 3.5e-3 / 2)


def assert_mass_balance_exact(fr, passage):
    """fed = present + passed for each species on every frame, and the feed ran."""
    for x in fr:
        gone = passage["time"] <= x["time"]
        for s in (0, 1):
            present = int(np.sum(x["particles"]["species"] == s))
            left = int(np.sum(gone & (passage["species"] == s)))
            assert x["fed"][s] == present + left, (x["time"], s)
    assert fr[-1]["fed"].sum() > fr[0]["fed"].sum()


def test_strip_runs_and_validates(strip_run):
    p, path = strip_run
    assert p.returncode == 0, p.stderr[-3000:]
    summary = schema.validate(path)
    assert summary["status"] == "finished" and summary["n_frames"] >= 10


def test_strip_small_pass_large_never(strip_run):
    p, path = strip_run
    fr, passage, _ = frames(path)
    assert_small_pass_large_never(passage)


def test_strip_mass_conservation_exact(strip_run):
    p, path = strip_run
    fr, passage, _ = frames(path)
    assert_mass_balance_exact(fr, passage)


# ---------------------------------------------------------------- the same strip on boxes
@pytest.fixture(scope="module")
def box_strip_run(tmp_path_factory, run_screen):
    out = tmp_path_factory.mktemp("box_strip")
    p = run_screen(SMALL, out, "duration_s=0.2", "surface=boxes", timeout=150)
    return p, out / "small_strip.h5"


def test_box_strip_runs_and_validates(box_strip_run):
    p, path = box_strip_run
    assert p.returncode == 0, p.stderr[-3000:]
    summary = schema.validate(path)
    assert summary["status"] == "finished" and summary["n_frames"] >= 10
    _, _, attrs = frames(path)
    assert json.loads(attrs["config"])["screen"]["surface"] == "boxes"


def test_box_strip_run_keeps_an_xdmf_index(box_strip_run):
    # the YADE side writes RUN.xdmf (stdlib + h5py); VTK's XDMF reader sees every frame
    from vtkmodules.vtkCommonExecutionModel import vtkStreamingDemandDrivenPipeline as S
    from vtkmodules.vtkIOXdmf2 import vtkXdmfReader
    p, path = box_strip_run
    x = os.path.splitext(str(path))[0] + ".xdmf"
    assert os.path.exists(x) and os.stat(x).st_mode & 0o777 == os.stat(path).st_mode & 0o777
    r = vtkXdmfReader()
    r.SetFileName(x)
    r.UpdateInformation()
    times = r.GetOutputInformation(0).Get(S.TIME_STEPS())
    with h5py.File(path, "r") as f:
        stored = sorted(float(g.attrs["time"]) for g in f["frames"].values()
                        if len(g["particles"]["id"]))
    assert np.allclose(times, stored)


def test_box_strip_mass_conservation_exact(box_strip_run):
    p, path = box_strip_run
    fr, passage, _ = frames(path)
    assert_mass_balance_exact(fr, passage)


def test_box_strip_small_pass_large_never(box_strip_run):
    p, path = box_strip_run
    fr, passage, _ = frames(path)
    assert_small_pass_large_never(passage)
    # no large bead sinks into the boxes: its centre stays above the moving plate's top face
    # (oz = 0.03 + displacement) by more than half a radius (0.71 r when resting in a hole)
    assert_large_above_plate(fr, 0.02, 0.02 + 0.09)                 # ox = 4 d_large, L = 90 mm


def test_box_strip_screen_moves_as_a_sine(box_strip_run):
    # the screen reference body is a box; its displacement is a sin(2 pi f t) along the vertical
    p, path = box_strip_run
    fr, _, _ = frames(path)
    t = np.array([x["time"] for x in fr])
    d = np.array([x["screen"]["displacement"] for x in fr])
    up = np.array([-math.sin(math.radians(25)), 0, math.cos(math.radians(25))])
    assert np.allclose(d, 1e-3 * np.sin(2 * math.pi * 4.0 * t)[:, None] * up, atol=1e-6)


def test_box_periodic_flow_frame_method_and_resume(tmp_path, run_screen):
    # rows are rings cut below half the cell along x (periodic flow), the screen static in
    # the frame method (newton.mask skips it), checkpoint and resume of a Box scene
    sets = ["surface=boxes", "periodic_flow=true", "strip_length_m=0.045", "method=frame",
            "rate_per_s=0", "checkpoint_every_frames=2", "keep_checkpoints=true"]   # the initial bed, passed ones re-fed
    p = run_screen(SMALL, tmp_path, "duration_s=0.1", *sets, timeout=120)
    assert p.returncode == 0, p.stderr[-2000:]
    p = run_screen(SMALL, tmp_path, "duration_s=0.14", *sets, timeout=120, extra=["--resume"])
    assert p.returncode == 0, p.stderr[-2000:]
    s = schema.validate(tmp_path / "small_strip.h5")
    assert s["status"] == "finished"
    fr, passage, attrs = frames(tmp_path / "small_strip.h5")
    t = np.array([x["time"] for x in fr])
    assert np.allclose(np.diff(t), 0.02, atol=1e-4) and t[-1] == pytest.approx(0.14, abs=1e-4)
    assert attrs["cell"][0] == pytest.approx(0.045)
    for x in fr:
        gone = passage["time"] <= x["time"]
        assert x["fed"].sum() == len(x["particles"]["id"]) + gone.sum()
    assert_large_above_plate(fr, -1.0, 1.0)                         # all over the (periodic) plate
    # the perf log was cut back to the checkpoint on resume: one row per frame, none twice
    rows = [json.loads(ln) for ln in open(tmp_path / "small_strip.perf.jsonl")]
    assert [r["t"] for r in rows] == pytest.approx(list(t))
    assert np.all(np.diff([r["wall_s"] for r in rows]) >= 0)


def test_strip_frames_and_counts(strip_run):
    p, path = strip_run
    fr, passage, attrs = frames(path)
    t = np.array([x["time"] for x in fr])
    assert np.all(np.diff(t) > 0)
    assert t[0] == 0.0 and t[-1] == pytest.approx(0.2, abs=2 * attrs["dt"])
    ids_seen = set()
    for x in fr:
        ids = x["particles"]["id"]
        assert len(np.unique(ids)) == len(ids)
        ids_seen |= set(ids.tolist())
    assert len(np.unique(passage["id"])) == len(passage["id"])    # each particle leaves once
    assert set(passage["id"].tolist()) <= ids_seen | set(passage["id"].tolist())
    assert np.all(np.diff(passage["time"]) >= 0)
    assert np.allclose(attrs["screen_axes"], np.eye(3))
    assert attrs["gravity"][0] > 0 and attrs["cell"][1] == pytest.approx(0.0225)
    # periodic images resolved: |branch| = radius for every contact, pos1 + branch1 = point
    last = fr[-1]
    P, C = last["particles"], last["contacts"]
    assert len(C["id1"]) > 0
    row = {k: j for j, k in enumerate(P["id"])}
    i1 = np.array([row[k] for k in C["id1"]])
    assert np.allclose(np.linalg.norm(C["branch1"], axis=1) / P["radius"][i1], 1, atol=0.01)
    assert np.allclose(P["pos"][i1] + C["branch1"], C["point"], atol=1e-9)
    pp = C["id2"] >= 0
    i2 = np.array([row[k] for k in C["id2"][pp]])
    assert np.allclose(np.linalg.norm(C["branch2"][pp], axis=1) / P["radius"][i2], 1, atol=0.01)
    # force on id1 from id2 is repulsive along the normal
    n = -C["branch1"] / np.linalg.norm(C["branch1"], axis=1)[:, None]
    assert np.all(np.sum(C["force"] * n, axis=1) > 0)
    assert np.all((P["pos"][:, 1] >= 0) & (P["pos"][:, 1] < attrs["cell"][1]))   # wrapped across


# ---------------------------------------------------------------- time step and guard
def test_unstable_dt_refused(tmp_path, run_screen):
    p = run_screen(SMALL, tmp_path, "dt_s=4e-5", timeout=60)
    assert p.returncode == 2
    assert "time.dt_s" in p.stderr and "stability limit" in p.stderr and "Traceback" not in p.stderr
    assert not (tmp_path / "small_strip.h5").exists()


def test_forced_unstable_run_stops_with_guard(tmp_path, run_screen):
    p = run_screen(SMALL, tmp_path, "dt_s=4e-5", "force_dt=true", "rate_per_s=0", timeout=90)
    assert p.returncode == 3, p.stderr[-2000:]
    assert "run guard" in p.stderr and "dt = 4e-05 s" in p.stderr and "t = " in p.stderr
    assert "Traceback" not in p.stderr
    s = schema.validate(tmp_path / "small_strip.h5")
    assert s["status"].startswith("failed: run guard") and s["n_frames"] >= 1


# ---------------------------------------------------------------- entry script behaviour
def test_bad_config_exit_2(tmp_path, run_screen):
    bad = tmp_path / "bad.toml"
    bad.write_text("[screen]\naperture_m = -1.0\n")
    p = run_screen(bad, tmp_path / "o", timeout=60)
    assert p.returncode == 2 and "screen.aperture_m" in p.stderr and "Traceback" not in p.stderr
    p = run_screen(SMALL, tmp_path / "o", "frequency=3", timeout=60)
    assert p.returncode == 2 and "frequency" in p.stderr


def test_refuses_to_overwrite(tmp_path, run_screen):
    (tmp_path / "small_strip.h5").write_bytes(b"")
    p = run_screen(SMALL, tmp_path, timeout=60)
    assert p.returncode == 2 and "--resume" in p.stderr and "Traceback" not in p.stderr


# ---------------------------------------------------------------- resume
def test_resume_check_treats_runs_before_surface_as_facets():
    from screenlib import config as C
    from screenlib.scene import config_difference
    new = json.loads(C.from_flat({"surface": "facets"}).to_json())
    old = json.loads(json.dumps(new))
    del old["screen"]["surface"]                     # a checkpoint written before the field
    assert config_difference(old, new) is None
    new["screen"]["surface"] = "boxes"
    assert config_difference(old, new) == "screen.surface"


def test_resume_from_checkpoint(tmp_path, run_screen):
    p = run_screen(SMALL, tmp_path, "duration_s=0.1", "checkpoint_every_frames=2",
                   "keep_checkpoints=true", timeout=120)
    assert p.returncode == 0, p.stderr[-2000:]
    assert (tmp_path / "small_strip.ckpt.json").exists()
    ck = json.loads((tmp_path / "small_strip.ckpt.json").read_text())
    assert ck["time"] == pytest.approx(0.06, abs=1e-3)     # frames 0, .02 (2nd), .04, .06 (4th)
    p = run_screen(SMALL, tmp_path, "duration_s=0.16", "checkpoint_every_frames=2", timeout=120,
                   extra=["--resume"])          # keep_checkpoints may differ: not the physics
    assert p.returncode == 0, p.stderr[-2000:]
    s = schema.validate(tmp_path / "small_strip.h5")
    assert s["status"] == "finished"
    fr, passage, _ = frames(tmp_path / "small_strip.h5")
    t = np.array([x["time"] for x in fr])
    assert np.all(np.diff(t) > 0) and t[-1] == pytest.approx(0.16, abs=1e-4)
    assert np.allclose(np.diff(t), 0.02, atol=1e-4)          # no frame lost or doubled
    for x in fr:
        gone = passage["time"] <= x["time"]
        assert x["fed"].sum() == len(x["particles"]["id"]) + gone.sum()
    # a changed configuration is refused
    p = run_screen(SMALL, tmp_path, "duration_s=0.2", "frequency_hz=6", timeout=60, extra=["--resume"])
    assert p.returncode == 2 and "frequency_hz" in p.stderr


def test_frame_method_matches_the_moving_screen(tmp_path, yade_driver):
    # d'Alembert: the screen kept still with -a(t) added to gravity is the moving screen seen
    # from its own frame; exported (lab-frame) trajectories of beads resting on, dropped onto
    # and bouncing on a 12 Hz / 2 mm deck (Gamma 1.16: thrown) agree until contact chaos
    # separates them.  The bead travel over 0.1 s is ~ 10 mm; a frame error (missing screen
    # velocity in the feed or the export, a phase lag in g(t)) would show at the mm level.
    r = yade_driver("frame_vs_moving.py", str(tmp_path), "12", "2e-3", timeout=180)
    a, b = r["moving"]["frames"], r["frame"]["frames"]
    assert r["frame"]["gravity_period"] > 1                     # g(t) held over blocks of steps
    assert len(a) == len(b) > 20
    dv = []
    for fa, fb in zip(a, b):
        if fa["t"] > 0.1:
            break
        pa, pb = np.array(fa["pos"]), np.array(fb["pos"])
        assert pa.shape == pb.shape == (3, 3)
        assert np.abs(pa - pb).max() < 2e-5, (fa["t"], np.abs(pa - pb).max())
        dv.append(np.abs(np.array(fa["vel"]) - np.array(fb["vel"])).max(axis=1))
        # the same screen motion, to the moving screen's own error: HarmonicMotionEngine sets
        # the velocity and Newton integrates it, a lag of ~ a w dt = 7.5e-7 m here
        assert np.allclose(fa["disp"], fb["disp"], atol=1.5e-6)
    # velocities: a frame that falls inside an impact (contact time ~ 1e-4 s) sees a
    # microsecond shift of the impact as mm/s; elsewhere they agree to < 0.2 mm/s
    dv = np.concatenate(dv)
    assert np.median(dv) < 2e-4 and dv.max() < 2e-2, (np.median(dv), dv.max())
    moved = np.abs(np.array(a[20]["pos"]) - np.array(a[0]["pos"])).max()
    assert moved > 1e-3                                          # the beads did travel


def test_perf_log_one_row_per_frame(box_strip_run):
    # every run writes <file>.perf.jsonl: one row per frame with the run's cumulative wall
    # time, iteration, beads and per-engine times (benchmarks/full_screen_rate.py reads it)
    p, path = box_strip_run
    assert p.returncode == 0, p.stderr[-3000:]
    rows = [json.loads(ln) for ln in open(str(path)[:-3] + ".perf.jsonl")]
    fr, _, _ = frames(path)
    assert [r["t"] for r in rows] == pytest.approx([x["time"] for x in fr])
    assert [r["beads"] for r in rows] == [len(x["particles"]["id"]) for x in fr]
    w = np.array([r["wall_s"] for r in rows])
    assert np.all(np.diff(w) >= 0) and w[-1] > 0
    eng = rows[-1]["engines_s"]
    assert {"iloop", "newton", "collider", "sf_tick"} <= set(eng) and eng["iloop"] > 0


def test_full_screen_short_run(tmp_path, run_screen):
    # the thesis's own scene as users run it (examples/full_screen.toml, the speed levers on):
    # 6872 boxes, feed at 7000 beads/s across the 308 mm width, 0.05 s; exact mass balance per
    # frame, lab-frame export (the frame method adds the screen motion back), the perf log
    full = os.path.join(ROOT, "examples", "full_screen.toml")
    p = run_screen(full, tmp_path, "duration_s=0.05", "every_s=0.01", timeout=240)
    assert p.returncode == 0, p.stderr[-3000:]
    path = tmp_path / "full_screen.h5"
    assert schema.validate(path)["status"] == "finished"
    fr, passage, attrs = frames(path)
    cfg = json.loads(attrs["config"])
    assert cfg["scene"]["kind"] == "full" and cfg["vibration"]["method"] == "frame"
    last = fr[-1]
    n = len(last["particles"]["id"])
    # 7000/s for 0.05 s, less what the last tick had not yet placed (a tick every 2000 steps)
    assert 250 <= last["fed"].sum() <= 351
    for x in fr:
        gone = passage["time"] <= x["time"]
        assert x["fed"].sum() == len(x["particles"]["id"]) + gone.sum()
    P = last["particles"]
    assert np.all((P["pos"][:, 1] > 0) & (P["pos"][:, 1] < 0.308))       # fed across the width
    assert np.ptp(P["pos"][:, 1]) > 0.25
    # lab frame: the file's screen displacement is the prescribed a sin(w t) vertical stroke
    t = np.array([x["time"] for x in fr])
    d = np.array([x["screen"]["displacement"] for x in fr])
    up = np.array([-math.sin(math.radians(25)), 0, math.cos(math.radians(25))])
    assert np.allclose(d, 1e-3 * np.sin(2 * math.pi * 4.0 * t)[:, None] * up, atol=1e-9)
    rows = [json.loads(ln) for ln in open(tmp_path / "full_screen.perf.jsonl")]
    assert len(rows) == len(fr) and rows[-1]["beads"] == n


# ---------------------------------------------------------------- rolling resistance
@pytest.mark.parametrize("mu_r", [0.05, 0.0])
def test_rolling_bead_stops_where_the_torque_says(tmp_path, mu_r, yade_driver):
    """A bead rolling without slip on a flat deck against a torque mu_r R m g decelerates at
    (5/7) mu_r g: it stops after v0^2 / (2 a), with both rolling models (on a fixed deck the
    pair's relative spin is the bead's own, so YADE's Mindlin moment and EDEM's CDT agree);
    with mu_r = 0 it keeps rolling (10 mm in 0.2 s; YADE's own eta = 0 would rock it to rest)."""
    res = yade_driver("rolling.py", str(tmp_path), str(mu_r), timeout=300)
    for model in ("mindlin", "cdt"):
        r = res[model]
        if mu_r > 0:
            assert r["distance"] == pytest.approx(r["expected"], rel=0.05), (model, r)
            assert r["speed_end"] < 0.05 * r["v0"], (model, r)   # mindlin: krot rocking
        else:
            assert r["distance"] > 0.9 * r["v0"] * 0.2, (model, r)


# ---------------------------------------------------------------- a thrown bed (Gamma > 1)
def test_thrown_bed_runs_guard_clear_and_coarse_grains(tmp_path, run_screen):
    """25 Hz / 2 mm vertical (Gamma = a w^2 / g = 5.0): the deck's downward acceleration exceeds
    g for part of every cycle, so the bed leaves it; the run must finish with the guard clear,
    an exact mass balance, frames where no bead touches the screen (or a wall), and such a frame
    must coarse-grain (no screen contacts at all) to finite density and stress fields."""
    from postproc import io as pio
    from postproc.bedprofile import BedProfile
    from postproc.cg import coarse_grain
    p = run_screen(SMALL, tmp_path, "frequency_hz=25", "amplitude_m=0.002", "duration_s=0.12",
                   "every_s=0.005", timeout=280)
    assert p.returncode == 0, p.stderr[-3000:]
    path = tmp_path / "small_strip.h5"
    assert schema.validate(str(path))["status"] == "finished"
    fr, passage, _ = frames(path)
    assert_mass_balance_exact(fr, passage)
    b = BedProfile(t0=0.06, n_windows=2).compute(path).results   # the cloud has landed
    assert b["frames_without_screen_contact"] >= 1, b
    with pio.open_run(path) as run:
        for f in run.frames(t0=0.06, screen=True):
            c = f.contacts
            if np.any(c["id2"] < 0):
                continue
            P = f.particles
            on = P["pos"][:, 2] > 0
            z = np.linspace(0.0, 0.03, 31)
            pts = np.column_stack([np.full_like(z, 0.045), np.full_like(z, 0.01), z])
            res = coarse_grain(P, c, pts, width=3e-3, cell=f.cell, cell_origin=f.cell_origin)
            assert np.all(np.isfinite(res.density)) and res.density.max() > 0
            assert np.all(np.isfinite(res.stress))
            assert on.sum() > 0
            break
        else:
            pytest.fail("no airborne frame found to coarse-grain")


def test_tick_gather_is_a_scan_of_the_bodies(tmp_path, yade_driver):
    # the tick reads the tracked spheres' cached State objects; after beads were fed and
    # erased (passed or discharged) the rows must be a fresh scan of O.bodies, in id order
    r = yade_driver("gather.py", str(tmp_path), timeout=300)
    checks = r["checks"]
    assert all(c["same"] and c["same_full"] for c in checks), [c for c in checks if not c["same"]]
    last = checks[-1]
    assert last["fed"] > r["fed_initial"] and last["gone"] > 0      # both the feed and the removal ran
    assert last["n"] == last["fed"] - last["gone"]                  # the tracked set is the live set
