"""Every fitted number says how far to trust it (issue 14): one status mechanism
(postproc.fitting.parameter_status / Estimate), the cluster bootstrap over runs in the study,
statuses in the report, summary.json, fits.json and the figures."""
import json
import os
import re
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from postproc import fitting, rheology
from postproc.fitting import AT_BOUND, DETERMINED, NOT_IDENTIFIABLE, fit_curve, parameter_status
from postproc.cg.config import CGConfig
from postproc.study import ProbeConfig, Study, fits_table


def line(x, a, b):
    return a * x + b


# ---------------------------------------------------------------- the status rule
def test_status_cases():
    assert parameter_status(0.38, 0.01, (0.36, 0.40)) == DETERMINED
    assert parameter_status(6e-18, 4.8, (-9.4, 9.4), 0.0, 1e4) == AT_BOUND     # the k_t
    assert parameter_status(0.1, 3.0, (-5.9, 6.1)) == NOT_IDENTIFIABLE
    assert parameter_status(0.1, np.inf, (-np.inf, np.inf)) == NOT_IDENTIFIABLE
    assert parameter_status(np.nan, 0.1, (0, 1)) == NOT_IDENTIFIABLE
    assert parameter_status(100.0, 1.0, (98, 102), 1e-6, 100.0) == AT_BOUND
    assert parameter_status(-2.0, 0.1, (-2.2, -1.8)) == DETERMINED              # sign is fixed


finite = st.floats(-1e6, 1e6, allow_nan=False)
anyf = st.one_of(finite, st.just(np.inf), st.just(-np.inf), st.just(np.nan))


@settings(max_examples=300, deadline=None)
@given(v=anyf, se=st.one_of(st.floats(0, 1e6), st.just(np.inf), st.just(np.nan)), lo=anyf, hi=anyf,
       b=st.tuples(st.one_of(finite, st.just(-np.inf)), st.one_of(finite, st.just(np.inf))))
def test_status_is_total_and_determined_means_a_usable_number(v, se, lo, hi, b):
    s = parameter_status(v, se, (lo, hi), *b)
    assert s in (DETERMINED, AT_BOUND, NOT_IDENTIFIABLE)
    e = fitting.Estimate("p", v, se, (lo, hi), s)
    if s == DETERMINED:
        assert np.isfinite([v, se, lo, hi]).all() and 0.5 * (hi - lo) < abs(v)
        assert e.value == v and e.text().startswith(format(v, ".3g"))
    else:
        assert e.value is None and s in e.text()
    json.dumps(e.as_dict())                       # always serialisable (no NaN/inf)


def test_fit_marks_an_unconstrained_parameter_and_one_on_a_bound():
    x = np.linspace(0, 1, 30)
    rng = np.random.default_rng(0)
    y = 2 * x + 1 + rng.normal(0, 0.05, x.size)
    r = fit_curve(line, x, y, (1, 0), ("a", "b"))
    assert r.status == {"a": DETERMINED, "b": DETERMINED} and r.determined
    # the model ignores c: no information about it in the data
    r = fit_curve(lambda x, a, c: a * x + 0 * c, x, y - 1, (1, 0.3), ("a", "c"))
    assert r.status["a"] == DETERMINED and r.status["c"] == NOT_IDENTIFIABLE
    assert r.estimates["c"].value is None and not r.determined
    # the best slope (-1) lies below the lower bound 0: the fit stops on it
    r = fit_curve(line, x, -x, (0.5, 0.0), ("a", "b"), bounds=([0, -1], [1, 1]))
    assert r.status["a"] == AT_BOUND and r.estimates["a"].text().startswith("at a bound")
    d = r.as_dict()
    assert d["parameters"]["a"]["status"] == AT_BOUND and d["parameters"]["a"]["value"] is None


def test_a_flat_friction_curve_does_not_pretend_to_fix_I0():
    """mu independent of I (R^2 ~ 0): mu_s is the level, I0 and mu_2 are not determined."""
    rng = np.random.default_rng(2)
    I = np.geomspace(1e-3, 1, 80)
    f = rheology.MuIFit(n_boot=0).compute(I, 0.4 + 0.01 * rng.standard_normal(I.size))
    assert f.status["mu_s"] == DETERMINED
    assert f.status["I0"] != DETERMINED


# ---------------------------------------------------------------- cluster bootstrap (bug 3)
def fake_runs(n_runs=8, n_points=30, run_sd=0.03, point_sd=0.003, seed=4):
    """Runs whose mu(I) follows the Jop law (Table 4.1 constants) with a per-run offset: the
    scatter between runs is 10x the scatter within a run, as between runs of a sweep."""
    rng = np.random.default_rng(seed)
    runs = []
    for k in range(n_runs):
        I = np.geomspace(2e-3, 0.8, n_points) * rng.uniform(0.9, 1.1)
        mu = rheology.mu_jop(I) + rng.normal(0, run_sd) + rng.normal(0, point_sd, n_points)
        phi = rheology.phi_exponential(I) + rng.normal(0, run_sd / 3) + rng.normal(0, point_sd / 3, n_points)
        r = SimpleNamespace(valid=np.ones(n_points, bool), volume_fraction=phi, z=np.full(n_points, 0.01),
                            inertial_number=I, effective_friction=mu, shear_rate=np.full(n_points, 5.0),
                            diameter=np.full(n_points, 4e-3))
        runs.append(SimpleNamespace(rheology=r, scaling=None, partition_fit=None, meta={"name": "r%d" % k}))
    return runs


def test_study_bootstrap_resamples_runs_and_widens_the_interval():
    st_ = Study(probe=ProbeConfig()).fit(fake_runs())          # fits use z > cg.width (5 mm)
    I, mu, phi = st_.rheology_points
    assert len(np.unique(st_.rheology_runs)) == 8 and len(st_.rheology_runs) == len(I)
    clustered = st_.fits["mu_jop"].result
    points = rheology.MuIFit(law="jop").compute(I, mu).result        # single points resampled
    w = lambda r, k: r.ci[k][1] - r.ci[k][0]                          # noqa: E731
    # with between-run scatter s_r >> within-run scatter, the level mu_s is known to about
    # s_r / sqrt(runs), not s_r / sqrt(points): the interval is ~sqrt(30) = 5.5x wider
    assert clustered.ci_boot_values is not None
    assert w(clustered, "mu_s") > 2.5 * w(points, "mu_s")
    assert clustered.ci["mu_s"][0] <= rheology.MU_S_GLASS <= clustered.ci["mu_s"][1]
    # phi(I): phi_max, b, c trade off against each other, so the pointwise interval is already
    # wide; resampling runs still widens it
    assert w(st_.fits["phi_exponential"].result, "phi_max") > 1.1 * w(
        rheology.PhiIFit().compute(I, phi).result, "phi_max")


def test_every_study_law_comes_from_the_law_tables():
    st_ = Study(probe=ProbeConfig()).fit(fake_runs(n_runs=3, n_points=12))
    expected = {"mu_" + n for n, law in rheology.MU_LAWS.items() if law.in_study} | {
        "phi_" + n for n, law in rheology.PHI_LAWS.items() if law.in_study}
    assert expected <= set(st_.fits) and "mu_jop" in expected and "phi_exponential" in expected


# ---------------------------------------------------------------- report, json, figures
def test_report_and_json_carry_statuses_and_no_placeholder(tmp_path):
    from postproc.testing import make_run
    paths = [make_run(tmp_path / ("r%g.h5" % f), "strip", vibration=(f, 1e-3), name="f%g" % f)
             for f in (4.0, 8.0, 12.0)]
    st_ = Study(probe=ProbeConfig(cg=CGConfig(cutoff=3.0), dz_m=1e-3, fit_partition=True)).compute(paths, progress=False)
    rep = open(st_.write_report(str(tmp_path / "rep"))).read()
    assert "t_start_s = -1" not in rep and "t_end_s = -1" not in rep
    assert "t_start_s = second half of the run" in rep
    fits = json.load(open(tmp_path / "rep" / "fits.json"))
    statuses = {p["status"] for f in fits.values() if "parameters" in f for p in f["parameters"].values()}
    assert statuses and statuses <= {DETERMINED, AT_BOUND, NOT_IDENTIFIABLE}
    for f in fits.values():
        for p in f.get("parameters", {}).values():
            assert (p["value"] is None) == (p["status"] != DETERMINED)
    assert "## Fits across runs" in rep
    summary = json.load(open(tmp_path / "rep" / "summary.json"))
    for row in summary:
        for k in ("k_t", "k"):
            if k + "_status" in row:
                assert (row[k] is None) == (row[k + "_status"] != DETERMINED)


def test_fits_table_gives_intervals_or_statuses_never_bare_numbers():
    st_ = Study(probe=ProbeConfig()).fit(fake_runs(n_runs=4, n_points=15))
    st_.fits["flat"] = rheology.MuIFit(n_boot=0).compute(np.geomspace(1e-3, 1, 40), np.full(40, 0.4) +
                                                         0.001 * np.sin(np.arange(40)))
    rows = [l for l in fits_table(st_) if l.startswith("| mu_jop") or l.startswith("| phi_exponential")
            or l.startswith("| flat")]
    assert len(rows) == 3
    for row in rows:
        for part in re.split(r", (?=\w+ = )", row.split("|")[2]):
            assert "[" in part or AT_BOUND in part or NOT_IDENTIFIABLE in part, row
    assert "I0 = at a bound" in rows[2] or "I0 = not identifiable" in rows[2]
    assert "eq. 4.13, Jop et al. 2006" in rows[1] and "mu_s = 0.382" in rows[1]


def test_figures_grey_out_undetermined_fits():
    from postproc import figures
    x = np.linspace(0.01, 1, 30)
    good = rheology.MuIFit(n_boot=0).compute(x, rheology.mu_jop(x))
    flat = rheology.MuIFit(n_boot=0).compute(x, 0.4 + 0.001 * np.sin(40 * x))
    fig = figures.mu_of_I_figure({"DEM": (x, rheology.mu_jop(x))}, fits={"good": good, "flat": flat})
    lines = {l.get_label(): l for l in fig.axes[0].get_lines()}
    assert lines["good"].get_linestyle() == "-"
    grey = [l for lab, l in lines.items() if lab.startswith("flat (")]
    assert len(grey) == 1 and "I0" in grey[0].get_label() and grey[0].get_linestyle() == "--"
    assert grey[0].get_color() == figures.UNDETERMINED_STYLE["color"]


def test_partition_figure_greys_families_of_undetermined_constants():
    from postproc import figures, partition
    z = np.linspace(0.002, 0.02, 12)
    part = partition.partition_stress(z, np.full(12, 5.0), np.full(12, 0.5), 50 * (0.022 - z) + 1)
    good = fitting.Estimate("k", 1.0, 0.1, (0.8, 1.2), DETERMINED)
    bad = fitting.Estimate("k_t", 6e-18, 4.8, (-9.4, 9.4), AT_BOUND)
    fit = SimpleNamespace(estimates={"k": good, "k_t": bad})
    fig = figures.stress_components_figure(part, d=4e-3, fit=fit)
    titles = {ax.get_title().split("\n")[0]: ax for ax in fig.axes}
    assert "k_t at a bound" in titles["turbulent"].get_title()
    assert "k_t at a bound" in titles["static"].get_title()
    assert titles["collisional"].get_title() == "collisional"
    assert titles["turbulent"].get_lines()[0].get_color() == figures.UNDETERMINED_STYLE["color"]


def test_first_order_rate_has_a_status():
    from postproc.screening import FirstOrderRate
    assert FirstOrderRate(10.0, 1.0, (8.0, 12.0), 100, 200).status == DETERMINED
    assert FirstOrderRate(0.5, 0.5, (0.01, 2.8), 1, 200).status == NOT_IDENTIFIABLE


def test_a_narrow_bootstrap_does_not_fix_what_the_covariance_does_not():
    """One rule for every table (positions' correlation criterion is gone): a bootstrap interval
    that is narrow only because few clusters were resampled (here: one run) or a bound keeps it
    on one side does not make a parameter determined while its Student-t interval from the
    covariance spans zero."""
    assert parameter_status(4.879, 1480.0, (3.7e-4, 9.604), 1e-6, 100.0) == DETERMINED   # bootstrap alone
    assert parameter_status(4.879, 1480.0, (3.7e-4, 9.604), 1e-6, 100.0,
                            ci_t=(-2900.0, 2910.0)) == NOT_IDENTIFIABLE
    assert parameter_status(0.38, 0.01, (0.36, 0.40), ci_t=(0.36, 0.40)) == DETERMINED
    # through a fit: the points of one "run" resampled as one cluster give a zero-width interval
    rng = np.random.default_rng(1)
    I = np.geomspace(0.05, 0.2, 6)
    mu = rheology.mu_jop(I) + 0.02 * rng.standard_normal(I.size)
    f = rheology.MuIFit().compute(I, mu, frames=np.zeros(I.size, int))
    lo, hi = f.result.ci["I0"]
    assert hi - lo < 1e-9 * max(1.0, abs(f.result.params["I0"]))     # the degenerate bootstrap
    assert f.status["I0"] != DETERMINED
