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
W = 2.0                                         # the default fit window
DT_F = 0.02                                     # export cadence of the synthetic runs [s]
TIMES = np.round(np.arange(DT_F, 4.0 + 1e-9, DT_F), 6)
BED = (45, 5, 5)                                # L = 90 mm: two 45 mm windows, 1125 beads


def _run(tmp_path, name, times=TIMES, **kw):
    kw = {"bed": BED, "shear": 0.0, "u0": 0.1, "split": "alternate", "passage": [],
          "slow_wall": None, **kw}
    return testing.make_run(tmp_path / (name + ".h5"), "full", times=times, **kw)


def t_star_exponential(tau, W, T, rel):
    """Where the drift over T of N(t) = N_inf (1 - exp(-t/tau)), its slope fitted over
    [t, t + W], falls to rel x its mean over [t, t + W].  The least-squares slope of y over
    [t, t + W] is b = 12/W^3 int_0^W (v - W/2) y(t + v) dv; with I = int_0^W (v - W/2)
    exp(-v/tau) dv = tau^2 (1 - q (1 + W/tau)) - (W/2) tau (1 - q), q = exp(-W/tau): drift
    b T = -12 N_inf x I T / W^3, x = exp(-t/tau); the mean N_inf (1 - x tau (1 - q) / W).
    drift = rel mean gives x* = rel / (-12 I T / W^3 + rel tau (1 - q) / W), t* = -tau ln x*."""
    q = math.exp(-W / tau)
    I = tau ** 2 * (1 - q * (1 + W / tau)) - 0.5 * W * tau * (1 - q)
    x = rel / (-12 * I * T / W ** 3 + rel * tau * (1 - q) / W)
    return -tau * math.log(x)


def sine_drift_bound(A, omega, W, T):
    """The largest |drift over T| a stationary wander A sin(omega t + phi) can show, its slope
    fitted over W (any phase): T 12/W^3 |int_0^W (v - W/2) exp(i omega v) dv|."""
    v = np.linspace(0.0, W, 20001)
    f = (v - W / 2) * np.exp(1j * omega * v)
    return A * T * 12 / W ** 3 * abs(np.sum((f[1:] + f[:-1]) / 2 * np.diff(v)))


def test_exponential_fill_is_steady_where_the_drift_falls_below_the_tolerance(tmp_path):
    tau = 0.3
    p = _run(tmp_path, "exp", present=lambda t: 1 - math.exp(-t / tau))
    r = steady.steady_from(p, vibration_terms=False, fit_window=T)
    t_star = t_star_exponential(tau, T, T, steady.DEFAULTS.rel_tol_inventory)   # 1.101 s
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
    assert s.inventory[-1].sum() == pytest.approx(45 * 5 * 5 * f_end, abs=1)


def test_exponential_fill_with_the_default_fit_window(tmp_path):
    # the slope fitted over W = 2 s: the fill is judged over a longer span (t* from the formula)
    tau = 0.6
    p = _run(tmp_path, "exp2", present=lambda t: 1 - math.exp(-t / tau))
    r = steady.steady_from(p, vibration_terms=False)
    t_star = t_star_exponential(tau, W, T, steady.DEFAULTS.rel_tol_inventory)
    assert 0.5 < t_star < 1.5, t_star
    assert r.status == "steady" and r.fit_window == W
    assert t_star - DT_F <= r.t_steady <= t_star + 2 * DT_F, (r.t_steady, t_star)
    assert "fitted over W = 2 s" in r.line()


def test_a_wandering_bed_is_steady_over_the_fit_window_not_over_T(tmp_path):
    # a steady bed whose <V> wanders at 1.3 Hz (not the 4 Hz vibration), 0.01 m/s: fitted over
    # T = 0.5 s the wander reads as a drift beyond the 0.005 m/s tolerance; over W = 2 s it
    # averages out (the bounds are the least-squares slope of a sine, any phase)
    A, om = 0.01, 2 * math.pi * 1.3
    assert sine_drift_bound(A, om, T, T) > 0.005 > sine_drift_bound(A, om, W, T)
    p = _run(tmp_path, "wander", ux=lambda t: A * math.sin(om * t + 0.4))
    over_T = steady.steady_from(p, fit_window=T)
    assert over_T.status == "not steady" and over_T.worst["kind"] == "V"
    over_W = steady.steady_from(p)
    assert over_W.status == "steady" and over_W.t_steady == pytest.approx(TIMES[0])
    v = [q for q in over_W.last if q["kind"] == "V"]
    # (sampled every 20 ms and fitted with the 4 Hz terms, the slope is within ~10 % of the bound's)
    assert max(abs(q["drift"]) for q in v) <= sine_drift_bound(A, om, W, T) * 1.15


def test_the_scene_tells_the_shared_drift_from_each_seeds_wander(tmp_path):
    # three replicas: the same fill of the deck (tau = 0.3 s), each <V> wandering 0.01 m/s at
    # 1.3 Hz with phases 0, 2 pi / 3, 4 pi / 3 (they sum to zero).  Fitted over T: every run is
    # unsteady by its wander; the scene's drift is the mean of the runs' (the wander cancels), so
    # it is steady where the fill's drift falls below its tolerance (the defaults: the seeds agree
    # on N and h exactly), t* of the formula
    A, om, tau = 0.01, 2 * math.pi * 1.3, 0.3
    paths = [_run(tmp_path, "w%d" % k, present=lambda t: 1 - math.exp(-t / tau),
                  ux=lambda t, k=k: A * math.sin(om * t + 2 * math.pi * k / 3)) for k in range(3)]
    runs = [steady.steady_from(p, replicas=[q for q in paths if q != p], fit_window=T, vibration_terms=False)
            for p in paths]
    assert all(r.status == "not steady" and r.worst["kind"] == "V" for r in runs)
    scene = steady.scene_steady_from(paths, fit_window=T, vibration_terms=False)
    assert scene.path == "scene of 3 runs" and scene.status == "steady"
    t_star = t_star_exponential(tau, T, T, steady.DEFAULTS.rel_tol_inventory)
    assert t_star - DT_F <= scene.t_steady <= t_star + 2 * DT_F, (scene.t_steady, t_star)
    v = [q for q in scene.last if q["kind"] == "V"]
    assert max(abs(q["drift"]) for q in v) < 1e-3 * A * 12          # the wander cancels to rounding
    with pytest.raises(ValueError, match="at least two runs"):
        steady.scene_steady_from(paths[:1])


def test_constant_bed_is_steady_from_the_first_window(tmp_path):
    r = steady.steady_from(_run(tmp_path, "const"))
    assert r.status == "steady" and r.t_steady == pytest.approx(TIMES[0])
    assert r.t_steady_range == (pytest.approx(TIMES[0]), pytest.approx(TIMES[0]))
    assert r.worst["ratio"] == pytest.approx(0.0, abs=1e-9)
    assert "steady from t = 0.02 s" in r.line()


def test_linearly_growing_bed_is_never_steady(tmp_path):
    # f = 0.2 + 0.2 t (all beads at t = 4 s): the drift over T is 0.1 / (0.2 + 0.2 t) of the
    # mean, > 2 % up to t = 4 s
    r = steady.steady_from(_run(tmp_path, "lin", present=lambda t: 0.2 + 0.2 * t))
    assert r.status == "not steady" and r.t_steady is None
    assert r.worst["ratio"] > 1
    expected = 0.2 * T / (0.2 + 0.2 * (4.0 - W / 2))        # drift / mean over the last fit window
    inv = [q for q in r.last if q["kind"] == "inventory"]
    assert max(q["drift"] / (q["tol"] / 0.02) for q in inv) == pytest.approx(expected, rel=0.05)
    assert "not steady by t_end = 4 s" in r.line() and r.worst["name"] in r.line()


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
    # (fitted over T = 0.5 s, two cycles: over the default 2 s the cycle averages out anyway)
    with_terms = steady.steady_from(p, fit_window=T)
    assert with_terms.status == "steady" and with_terms.t_steady == pytest.approx(TIMES[0])
    assert steady.steady_from(p).status == "steady"
    trend_only = steady.steady_from(p, vibration_terms=False, fit_window=T)
    assert trend_only.status == "not steady" and trend_only.worst["kind"] == "V"


def test_run_shorter_than_the_window_says_so(tmp_path):
    r = steady.steady_from(_run(tmp_path, "short", times=TIMES[:10]))
    assert r.status == "too short" and r.t_steady is None
    assert "too short" in r.line() and "0.18 s" in r.line()
    r = steady.steady_from(_run(tmp_path, "sparse", times=np.round(np.arange(0.1, 3.0, 0.3), 6)))
    assert r.status == "too few frames" and "need >= 8" in r.line()     # 7 frames in a 2 s fit window
    r = steady.steady_from(_run(tmp_path, "short2", times=TIMES[:60]))
    assert r.status == "too short" and "fit window W = 2 s" in r.line()


def test_replicas_set_the_tolerance_to_the_seed_scatter(tmp_path):
    # three "seeds": the same fill curve, the plateau differing by a few beads per run
    paths = [_run(tmp_path, "seed%d" % k, present=lambda t, k=k: (0.9 + 0.02 * k) * (1 - math.exp(-t / 0.2)))
             for k in range(3)]
    res = [steady.steady_from(p, replicas=[q for q in paths if q != p]) for p in paths]
    for r in res:
        assert r.tolerance_source == "seed scatter of 3 runs"
        assert r.status == "steady"
    # the seed scatter of N[small]: per T-block of the last fit window the sd of the runs' block
    # means, pooled (rms); nominally sd(0.90, 0.92, 0.94) x 562.5 beads = 11.25 (counts round it)
    t0 = res[0].windows["start"][-1]
    blocks = []
    for p in paths:
        with open_run(p) as run:
            s = steady.deck_series(run)
        blocks.append([s.inventory[(s.times >= a - 1e-9) & (s.times < a + T - 1e-9), 0].mean()
                       for a in t0 + T * np.arange(4)])
    inv = [q for q in res[0].last if q["name"] == "N[small]"][0]
    assert inv["tol"] == pytest.approx(np.sqrt(np.mean(np.var(blocks, axis=0, ddof=1))), rel=1e-9)
    assert inv["tol"] == pytest.approx(11.25, rel=0.1)
    assert inv["tol_se"] == pytest.approx(inv["tol"] / 4, rel=1e-9)            # s / sqrt(2 (3 - 1) 4 blocks)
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
    growing = _run(tmp_path, "grow", present=lambda t: 0.2 + 0.2 * t)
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
    # replicas: each run and the scene, the exit code the scene's
    assert cli.main(["steady", good, growing, "--fit-window", "0.5"]) == 1
    o = capsys.readouterr().out.splitlines()
    assert o[0].startswith(good + ":") and o[2].startswith("scene of 2 runs: not steady")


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
    r = steady.steady_from(p, fit_window=T)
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


def test_x_max_leaves_out_the_deck_end_but_not_the_inventory(tmp_path, capsys):
    from screenflow import cli
    p = _run(tmp_path, "xmax")
    with open_run(p) as run:
        whole = steady.deck_series(run)
        first = steady.deck_series(run, steady.DEFAULTS.replace(x_max=0.045))
        with pytest.raises(ValueError, match="x_max = 0.01 m leaves no whole 45 mm window"):
            steady.deck_series(run, steady.DEFAULTS.replace(x_max=0.01))
    assert whole.x.size == 2 and first.x.size == 1 and first.x[0] == pytest.approx(0.0225)
    assert np.array_equal(first.inventory, whole.inventory) and np.array_equal(first.h[:, 0], whole.h[:, 0])
    assert cli.main(["steady", p, "--x-max", "0.045"]) == 0
    assert "h[x=67.5 mm]" not in capsys.readouterr().out
    with pytest.raises(ValueError, match="x_max"):
        steady.SteadyConfig(x_max=0)
