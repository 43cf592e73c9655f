"""Position-resolved study (postproc.positions) on a synthetic full screen of known physics.

The deck (80 x 60 mm, side walls, open along x) carries a simple-cubic bed of touching spheres
(solid fraction pi/6) 10 layers deep (20 mm) for x < 40 mm and 6 layers (12 mm) beyond; the lower
half of each column is species 0 (small), the upper half species 1 (large).  Velocity
u_x = U0 + GAMMA z, halved in a strip y < 16 mm along the y = 0 side wall.  Passage rows are put
at known places and times.  The tool must recover phi, u, h(x), <V>, the wall/centre selection,
the segregation and the local passage rates."""
import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from postproc import positions as P
from postproc.cg import CGConfig
from postproc.probes import positions
from postproc.study import ProbeConfig, Study
from screenlib import schema
from test_cg_synth import lattice

A, R, RHO = 2e-3, 1e-3, 2500.0
NX, NY = 40, 30                 # 80 x 60 mm
U0, GAMMA = 0.1, 5.0
Y_WALL = 16e-3                  # the slow strip along the y = 0 wall
TIMES = (1.5, 1.6, 1.7, 1.8)
PHI = math.pi / 6
W_CG = 1.5e-3


def make_full(path, nz=(10, 6), jitter=0.0, wall_slow=True, periodic_y=False, name="synth_full",
              origin=(0.0, 0.0, 0.0)):
    """origin: the screen origin in the lab frame (the open strip's is (20, 0, 30) mm); particle
    and passage positions are stored in the lab frame, as the scene writes them."""
    origin = np.asarray(origin, float)
    kind = "strip" if periodic_y else "full"
    cfg = {"name": name, "scene": {"kind": kind, "strip_length_m": NX * A if periodic_y else 0.0,
                                   "strip_width_m": NY * A},
           "screen": {"length_m": NX * A, "width_m": NY * A, "side_walls": not periodic_y},
           "vibration": {"frequency_hz": 4.0, "amplitude_m": 1e-3}}
    w = schema.RunWriter(path, config=cfg, dt=1e-6, species=[
        {"name": "small", "radius": R, "density": RHO}, {"name": "large", "radius": R, "density": RHO}],
        cell=(0.0, NY * A if periodic_y else 0.0, 0.0), gravity=(4.15, 0, -8.89), screen_origin=origin)
    parts = []
    for half, n in ((0, nz[0]), (1, nz[1])):
        p = lattice((NX // 2, NY, n), a=A, r=R, density=RHO, offset=(half * NX // 2 * A, 0, 0))
        p["species"] = (p["pos"][:, 2] > 0.5 * n * A).astype(np.int64)
        parts.append(p)
    base = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    base["id"] = np.arange(len(base["id"]))
    for k, t in enumerate(TIMES):
        p = {kk: v.copy() for kk, v in base.items()}
        ux = U0 * (1 + jitter * (k - 1.5)) + GAMMA * p["pos"][:, 2]
        if wall_slow:
            ux = np.where(p["pos"][:, 1] < Y_WALL, 0.5 * ux, ux)
        p["vel"][:, 0] = ux
        p["pos"] = p["pos"] + origin
        w.write_frame(t, 1000 * (k + 1), p, schema.empty_contacts(0), fed=[20000, 20000])
    # passage: 60 small at (20, 30) mm and 20 at (20, 4) mm (wall band) in the steady window,
    # 10 at (60, 30) mm, 30 before it (t < 1.5) at (20, 30) mm
    rows = [(1.55, 0.02, 0.03, 60), (1.65, 0.02, 0.004, 20), (1.75, 0.06, 0.03, 10), (1.0, 0.02, 0.03, 30)]
    pos = np.concatenate([np.tile([x, y, -0.01], (n, 1)) for _, x, y, n in rows]) + origin
    tt = np.concatenate([np.full(n, t) for t, _, _, n in rows])
    m = len(tt)
    w.append_passage({"time": tt, "id": np.arange(m) + 10**6, "species": np.zeros(m, int),
                      "radius": np.full(m, R), "pos": pos, "kind": np.zeros(m, int)})
    w.set_status("finished")
    w.close()
    return path


PROBE = ProbeConfig(t_start_s=1.5, cg=CGConfig(width=W_CG, cutoff=3.0), dz_m=0.5e-3, fit_partition=False)


def config(**kw):
    base = dict(positions_m=(0.02, 0.06), x_length_m=0.016, central_width_m=0.01, wall_band_m=0.008,
                wall_x_m=0.02, t_instant_s=1.5, instant_half_window_s=0.03, n_blocks=2)
    base.update(kw)
    return P.PositionsConfig(**base)


def PS(cfg, probe=PROBE):
    """The study with the positions layout (the one pipeline, postproc.study.Study)."""
    return Study(positions(cfg), probe)


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    path = make_full(tmp_path_factory.mktemp("pos") / "full.h5")
    return PS(config()).compute([path], progress=False)


def _get(study, kind="centre", when="steady", x=0.02):
    [p] = [q for q in study.profiles if q.kind == kind and q.when == when and abs(q.x_m - x) < 1e-9]
    return p


def _bulk(z, lo, hi):
    return (z > lo) & (z < hi)


@pytest.mark.parametrize("x, h", [(0.02, 10 * A), (0.06, 6 * A)])
def test_centre_recovers_phi_u_and_depth_at_each_position(study, x, h):
    p = _get(study, x=x)
    pr = p.profile
    z = pr["z"]
    bulk = _bulk(z, 3 * W_CG, h - 3 * W_CG)     # 3 kernel widths from the deck and the surface
    assert bulk.sum() >= 4
    assert np.allclose(pr["phi"][bulk], PHI, rtol=0.01)
    assert np.allclose(pr["u"][bulk, 0], U0 + GAMMA * z[bulk], rtol=0.01)
    row = p.row()
    # threshold depth: phi falls to half its plateau at the bed surface
    assert row["h_m"] == pytest.approx(h, rel=0.04)
    # depth average of a linear profile (eq. 3.20): U0 + GAMMA h / 2
    assert row["mean_velocity_m_s"] == pytest.approx(U0 + GAMMA * h / 2, rel=0.04)
    # mass-equivalent depth at phi = 0.55: h phi / 0.55 (the kernel tail below the deck lost)
    assert row["h_integral_m"] == pytest.approx(h * PHI / 0.55, rel=0.1)
    # the particles' own solid volume: exactly h phi / 0.55 (whole lattice cells in the window)
    assert row["h_particles_m"] == pytest.approx(h * PHI / 0.55, rel=1e-9)
    assert row["small_volume_share_particles"] == pytest.approx(0.5)


def test_wall_band_selects_the_wall_and_misses_the_kernel_beyond_it(study):
    p = _get(study, kind="wall")
    pr = p.profile
    z = pr["z"]
    bulk = _bulk(z, 3 * W_CG, 10 * A - 3 * W_CG)
    # the slow strip along the wall: half the centre's velocity
    assert np.allclose(pr["u"][bulk, 0], 0.5 * (U0 + GAMMA * z[bulk]), rtol=0.01)
    # a uniform bed against the wall: the band average of the CG field is low by w / (B sqrt(2 pi))
    expect = PHI * (1 - W_CG / (0.008 * math.sqrt(2 * math.pi)))
    assert np.allclose(pr["phi"][bulk], expect, rtol=0.015)
    assert p.y_window == (0.0, 0.008)


def test_constituent_velocity_and_segregation(study):
    p = _get(study)
    z = p.profile["z"]
    us = p.detail["_u_s"]
    h = 10 * A
    small = _bulk(z, 3 * W_CG, 0.5 * h - 3 * W_CG)
    large = _bulk(z, 0.5 * h + 3 * W_CG, h - 3 * W_CG)
    assert np.allclose(us[small, 0], U0 + GAMMA * z[small], rtol=0.01)
    assert np.allclose(us[large, 1], U0 + GAMMA * z[large], rtol=0.01)
    r = p.row()
    # large above small: centres of mass h/4 and 3h/4, S = 0.5; the kernel tail cut at the deck
    # lifts the small one by ~0.4 mm (S ~ 0.47)
    assert r["z_com_large"] == pytest.approx(0.75 * h, rel=0.02)
    assert r["z_com_small"] == pytest.approx(0.25 * h, abs=0.6e-3)
    assert r["segregation_index"] == pytest.approx(0.5, abs=0.04)
    assert r["small_volume_share"] == pytest.approx(0.5, abs=0.04)


def test_local_passage_rates(study):
    dt = TIMES[-1] - TIMES[0]
    c = _get(study).row()["passage_rate_small_per_s_m2"]
    assert c == pytest.approx(60 / (dt * 0.016 * 0.01))       # wall-band and early rows excluded
    w = _get(study, kind="wall").row()["passage_rate_small_per_s_m2"]
    assert w == pytest.approx(20 / (dt * 0.016 * 0.008))
    far = _get(study, x=0.06).row()["passage_rate_small_per_s_m2"]
    assert far == pytest.approx(10 / (dt * 0.016 * 0.01))
    run = study.runs[0].row
    total = np.sum([r[0] for r in run["passage_along_x"]["rate_per_s_m2"]]) * (NX * A / 10) * NY * A * dt
    assert total == pytest.approx(90)


def test_passage_rates_in_screen_coordinates_with_an_offset_origin(tmp_path, study):
    """The open strip's screen origin is 20 mm down-slope of the lab origin (and 30 mm up): the
    stored /passage positions are lab-frame, the windows screen-frame.  The same run stored with
    that origin must give the same local rates and passage along x (it gave 0 and rates shifted
    by 20 mm when the lab x was compared with the screen windows)."""
    path = make_full(tmp_path / "offset.h5", origin=(0.02, 0.0, 0.03))
    off = PS(config()).compute([path], progress=False)
    for kind, x in (("centre", 0.02), ("wall", 0.02), ("centre", 0.06)):
        a, b = (_get(s, kind=kind, x=x).row() for s in (study, off))
        assert b["passage_rate_small_per_s_m2"] == pytest.approx(a["passage_rate_small_per_s_m2"])
        assert b["passage_rate_small_per_s_m2"] > 0
        assert b["h_m"] == pytest.approx(a["h_m"], rel=1e-4)   # positions rounded by the shift
    assert off.runs[0].row["passage_along_x"] == study.runs[0].row["passage_along_x"]


def test_instant_profile_uses_the_frames_around_t(study):
    p = _get(study, when="instant")
    assert p.row()["n_frames"] == 1 and p.row()["t_window_s"] == [1.5, 1.5]
    assert p.row()["h_m"] == pytest.approx(10 * A, rel=0.04)


def test_regime_layers_of_the_lattice_bed(study):
    # phi = 0.52: dense by phi all through the bed's core, no quasi-static layer
    t = _get(study).detail["thickness_by_phi_m"]
    assert t["quasi-static"] == 0.0 and t["dense"] > 0.012


def test_report_files_and_cli(tmp_path):
    path = make_full(tmp_path / "full.h5")
    out = tmp_path / "rep"
    cmd = [sys.executable, "-m", "screenflow.cli", "study", str(path), "--positions", "0.02,0.06",
           "--x-length", "0.016", "--central-width", "0.01", "--wall-band", "0.008", "--t", "1.5",
           "--t0", "1.5", "--width", "1.5e-3", "--cutoff", "3", "--out", str(out)]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    for f in ("report.md", "summary.json", "along_x.png", "profile_synth_full_centre_x020.csv",
              "profile_synth_full_wall_x020.csv", "profile_synth_full_centre_x020_t1.5.csv"):
        assert (out / f).exists(), f
    s = json.loads((out / "summary.json").read_text())
    hs = {r["x_m"]: r["h_m"] for r in s["profiles"] if r["kind"] == "centre" and r["when"] == "steady"}
    assert hs[0.02] == pytest.approx(10 * A, rel=0.04) and hs[0.06] == pytest.approx(6 * A, rel=0.04)
    head = (out / "profile_synth_full_centre_x020.csv").read_text().splitlines()[0]
    assert head.startswith("z_m,z_over_d,phi,phi_small,u_x_small_m_s,phi_large")


@pytest.mark.parametrize("args, msg", [
    (["--positions", "0.02,abc"], "'abc' is not a number"),
    (["--positions", "0.5"], "off the deck"),
    (["--positions", "0.02", "--x-length", "-1"], "--x-length must be a positive number"),
    (["--positions", "0.02", "--t0", "9"], "is before t0"),
    (["--positions", "0.02", "--t0", "1.61", "--t1", "1.69"], "no frame in 1.61..1.69 s"),   # Run.window's words
])
def test_cli_user_errors_are_one_line(tmp_path, args, msg):
    path = make_full(tmp_path / "full.h5")
    p = subprocess.run([sys.executable, "-m", "screenflow.cli", "study", str(path), "--out",
                        str(tmp_path / "o")] + args, capture_output=True, text=True, timeout=120)
    assert p.returncode == 2
    errors = [ln for ln in p.stderr.splitlines() if "error" in ln]    # (progress bars aside)
    assert len(errors) == 1 and msg in errors[0] and "Traceback" not in p.stderr


def test_frames_without_particles_give_a_report(tmp_path):
    path = tmp_path / "empty.h5"
    w = schema.RunWriter(path, config={"name": "empty", "scene": {"kind": "full"},
                                       "screen": {"length_m": NX * A, "width_m": NY * A}}, dt=1e-6,
                         species=[{"name": "small", "radius": R, "density": RHO},
                                  {"name": "large", "radius": R, "density": RHO}])
    none = {k: v[:0] for k, v in lattice((1, 1, 1)).items()}
    for k, t in enumerate(TIMES):
        w.write_frame(t, k, none, schema.empty_contacts(0), fed=[0, 0])
    w.set_status("finished")
    w.close()
    st = PS(config()).compute([path], progress=False)
    assert all(math.isnan(p.row()["h_m"]) and p.row()["h_particles_m"] == 0 for p in st.profiles)
    assert os.path.exists(st.write_report(str(tmp_path / "rep")))


def test_periodic_along_x_is_refused(tmp_path):
    from test_study import make_run
    path = make_run(tmp_path / "per.h5")
    with pytest.raises(ValueError, match="periodic along x"):
        PS(config()).compute([path], progress=False)


def test_instant_outside_the_run_is_a_note_not_an_error(tmp_path):
    path = make_full(tmp_path / "full.h5")
    st = PS(config(t_instant_s=5.0)).compute([path], progress=False)
    assert not [p for p in st.profiles if p.when == "instant"]
    assert any("no instant profiles" in n for n in st.notes)


def test_strip_against_full_centre(tmp_path):
    full = PS(config()).compute([make_full(tmp_path / "f.h5", jitter=0.02)], progress=False)
    same = PS(config(wall_x_m=float("nan"))).compute(
        [make_full(tmp_path / "s.h5", jitter=0.02, wall_slow=False, periodic_y=True, name="strip")], progress=False)
    thin = PS(config(wall_x_m=float("nan"))).compute(
        [make_full(tmp_path / "t.h5", nz=(7, 6), jitter=0.02, wall_slow=False, periodic_y=True, name="strip")],
        progress=False)
    rows = P.compare_scenes(full, same)
    r = {q["x_m"]: q for q in rows}
    # same bed at the centre: no difference beyond the scatter (the <V> jitter gives a scatter)
    assert r[0.02]["mean_velocity_m_s"]["scatter"] > 0
    for q in rows:
        for k in ("h_m", "mean_velocity_m_s", "phi_bed_mean"):
            assert q[k]["verdict"] == "within scatter", (q["x_m"], k, q[k])
        assert q["rms_diff_phi"] < 1e-6
    # a bed 7 layers deep instead of 10 at x = 20 mm: h differs by 6 mm
    r = {q["x_m"]: q for q in P.compare_scenes(full, thin)}
    assert r[0.02]["h_m"]["diff"] == pytest.approx(-3 * A, rel=0.1)
    assert r[0.02]["h_m"]["verdict"] == "differs"
    assert r[0.06]["h_m"]["verdict"] == "within scatter"
    md = P.write_comparison(str(tmp_path / "cmp"), rows, ["f"], ["s"])
    assert os.path.exists(md) and os.path.exists(os.path.join(tmp_path, "cmp", "comparison.csv"))


# ------------------------------------------------------------------ pure helpers
@given(st.lists(st.integers(0, 2), min_size=0, max_size=40))
@settings(max_examples=60, deadline=None)
def test_regime_layers_tile_the_depth(codes):
    z = np.arange(len(codes)) * 0.5e-3
    layers = P.regime_layers(z, codes)
    if not codes:
        assert layers == []
        return
    assert layers[0][1] == z[0] and layers[-1][2] == z[-1]
    assert all(a[2] == b[1] for a, b in zip(layers, layers[1:]))        # contiguous
    assert all(a[0] != b[0] for a, b in zip(layers, layers[1:]))        # maximal
    assert sum(P.layer_thickness(layers).values()) == pytest.approx(z[-1] - z[0])


@given(st.integers(0, 30), st.integers(0, 30))
@settings(max_examples=40, deadline=None)
def test_segregation_of_two_slabs(ns, nl):
    # small in [0, a), large in [a, 2a): z_c = a/2 and 3a/2, S = 1/2; a constituent absent: NaN
    z = np.linspace(0, 2e-2, 401)
    a = 1e-2
    ps = np.where(z < a, 0.3, 0.0) * (ns > 0)
    pl = np.where(z >= a, 0.3, 0.0) * (nl > 0)
    s = P.segregation(z, ps, pl)
    if ns and nl:
        assert s["segregation_index"] == pytest.approx(0.5, abs=0.01)
        assert s["small_volume_share"] == pytest.approx(0.5, abs=0.01)
    else:
        assert math.isnan(s["segregation_index"])
        if not ns and not nl:
            assert math.isnan(s["small_volume_share"])


def test_passage_rate_edges():
    empty = {"time": np.zeros(0), "species": np.zeros(0, int), "kind": np.zeros(0, int), "pos": np.zeros((0, 3)),
             "frame": "screen"}
    assert np.all(P.passage_rate(empty, 0.0, 1.0, (0, 1), (0, 1)) == 0)
    assert np.all(np.isnan(P.passage_rate(None, 0.0, 1.0)))
    assert np.all(np.isnan(P.passage_rate(empty, 1.0, 1.0)))


def test_passage_rate_refuses_the_lab_frame_log():
    lab = {"time": np.zeros(1), "species": np.zeros(1, int), "kind": np.zeros(1, int), "pos": np.zeros((1, 3))}
    with pytest.raises(ValueError, match="screen coordinates"):
        P.passage_rate(lab, 0.0, 1.0, (0, 1), (0, 1))


def test_one_status_rule_in_the_pooled_fits(tmp_path):
    """The pooled-fit table and summary.json carry fitting.Estimate's statuses (no second rule)."""
    study = PS(config(positions_m=(0.01, 0.03, 0.05, 0.07), wall_x_m=float("nan"))).compute(
        [make_full(tmp_path / "full.h5")], progress=False)
    s = P.summary(study)
    assert "scaling_velocity" in s["fits"] and "scaling_velocity_h_part" in s["fits"]
    assert s["fits"]["scaling_velocity"]["n"]["thesis"] == 0.4017
    text = (tmp_path / "rep" / "report.md").read_text() if study.write_report(str(tmp_path / "rep")) else ""
    for k, f in study.fits.items():
        if isinstance(f, Exception):
            continue
        for n, e in f.estimates.items():
            assert s["fits"][k][n]["status"] == e.status
            assert s["fits"][k][n]["value"] == e.value          # None unless determined
            assert "| %s | %s |" % (k, n) in text and e.status in text
    assert not hasattr(P, "fit_status")


# ------------------------------------------------------------------ one real YADE run
@pytest.mark.yade
def test_real_reduced_full_screen(tmp_path):
    """A tiny kind = 'full' screen (60 x 50 mm, side walls, 0.15 s): the study runs on a real file
    and its numbers obey what must hold: a bed under the feed, flow down the slope, phi below
    random close packing, and passage rates that count exactly the /passage rows."""
    from screenlib.schema import PASSAGE_THROUGH
    from postproc.io import open_run
    from test_yade_scene import run_screen
    cfg = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "examples", "full_screen.toml")
    r = run_screen(cfg, tmp_path, "length_m=0.06", "width_m=0.05", "duration_s=0.15", "rate_per_s=3000",
                   "every_s=0.025", "threads=1", timeout=240)
    assert r.returncode == 0, r.stderr[-2000:]
    path = tmp_path / "full_screen.h5"
    c = P.PositionsConfig(positions_m=(0.015, 0.045), x_length_m=0.02, central_width_m=0.03, wall_band_m=0.01,
                          t_instant_s=0.1, n_blocks=2)
    st = PS(c, ProbeConfig(t_start_s=0.075, cg=CGConfig.for_rheology(width=3e-3), fit_partition=False)).compute(
        [path], progress=False)
    first = _get(st, x=0.015).row()
    assert first["h_m"] > 3e-3 and 0.05 < first["phi_max_measured"] < 0.64
    assert all(p.row()["mean_velocity_m_s"] > 0 for p in st.profiles if p.scaling is not None)
    assert _get(st, kind="wall", x=0.015).y_window == (0.0, 0.01)
    with open_run(path) as run:
        pg = run.passage
    t0, t1 = st.runs[0].row["t_steady_s"]
    n = np.sum((pg["time"] >= t0) & (pg["time"] <= t1) & (pg["kind"] == PASSAGE_THROUGH) & (pg["species"] == 0))
    pa = st.runs[0].row["passage_along_x"]
    counted = np.sum([v[0] for v in pa["rate_per_s_m2"]]) * (0.06 / 10) * 0.05 * (t1 - t0)
    assert counted == pytest.approx(n) and n > 0
    st.write_report(str(tmp_path / "rep"))
    assert (tmp_path / "rep" / "report.md").exists()


# ------------------------------------------------------------------ --positions with --cluster
@pytest.mark.timeout(600)
def test_positions_on_a_local_cluster_equal_the_serial_study(tmp_path, study):
    """`--positions` honours --cluster: each profile's frames go to the workers (2 frames a
    task) and the time average is the view's own, so every number equals the serial study's."""
    pytest.importorskip("distributed")
    from postproc.parallel import DaskMap
    from screenflow import backends
    path = make_full(tmp_path / "full.h5")
    with backends.dask_client(cluster="local:1") as client:
        dist = PS(config()).compute([path], progress=False, mapper=DaskMap(client, 2))
    assert [p.label for p in dist.profiles] == [p.label for p in study.profiles]
    for a, b in zip(study.profiles, dist.profiles):
        ra, rb = a.row(), b.row()
        for k, v in ra.items():
            if isinstance(v, float):
                assert (math.isnan(v) and math.isnan(rb[k])) or rb[k] == pytest.approx(v, rel=1e-12, abs=1e-300), k
        np.testing.assert_allclose(a.profile["phi"], b.profile["phi"], rtol=1e-12)


@pytest.mark.parametrize("args, msg", [
    (["--x-windows", "3"], "--x-windows and --positions are two probe layouts"),
    (["--x-window", "0", "0.04"], "--x-window and --positions are two probe layouts"),
    (["--cluster", "local:2", "--queue", "q"], "--queue needs --cluster slurm"),
])
def test_positions_with_study_only_options_is_one_line(tmp_path, args, msg):
    path = make_full(tmp_path / "full.h5")
    p = subprocess.run([sys.executable, "-m", "screenflow.cli", "study", str(path), "--out", str(tmp_path / "o"),
                        "--positions", "0.02"] + args, capture_output=True, text=True, timeout=120)
    errors = [ln for ln in p.stderr.splitlines() if "error" in ln]
    assert p.returncode == 2 and len(errors) == 1 and msg in errors[0], p.stderr[-1500:]
