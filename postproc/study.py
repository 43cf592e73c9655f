"""The study: from run files to the thesis's tables and figures.

`RunAnalysis(ProbeConfig(...)).compute(path)` post-processes one run: a time-averaged CG depth
profile at the probe (the thesis's "red line", Fig. 3.5: a window along the flow, averaged over
the width), the rheology along it (I, mu, phi), the stress partition of chapter 4 with k_t fitted,
the scaling point (h, <V>, Q*) and the screening summary from the passage log.

`Study(ProbeConfig(...)).compute(paths)` does that for every run of a sweep, fits across runs
(phi(I) eq. 4.10, mu(I) Jop et al. 2006, <V>/sqrt(gd) = a (h/d)^n, the shear-rate constant) and
writes one markdown report with PNG figures: the analogues of Tables 5.1/5.2 (transition I
against f and a), phi and velocity profiles, the scaling fits, the regime map and the screening
efficiency per case.
"""
from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass, field

import numpy as np

from . import figures, partition, reference, rheology, scaling, screening
from .cg.config import CGConfig
from .io import open_run
from .report import cfg_get, figure_section, fmt, write_text
from .study_config import ProbeConfig
from screenlib.schema import PASSAGE_THROUGH

G = 9.81


# ProbeConfig: the probe's settings, their flags and checks (postproc/study_config.py)


class RunAnalysis:
    """One run at its probe (freud style: configure, compute(path), read properties)."""

    def __init__(self, probe: ProbeConfig | None = None):
        self.probe = probe or ProbeConfig()

    def compute(self, path, progress=False, frame_map=None):
        """frame_map(path, view, frame indices) -> the view's per-frame results in frame order,
        computed elsewhere (postproc.cluster: on Dask workers); None: here, frame by frame."""
        from .cg import DepthProfile
        pr = self.probe
        with open_run(path) as run:
            if run.n_frames == 0:
                raise ValueError("%s: the run has no complete frame" % path)
            idx = [int(i) for i in run.window(pr.t_start_s, pr.t_end_s, pr.stride)]
            cfg = run.config
            species = run.species
            status = run.status
            zmax = pr.z_max_m
            if zmax <= 0:
                last = run.frame(idx[-1]).to_screen()
                pz = np.asarray(last.particles["pos"])[:, 2]
                zmax = (float(np.max(pz)) if pz.size else 0.0) + 2 * float(np.max(species["radius"]))
            z = np.arange(0.0, max(zmax, 4 * pr.dz_m), pr.dz_m)
            view = DepthProfile(z, x_window=pr.x_window_m, config=pr.cg.replace(progress=progress))
            if frame_map is None:
                view.compute_series((run.frame(i) for i in idx), keep_series=False)
            else:   # per-frame CG done on the workers; the view's own time average here
                view.average(frame_map(path, view, idx), keep_series=False)
            passage = run.screen_passage
            fed = self._fed(run, idx[-1])
            plate_l, plate_w, _, _ = run.plate          # the layout the scene built
            area = float(plate_l * plate_w)
            self.screen_origin = np.asarray(run.screen_origin)
            self.screen_axes = np.asarray(run.screen_axes)
        return self.analyse_view(path, z, view, species, cfg, passage, fed, status=status,
                                 screen_area=area)

    def analyse_view(self, path, z, view, species, cfg, passage=None, fed=None, status=None,
                     screen_area=float("nan")):
        """The rheology, scaling, partition and screening of a computed DepthProfile `view` on
        depths z (also used by postproc.positions for profiles at positions along the screen).
        passage: Run.screen_passage; screen_area [m^2]: the deck area under the probe (for the
        passage rate); status: the run's.  Returns self."""
        self.status, self.times, self.screen_area = status, view.times, float(screen_area)
        pr = self.probe
        f = view.fields
        rad = np.asarray(species["radius"], float)
        phis = np.column_stack([p.volume_fraction for p in view.partial]) if view.partial else f.volume_fraction[:, None]
        d_local = rheology.volume_weighted_mean_diameter(np.clip(phis, 1e-12, None), 2 * rad[:phis.shape[1]])
        self.profile = {
            "z": z, "phi": f.volume_fraction, "phi_species": phis, "rho": f.density,
            "u": np.nan_to_num(f.velocity), "stress": f.stress, "shear_rate": f.shear_rate,
            "temperature": f.temperature, "d": d_local,
        }
        vib_f = float(cfg_get(cfg, "vibration", "frequency_hz", default=np.nan))
        vib_a = float(cfg_get(cfg, "vibration", "amplitude_m", default=np.nan))
        d_mean = float(np.nanmean(d_local[f.volume_fraction > pr.min_phi])) if np.any(
            f.volume_fraction > pr.min_phi) else float(2 * rad.mean())
        rho_p = float(np.median(np.asarray(species["density"], float)))
        self.meta = {
            "path": os.fspath(path), "name": cfg_get(cfg, "name", default=os.path.basename(os.fspath(path))),
            "status": self.status,
            "frequency_hz": vib_f, "amplitude_m": vib_a,
            "Gamma": float(scaling.vibration_intensity(vib_a, vib_f)) if np.isfinite(vib_f * vib_a) else np.nan,
            "direction": cfg_get(cfg, "vibration", "direction", default="?"),
            "scene": cfg_get(cfg, "scene", "kind", default="?"),
            "t_window_s": (float(self.times[0]), float(self.times[-1])), "n_frames": int(len(self.times)),
            "d_mean_m": d_mean, "particle_density": rho_p,
        }
        bed = f.volume_fraction > pr.min_phi
        self.rheology = rheology.rheology_from_profile(
            {k: (v[bed] if np.ndim(v) and len(v) == len(z) else v) for k, v in self.profile.items()},
            diameter=d_local[bed], particle_density=rho_p) if bed.sum() >= 3 else None
        self.scaling = scaling.scaling_from_profile(
            {"z": z, "phi": f.volume_fraction, "u": self.profile["u"]}, d_mean,
            method=pr.bed_method) if bed.sum() >= 3 else None
        self.partition = None
        self.partition_fit = None
        r = self.rheology
        if r is not None and pr.fit_partition:
            h = self.scaling.h if self.scaling is not None else None
            try:
                fit = partition.PartitionFit(free=("k_t", "k"), params=partition.DEFAULTS.with_(
                    d=d_mean, rho_p=rho_p)).compute_profile(r, h=h)
                self.partition_fit = fit
                self.partition = fit.partition
            except (ValueError, RuntimeError):   # too few sheared points below phi_c, or no fit
                self.partition_fit = None
        self.screening = None
        self.passage = passage
        self.fed = fed
        if passage is not None and fed is not None and len(fed) >= 2 and min(fed[:2]) > 0:
            self.screening = screening.screening_summary(passage, fed)
        return self

    @staticmethod
    def _fed(run, i):
        fed = run.fed(int(i))
        return None if fed is None else np.asarray(fed, float)

    def summary(self):
        """One row of numbers (dict) for the report tables."""
        m = dict(self.meta)
        s, r = self.scaling, self.rheology
        if s is not None:
            m.update(h_m=s.h, h_over_d=s.h_over_d, mean_velocity_m_s=s.mean_velocity,
                     scaled_velocity=s.scaled_velocity, q_star=s.q_star_printed)
        if r is not None and np.any(r.valid):
            v = r.valid
            reg = np.asarray(partition.regime_by_volume_fraction(r.volume_fraction[v]))
            m.update(I_min=float(np.min(r.inertial_number[v])), I_max=float(np.max(r.inertial_number[v])),
                     share_quasi_static=float(np.mean(reg == 0)), share_dense=float(np.mean(reg == 1)),
                     share_inertial=float(np.mean(reg == 2)))
            m.update(I_median=float(np.median(r.inertial_number[v])), mu_median=float(np.median(r.effective_friction[v])),
                     phi_max_measured=float(np.max(r.volume_fraction)),
                     shear_rate_median=float(np.median(r.shear_rate[v])))
        if self.partition_fit is not None:
            for k, e in self.partition_fit.estimates.items():
                m.update(_estimate_columns(k, e))
        if self.screening is not None:
            m.update(asdict(self.screening))
        if self.passage is not None and len(self.passage["time"]):
            # passage rate of undersize through the apertures in the probe's time window, per
            # screen area: meaningful also for periodic strips, where passed particles are re-fed
            t0, t1 = self.meta["t_window_s"]
            pt, sp, kind = (np.asarray(self.passage[k]) for k in ("time", "species", "kind"))
            n = np.sum((pt >= t0) & (pt <= t1) & (sp == 0) & (kind == PASSAGE_THROUGH))
            if t1 > t0 and self.screen_area > 0:
                m["passage_rate_small_per_s_m2"] = float(n / (t1 - t0) / self.screen_area)
        return m


def _estimate_columns(name, e):
    """Flat summary columns of one Estimate: the value (None unless determined), its interval,
    standard error and status."""
    d = e.as_dict()
    return {name: d["value"], name + "_ci": d["ci"], name + "_stderr": d["stderr"],
            name + "_status": d["status"]}


def _fmt_est(ra, name):
    """A per-run fitted constant for the report: value when determined, else its status."""
    f = ra.partition_fit
    if f is None or name not in f.estimates:
        return "-"
    e = f.estimates[name]
    return fmt(e.fit_value) if e.determined else e.status


# the across-run rheology fits: every law of these tables marked in_study
_STUDY_LAWS = {"phi": (rheology.PHI_LAWS, rheology.PhiIFit), "mu": (rheology.MU_LAWS, rheology.MuIFit)}


def _law_fits(I, ys, runs):
    """{"<quantity>_<law>": fit or the exception}; runs labels the points for the bootstrap."""
    out = {}
    for q, (laws, cls) in _STUDY_LAWS.items():
        for law in laws.values():
            if law.in_study:
                try:
                    out["%s_%s" % (q, law.name)] = cls(law=law.name).compute(I, ys[q], frames=runs)
                except (ValueError, RuntimeError) as e:
                    out["%s_%s" % (q, law.name)] = e
    return out


def _law_of(name):
    q, _, law = name.partition("_")
    laws = _STUDY_LAWS.get(q, ({},))[0]
    return laws.get(law)


@dataclass
class Pool:
    """The fits across probes (runs, windows, positions): {name: fit or the exception}, the
    pooled (I, mu, phi) points with each point's probe index, and the chapter-4 transitions per
    probe.  Every fit's parameters carry fitting.Estimate's one status rule."""
    fits: dict
    rheology_points: tuple | None = None      # (I, mu, phi) of the dense points
    rheology_runs: np.ndarray | None = None   # probe index of each point (cluster bootstrap)
    transitions: dict = field(default_factory=dict)


# The scaling laws fitted across probes, a (x)^n (Figs 3.6-3.7): name -> (x, y) columns of a
# probe's row (scaling_row, or a position profile's row with h_part_over_d); the thesis's values:
# postproc.reference.  h is the threshold bed depth; h_part the particles' solid volume / (window
# area x 0.55) (postproc.positions), which a sparse layer of beads does not pin to one bead.
SCALING_FITS = {
    "scaling_velocity": ("h_over_d", "scaled_velocity"),
    "scaling_flow_rate": ("h_over_d", "sqrt_q_star"),
    "scaling_velocity_h_part": ("h_part_over_d", "scaled_velocity"),
    "scaling_flow_rate_h_part": ("h_part_over_d", "sqrt_q_star"),
}


def scaling_row(s):
    """The scaling columns of one probe from its scaling.ScalingPoint."""
    q = s.q_star_printed
    return {"h_over_d": s.h_over_d, "scaled_velocity": s.scaled_velocity, "mean_velocity_m_s": s.mean_velocity,
            "sqrt_q_star": float(np.sqrt(q)) if np.isfinite(q) and q > 0 else float("nan")}


def scaling_fits(rows, names):
    """{name: PowerLawFit or the exception} of the SCALING_FITS entries `names` over the probes'
    rows with x > 0 and a down-slope flow (<V> > 0); a fit needs three such probes."""
    out = {}
    for name in names:
        xk, yk = SCALING_FITS[name]
        ok = [r for r in rows if r.get(xk, 0) > 0 and r.get("mean_velocity_m_s", 0) > 0]
        if len(ok) < 3:
            continue
        try:
            out[name] = scaling.PowerLawFit().compute(np.array([r[xk] for r in ok]), np.array([r[yk] for r in ok]))
        except (ValueError, RuntimeError) as e:
            out[name] = e
    return out


def pool_fits(analyses, probe):
    """Fit across RunAnalysis objects (Study's runs, or a position study's steady centre
    profiles): phi(I) and mu(I) of the law tables on the dense points (phi > fit_min_phi,
    z > the kernel width), the scaling laws <V>/sqrt(gd) and sqrt(Q*) against h/d, the
    shear-rate constant, and the chapter-4 transitions with each probe's fitted k_t."""
    fits, points, labels = {}, None, None
    I_all, mu_all, phi_all, lab = [], [], [], []
    for k, ra in enumerate(analyses):
        r = ra.rheology
        if r is None:
            continue
        v = r.valid & (r.volume_fraction > probe.fit_min_phi) & (r.z > probe.width_m)
        I_all.append(r.inertial_number[v]); mu_all.append(r.effective_friction[v])
        phi_all.append(r.volume_fraction[v]); lab.append(np.full(v.sum(), k))
    if I_all:
        I, mu, phi, labels = map(np.concatenate, (I_all, mu_all, phi_all, lab))
        points = (I, mu, phi)
        # points of one probe are correlated (one profile, one kernel): the bootstrap resamples
        # whole probes (cluster bootstrap), not single points
        fits.update(_law_fits(I, {"phi": phi, "mu": mu}, labels))
    fits.update(scaling_fits([scaling_row(ra.scaling) for ra in analyses if ra.scaling is not None],
                             ("scaling_velocity", "scaling_flow_rate")))
    gd, dd = [], []
    for ra in analyses:
        r = ra.rheology
        if r is not None and np.any(r.valid):
            gd.append(r.shear_rate[r.valid]); dd.append(r.diameter[r.valid])
    if gd:
        try:
            fits["shear_rate_scale"] = scaling.ShearRateScale().compute(np.concatenate(gd), np.concatenate(dd))
        except (ValueError, RuntimeError, TypeError) as e:
            fits["shear_rate_scale"] = e
    # transitions (Tables 5.1/5.2 analogues): the chapter-4 model with each probe's fitted k_t
    transitions = {}
    for ra in analyses:
        if ra.partition_fit is None:
            continue
        prm = ra.partition_fit.fitted_parameters
        transitions[ra.meta["name"]] = {
            v: partition.model_transitions(prm, variant=v) for v in ("printed", "consistent")}
    return Pool(fits, points, labels, transitions)


@dataclass
class Study:
    """A sweep of runs -> fits across runs and one report (markdown + PNG)."""
    probe: ProbeConfig = field(default_factory=ProbeConfig)

    def compute(self, paths, progress=True, mapper=None):
        """mapper: None (serial) or a postproc.cluster.ClusterMap (runs and their frames over
        Dask workers); both give the same numbers."""
        from tqdm.auto import tqdm
        self.runs, self.failed = [], []
        paths = list(paths)
        if mapper is None:
            done = (self._analyse(p) for p in paths)
        else:
            done = mapper.map(lambda p: self._analyse(p, mapper.frame_map), paths)
        for ras, failure in tqdm(done, total=len(paths), desc="runs", disable=not progress):
            self.runs.extend(ras)
            if failure:
                self.failed.append(failure)
        seen = {}
        for ra in self.runs:  # figure and table names must be unique
            n = str(ra.meta["name"])
            seen[n] = seen.get(n, 0) + 1
            if seen[n] > 1:
                ra.meta["name"] = "%s_%d" % (n, seen[n])
        if not self.runs:
            raise ValueError("no run could be analysed: " + "; ".join("%s (%s)" % f for f in self.failed))
        return self.fit_across()

    def _analyse(self, p, frame_map=None):
        """([RunAnalysis] of one run's probes, None), or the probes done before it broke and
        (path, reason): a broken run must not stop the study."""
        ras = []
        try:
            for probe, tag in self._probes_for(p):
                ra = RunAnalysis(probe).compute(p, frame_map=frame_map)
                if tag:
                    ra.meta["name"] = "%s_%s" % (ra.meta["name"], tag)
                ras.append(ra)
        except Exception as e:
            return ras, (os.fspath(p), "%s: %s" % (type(e).__name__, e))
        return ras, None

    def _probes_for(self, path):
        """[(ProbeConfig, name tag)]: the layout postproc.probes.whole, or x_windows(n) along a
        plate open along x."""
        from dataclasses import replace
        from . import probes
        pr = self.probe
        if pr.n_x_windows <= 1 or pr.x_window_m is not None:
            return [(pr, "")]
        with open_run(path) as run:
            windows = probes.x_windows(run, pr, pr.n_x_windows)
        if not windows:
            return [(pr, "")]
        return [(replace(pr, x_window_m=p.x_window), p.label) for p in windows]

    def fit_across(self):
        """The fits across self.runs (pool_fits; compute() calls it).  Returns self."""
        self.pool = pool_fits(self.runs, self.probe)
        self.fits = self.pool.fits
        self.transitions = self.pool.transitions
        if self.pool.rheology_points is not None:
            self.rheology_points, self.rheology_runs = self.pool.rheology_points, self.pool.rheology_runs
        return self

    # ------------------------------------------------------------------ report
    def write_report(self, out):
        os.makedirs(out, exist_ok=True)
        probe = {k: ("second half of the run" if k == "t_start_s" else "last frame") if v is None
                 and k in ("t_start_s", "t_end_s") else v for k, v in asdict(self.probe).items()}
        L = ["# Study report", "", "Generated by `screenflow post study` (postproc.study). Probe: %s." % (
            ", ".join("%s = %s" % kv for kv in probe.items())), "",
             "Fitted numbers are given as value [%d %% interval] when determined; otherwise the "
             "status says why there is no number: *at a bound* (the fit stopped on a limit of "
             "its range) or *not identifiable* (the data do not fix it). Bootstrap intervals "
             "resample whole runs." % 95, ""]
        if self.failed:
            L += ["**Runs that could not be analysed:**", ""] + ["- `%s`: %s" % f for f in self.failed] + [""]
        unfinished = [ra.meta["name"] for ra in self.runs if ra.meta.get("status") != "finished"]
        if unfinished:
            L += ["**Not finished (running or failed) when analysed:** " + ", ".join(unfinished), ""]
        L += ["## Runs", "", "| run | f [Hz] | a [mm] | Gamma | frames | t window [s] | h/d | <V> [m/s] | "
              "<V>/sqrt(gd) | median I | median mu | k_t | k (eq. 4.17) | undersize recovery | Newton eff. | passage rate [1/(s m^2)] |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for ra in self.runs:
            s = ra.summary()
            L.append("| %s | %s | %s | %s | %d | %s-%s | %s | %s | %s | %s | %s | %s | %s | %s | %s | %s |" % (
                s["name"], fmt(s["frequency_hz"]), fmt(s["amplitude_m"] * 1e3), fmt(s["Gamma"]),
                s["n_frames"], fmt(s["t_window_s"][0]), fmt(s["t_window_s"][1]), fmt(s.get("h_over_d")),
                fmt(s.get("mean_velocity_m_s")), fmt(s.get("scaled_velocity")), fmt(s.get("I_median")),
                fmt(s.get("mu_median")), _fmt_est(ra, "k_t"), _fmt_est(ra, "k"), fmt(s.get("undersize_recovery")),
                fmt(s.get("newton_efficiency")), fmt(s.get("passage_rate_small_per_s_m2"))))
        L += ["", "## Transition inertial numbers (Tables 5.1 / 5.2 analogues)", "",
              "Measured: the range of I over the bed and the share of bed points in each phi regime "
              "(quasi-static phi >= 0.58, dense 0.4-0.58, inertial < 0.4). Model: the chapter-4 mu(I) "
              "(eq. 4.31, Table 4.1 constants, k_t and the collisional prefactor k of eq. 4.17 fitted per "
              "run to the measured tau(z)). Thesis base case: 0.018 (quasi-static -> dense) and 0.49 (dense -> "
              "inertial). The consistent variant (p_c = tau_c/3) has no maximum with these constants.", "",
              "| run | f [Hz] | a [mm] | Gamma | measured I range | bed share QS / dense / inertial (by phi) | QS->dense (model, printed) | dense->inertial (model, printed) | QS->dense (consistent) | dense->inertial (consistent) |",
              "|---|---|---|---|---|---|---|---|---|---|"]
        for ra in self.runs:
            tr = self.transitions.get(ra.meta["name"])
            if tr is None:
                continue
            sm = ra.summary()
            L.append("| %s | %s | %s | %s | %s-%s | %s / %s / %s | %s | %s | %s | %s |" % (
                ra.meta["name"], fmt(ra.meta["frequency_hz"]), fmt(ra.meta["amplitude_m"] * 1e3),
                fmt(ra.meta["Gamma"]), fmt(sm.get("I_min")), fmt(sm.get("I_max")),
                fmt(sm.get("share_quasi_static"), ".2f"), fmt(sm.get("share_dense"), ".2f"),
                fmt(sm.get("share_inertial"), ".2f"),
                fmt(tr["printed"].quasi_static_to_dense), fmt(tr["printed"].dense_to_inertial),
                fmt(tr["consistent"].quasi_static_to_dense), fmt(tr["consistent"].dense_to_inertial)))
        L += self._fits_table()
        L += figure_section(self._figures(out))
        path = os.path.join(out, "report.md")
        write_text(path, "\n".join(L) + "\n")
        rows = [dict((k, (v if not isinstance(v, tuple) else list(v))) for k, v in ra.summary().items()) for ra in self.runs]
        write_text(os.path.join(out, "summary.json"), json.dumps(rows, indent=1, default=float))
        fits = {name: ({"error": str(f)} if isinstance(f, Exception) else f.result.as_dict())
                for name, f in self.fits.items()}
        write_text(os.path.join(out, "fits.json"), json.dumps(fits, indent=1, default=float))
        return path

    def _fits_table(self):
        """The report's "Fits across runs" section: each parameter as value [interval] when
        determined, else its status; source and published values from the law table."""
        L = ["", "## Fits across runs", "", "| fit | parameters: value [95 % interval] or status | R^2 | points (runs) | source | thesis |",
             "|---|---|---|---|---|---|"]
        for name, fit in self.fits.items():
            law = _law_of(name)
            src = law.source if law else ""
            ref = law.reference if law else reference.text(name)
            if isinstance(fit, Exception):
                L.append("| %s | not fitted: %s | - | - | %s | %s |" % (name, fit, src, ref))
                continue
            ps = ", ".join("%s = %s" % (k, e.text()) for k, e in fit.estimates.items())
            nruns = len(np.unique(self.rheology_runs)) if law else fit.result.n_points
            L.append("| %s | %s | %s | %d (%d) | %s | %s |" % (name, ps, fmt(fit.r2), fit.result.n_points,
                                                               nruns, src, ref))
        return L

    def _figures(self, out):
        return study_figures(self.runs, self.pool, out)


def study_figures(runs, pool, out):
    """The per-probe figures (phi, u, stresses against depth), mu(I) and phi(I) with the pooled
    fits, <V>/sqrt(gd) against h/d and the regime map: [(title, path)]."""
    figs = []
    for ra in runs:
        name = str(ra.meta["name"])
        p = ra.profile
        d = ra.meta["d_mean_m"]
        try:
            fn = os.path.join(out, "phi_%s.png" % name)
            figures.volume_fraction_profile_figure(p["z"], p["phi"], d, phi_species=p["phi_species"], path=fn)
            figs.append(("phi against depth, %s" % name, fn))
            fn = os.path.join(out, "velocity_%s.png" % name)
            figures.velocity_profile_figure(p["z"], p["u"][:, 0], d, path=fn)
            figs.append(("down-slope velocity against depth, %s" % name, fn))
            if ra.partition is not None:
                fn = os.path.join(out, "stress_%s.png" % name)
                figures.stress_components_figure(ra.partition, d=d, path=fn, fit=ra.partition_fit)
                figs.append(("stress components against depth, %s" % name, fn))
        except (ValueError, RuntimeError) as e:
            figs.append(("figure for %s failed: %s" % (name, e), ""))
    if pool.rheology_points is not None:
        I, mu, phi = pool.rheology_points
        try:
            fn = os.path.join(out, "mu_of_I.png")
            fits = _law_fits_for(pool.fits, "mu")
            II = np.geomspace(1e-4, 3, 400)
            curves = {"eq. 4.31 printed (Table 4.1)": (II, partition.effective_friction_model(II, variant="printed"))}
            figures.mu_of_I_figure({"DEM (all runs)": (I, mu)}, fits=fits, model_curves=curves, path=fn)
            figs.append(("mu(I)", fn))
            fn = os.path.join(out, "phi_of_I.png")
            fits = _law_fits_for(pool.fits, "phi")
            figures.phi_of_I_figure(I, phi, fits=fits, path=fn)
            figs.append(("phi(I)", fn))
        except (ValueError, RuntimeError) as e:
            figs.append(("rheology figures failed: %s" % e, ""))
    pts = [(ra.meta, ra.scaling) for ra in runs if ra.scaling is not None]
    if len(pts) >= 2:
        try:
            x = np.array([s.h_over_d for _, s in pts])
            fn = os.path.join(out, "scaling_velocity.png")
            fit = pool.fits.get("scaling_velocity")
            figures.scaling_figure(x, np.array([s.scaled_velocity for _, s in pts]),
                                   fit=None if isinstance(fit, Exception) else fit, kind="velocity", path=fn)
            figs.append(("<V>/sqrt(gd) against h/d", fn))
        except (ValueError, RuntimeError, TypeError) as e:
            figs.append(("scaling figure failed: %s" % e, ""))
        figs.append(_regime_map(runs, out))
    return [f for f in figs if f[1]]

def _law_fits_for(fits, quantity):
    """{legend label: fit} of the across-run fits of one quantity (figures grey out the
    ones not determined)."""
    return {"%s fit (%s)" % (_law_of(n).name, _law_of(n).source): f for n, f in fits.items()
            if n.startswith(quantity + "_") and _law_of(n) and not isinstance(f, Exception)}

def _regime_map(runs, out):
    """Regime map: each run's profile points in (Gamma, I), coloured by the phi regime."""
    import matplotlib
    matplotlib.use("Agg")
    from matplotlib.figure import Figure
    fig = Figure(figsize=(5, 3.6))
    ax = fig.add_subplot(111)
    cols = {0: "C0", 1: "C1", 2: "C3"}
    names = {0: "quasi-static", 1: "dense", 2: "inertial"}
    seen = set()
    for ra in runs:
        r = ra.rheology
        if r is None or not np.any(r.valid):
            continue
        reg = partition.regime_by_volume_fraction(r.volume_fraction[r.valid])
        for k in (0, 1, 2):
            sel = np.asarray(reg) == k
            if sel.any():
                ax.semilogy(np.full(sel.sum(), ra.meta["Gamma"]), r.inertial_number[r.valid][sel], "o",
                            color=cols[k], ms=3, label=None if k in seen else names[k])
                seen.add(k)
    ax.set_xlabel(r"vibration intensity $\Gamma = a\omega^2/g$")
    ax.set_ylabel("inertial number I")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fn = os.path.join(out, "regime_map.png")
    figures.save_figure(fig, fn)
    return ("regime map (phi regimes against Gamma and I)", fn)
