"""The probe layouts of the one study pipeline (postproc.probes -> postproc.study.Study): a
layout is one class; the study, the pool and the report come with it."""
import numpy as np
import pytest

from postproc import probes, testing
from postproc.cg import CGConfig
from postproc.study import ProbeConfig, Study

PROBE = ProbeConfig(cg=CGConfig.for_rheology(width=2e-3), dz_m=0.5e-3, fit_partition=False)


@pytest.fixture(scope="module")
def strip(tmp_path_factory):
    # frames at 0.1, 0.2, 0.3, 0.4 s; u_x = u0 (1 + drift (k - 1.5)) + shear z in frame k
    return testing.make_run(tmp_path_factory.mktemp("lay") / "strip.h5", "strip", u0=0.1, drift=0.5, shear=0.0)


def test_instant_layout_averages_only_the_frames_around_t(strip, tmp_path):
    st = Study(probes.instant(0.2, 0.03), PROBE).compute([strip], progress=False)
    [pa] = st.profiles
    assert pa.meta["t_window_s"] == (0.2, 0.2) and pa.meta["n_frames"] == 1 and pa.when == "instant"
    assert pa.name == "%s_t0.2" % st.runs[0].name
    z, phi, u = pa.profile["z"], pa.profile["phi"], pa.profile["u"][:, 0]
    bulk = (z > 8e-3) & (z < 12e-3)
    assert np.allclose(phi[bulk], np.pi / 6, rtol=0.01)          # the lattice's solid fraction
    # frame k = 1 moves at u0 (1 + 0.5 (1 - 1.5)) = 0.75 u0; the steady window (Run.window: frames
    # 0.3 and 0.4 s, k = 2, 3) at the mean of 1.25 u0 and 1.75 u0
    assert np.allclose(u[bulk], 0.075, rtol=1e-6)
    steady = Study(probes.whole(), PROBE).compute([strip], progress=False).profiles[0]
    assert np.allclose(steady.profile["u"][bulk, 0], 0.15, rtol=1e-6)
    text = open(st.write_report(str(tmp_path / "rep"))).read()
    assert "| %s | 4 | 1 |" % pa.name in text          # the study report's runs table, f and a


def test_instant_without_a_frame_skips_the_run_in_one_line(strip):
    st = Study(probes.instant(5.0, 0.03), PROBE)
    with pytest.raises(ValueError, match="no run could be analysed: .*no frame within 5 \\+- 0.03 s"):
        st.compute([strip], progress=False)


def test_every_layout_names_its_report_and_pooling():
    from postproc.study_config import PositionsConfig
    for lay in (probes.whole(), probes.x_windows(3), probes.instant(1.5, 0.03), probes.positions(PositionsConfig())):
        assert lay.report in ("study", "positions") and isinstance(lay.strict, bool)
        assert callable(lay.probes) and callable(lay.pools) and callable(lay.run_row)


def test_duplicate_run_names_are_numbered_once_for_runs_and_profiles(strip, tmp_path):
    other = testing.make_run(tmp_path / "b.h5", "strip", name=Study(probe=PROBE).compute(
        [strip], progress=False).runs[0].name)
    st = Study(probes.instant(0.2, 0.03), PROBE, cg=CGConfig.for_rheology(width=3e-3)).compute(
        [strip, other], progress=False)
    a, b = (r.name for r in st.runs)
    assert b == a + "_2" and [p.name for p in st.profiles] == [a + "_t0.2", b + "_t0.2"]
    assert st.probe.cg.width == 3e-3 and st.probe.dz_m == PROBE.dz_m      # cg replaces the probe's CG only


def test_x_window_rows_report_the_passage_of_their_window(tmp_path):
    # a deck 80 x 20 mm (lattice spacing 2 mm, first centre at x = 1 mm), stored with
    # postproc.testing's non-zero screen origin (13.7 mm along x: a lab-frame count would move
    # rows across the window edge at x = 41 mm); passage rows (t, x, y, n, species) in screen
    # coordinates, frames at 1.5 ... 1.8 s
    rows = [((1.55, 1.75), 0.010, 0.01, 30, 0), (1.60, 0.030, 0.005, 12, 0),   # window 0
            (1.65, 0.060, 0.01, 9, 0),                                         # window 1
            (1.70, 0.060, 0.01, 5, 1),            # large beads: not undersize
            (1.62, 0.0005, 0.01, 4, 0),           # on the plate, upstream of the first window
            (1.00, 0.010, 0.01, 40, 0)]           # before the time window
    path = testing.make_run(tmp_path / "deck.h5", "full", bed=(40, 10, 3), passage=rows, slow_wall=None)
    probe = ProbeConfig(cg=CGConfig.for_rheology(width=2e-3), dz_m=0.5e-3, fit_partition=False, t_start_s=1.5)
    a = 2e-3
    L, W, span = 40 * a, 10 * a, 1.8 - 1.5
    edges = [0.5 * a, 0.5 * a + 0.5 * L, 0.5 * a + L]   # n windows of L / n from the upstream bead
    st = Study(probes.x_windows(2), probe).compute([path], progress=False)
    w0, w1 = st.profiles
    assert w0.x_window == pytest.approx(tuple(edges[:2])) and w1.x_window == pytest.approx(tuple(edges[1:]))
    # counts in [x0, x1) per deck area under the window (the last window's part beyond the
    # plate's end at x = L holds no aperture) and per time
    assert w0.row()["passage_rate_small_per_s_m2"] == pytest.approx(42 / span / ((edges[1] - edges[0]) * W))
    assert w1.row()["passage_rate_small_per_s_m2"] == pytest.approx(9 / span / ((L - edges[1]) * W))
    # the whole deck: every undersize row of the window, over the plate's area
    [whole] = Study(probes.whole(), probe).compute([path], progress=False).profiles
    assert whole.row()["passage_rate_small_per_s_m2"] == pytest.approx((42 + 9 + 4) / span / (L * W))
