"""The positions layout's physics and report: profiles at positions along a run open along the
flow, as the thesis took them (ch. 3-5).

The thesis took its averages at positions along the deck (Fig. 3.2a) across the width (Fig. 3.5),
at t = 1.5 s (Fig. 4.3) and at steady flow.  `screenflow study --positions ...` is
`Study(probes.positions(PositionsConfig(...)), probe)` of postproc.study, the one pipeline:

- the layout (postproc.probes.positions): depth profiles at positions x along the screen, each a
  CG average over a window of length `x_length_m` along x and, across, over the central
  `central_width_m` of the width (the whole cell if the run is periodic across), plus one profile
  in a band of `wall_band_m` at the y = 0 side wall; each at one instant (frames within +-dt of
  `t_instant_s`, `Run.around`) and time-averaged over the steady part (`Run.window`);
- per profile (postproc.study.ProfileAnalysis, the same analysis as `screenflow study`):
  phi(z) and u(z) of the mixture and per constituent, I(z), mu(I), the regime layers by phi and
  by I (thesis thresholds), the stress partition fit, h, <V>, the passage rate through the deck
  under the window and the segregation of the two sizes;
- pooled over the steady centre profiles (postproc.study.pool_fits): the scaling fits of
  Figs 3.6-3.7 (against h and h_part), phi(I) eq. 4.10 and mu(I), each with its interval and
  status (fitting.parameter_status);
- here: the physics helpers (regime layers, segregation, local passage rate), the per-run row,
  the report (`write_report`) and `compare_scenes`, the open strip against the full screen's
  centre at the same x, differences against the scatter of the time-block means (or of
  repeated runs when several files are given).

Screen coordinates throughout (x down-slope from the feed end, y across from the y = 0 side wall,
z normal to the deck), lab frame, SI units.
"""
from __future__ import annotations

import math
import os
from dataclasses import asdict

import numpy as np

from . import figures, partition, probes as layouts, reference, rheology, screening
from .report import Column, cfg_get, col, figure_section, fmt, jsonable, table, write_csv, write_json, write_text
from .study_config import PositionsConfig, parse_positions  # noqa: F401 (parse_positions: re-exported)
from .along import passage_rate  # noqa: F401  (the local passage rate; re-exported)

REGIMES = ("quasi-static", "dense", "inertial")


# ------------------------------------------------------------------ physics helpers (pure numpy)
def regime_layers(z, codes):
    """Contiguous layers of equal regime code along z: [(regime name, z_lo, z_hi)] with the
    boundaries half-way between grid points (the ends at the first/last point)."""
    z, codes = np.asarray(z, float), np.asarray(codes)
    out = []
    if z.size == 0:
        return out
    start = 0
    for i in range(1, z.size + 1):
        if i == z.size or codes[i] != codes[start]:
            lo = z[start] if start == 0 else 0.5 * (z[start - 1] + z[start])
            hi = z[i - 1] if i == z.size else 0.5 * (z[i - 1] + z[i])
            out.append((REGIMES[int(codes[start])], float(lo), float(hi)))
            start = i
    return out


def layer_thickness(layers):
    """Total thickness [m] per regime name of a regime_layers list."""
    t = {r: 0.0 for r in REGIMES}
    for r, lo, hi in layers:
        t[r] += hi - lo
    return t


def segregation(z, phi_small, phi_large):
    """Centre-of-mass heights z_c = int z phi_s dz / int phi_s dz of the small and large
    constituents, the segregation index S = (z_c,large - z_c,small) / (z_c,large + z_c,small)
    (0 mixed, > 0 large above small; definition: this module) and the small share of the solid
    volume.  NaN where a constituent (or the bed) is absent."""
    z = np.asarray(z, float)
    ps, pl = (np.clip(np.asarray(p, float), 0.0, None) for p in (phi_small, phi_large))
    ms, ml = float(np.trapezoid(ps, z)), float(np.trapezoid(pl, z))
    zs = float(np.trapezoid(z * ps, z) / ms) if ms > 0 else float("nan")
    zl = float(np.trapezoid(z * pl, z) / ml) if ml > 0 else float("nan")
    S = (zl - zs) / (zl + zs) if np.isfinite(zs + zl) and zl + zs > 0 else float("nan")
    share = ms / (ms + ml) if ms + ml > 0 else float("nan")
    return {"z_com_small": zs, "z_com_large": zl, "segregation_index": float(S),
            "small_volume_share": float(share)}


# ------------------------------------------------------------------ per run, per profile
def run_row(run, info, probes, config):
    """A run's numbers for the positions report: scene, vibration, the deck, the steady window,
    the screening summary and the passage along the whole deck (full width, 10 bins)."""
    times = info.times
    L, W, _ = info.deck
    yc = layouts.central_band(run, config)
    idx_s = [p.frames for p in probes if p.when == "steady"][0]
    passage = info.passage
    fed = run.fed(int(idx_s[-1]))
    nsp = len(info.species["radius"])
    cfg = info.config
    rinfo = {"name": info.name, "path": info.path, "status": info.status,
             "scene": cfg_get(cfg, "scene", "kind", default="?"),
             "frequency_hz": float(cfg_get(cfg, "vibration", "frequency_hz", default=np.nan)),
             "amplitude_m": float(cfg_get(cfg, "vibration", "amplitude_m", default=np.nan)),
             "deck_length_m": L, "deck_width_m": W, "central_band_m": list(yc),
             "t_steady_s": [float(times[idx_s[0]]), float(times[idx_s[-1]])],
             "n_frames_steady": int(len(idx_s)), "t_last_frame_s": float(times[-1]),
             "fed": None if fed is None else [int(v) for v in fed]}
    ts0, ts1 = rinfo["t_steady_s"]
    if passage is not None and fed is not None and len(fed) >= 2 and min(fed[:2]) > 0:
        rinfo.update(asdict(screening.screening_summary(passage, fed, until=float(times[idx_s[-1]]))))
    edges = np.linspace(0.0, L, 11)
    rinfo["passage_along_x"] = {
        "x_edges_m": edges.tolist(),
        "rate_per_s_m2": [passage_rate(passage, ts0, ts1, (a, b), (0.0, W), nsp).tolist()
                          for a, b in zip(edges[:-1], edges[1:])]}
    return rinfo


# the columns of a position profile's row in summary.json, in order (then its detail, then the
# time-block standard errors); a number the profile does not have is NaN
POSITION_COLUMNS = ("h_m", "h_over_d", "mean_velocity_m_s", "scaled_velocity", "q_star", "I_min", "I_max",
                    "I_median", "mu_median", "phi_max_measured", "share_quasi_static", "share_dense",
                    "share_inertial", "k_t", "k_t_stderr", "k", "k_stderr")


def position_row(pa):
    """The position profile's row (summary.json's "profiles", the tables): a selection of
    ProfileAnalysis.row()."""
    s = pa.row()
    r = {k: s[k] for k in ("run", "label", "kind", "when", "x_m", "x_window_m", "y_window_m", "n_frames",
                           "t_window_s", "d_mean_m")}
    for k in POSITION_COLUMNS:
        r[k] = s.get(k, float("nan"))
    r["sqrt_q_star"] = s["sqrt_q_star"]
    r.update({k: v for k, v in pa.detail.items() if not k.startswith("_")})
    for k in ("h_m_se", "mean_velocity_m_s_se", "phi_bed_mean_se"):
        if k in s:
            r[k] = s[k]
    return r


def profile_table(pa):
    """Columns of the per-position CSV: name -> (M,) array."""
    p, ex = pa.profile, pa.detail
    z = np.asarray(p["z"])
    cols = {"z_m": z, "z_over_d": z / pa.meta["d_mean_m"], "phi": p["phi"]}
    for g, nm in enumerate(ex["_species"]):
        cols["phi_" + nm] = ex["_phi_s"][:, g]
        cols["u_x_" + nm + "_m_s"] = ex["_u_s"][:, g]
    cols["u_x_m_s"] = p["u"][:, 0]
    cols["shear_rate_1_s"] = p["shear_rate"] if np.ndim(p["shear_rate"]) == 1 else np.full(z.size, np.nan)
    P, tau = rheology.pressure_and_shear_stress(np.nan_to_num(p["stress"]))
    cols["pressure_Pa"], cols["shear_stress_Pa"] = P, tau
    I = np.full(z.size, np.nan)
    mu = np.full(z.size, np.nan)
    if pa.rheology is not None:
        idx = np.searchsorted(z, pa.rheology.z)
        I[idx], mu[idx] = pa.rheology.inertial_number, pa.rheology.effective_friction
    cols["I"], cols["mu"] = I, mu
    cols["regime_by_phi"] = np.where(p["phi"] > pa.config.min_phi,
                                     partition.regime_by_volume_fraction(p["phi"]), -1)
    cols["regime_by_I"] = np.where(np.isfinite(I), partition.regime_by_inertial_number(np.nan_to_num(I, nan=1.0)), -1)
    return cols


# ------------------------------------------------------------------ the report
def summary(st):
    """summary.json of a positions study: the settings, runs, notes, profile rows, fits."""
    c = asdict(st.layout.config)
    c.pop("t_steady_s")
    c["probe"] = asdict(st.probe.replace(t_start_s=st.layout.t_start(st.probe)))
    return {"config": jsonable(c), "runs": [r.row for r in st.runs], "notes": st.notes,
            "profiles": [jsonable(position_row(p)) for p in st.profiles],
            "fits": {k: {n: dict(e.as_dict(), thesis=reference.value(k, n)) for n, e in f.estimates.items()}
                     for k, f in st.fits.items() if not isinstance(f, Exception)},
            "fits_failed": {k: str(f) for k, f in st.fits.items() if isinstance(f, Exception)},
            "phi_of_I_data": st.pool.phi_of_I_data if st.pooled else None}


RUN_COLUMNS = [
    Column("run", lambda r: r["name"]), Column("scene", lambda r: r["scene"]), Column("status", lambda r: r["status"]),
    col("f [Hz]", "frequency_hz"), col("a [mm]", "amplitude_m", scale=1e3),
    Column("steady window [s]", lambda r: "%s-%s" % (fmt(r["t_steady_s"][0]), fmt(r["t_steady_s"][1]))),
    Column("frames", lambda r: "%d" % r["n_frames_steady"]), col("last frame [s]", "t_last_frame_s"),
    col("undersize recovery", "undersize_recovery"), col("Newton eff.", "newton_efficiency"),
]

ALONG_X_COLUMNS = [
    Column("run", lambda r: r["run"]), Column("profile", lambda r: r["kind"]), col("x [mm]", "x_m", scale=1e3),
    Column("frames", lambda r: "%d" % r["n_frames"]),
    Column("h [mm]", lambda r: _pm(r["h_m"], r.get("h_m_se"), 1e3)),
    col("h_int [mm]", "h_integral_m", scale=1e3), col("h_part [mm]", "h_particles_m", scale=1e3),
    col("h/d", "h_over_d"), Column("<V> [m/s]", lambda r: _pm(r["mean_velocity_m_s"], r.get("mean_velocity_m_s_se"))),
    Column("<V> small / large [m/s]", lambda r: "%s / %s" % (fmt(r.get("mean_velocity_small_m_s")),
                                                            fmt(r.get("mean_velocity_large_m_s")))),
    col("<V>/sqrt(gd)", "scaled_velocity"), col("sqrt(Q*)", "sqrt_q_star"), col("mean phi in bed", "phi_bed_mean"),
    col("max phi", "phi_max_measured"), col("passage small [1/(s m^2)]", "passage_rate_small_per_s_m2"),
    Column("z_c small / large [mm]", lambda r: "%s / %s" % (fmt(_mm(r.get("z_com_small"))), fmt(_mm(r.get("z_com_large"))))),
    col("segregation S", "segregation_index", ".2f"), col("small share", "small_volume_share", ".2f"),
    col("median I", "I_median"), col("median mu", "mu_median"),
]

LAYER_COLUMNS = [
    Column("run", lambda p: p.run), Column("profile", lambda p: p.kind), Column("x [mm]", lambda p: fmt(p.x_m * 1e3)),
    Column("by phi: QS / dense / inertial [mm]", lambda p: _thick(p.detail["thickness_by_phi_m"])),
    Column("layers by phi (from the deck)", lambda p: _layers(p.detail["layers_by_phi"])),
    Column("by I: QS / dense / inertial [mm]", lambda p: _thick(p.detail["thickness_by_I_m"])),
    Column("layers by I", lambda p: _layers(p.detail["layers_by_I"])),
]


def _dominant(p):
    if p.partition_fit is None:
        return "not fitted (too few sheared bed points below phi_c)"
    dom = p.detail.get("dominant_shear")
    return "; ".join("%s %s" % (k, ", ".join("%.1f-%.1f" % (a * 1e3, b * 1e3) for a, b in v))
                     for k, v in (dom or {}).items()) or "-"


PARTITION_COLUMNS = [
    Column("run", lambda p: p.run), Column("profile", lambda p: p.kind), Column("x [mm]", lambda p: fmt(p.x_m * 1e3)),
    Column("k_t", lambda p: _pm(p.row().get("k_t"), p.row().get("k_t_stderr")) + _st(p, "k_t")),
    Column("k (eq. 4.17)", lambda p: _pm(p.row().get("k"), p.row().get("k_stderr")) + _st(p, "k")),
    Column("dominant shear component (z ranges, mm)", _dominant),
]


def write_report(st, out):
    """The positions report of a Study with the positions layout: report.md, summary.json, one
    CSV per profile, PNGs; returns the markdown path."""
    os.makedirs(out, exist_ok=True)
    c, pr = st.layout.config, st.probe
    L = ["# Position-resolved study (thesis Figs 3.2a, 3.6-3.7, 4.2-4.5, 5.1-5.4)", "",
         "Generated by `screenflow study ... --positions` (postproc.positions). Windows: %g mm along x "
         "centred on each position; across: %s (%s); near-wall band y = 0..%g mm at x = %s mm; instant "
         "t = %g s (frames within +- %g s); steady: t >= %s s. CG: w = %g mm, cut-off %g w, dz = %g mm. "
         "Bed depth h: %s (scaling.bed_depth); h_int = int phi dz / 0.55 (CG, z >= 0); h_part = solid volume of "
         "the particles centred in the window / (window area x 0.55), the issue's first-look depth. The wall band misses the kernel "
         "mass beyond the wall: for a uniform bed its phi is low by w / (B sqrt(2 pi)) = %.1f %% (B the band). "
         "Screen coordinates, lab frame, SI." % (
             c.x_length_m * 1e3, c.across,
             "central %g mm of the width" % (c.central_width_m * 1e3) if c.across == "central" else "the whole width",
             c.wall_band_m * 1e3, "%g" % ((c.positions_m[0] if c.wall_x_m is None else c.wall_x_m) * 1e3),
             c.t_instant_s, c.instant_half_window_s, fmt(st.layout.t_start(pr)), pr.width_m * 1e3,
             pr.cg.cutoff, pr.dz_m * 1e3, pr.bed_method,
             100 * pr.width_m / (c.wall_band_m * math.sqrt(2 * math.pi))), ""]
    if st.notes:
        L += ["**Notes:**", ""] + ["- " + n for n in st.notes] + [""]
    L += ["## Runs", ""] + table(RUN_COLUMNS, [r.row for r in st.runs])
    for when in ("steady", "instant"):
        rows = [position_row(p) for p in st.profiles if p.when == when]
        if not rows:
            continue
        rows.sort(key=lambda r: (r["run"], r["kind"] != "centre", r["x_m"]))
        L += ["", "## Along x, %s (centre band; wall band last)" % (
            "time-averaged over the steady window" if when == "steady" else "at t = %g s" % c.t_instant_s), ""]
        L += table(ALONG_X_COLUMNS, rows)
    steady = [p for p in st.profiles if p.when == "steady"]
    L += ["", "Values +- are the standard error of the mean over %d time blocks of the steady window." % c.n_blocks,
          "", "## Regime layers (steady; thesis thresholds: phi >= 0.58 quasi-static, 0.4-0.58 dense, < 0.4 "
          "inertial; I <= 0.018 quasi-static, 0.018-0.5 dense, > 0.5 inertial)", ""]
    L += table(LAYER_COLUMNS, steady)
    L += ["", "## Stress partition (eq. 4.16-4.31, k_t and k fitted per profile; Figs 5.1-5.3)", ""]
    L += table(PARTITION_COLUMNS, steady)
    L += ["", "## Pooled fits (steady centre profiles of all positions and runs)", "",
          "Status (fitting.parameter_status, the one rule of every table and figure): 'at a bound' = "
          "the value sits on a bound of the fit; 'not identifiable' = its 95 % interval is not finite "
          "or its half-width reaches |value|.", ""]
    cells = [[k, n, fmt(e.fit_value, ".4g"), "%s .. %s" % (fmt(e.ci[0], ".4g"), fmt(e.ci[1], ".4g")), fmt(e.stderr),
              e.status, fmt(reference.value(k, n))]
             for k, f in st.fits.items() if not isinstance(f, Exception) for n, e in f.estimates.items()]
    cells += [[k, "-", "not fitted: %s" % f, None, None, None, reference.text(k)]
              for k, f in st.fits.items() if isinstance(f, Exception)]
    from ._util import markdown_table
    L += markdown_table(["fit", "parameter", "value", "95 % interval", "stderr", "status", "thesis"], cells)
    pi = st.pool.phi_of_I_data if st.pooled else None
    if pi:
        L += ["", "phi(I) data: %d dense points (phi > %g, z > w), I = %s..%s (%s decades), phi = %s..%s%s. "
              "The thesis's fit spans I ~ 1e-3..1 (3 decades); b and c are separated only if I spans "
              "well over one decade (their correlation is given)." % (
                  pi["n_points"], pr.fit_min_phi, fmt(pi.get("I_min")), fmt(pi.get("I_max")),
                  fmt(pi.get("I_decades"), ".2f"), fmt(pi.get("phi_min")), fmt(pi.get("phi_max")),
                  "; corr(b, c) = %s, corr(phi_max, b) = %s" % (fmt(pi.get("corr_b_c"), ".3f"), fmt(pi.get("corr_phi_max_b"), ".3f"))
                  if "corr_b_c" in pi else "")]
    L += ["", "## Passage through the deck along x (full width, steady window)", ""]
    cells = []
    for r in st.runs:
        pa = r.row["passage_along_x"]
        e = pa["x_edges_m"]
        for i, rate in enumerate(pa["rate_per_s_m2"]):
            cells.append([r.name, "%s-%s" % (fmt(e[i] * 1e3), fmt(e[i + 1] * 1e3)), fmt(rate[0]),
                          fmt(rate[1] if len(rate) > 1 else None)])
    L += markdown_table(["run", "x [mm]", "small [1/(s m^2)]", "large [1/(s m^2)]"], cells)
    L += figure_section(_figures(st, out))
    csvs = [write_csv(os.path.join(out, "profile_%s.csv" % p.name), profile_table(p)) for p in st.profiles]
    L += ["## Files", "", "Per-profile CSV (z, phi, phi and u_x per constituent, shear rate, P, tau, I, mu, "
          "regime codes 0/1/2 = quasi-static/dense/inertial, -1 = outside the bed): " +
          ", ".join("`%s`" % os.path.basename(f) for f in csvs), ""]
    path = os.path.join(out, "report.md")
    write_text(path, "\n".join(L) + "\n")
    write_json(os.path.join(out, "summary.json"), summary(st))
    return path


def _figures(st, out):
    """Per position (study.study_figures: phi, u, stresses; plus per-constituent u), the along-x
    figure, the position overlays, the scaling plots (Figs 3.6-3.7), phi(I) and mu(I)."""
    from .study import study_figures
    figs = study_figures(st.select(), st.pool, out) if st.select() else []
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    for p in st.profiles:
        if p.when != "steady":
            continue
        ra = p
        d = ra.meta["d_mean_m"]
        fn = os.path.join(out, "velocity_species_%s.png" % p.name)
        try:
            figures.velocity_profile_figure(ra.profile["z"], ra.profile["u"][:, 0], d, species={
                nm: p.detail["_u_s"][:, g] for g, nm in enumerate(p.detail["_species"])}, path=fn)
            figs.append(("u_x per constituent, %s" % p.name, fn))
        except (ValueError, RuntimeError) as e:
            st.notes.append("figure %s: %s" % (fn, e))
    for run in [r.name for r in st.runs]:
        for when in ("steady", "instant"):
            ps = [p for p in st.profiles if p.run == run and p.when == when]
            if not ps:
                continue
            fig = Figure(figsize=(8, 3.6), layout="constrained")
            FigureCanvasAgg(fig)
            ax1, ax2 = fig.subplots(1, 2, sharey=True)
            for k, p in enumerate(ps):
                pr = p.profile
                ls = "--" if p.kind == "wall" else "-"
                lab = "%s x = %g mm" % (p.kind, p.x_m * 1e3)
                ax1.plot(pr["phi"], pr["z"] * 1e3, ls, color="C%d" % k, label=lab)
                ax2.plot(pr["u"][:, 0], pr["z"] * 1e3, ls, color="C%d" % k, label=lab)
            ax1.set_xlabel(r"$\phi$"); ax1.set_ylabel("z [mm]"); ax2.set_xlabel(r"$u_x$ [m/s]")
            ax1.legend(fontsize=6)
            ax1.set_title("%s, %s" % (run, when), fontsize=8)
            fn = os.path.join(out, "profiles_%s_%s.png" % (run, when))
            figures.save_figure(fig, fn)
            figs.append(("phi(z) and u(z) at all positions, %s, %s" % (run, when), fn))
    # along x
    fig = Figure(figsize=(8, 6), layout="constrained")
    FigureCanvasAgg(fig)
    axs = fig.subplots(2, 2, sharex=True).ravel()
    for k, r in enumerate(st.runs):
        ps = sorted(st.select(run=r.name), key=lambda p: p.x_m)
        if ps:
            rows = [position_row(p) for p in ps]
            x = [q["x_m"] * 1e3 for q in rows]
            axs[0].plot(x, [q["h_m"] * 1e3 for q in rows], "o-", color="C%d" % k, label="%s h" % r.name)
            axs[0].plot(x, [q["h_integral_m"] * 1e3 for q in rows], "s--", color="C%d" % k, label="h_int")
            axs[1].plot(x, [q["mean_velocity_m_s"] for q in rows], "o-", color="C%d" % k, label=r.name)
            axs[3].plot(x, [q.get("segregation_index", np.nan) for q in rows], "o-", color="C%d" % k)
        pa = r.row["passage_along_x"]
        e = np.asarray(pa["x_edges_m"]) * 1e3
        axs[2].step(e[:-1], [v[0] for v in pa["rate_per_s_m2"]], where="post", color="C%d" % k, label=r.name)
    axs[0].set_ylabel("h [mm]"); axs[1].set_ylabel(r"$\langle V\rangle$ [m/s]")
    axs[2].set_ylabel("small passage [1/(s m$^2$)]"); axs[3].set_ylabel("segregation S")
    axs[2].set_xlabel("x [mm]"); axs[3].set_xlabel("x [mm]")
    axs[0].legend(fontsize=6); axs[1].legend(fontsize=6)
    fn = os.path.join(out, "along_x.png")
    figures.save_figure(fig, fn)
    figs.append(("h(x), <V>(x), passage along x, segregation (steady)", fn))
    # Fig. 3.6 (flow rate) with the run as group; study_figures gives Fig. 3.7
    ps = [p for p in st.select() if p.scaling is not None]
    if len(ps) >= 2:
        rows = [position_row(p) for p in ps]
        f = st.fits.get("scaling_flow_rate")
        fn = os.path.join(out, "scaling_flow_rate.png")
        try:
            figures.scaling_figure([q["h_over_d"] for q in rows], [q["sqrt_q_star"] for q in rows],
                                   fit=None if isinstance(f, Exception) else f, kind="flow_rate",
                                   groups=[q["run"] for q in rows], path=fn)
            figs.append(("sqrt(Q*) against h/d (Fig. 3.6)", fn))
        except (ValueError, RuntimeError, TypeError) as e:
            st.notes.append("figure %s: %s" % (fn, e))
        for kind, key in (("velocity", "scaled_velocity"), ("flow_rate", "sqrt_q_star")):
            f = st.fits.get("scaling_%s_h_part" % kind)
            if f is None:
                continue
            fn = os.path.join(out, "scaling_%s_h_part.png" % kind)
            ok = [q for q in rows if q["h_particles_m"] > 0 and q["mean_velocity_m_s"] > 0]
            try:
                fig = figures.scaling_figure([q["h_particles_m"] / q["d_mean_m"] for q in ok], [q[key] for q in ok],
                                             fit=None if isinstance(f, Exception) else f, kind=kind,
                                             groups=[q["run"] for q in ok])
                fig.axes[0].set_xlabel(r"$h_{part}/d$ (solid volume / area / 0.55 / d)")
                figures.save_figure(fig, fn)
                figs.append(("%s against h_part/d" % ("<V>/sqrt(gd)" if kind == "velocity" else "sqrt(Q*)"), fn))
            except (ValueError, RuntimeError, TypeError) as e:
                st.notes.append("figure %s: %s" % (fn, e))
    return [f for f in figs if f[1]]


# ------------------------------------------------------------------ section 4: strip vs full screen
def compare_scenes(full, strip, n_sigma=2.0):
    """The open strip against the full screen's centre at the same x (steady profiles): per
    position h, <V>, mean phi in the bed, the small passage rate, and the rms differences of
    phi(z) and u_x(z) on the common depths.  Scatter: the spread of repeated runs when a scene has
    several, else the standard error of the time-block means; a difference 'within scatter' if
    |diff| <= n_sigma x the combined scatter.  Returns a list of row dicts (SI)."""
    def by_x(st):
        out = {}
        for p in st.select():
            out.setdefault(round(p.x_m, 6), []).append(p)
        return out
    F, S = by_x(full), by_x(strip)
    rows = []
    for x in sorted(set(F) & set(S)):
        pf, ps = F[x], S[x]
        row = {"x_m": x}
        for key, se_key in (("h_m", "h_m_se"), ("mean_velocity_m_s", "mean_velocity_m_s_se"),
                            ("phi_bed_mean", "phi_bed_mean_se"), ("passage_rate_small_per_s_m2", None)):
            vf = np.array([position_row(p)[key] for p in pf], float)
            vs = np.array([position_row(p)[key] for p in ps], float)
            sf, ss = (_scatter(v, [position_row(p).get(se_key, np.nan) if se_key else _poisson_se(p) for p in g])
                      for v, g in ((vf, pf), (vs, ps)))
            diff = float(np.nanmean(vs) - np.nanmean(vf))
            sc = float(math.hypot(sf, ss)) if np.isfinite(sf) and np.isfinite(ss) else float("nan")
            row[key] = {"full": float(np.nanmean(vf)), "strip": float(np.nanmean(vs)), "diff": diff,
                        "scatter": sc, "verdict": "-" if not np.isfinite(sc + diff) else
                        ("within scatter" if abs(diff) <= n_sigma * sc + 1e-9 * abs(np.nanmean(vf)) else "differs")}
        for fld in ("phi", "u"):
            a, b = _on_common_z(pf[0], ps[0], fld)
            row["rms_diff_" + fld] = float(np.sqrt(np.mean((a - b) ** 2))) if a.size else float("nan")
        rows.append(row)
    return rows


def _scatter(values, se_list):
    """Run-to-run spread (std of the run means) with >= 2 runs, else the time-block standard error."""
    v = np.asarray(values, float)
    if np.sum(np.isfinite(v)) >= 2:
        return float(np.nanstd(v, ddof=1) / math.sqrt(np.sum(np.isfinite(v))))
    s = np.asarray(se_list, float)
    return float(s[0]) if s.size else float("nan")


def _poisson_se(p):
    """Standard error of a passage rate from the count (Poisson): rate / sqrt(count)."""
    r = position_row(p)
    rate = r.get("passage_rate_small_per_s_m2", np.nan)
    tw = r["t_window_s"]
    area = (p.x_window[1] - p.x_window[0]) * (p.y_window[1] - p.y_window[0])
    n = rate * (tw[1] - tw[0]) * area
    return float(rate / math.sqrt(n)) if n > 0 else float("nan")


def _on_common_z(pa, pb, fld):
    za, zb = pa.profile["z"], pb.profile["z"]
    top = min(za[-1], zb[-1])
    z = za[za <= top]
    ga = pa.profile[fld]
    gb = pb.profile[fld]
    if fld == "u":
        ga, gb = ga[:, 0], gb[:, 0]
    return np.interp(z, za, ga), np.interp(z, zb, gb)


def write_comparison(out, rows, full_names=(), strip_names=()):
    """comparison.md + comparison.csv of compare_scenes rows; returns the markdown path."""
    os.makedirs(out, exist_ok=True)
    L = ["# Open strip against the full screen's centre (issue 11 section 4)", "",
         "Full screen: %s; strip: %s. Steady windows; scatter = spread of repeated runs if a scene has "
         "several, else the standard error of the time-block means (passage: Poisson); 'differs' if "
         "|strip - full| > 2 x the combined scatter." % (", ".join(full_names) or "-", ", ".join(strip_names) or "-"), "",
         "| x [mm] | quantity | full | strip | strip - full | scatter | verdict |", "|---|---|---|---|---|---|---|"]
    flat = []
    for r in rows:
        for key, unit in (("h_m", 1e3), ("mean_velocity_m_s", 1), ("phi_bed_mean", 1), ("passage_rate_small_per_s_m2", 1)):
            q = r[key]
            name = {"h_m": "h [mm]", "mean_velocity_m_s": "<V> [m/s]", "phi_bed_mean": "mean phi in bed",
                    "passage_rate_small_per_s_m2": "small passage [1/(s m^2)]"}[key]
            L.append("| %s | %s | %s | %s | %s | %s | %s |" % (fmt(r["x_m"] * 1e3), name, fmt(q["full"] * unit),
                                                             fmt(q["strip"] * unit), fmt(q["diff"] * unit),
                                                             fmt(q["scatter"] * unit), q["verdict"]))
            flat.append([r["x_m"], key, q["full"], q["strip"], q["diff"], q["scatter"], q["verdict"]])
        L.append("| %s | rms phi(z) diff / rms u_x(z) diff [m/s] | | | %s / %s | | |" % (
            fmt(r["x_m"] * 1e3), fmt(r["rms_diff_phi"]), fmt(r["rms_diff_u"])))
        flat.append([r["x_m"], "rms_diff_phi", "", "", r["rms_diff_phi"], "", ""])
        flat.append([r["x_m"], "rms_diff_u_m_s", "", "", r["rms_diff_u"], "", ""])
    path = os.path.join(out, "comparison.md")
    write_text(path, "\n".join(L) + "\n")
    lines = ["x_m,quantity,full,strip,diff,scatter,verdict"] + [",".join(str(v) for v in f) for f in flat]
    write_text(os.path.join(out, "comparison.csv"), "\n".join(lines) + "\n")
    return path


# ------------------------------------------------------------------ formatting
def _mm(v):
    return None if v is None or not np.isfinite(v) else v * 1e3


def _pm(v, se=None, scale=1.0):
    if v is None or not np.isfinite(v):
        return "-"
    s = fmt(v * scale)
    if se is not None and np.isfinite(se):
        s += " +- " + fmt(se * scale, ".2g")
    return s


def _st(p, name):
    st = p.detail.get("partition_status", {}).get(name)
    return "" if st is None else " (%s)" % st


def _thick(t):
    return " / ".join("%.1f" % (t[r] * 1e3) for r in REGIMES)


def _layers(layers):
    return "; ".join("%s %.1f-%.1f" % (r, lo * 1e3, hi * 1e3) for r, lo, hi in layers) or "-"


# ------------------------------------------------------------------ CLI glue (postproc.cli)
def run_cli(a, probe, mapper=None):
    """`screenflow study RUN.h5 ... --positions ...` (a: argparse namespace, probe: ProbeConfig,
    mapper: None or a postproc.parallel mapper for --cluster/--scheduler)."""
    import sys
    from .options import given
    from .study import Study
    cfg = PositionsConfig(**given(PositionsConfig, a))   # the flags given (postproc.cli._guard)
    st = Study(layouts.positions(cfg), probe).compute(a.runs, mapper=mapper)
    path = st.write_report(a.out)
    print("report: %s (%d runs, %d profiles)" % (path, len(st.runs), len(st.profiles)))
    for r in st.select():
        q = position_row(r)
        print("  %s x = %5.0f mm  h = %.2f mm (h/d %.2f)  <V> = %.3f m/s" % (
            r.run, q["x_m"] * 1e3, q["h_m"] * 1e3, q["h_over_d"], q["mean_velocity_m_s"]))
    if a.compare_strip:
        strip = Study(layouts.positions(cfg.replace(wall_x_m=float("nan"))), probe).compute(a.compare_strip, mapper=mapper)
        strip.write_report(os.path.join(a.out, "strip"))
        cp = write_comparison(a.out, compare_scenes(st, strip), [r.name for r in st.runs],
                              [r.name for r in strip.runs])
        print("comparison: %s" % cp)
    for n in st.notes:
        print("note: %s" % n, file=sys.stderr)
    return 0
