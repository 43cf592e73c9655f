"""The study pipeline on synthetic run files with known physics: a periodic simple-cubic bed
(solid fraction pi/6 per lattice cell) sheared with u_x = gamma_dot * z, plus a passage log."""
import json
import subprocess
import sys

import numpy as np
import pytest

from postproc.cg import CGConfig
from postproc.study import ProbeConfig, Study
from screenlib import schema
from test_cg_synth import lattice

A, R, RHO = 2e-3, 1e-3, 2678.0     # touching spheres: phi = pi/6
NX, NY, NZ = 20, 14, 10            # bed height 20 mm, periodic in x and y
GAMMA = 5.0                        # shear rate [1/s]


def make_run(path, freq=4.0, amp=1e-3, n_frames=4, passed=(30, 0), fed=(100, 40), periodic_x=True):
    cfg = {"name": "f%g" % freq, "vibration": {"frequency_hz": freq, "amplitude_m": amp},
           "screen": {"length_m": 0.45}, "scene": {"kind": "strip", "strip_length_m": NX * A}}
    w = schema.RunWriter(path, config=cfg, dt=1e-6, species=[
        {"name": "small", "radius": R, "density": RHO}, {"name": "large", "radius": 1.6 * R, "density": RHO}],
        cell=(NX * A if periodic_x else 0.0, NY * A, 0.0), gravity=(4.15, 0, -8.89))
    for k in range(n_frames):
        p = lattice((NX, NY, NZ), a=A, r=R, density=RHO)
        p["vel"][:, 0] = GAMMA * p["pos"][:, 2]
        w.write_frame(0.1 * (k + 1), 1000 * (k + 1), p, schema.empty_contacts(0), fed=list(fed))
    n = sum(passed)
    w.append_passage({"time": np.linspace(0.01, 0.3, n), "id": np.arange(n) + 10**6,
                      "species": np.r_[np.zeros(passed[0]), np.ones(passed[1])].astype(int),
                      "radius": np.r_[np.full(passed[0], R), np.full(passed[1], 1.6 * R)],
                      "pos": np.zeros((n, 3)), "kind": np.zeros(n, int)})
    w.set_status("finished")
    w.close()
    return path


@pytest.fixture(scope="module")
def analysis(tmp_path_factory):
    p = make_run(tmp_path_factory.mktemp("st") / "run.h5")
    st = Study(probe=ProbeConfig(cg=CGConfig.for_rheology(width=2e-3), dz_m=0.5e-3, fit_partition=False))
    return st.compute([p], progress=False).profiles[0]


def test_bulk_volume_fraction_is_the_lattice_value(analysis):
    z, phi = analysis.profile["z"], analysis.profile["phi"]
    bulk = (z > 8e-3) & (z < 12e-3)   # > 4 kernel widths from the floor and the surface (half-empty kernels there)
    assert np.allclose(phi[bulk], np.pi / 6, rtol=0.01)


def test_shear_rate_and_velocity_recovered(analysis):
    z = analysis.profile["z"]
    bulk = (z > 8e-3) & (z < 12e-3)
    assert np.allclose(analysis.profile["shear_rate"][bulk], GAMMA, rtol=0.02)
    assert np.allclose(analysis.profile["u"][bulk, 0], GAMMA * z[bulk], rtol=0.02)


def test_bed_depth_and_mean_velocity(analysis):
    # threshold bed depth: phi falls to half its plateau at the bed surface z = NZ * A
    s = analysis.scaling
    assert s.h == pytest.approx(NZ * A, rel=0.05)
    # depth-averaged u_x of a linear profile: gamma h / 2
    assert s.mean_velocity == pytest.approx(GAMMA * s.h / 2, rel=0.08)


def test_screening_summary_from_the_log(analysis):
    sc = analysis.screening
    assert sc.undersize_recovery == pytest.approx(30 / 100)
    assert sc.oversize_misplacement == 0.0


def test_meta_carries_vibration_intensity(analysis):
    # Gamma = a (2 pi f)^2 / g (eq. 5.1)
    assert analysis.meta["Gamma"] == pytest.approx(1e-3 * (2 * np.pi * 4) ** 2 / 9.81)


def test_study_report_and_bad_run_does_not_stop_it(tmp_path):
    paths = [make_run(tmp_path / ("r%d.h5" % k), freq=f) for k, f in enumerate((4.0, 8.0, 12.0))]
    bad = tmp_path / "broken.h5"
    bad.write_bytes(b"garbage")
    st = Study(probe=ProbeConfig(cg=CGConfig(cutoff=3.0), dz_m=1e-3, fit_partition=False)).compute(paths + [bad], progress=False)
    assert len(st.runs) == 3 and len(st.profiles) == 3 and len(st.failed) == 1 and "broken.h5" in st.failed[0][0]
    rep = st.write_report(str(tmp_path / "rep"))
    text = open(rep).read()
    assert "| f4 | 4 |" in text and "| f12 | 12 |" in text and "broken.h5" in text
    rows = json.load(open(tmp_path / "rep" / "summary.json"))
    assert [r["frequency_hz"] for r in rows] == [4.0, 8.0, 12.0]


def test_cli_profile_writes_vtk_and_csv(tmp_path):
    import pyvista as pv
    p = make_run(tmp_path / "run.h5")
    r = subprocess.run([sys.executable, "-m", "screenflow.cli", "post", "profile", str(p), "--out",
                        str(tmp_path / "cg"), "--spacing", "1e-3", "--cutoff", "4", "--width", "2e-3",
                        "--kinetic-reference", "point"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    grid = pv.read(str(next((tmp_path / "cg").glob("profile.vt*"))))
    phi = np.asarray(grid["volume_fraction"])
    assert abs(np.max(phi) - np.pi / 6) < 0.01 * np.pi / 6
    assert (tmp_path / "cg" / "profile.csv").exists()


def test_cli_errors_are_one_line(tmp_path):
    r = subprocess.run([sys.executable, "-m", "screenflow.cli", "post", "profile", str(tmp_path / "none.h5"),
                        "--out", str(tmp_path)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "does not exist" in r.stderr and "Traceback" not in r.stderr
    p = make_run(tmp_path / "run.h5")
    r = subprocess.run([sys.executable, "-m", "screenflow.cli", "post", "profile", str(p), "--out",
                        str(tmp_path / "o"), "--t0", "5", "--t1", "6"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "no frame in" in r.stderr


def test_cli_particles_series_reads_back(tmp_path):
    import pyvista as pv
    p = make_run(tmp_path / "run.h5", n_frames=3)
    r = subprocess.run([sys.executable, "-m", "screenflow.cli", "post", "particles", str(p), "--out",
                        str(tmp_path / "pp")], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    reader = pv.get_reader(str(tmp_path / "pp" / "particles.pvd"))
    assert np.allclose(reader.time_values, [0.1, 0.2, 0.3])
    reader.set_active_time_value(0.2)
    cloud = reader.read()[0]
    assert cloud.n_points == NX * NY * NZ
    assert np.allclose(np.asarray(cloud["radius"]), R)


def test_cli_plane_series_reads_back(tmp_path):
    import pyvista as pv
    p = make_run(tmp_path / "run.h5", n_frames=2)
    r = subprocess.run([sys.executable, "-m", "screenflow.cli", "post", "plane", str(p), "--out",
                        str(tmp_path / "pl"), "--t0", "0", "--spacing", "2e-3", "--width", "2e-3"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    reader = pv.get_reader(str(tmp_path / "pl" / "plane.pvd"))
    assert np.allclose(reader.time_values, [0.1, 0.2])
    grid = reader.read()[0]
    phi = np.asarray(grid["volume_fraction"])
    assert abs(np.max(phi) - np.pi / 6) < 0.02 * np.pi / 6


def test_open_strip_probed_in_windows_along_x(tmp_path):
    p = make_run(tmp_path / "open.h5", periodic_x=False)
    st = Study(probe=ProbeConfig(cg=CGConfig.for_rheology(width=2e-3), dz_m=0.5e-3, fit_partition=False,
                                 n_x_windows=2)).compute([p], progress=False)
    assert [ra.meta["name"] for ra in st.profiles] == ["f4_x00", "f4_x01"]
    for ra in st.profiles:
        z, phi = ra.profile["z"], ra.profile["phi"]
        bulk = (z > 8e-3) & (z < 12e-3)
        # each window holds half the lattice: the bulk fraction is at most pi/6, less the part of
        # the window beyond the lattice's open end and the kernel mass lost there (< 10 %)
        assert np.all(phi[bulk] <= np.pi / 6 * 1.001) and np.all(phi[bulk] > 0.9 * np.pi / 6)
        assert ra.meta["status"] == "finished"


def test_cli_study_top_level_command(tmp_path):
    paths = [str(make_run(tmp_path / ("r%d.h5" % k), freq=f)) for k, f in enumerate((4.0, 8.0))]
    r = subprocess.run([sys.executable, "-m", "screenflow.cli", "study", *paths, "--out", str(tmp_path / "rep"),
                        "--width", "2e-3"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    text = (tmp_path / "rep" / "report.md").read_text()
    assert "| f4 | 4 |" in text and "| f8 | 8 |" in text
