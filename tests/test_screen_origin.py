"""Frame invariance: the same bed stored with the screen at the global origin and at
postproc.testing.SCREEN_ORIGIN (non-zero on every axis) gives the same results in every
analysis, because every analysis works in screen coordinates.  The passage log is stored in
global coordinates too, so an analysis that bins it without going to the screen frame shows
here as a difference."""
import warnings

import numpy as np
import pytest

from postproc import testing
from postproc.cg import CGConfig
from postproc.probes import positions
from postproc.study import ProbeConfig, Study

ORIGINS = {"zero": (0.0, 0.0, 0.0), "offset": tuple(testing.SCREEN_ORIGIN)}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    d = tmp_path_factory.mktemp("origin")
    # the bed 14 um above the deck: no lattice layer exactly at a kernel's cut-off distance from a
    # profile point (there, round-off in the origin's subtraction would decide whether it counts)
    return {(kind, k): testing.make_run(d / ("%s_%s.h5" % (kind, k)), kind, screen_origin=o,
                                        bed_offset=(0.0, 0.0, 1.4e-5))
            for kind in ("strip", "full") for k, o in ORIGINS.items()}


def test_study_profile_does_not_see_the_origin(runs):
    cfg = ProbeConfig(cg=CGConfig.for_rheology(width=2e-3), dz_m=0.5e-3, fit_partition=False)
    a, b = (Study(probe=cfg).compute([runs["strip", k]], progress=False).profiles[0] for k in ORIGINS)
    for key in ("z", "phi", "shear_rate"):
        assert np.allclose(a.profile[key], b.profile[key], rtol=1e-6, atol=1e-9, equal_nan=True), key
    assert a.scaling.h == pytest.approx(b.scaling.h, rel=1e-6)
    assert a.scaling.h == pytest.approx(10 * testing.A, rel=0.05)      # and both are right
    assert a.screening.undersize_recovery == b.screening.undersize_recovery


def test_bed_profile_and_its_passage_along_x_do_not_see_the_origin(runs):
    from postproc.bedprofile import BedProfile
    a, b = (BedProfile(t0=1.5, n_windows=2).compute(runs["full", k]).results for k in ORIGINS)
    assert np.allclose(a["h_m"], b["h_m"], rtol=1e-9)
    assert a["passage_per_s_per_m"] == b["passage_per_s_per_m"]
    assert sum(a["passage_per_s_per_m"]) > 0


def test_local_passage_rates_do_not_see_the_origin(runs):
    from postproc import positions as P
    cfg = P.PositionsConfig(positions_m=(0.02, 0.06), x_length_m=0.016, central_width_m=0.01, wall_band_m=0.008,
                            wall_x_m=0.02, t_instant_s=1.5, instant_half_window_s=0.03, n_blocks=2)
    probe = ProbeConfig(t_start_s=1.5, cg=CGConfig(width=1.5e-3, cutoff=3.0), dz_m=0.5e-3, fit_partition=False)
    rates = {}
    for k in ORIGINS:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            st = Study(positions(cfg), probe).compute([runs["full", k]], progress=False)
        rates[k] = {(p.kind, round(p.x_m, 6)): p.row()["passage_rate_small_per_s_m2"]
                    for p in st.profiles if p.when == "steady"}
    # 60 small beads at (20, 30) mm in the steady window 1.5-1.8 s, over 16 x 10 mm
    assert rates["zero"]["centre", 0.02] == pytest.approx(60 / (0.3 * 0.016 * 0.01))
    assert rates["offset"] == pytest.approx(rates["zero"])
