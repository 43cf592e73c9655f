"""postproc.steady: the steadiness criterion on synthetic run files of known time course
(postproc.testing.make_run, present= / ux=), the command, and property tests of the
per-frame bookkeeping and the drift fit."""
import json
import math

import numpy as np
import pytest

from postproc import steady, testing
from postproc.io import open_run
from conftest import load_benchmark  # noqa: E402

T = 0.5
DT_F = 0.02                                     # export cadence of the synthetic runs [s]
TIMES = np.round(np.arange(DT_F, 2.0 + 1e-9, DT_F), 6)
BED = (45, 5, 5)                                # L = 90 mm: two 45 mm windows, 1125 beads


def _run(tmp_path, name, times=TIMES, **kw):
    kw = {"bed": BED, "shear": 0.0, "u0": 0.1, "split": "alternate", "passage": [],
          "slow_wall": None, **kw}
    return testing.make_run(tmp_path / (name + ".h5"), "full", times=times, **kw)


def t_star_exponential(tau, T, rel):
    """Where the drift of N(t) = N_inf (1 - exp(-t/tau)) over [t, t + T] falls to rel x its mean.
    The least-squares slope of y over [t, t + T] is b = 12/T^3 int_0^T (v - T/2) y(t + v) dv;
    with I = int_0^T (v - T/2) exp(-v/tau) dv = tau^2 (1 - q (1 + T/tau)) - (T/2) tau (1 - q),
    q = exp(-T/tau): drift b T = -12 N_inf x I / T^2, x = exp(-t/tau); window mean
    N_inf (1 - x tau (1 - q) / T).  drift = rel mean gives
    x* = rel / (-12 I / T^2 + rel tau (1 - q) / T), t* = -tau ln x*."""
    q = math.exp(-T / tau)
    I = tau ** 2 * (1 - q * (1 + T / tau)) - 0.5 * T * tau * (1 - q)
    x = rel / (-12 * I / T ** 2 + rel * tau * (1 - q) / T)
    return -tau * math.log(x)


def test_exponential_fill_is_steady_where_the_drift_falls_below_the_tolerance(tmp_path):
    tau = 0.3
    p = _run(tmp_path, "exp", present=lambda t: 1 - math.exp(-t / tau))
    r = steady.steady_from(p, vibration_terms=False)
    t_star = t_star_exponential(tau, T, steady.DEFAULTS.rel_tol_inventory)   # 1.101 s
    assert 1.09 < t_star < 1.11
    # windows start at frames: the first frame at or after t*, within one frame spacing
    # (the sampled window's slope differs from the continuous one by O(dt_f / T))
    assert r.status == "steady"
    assert t_star - DT_F <= r.t_steady <= t_star + 2 * DT_F, (r.t_steady, t_star)
    lo, hi = r.t_steady_range
    assert lo <= r.t_steady <= hi
    # every measure is proportional to 1 - exp(-t/tau): the inventory and h drift the same share
    last = {q["name"]: q for q in r.last}
    assert last["N[small]"]["ratio"] < 1 and last["h[x=22.5 mm]"]["ratio"] < 1
    # h is issue 11's: 5 layers of 2 mm spacing (phi = pi/6), the window [0, 45) mm holding 22
    # lattice columns (centres 1..43 mm) and [45, 90) mm 23: h = cols 2 mm / 45 mm 10 mm pi/6 / 0.55
    with open_run(p) as run:
        s = steady.deck_series(run)
    f_end = 1 - math.exp(-TIMES[-1] / tau)
    expected = np.array([22, 23]) * 2.0 / 45.0 * 0.010 * (math.pi / 6) / 0.55 * f_end
    assert s.h[-1] == pytest.approx(expected, rel=0.01)
    assert s.inventory[-1].sum() == pytest.approx(45 * 5 * 5 * (1 - math.exp(-2.0 / tau)), abs=1)


def test_constant_bed_is_steady_from_the_first_window(tmp_path):
    r = steady.steady_from(_run(tmp_path, "const"))
    assert r.status == "steady" and r.t_steady == pytest.approx(TIMES[0])
    assert r.t_steady_range == (pytest.approx(TIMES[0]), pytest.approx(TIMES[0]))
    assert r.worst["ratio"] == pytest.approx(0.0, abs=1e-9)
    assert "steady from t = 0.02 s" in r.line()


def test_linearly_growing_bed_is_never_steady(tmp_path):
    # f = 0.2 + 0.4 t: the drift over T is 0.2 / (0.2 + 0.4 t) of the mean, > 2 % up to t = 2 s
    r = steady.steady_from(_run(tmp_path, "lin", present=lambda t: 0.2 + 0.4 * t))
    assert r.status == "not steady" and r.t_steady is None
    assert r.worst["ratio"] > 1
    expected = 0.4 * T / (0.2 + 0.4 * (2.0 - T / 2))        # drift / mean over the last window
    inv = [q for q in r.last if q["kind"] == "inventory"]
    assert max(q["drift"] / (q["tol"] / 0.02) for q in inv) == pytest.approx(expected, rel=0.05)
    assert "not steady by t_end = 2 s" in r.line() and r.worst["name"] in r.line()


def test_a_drifting_velocity_alone_is_not_steady_and_named(tmp_path):
    # <V> grows 0.02 m/s per second: 0.01 m/s over T, twice the 0.005 m/s tolerance
    r = steady.steady_from(_run(tmp_path, "vdrift", ux=lambda t: 0.02 * t))
    assert r.status == "not steady"
    assert r.worst["kind"] == "V" and r.worst["ratio"] == pytest.approx(2.0, rel=0.01)


def test_vibration_cycle_is_not_a_drift(tmp_path):
    # <V> oscillating at the 4 Hz vibration, amplitude 0.02 m/s, on a steady bed: the trend
    # alone reads the cycle as drifts of up to ~ amplitude (sine phase); with the vibration terms
    # the drift is zero
    p = _run(tmp_path, "vib", ux=lambda t: 0.02 * math.sin(2 * math.pi * 4.0 * t + 0.3))
    with_terms = steady.steady_from(p)
    assert with_terms.status == "steady" and with_terms.t_steady == pytest.approx(TIMES[0])
    trend_only = steady.steady_from(p, vibration_terms=False)
    assert trend_only.status == "not steady" and trend_only.worst["kind"] == "V"


def test_run_shorter_than_the_window_says_so(tmp_path):
    r = steady.steady_from(_run(tmp_path, "short", times=TIMES[:10]))
    assert r.status == "too short" and r.t_steady is None
    assert "too short" in r.line() and "0.18 s" in r.line()
    r = steady.steady_from(_run(tmp_path, "sparse", times=[0.1, 0.4, 0.7, 1.0]))
    assert r.status == "too few frames" and "need >= 8" in r.line()


def test_replicas_set_the_tolerance_to_the_seed_scatter(tmp_path):
    # three "seeds": the same fill curve, the plateau differing by a few beads per run
    paths = [_run(tmp_path, "seed%d" % k, present=lambda t, k=k: (0.9 + 0.02 * k) * (1 - math.exp(-t / 0.2)))
             for k in range(3)]
    res = [steady.steady_from(p, replicas=[q for q in paths if q != p]) for p in paths]
    for r in res:
        assert r.tolerance_source == "seed scatter of 3 runs"
        assert r.status == "steady"
    means = []
    for p in paths:
        with open_run(p) as run:
            s = steady.deck_series(run)
        means.append(s.inventory[s.times >= TIMES[-1] - T - 1e-9, 0].mean())
    inv = [q for q in res[0].last if q["name"] == "N[small]"][0]
    # the seed scatter of N[small]: sd of the last window's means, nominally sd(0.90, 0.92, 0.94)
    # x 562.5 beads = 11.25 (the bead counts round it)
    assert inv["tol"] == pytest.approx(np.std(means, ddof=1), rel=1e-9)
    assert inv["tol"] == pytest.approx(11.25, rel=0.1)
    assert inv["tol_se"] == pytest.approx(inv["tol"] / 2, rel=1e-9)            # s / sqrt(2 (3 - 1))
    # <V> is the same in every seed (to rounding): no scatter, the default tolerance
    v = [q for q in res[0].last if q["kind"] == "V"][0]
    assert v["tol"] == pytest.approx(steady.DEFAULTS.v_tol) and v["tol_se"] == 0


def test_not_a_replica_is_refused(tmp_path):
    a = _run(tmp_path, "a")
    b = _run(tmp_path, "b", bed=(70, 5, 5))             # three windows, not two
    with pytest.raises(ValueError, match="not a replica"):
        steady.steady_from(a, replicas=[b])


def test_the_command(tmp_path, capsys):
    from screenflow import cli
    good = _run(tmp_path, "good")
    growing = _run(tmp_path, "grow", present=lambda t: 0.2 + 0.4 * t)
    out = tmp_path / "s.json"
    assert cli.main(["steady", good, "--json", str(out)]) == 0
    o = capsys.readouterr().out
    assert o.splitlines()[0].startswith(good + ": steady from t = 0.02 s")
    assert "drift +- SE" in o and "N[small]" in o
    d = json.loads(out.read_text())
    assert d[0]["status"] == "steady" and d[0]["t_steady"] == pytest.approx(0.02)
    assert cli.main(["steady", growing]) == 1
    assert "not steady by t_end" in capsys.readouterr().out
    assert cli.main(["steady", growing, "--window", "1.0"]) == 1      # another T is taken
    capsys.readouterr()


@pytest.mark.parametrize("args, says", [
    (["nope.h5"], "nope.h5"),
    (["--window", "-1", "RUN"], "window: a finite number > 0"),
    (["--min-frames", "2", "RUN"], "min_frames"),
])
def test_user_mistakes_are_one_line(tmp_path, capsys, args, says):
    from screenflow import cli
    run = _run(tmp_path, "r")
    args = [run if a == "RUN" else str(tmp_path / a) if a == "nope.h5" else a for a in args]
    assert cli.main(["steady"] + args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and says in err and "Traceback" not in err


def test_bad_file_is_one_line(tmp_path, capsys):
    from screenflow import cli
    bad = tmp_path / "bad.h5"
    bad.write_bytes(b"not an hdf5 file")
    assert cli.main(["steady", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "bad.h5" in err


def test_config_validates_and_has_one_set_of_defaults():
    assert steady.SteadyConfig() == steady.DEFAULTS
    assert steady.DEFAULTS.window == 0.5 and steady.DEFAULTS.rel_tol_h == 0.02
    assert steady.DEFAULTS.v_tol == 0.005
    with pytest.raises(ValueError, match="not a SteadyConfig setting"):
        steady.DEFAULTS.replace(windw=1.0)
    for bad in (dict(window=0), dict(v_tol=-1), dict(rel_tol_h=math.nan), dict(min_frames=3)):
        with pytest.raises(ValueError):
            steady.SteadyConfig(**bad)


def test_steadiness_needs_compute_first():
    s = steady.Steadiness(window=1.0)
    assert s.config.window == 1.0 and not s.computed
    with pytest.raises(RuntimeError, match="call compute"):
        s.status


def test_a_species_outside_the_table_is_refused():
    parts, _, _ = testing.make_frame(10, 1, n_species=2, species_offset=1)
    with pytest.raises(ValueError, match="not in the species table"):
        steady.frame_measures(parts, 0.02, 0.018, steady.x_edges(0.02, 0.005), 2)


def test_drift_of_a_line_and_of_noise():
    t = np.linspace(0, 0.5, 26)
    d, se, n = steady.drift(t, 3.0 + 2.0 * t, 0.5)
    assert d == pytest.approx(1.0) and se == 0.0 and n == 26
    rng = np.random.default_rng(1)
    # white noise: the drift's standard error is sigma sqrt(12 / n) (T cancels), about
    ds, ses = [], []
    for _ in range(400):
        d, se, _ = steady.drift(t, rng.normal(0, 1.0, t.size), 0.5)
        ds.append(d)
        ses.append(se)
    assert np.std(ds) == pytest.approx(math.sqrt(12 / 26), rel=0.1)
    assert np.median(ses) == pytest.approx(np.std(ds), rel=0.25)


def test_engine_parity_reads_the_same_bookkeeping(tmp_path):
    ep = load_benchmark("engine_parity")
    p = _run(tmp_path, "ep", shear=3.0)
    with open_run(p) as run:
        a = ep.along(run, 0.0)
        s = steady.deck_series(run)
    assert np.allclose(a["h_over_d"], s.h.mean(0) / steady.D_MEAN, rtol=1e-12)
    assert np.allclose(a["V"], s.V.mean(0), rtol=1e-9)     # a constant bed: mean of ratios = ratio


# ---------------------------------------------------------------- properties
hyp = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@settings(max_examples=60, deadline=None)
@given(testing.frames(), st.floats(0.005, 0.05), st.sampled_from([0.0, 0.3, -0.3]))
def test_frame_measures_properties(fr, length, shift):
    parts, _, _ = fr
    parts = dict(parts)
    parts["pos"] = parts["pos"] + [shift, 0.0, 0.0]            # far off the plate when shifted
    W = float(testing.BOX[1])
    edges = steady.x_edges(length, 0.005)
    ns = 4                                                       # labels up to 3 (a gap at 0)
    inv, minv, h, V = steady.frame_measures(parts, length, W, edges, ns, band=W)
    pos, r = parts["pos"], parts["radius"]
    on = (pos[:, 0] >= 0) & (pos[:, 0] < length) & (pos[:, 2] > -r)
    assert inv.sum() == on.sum() and np.all(inv >= 0) and np.all(minv >= 0)
    assert minv.sum() == pytest.approx(parts["mass"][on].sum(), rel=1e-12)
    if shift != 0.0:
        assert inv.sum() == 0 and np.all(h == 0) and np.all(np.isnan(V))
    assert np.all(h >= 0)
    vx = parts["vel"][:, 0]
    fin = np.isfinite(V)
    if fin.any():
        assert np.all(V[fin] >= vx.min() - 1e-12) and np.all(V[fin] <= vx.max() + 1e-12)
    # the solid volume is conserved: sum h area phi = volume of the beads in whole windows
    inside = on & (pos[:, 0] < edges[-1])
    assert np.sum(h * np.diff(edges) * W * steady.PHI_BULK) == pytest.approx(
        np.sum(4 / 3 * np.pi * r[inside] ** 3), rel=1e-9, abs=1e-18)


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(n_frames=st.integers(1, 40), where=st.sampled_from(["deck", "empty", "beyond", "below"]))
def test_edge_case_runs_give_a_status_not_a_crash(tmp_path_factory, n_frames, where):
    d = tmp_path_factory.mktemp("edge")
    kw = {"deck": {}, "empty": {"present": lambda t: 0.0},
          "beyond": {"bed_offset": (0.5, 0.0, 0.0)}, "below": {"bed_offset": (0.0, 0.0, -0.05)}}[where]
    p = _run(d, "e", times=TIMES[:n_frames], bed=(45, 3, 2), **kw)
    r = steady.steady_from(p)
    assert r.status in ("steady", "not steady", "too short", "too few frames")
    if TIMES[n_frames - 1] - TIMES[0] < T - 1e-9:
        assert r.status == "too short"
    elif r.status != "too few frames":
        assert r.status == "steady"                  # every case is constant in time
        assert r.t_steady == pytest.approx(TIMES[0])
    json.dumps(r.to_dict(), allow_nan=False)        # no NaN in the JSON
    if where != "deck":
        with open_run(p) as run:
            s = steady.deck_series(run)
        assert np.all(s.inventory == 0) and np.all(s.h == 0) and np.all(np.isnan(s.V))


@settings(max_examples=80, deadline=None)
@given(st.integers(0, 30), st.floats(-1e3, 1e3), st.floats(-1e3, 1e3), st.integers(0, 2 ** 31 - 1))
def test_drift_properties(n, a, b, seed):
    rng = np.random.default_rng(seed)
    t = np.sort(rng.uniform(0, 1, n))
    y = a + b * t + rng.normal(0, 1, n)
    y[rng.uniform(0, 1, n) < 0.1] = np.nan                     # empty frames of a <V> window
    d, se, used = steady.drift(t, y, 1.0)
    assert used == np.isfinite(y).sum()
    if used < 4 or np.unique(t[np.isfinite(y)]).size < 2:
        return
    assert math.isfinite(d) and se >= 0
    d2, _, _ = steady.drift(t, -y, 1.0)                        # odd in y
    assert d2 == pytest.approx(-d, rel=1e-9, abs=1e-9)
    d3, se3, _ = steady.drift(t, y + 5.0, 1.0)                 # blind to an offset
    assert d3 == pytest.approx(d, rel=1e-6, abs=1e-6) and se3 == pytest.approx(se, rel=1e-6, abs=1e-6)
