"""The study: from run files to the thesis's tables and figures, one pipeline for every layout.

    probes (a layout) -> CG depth profile per probe -> ProfileAnalysis -> pool of fits -> report

`Study(layout, probe, cg).compute(paths)` takes each run, asks the layout (postproc.probes:
`whole()`, `x_windows(n)`, `instant(t, dt)`, `positions(config)`) for its probes, coarse-grains each probe's frames
into a time-averaged depth profile (the thesis's "red line", Fig. 3.5: a window along the flow,
averaged across), and analyses it (`ProfileAnalysis`): the rheology along it (I, mu, phi), the
stress partition of chapter 4 with k_t fitted, the scaling point (h, <V>, Q*), the screening
summary and the passage rate from the passage log (screen coordinates), and for position probes
the per-constituent fields, regime layers, h_part and the time-block scatter.  The pool
(`pool_fits`) fits across probes: phi(I) eq. 4.10 and mu(I) of the law tables, the scaling laws
of `SCALING_FITS` (thesis values: postproc.reference), the shear-rate constant, and the
chapter-4 transitions per probe.  The layout names its report: the study report here
(`write_study_report`: Tables 5.1/5.2 analogues, profiles, scaling fits, regime map, screening
per case) or the positions report (postproc.positions).

Where the CG runs: postproc.parallel (here, or on Dask workers); the numbers are the same.
"""
from __future__ import annotations

import os
import warnings
from dataclasses import asdict, dataclass, field

import numpy as np

from . import along, figures, partition, probes as layouts, reference, rheology, scaling, screening
from .compute import Compute, computed_property
from .io import open_run
from .report import Column, cfg_get, col, figure_section, fmt, table, write_json, write_text
from .study_config import ProbeConfig


# ------------------------------------------------------------------ one run
@dataclass
class RunInfo:
    """What the analysis needs of one run besides its frames: the configuration, species, the
    plate the scene built (`Run.plate`), the deck in screen coordinates (`Run.deck`) and the
    passage log already in screen coordinates (`Run.screen_passage`).  row: the layout's per-run
    numbers (the positions report's runs table)."""
    path: str
    name: str
    config: dict
    species: dict
    status: str
    plate: tuple
    deck: tuple
    times: np.ndarray
    passage: dict
    row: dict = field(default_factory=dict)

    @classmethod
    def of(cls, run, path):
        return cls(os.fspath(path), run_name(run.config, path), run.config, run.species, run.status,
                   tuple(run.plate), tuple(run.deck), np.asarray(run.times), run.screen_passage)


def run_name(cfg, path):
    """A run's name: its configuration's, else the file's stem."""
    return str(cfg_get(cfg, "name", default=os.path.splitext(os.path.basename(os.fspath(path)))[0]))


def profile_depths(run, probe, config):
    """Depths 0 .. top spaced config.dz_m (config.z_max_m > 0 fixes the top).  The top is the
    highest particle centre + one large diameter: for whole/window probes over all particles of
    the last frame (at least 4 dz), for position probes over the particles in the window in the
    first, middle and last frames (at least 8 dz), as the two study paths had it (outputs kept)."""
    rmax = float(np.max(run.species["radius"]))
    top, idx = config.z_max_m, probe.frames
    if top <= 0:
        top = 0.0
        if probe.detail:
            xw, yw = probe.x_window, probe.y_window
            for i in (idx[0], idx[len(idx) // 2], idx[-1]):
                p = np.asarray(run.frame(int(i)).to_screen().particles["pos"])
                if p.size:
                    m = (p[:, 0] >= xw[0]) & (p[:, 0] <= xw[1]) & (p[:, 1] >= yw[0]) & (p[:, 1] <= yw[1])
                    if m.any():
                        top = max(top, float(np.max(p[m, 2])))
        else:
            pz = np.asarray(run.frame(idx[-1]).to_screen().particles["pos"])[:, 2]
            top = float(np.max(pz)) if pz.size else 0.0
        top += 2 * rmax
    return np.arange(0.0, max(top, (8 if probe.detail else 4) * config.dz_m), config.dz_m)


# ------------------------------------------------------------------ one profile
@dataclass
class Results:
    """Everything ProfileAnalysis.compute finds for one probe (one namespace; row() flattens it)."""
    profile: dict                 # z, phi, phi_species, rho, u, stress, shear_rate, temperature, d
    meta: dict                    # run, vibration, window, mean diameter
    rheology: object = None       # rheology.RheologyProfile over the bed (None: < 3 bed points)
    scaling: object = None        # scaling.ScalingPoint
    partition_fit: object = None  # partition.PartitionFit (k_t, k fitted)
    screening: object = None      # screening.ScreeningSummary
    passage_rate: float | None = None   # undersize through the deck under the probe [1/(s m^2)]
    detail: dict = field(default_factory=dict)   # position probes: constituents, layers, h_part, ...
    blocks: list = field(default_factory=list)   # [(h, <V>, phi_bed_mean)] per time block


class ProfileAnalysis(Compute):
    """One probe's depth profile analysed (freud style: configure, compute(...), read).

    ProfileAnalysis(ProbeConfig(...)).compute(view, info, probe, fed, solid): view a computed
    postproc.cg.DepthProfile (keep_series when probe.n_blocks > 1), info the run's RunInfo,
    probe its postproc.probes.Probe, fed the particles fed per species by the window's last
    frame, solid the particles' solid volume per species with the centre in the window summed
    over the frames (position probes).  Returns self."""
    _results = "results"

    def __init__(self, config: ProbeConfig | None = None):
        self.config = config or ProbeConfig()
        self.results = None

    def compute(self, view, info, probe, fed=None, solid=None, name=None):
        pr = self.config
        self.probe, self.info = probe, info
        z = view.z
        f = view.fields
        species, cfg = info.species, info.config
        rad = np.asarray(species["radius"], float)
        times = view.times
        phis = np.column_stack([p.volume_fraction for p in view.partial]) if view.partial else f.volume_fraction[:, None]
        d_local = rheology.volume_weighted_mean_diameter(np.clip(phis, 1e-12, None), 2 * rad[:phis.shape[1]])
        prof = {"z": z, "phi": f.volume_fraction, "phi_species": phis, "rho": f.density,
                "u": np.nan_to_num(f.velocity), "stress": f.stress, "shear_rate": f.shear_rate,
                "temperature": f.temperature, "d": d_local}
        vib_f = float(cfg_get(cfg, "vibration", "frequency_hz", default=np.nan))
        vib_a = float(cfg_get(cfg, "vibration", "amplitude_m", default=np.nan))
        bed = f.volume_fraction > pr.min_phi
        d_mean = float(np.nanmean(d_local[bed])) if np.any(bed) else float(2 * rad.mean())
        rho_p = float(np.median(np.asarray(species["density"], float)))
        meta = {
            "path": info.path, "name": name or info.name, "status": info.status,
            "frequency_hz": vib_f, "amplitude_m": vib_a,
            "Gamma": float(scaling.vibration_intensity(vib_a, vib_f)) if np.isfinite(vib_f * vib_a) else np.nan,
            "direction": cfg_get(cfg, "vibration", "direction", default="?"),
            "scene": cfg_get(cfg, "scene", "kind", default="?"),
            "t_window_s": (float(times[0]), float(times[-1])), "n_frames": int(len(times)),
            "d_mean_m": d_mean, "particle_density": rho_p,
        }
        R = Results(prof, meta)
        if bed.sum() >= 3:
            R.rheology = rheology.rheology_from_profile(
                {k: (v[bed] if np.ndim(v) and len(v) == len(z) else v) for k, v in prof.items()},
                diameter=d_local[bed], particle_density=rho_p)
            R.scaling = scaling.scaling_from_profile({"z": z, "phi": f.volume_fraction, "u": prof["u"]},
                                                     d_mean, method=pr.bed_method)
        if R.rheology is not None and pr.fit_partition:
            try:
                R.partition_fit = partition.PartitionFit(free=("k_t", "k"), params=partition.DEFAULTS.with_(
                    d=d_mean, rho_p=rho_p)).compute_profile(R.rheology, h=R.scaling.h)
            except (ValueError, RuntimeError):   # too few sheared points below phi_c, or no fit
                R.partition_fit = None
        passage = info.passage
        if passage is not None and fed is not None and len(fed) >= 2 and min(fed[:2]) > 0:
            R.screening = screening.screening_summary(passage, fed, until=float(times[-1]))
        # passage rate of undersize through the apertures under the probe (its x and y windows,
        # screen coordinates) in the window's time span, per deck area under the probe: the
        # screening rate of that part of the deck; meaningful also for periodic strips, where
        # passed particles are re-fed
        t0, t1 = meta["t_window_s"]
        area = self.screen_area
        if passage is not None and len(passage["time"]) and t1 > t0 and area > 0:
            n = along.passage_counts(passage, t0, t1, probe.x_window, probe.y_window)[0]
            R.passage_rate = float(n / (t1 - t0) / area)
        self.results = R
        if probe.detail:
            R.detail, R.blocks = self._detail(view, solid)
        return self

    @property
    def screen_area(self):
        """The deck area under the probe [m^2]: the plate's (run.plate) for a probe without
        windows; else its x and y windows clipped to the deck (run.deck, the extent the windows
        are laid on: no aperture beyond its ends), the deck's length or width along an axis
        without a window."""
        xw, yw = self.probe.x_window, self.probe.y_window
        if xw is None and yw is None:
            plate_l, plate_w = self.info.plate[:2]          # the layout the scene built
            return float(plate_l * plate_w)

        def span(w, length):
            return float(length) if w is None else max(0.0, min(float(w[1]), length) - max(float(w[0]), 0.0))
        deck_l, deck_w = self.info.deck[:2]
        return span(xw, deck_l) * span(yw, deck_w)

    def _detail(self, view, solid):
        """A position probe's extra numbers: per-constituent phi and u_x, h_int, h_part, the mean
        phi in the bed, constituent velocities, segregation, regime layers, the passage under
        the window, the dominant shear stress; and the time blocks' (h, <V>, phi_bed_mean)."""
        from .cg import time_average
        from .positions import layer_thickness, regime_layers, segregation
        R, pr, info, probe = self.results, self.config, self.info, self.probe
        z = view.z
        nsp = len(info.species["radius"])
        names = [("small", "large")[g] if nsp == 2 else str(info.species["name"][g]) for g in range(nsp)]
        phi_s = np.zeros((z.size, nsp))
        u_s = np.full((z.size, nsp), np.nan)
        for g, pf in enumerate(view.partial[:nsp]):
            phi_s[:, g] = pf.volume_fraction
            u_s[:, g] = np.where(pf.volume_fraction > 1e-3, np.nan_to_num(pf.velocity[:, 0]), np.nan)
        ex = {"_species": names, "_phi_s": phi_s, "_u_s": u_s}
        phi = view.fields.volume_fraction
        bed = phi > pr.min_phi
        ex["h_integral_m"] = float(np.trapezoid(phi, z) / along.PHI_REF)   # CG solid depth at phi = 0.55 (z >= 0)
        # the particles' solid volume over the window area at phi = 0.55 (issue 11's first look)
        solid = np.zeros(nsp) if solid is None else np.asarray(solid, float)
        ex["h_particles_m"] = float(along.solid_depth(solid.sum(), len(probe.frames), self.screen_area))
        ex["small_volume_share_particles"] = float(solid[0] / solid.sum()) if solid.sum() > 0 else float("nan")
        hb = R.scaling.h if R.scaling is not None else float("nan")
        ex["phi_bed_mean"] = float(np.trapezoid(phi[z <= hb], z[z <= hb]) / hb) if np.isfinite(hb) and hb > 0 and np.sum(z <= hb) >= 2 else float("nan")
        for g, nm in enumerate(names):   # depth-averaged constituent velocity, weighted by its phi
            w = phi_s[bed, g]
            ex["mean_velocity_%s_m_s" % nm] = float(np.sum(w * np.nan_to_num(u_s[bed, g])) / np.sum(w)) if w.sum() > 0 else float("nan")
        if nsp >= 2:
            ex.update(segregation(z, phi_s[:, 0], phi_s[:, 1]))
        ex["layers_by_phi"] = regime_layers(z[bed], partition.regime_by_volume_fraction(phi[bed]))
        ex["thickness_by_phi_m"] = layer_thickness(ex["layers_by_phi"])
        r = R.rheology
        if r is not None and np.any(r.valid):
            v = r.valid
            ex["layers_by_I"] = regime_layers(r.z[v], partition.regime_by_inertial_number(r.inertial_number[v]))
        else:
            ex["layers_by_I"] = []
        ex["thickness_by_I_m"] = layer_thickness(ex["layers_by_I"])
        if R.partition_fit is not None:
            ex["partition_status"] = dict(R.partition_fit.status)
            ex["dominant_shear"] = {k: [list(map(float, seg)) for seg in v] for k, v in
                                    R.partition_fit.partition.dominance_ranges("shear").items()}
        t0, t1 = probe.passage_span or R.meta["t_window_s"]
        rate = along.passage_rate(info.passage, t0, t1, probe.x_window, probe.y_window, nsp)
        ex["passage_rate_small_per_s_m2"] = float(rate[0])
        if nsp > 1:
            ex["passage_rate_large_per_s_m2"] = float(rate[1])
        blocks = []
        if probe.n_blocks > 1 and len(view.series) >= probe.n_blocks:
            for part in np.array_split(np.arange(len(view.series)), probe.n_blocks):
                f = time_average([view.series[i][1] for i in part])
                try:
                    sp = scaling.scaling_from_profile({"z": z, "phi": f.volume_fraction,
                                                       "u": np.nan_to_num(f.velocity)}, R.meta["d_mean_m"],
                                                      method=pr.bed_method)
                    pm = f.volume_fraction[z <= sp.h]
                    blocks.append((sp.h, sp.mean_velocity, float(np.trapezoid(pm, z[z <= sp.h]) / sp.h)
                                   if pm.size >= 2 and sp.h > 0 else float("nan")))
                except ValueError:
                    blocks.append((np.nan, np.nan, np.nan))
            view.series = []
        return ex, blocks

    # the results, read after compute()
    @computed_property
    def profile(self):
        return self.results.profile

    @computed_property
    def meta(self):
        return self.results.meta

    @computed_property
    def rheology(self):
        return self.results.rheology

    @computed_property
    def scaling(self):
        return self.results.scaling

    @computed_property
    def partition_fit(self):
        return self.results.partition_fit

    @computed_property
    def partition(self):
        f = self.results.partition_fit
        return None if f is None else f.partition

    @computed_property
    def screening(self):
        return self.results.screening

    @computed_property
    def detail(self):
        return self.results.detail

    @property
    def name(self):
        return str(self.meta["name"])

    # the probe's description (position probes: the positions report's columns)
    run = property(lambda self: self.info.name)
    label = property(lambda self: self.probe.label)
    kind = property(lambda self: self.probe.kind)
    when = property(lambda self: self.probe.when)
    x_m = property(lambda self: self.probe.x_m)
    x_window = property(lambda self: self.probe.x_window)
    y_window = property(lambda self: self.probe.y_window)

    def row(self):
        """The probe's numbers (dict, SI units): the run and window (meta), the scaling point,
        the rheology's ranges and regime shares, the partition fit's estimates, the screening
        summary, the passage rate; for position probes also the probe's place, sqrt(Q*), the
        detail (constituents, layers, h_part, local passage) and the time-block standard errors.
        Every report and summary.json reads its columns from here."""
        R = self._require()
        m = dict(R.meta)
        m["t_window_s"] = list(m["t_window_s"])
        s, r = R.scaling, R.rheology
        if s is not None:
            m.update(h_m=s.h, h_over_d=s.h_over_d, mean_velocity_m_s=s.mean_velocity,
                     scaled_velocity=s.scaled_velocity, q_star=s.q_star_printed)
        if r is not None and np.any(r.valid):
            v = r.valid
            reg = np.asarray(partition.regime_by_volume_fraction(r.volume_fraction[v]))
            m.update(I_min=float(np.min(r.inertial_number[v])), I_max=float(np.max(r.inertial_number[v])),
                     share_quasi_static=float(np.mean(reg == partition.Regime.QUASI_STATIC)),
                     share_dense=float(np.mean(reg == partition.Regime.DENSE)),
                     share_inertial=float(np.mean(reg == partition.Regime.INERTIAL)))
            m.update(I_median=float(np.median(r.inertial_number[v])), mu_median=float(np.median(r.effective_friction[v])),
                     phi_max_measured=float(np.max(r.volume_fraction)),
                     shear_rate_median=float(np.median(r.shear_rate[v])))
        if R.partition_fit is not None:
            for k, e in R.partition_fit.estimates.items():
                m.update(_estimate_columns(k, e))
        if R.screening is not None:
            m.update(asdict(R.screening))
        if R.passage_rate is not None:
            m["passage_rate_small_per_s_m2"] = R.passage_rate
        if self.probe.detail:
            p = self.probe
            m.update(run=self.run, label=p.label, kind=p.kind, when=p.when, x_m=p.x_m,
                     x_window_m=list(p.x_window), y_window_m=list(p.y_window))
            for k in ("h_m", "h_over_d", "mean_velocity_m_s", "scaled_velocity", "q_star"):
                m.setdefault(k, float("nan"))       # no bed: the position tables show "-"
            m["sqrt_q_star"] = scaling_row(s)["sqrt_q_star"] if s is not None else float("nan")
            m.update({k: v for k, v in R.detail.items() if not k.startswith("_")})
            if len(R.blocks) >= 2:
                b = np.asarray(R.blocks, float)
                with warnings.catch_warnings():      # blocks without a bed: NaN
                    warnings.simplefilter("ignore", RuntimeWarning)
                    se = np.nanstd(b, axis=0, ddof=1) / np.sqrt(len(b))
                m["h_m_se"], m["mean_velocity_m_s_se"], m["phi_bed_mean_se"] = (float(v) for v in se)
        return m


def _estimate_columns(name, e):
    """Flat summary columns of one Estimate: the value (None unless determined), its interval,
    standard error and status."""
    d = e.as_dict()
    return {name: d["value"], name + "_ci": d["ci"], name + "_stderr": d["stderr"],
            name + "_status": d["status"]}


def analyse_probe(run, info, probe, config, mapper=None):
    """The CG depth profile of one probe (its frames through the mapper, postproc.parallel;
    default here) analysed: a ProfileAnalysis."""
    from .cg import DepthProfile
    from .parallel import Serial
    mapper = mapper or Serial()
    z = profile_depths(run, probe, config)
    view = DepthProfile(z, x_window=probe.x_window, y_window=probe.y_window, config=config.cg)
    nsp = len(run.species["radius"])
    solid = np.zeros(nsp)      # particle volume with the centre in the window, summed over frames
    each = None
    if probe.detail:
        xw, yw = probe.x_window, probe.y_window

        def each(fr):
            pp = fr.particles
            pos = np.asarray(pp["pos"], float)
            m = along.in_window(pos, xw, yw) if pos.size else np.zeros(0, bool)
            vol = 4.0 / 3.0 * np.pi * np.asarray(pp["radius"], float)[m] ** 3
            solid[:] += np.bincount(np.asarray(pp["species"])[m].astype(int), vol, minlength=nsp)[:nsp]
    view.average(mapper.per_frame(run, view, probe.frames, each), keep_series=probe.n_blocks > 1)
    fed = run.fed(int(probe.frames[-1]))
    fed = None if fed is None else np.asarray(fed, float)
    name = "%s_%s" % (info.name, probe.label) if probe.label else info.name
    return ProfileAnalysis(config).compute(view, info, probe, fed, solid if probe.detail else None, name=name)


# ------------------------------------------------------------------ the pool
# the across-probe rheology fits: every law of these tables marked in_study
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


@dataclass(frozen=True)
class ScalingFit:
    """A scaling law fitted across probes, y = a x^n (Figs 3.6-3.7): the x and y columns of a
    probe's scaling_row; its thesis values: postproc.reference.THESIS[name]."""
    x: str
    y: str


# h: the threshold bed depth; h_part: the particles' solid volume / (window area x 0.55) (position
# probes), which a sparse layer of beads does not pin to one bead.  The h_part fits are pooled
# after the shear-rate constant (the order of the positions report's fits table).
SCALING_FITS = {
    "scaling_velocity": ScalingFit("h_over_d", "scaled_velocity"),
    "scaling_flow_rate": ScalingFit("h_over_d", "sqrt_q_star"),
    "scaling_velocity_h_part": ScalingFit("h_part_over_d", "scaled_velocity"),
    "scaling_flow_rate_h_part": ScalingFit("h_part_over_d", "sqrt_q_star"),
}


def scaling_row(s, h_particles=None, d_mean=None):
    """The scaling columns of one probe from its scaling.ScalingPoint (and h_part/d if the
    particles' depth h_particles and the mean diameter are given)."""
    q = s.q_star_printed
    row = {"h_over_d": s.h_over_d, "scaled_velocity": s.scaled_velocity, "mean_velocity_m_s": s.mean_velocity,
           "sqrt_q_star": float(np.sqrt(q)) if np.isfinite(q) and q > 0 else float("nan")}
    if h_particles is not None:
        row["h_part_over_d"] = h_particles / d_mean
    return row


def scaling_fits(rows, names):
    """{name: PowerLawFit or the exception} of the SCALING_FITS entries `names` over the probes'
    rows with x > 0 and a down-slope flow (<V> > 0); a fit needs three such probes."""
    out = {}
    for name in names:
        xk, yk = SCALING_FITS[name].x, SCALING_FITS[name].y
        ok = [r for r in rows if r.get(xk, 0) > 0 and r.get("mean_velocity_m_s", 0) > 0]
        if len(ok) < 3:
            continue
        try:
            out[name] = scaling.PowerLawFit().compute(np.array([r[xk] for r in ok]), np.array([r[yk] for r in ok]))
        except (ValueError, RuntimeError) as e:
            out[name] = e
    return out


@dataclass
class Pool:
    """The fits across probes (runs, windows, positions): {name: fit or the exception}, the
    pooled (I, mu, phi) points with each point's probe index, the chapter-4 transitions per
    probe and the phi(I) data's span.  Every fit's parameters carry fitting.Estimate's one
    status rule."""
    fits: dict
    rheology_points: tuple | None = None      # (I, mu, phi) of the dense points
    rheology_runs: np.ndarray | None = None   # probe index of each point (cluster bootstrap)
    transitions: dict = field(default_factory=dict)
    phi_of_I_data: dict | None = None


def pool_fits(analyses, probe, scaling_names=("scaling_velocity", "scaling_flow_rate")):
    """Fit across ProfileAnalysis objects: phi(I) and mu(I) of the law tables on the dense points
    (phi > fit_min_phi, z > the kernel width), the SCALING_FITS `scaling_names` (h-based, then
    after the shear-rate constant the h_part-based ones), the shear-rate constant, the chapter-4
    transitions with each probe's fitted k_t, and the span of the phi(I) data."""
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
    rows = [scaling_row(ra.scaling, *((ra.detail["h_particles_m"], ra.meta["d_mean_m"]) if ra.probe.detail else ()))
            for ra in analyses if ra.scaling is not None]
    fits.update(scaling_fits(rows, [n for n in scaling_names if SCALING_FITS[n].x == "h_over_d"]))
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
    if analyses:
        fits.update(scaling_fits(rows, [n for n in scaling_names if SCALING_FITS[n].x != "h_over_d"]))
    # transitions (Tables 5.1/5.2 analogues): the chapter-4 model with each probe's fitted k_t
    transitions = {}
    for ra in analyses:
        if ra.partition_fit is None:
            continue
        prm = ra.partition_fit.fitted_parameters
        transitions[ra.meta["name"]] = {
            v: partition.model_transitions(prm, variant=v) for v in ("printed", "consistent")}
    return Pool(fits, points, labels, transitions, _phi_of_I_data(fits, points))


def _phi_of_I_data(fits, points):
    """The span of the pooled phi(I) points and the phi(I) fit's parameter correlations."""
    if points is None:
        return None
    I, mu, phi = points
    info = {"n_points": int(I.size)}
    if I.size:
        info.update(I_min=float(I.min()), I_max=float(I.max()),
                    I_decades=float(np.log10(I.max() / I.min())) if I.min() > 0 else float("nan"),
                    phi_min=float(phi.min()), phi_max=float(phi.max()))
    f = fits.get("phi_exponential")
    if f is not None and not isinstance(f, Exception):
        cov = f.result.covariance
        sd = np.sqrt(np.clip(np.diag(cov), 1e-300, None))
        with np.errstate(invalid="ignore", divide="ignore"):
            corr = cov / np.outer(sd, sd)
        info["corr_b_c"] = float(corr[1, 2]) if np.all(np.isfinite(corr)) else float("nan")
        info["corr_phi_max_b"] = float(corr[0, 1]) if np.all(np.isfinite(corr)) else float("nan")
    return info


# ------------------------------------------------------------------ the study
class Study(Compute):
    """Runs -> probes (the layout) -> ProfileAnalysis per probe -> the pool of fits -> a report.

    Study(layout, probe, cg): layout one of postproc.probes' (default whole()), probe a
    ProbeConfig (times, spacing, bed rule), cg a CGConfig replacing probe.cg.  After compute():
    runs ([RunInfo]), profiles ([ProfileAnalysis], every probe), pooled (the profiles the
    layout pools), pool (Pool), fits, failed ([(path, reason)] of skipped runs), notes."""
    _results = "pool"

    def __init__(self, layout=None, probe: ProbeConfig | None = None, cg=None):
        probe = probe or ProbeConfig()
        self.probe = probe if cg is None else probe.replace(cg=cg)
        self.layout = layout or layouts.x_windows(self.probe.n_x_windows)
        self.runs, self.profiles, self.failed, self.notes = [], [], [], []
        self.pool = None

    def compute(self, paths, progress=True, mapper=None):
        """mapper: None (here) or a postproc.parallel mapper (DaskMap: the runs and their frames
        over Dask workers); both give the same numbers.  Returns self."""
        from tqdm.auto import tqdm
        from .parallel import Serial
        mapper = mapper or Serial()
        self.runs, self.profiles, self.failed, self.notes = [], [], [], []
        paths = list(paths)
        done = mapper.map(lambda p: self._one_run(p, mapper), paths)
        seen = {}
        for info, profs, notes, failure in tqdm(done, total=len(paths), desc="runs", disable=not progress):
            self.notes.extend(notes)
            if failure:
                self.failed.append(failure)
            if info is None:
                continue
            n = info.name        # figure and table names must be unique
            seen[n] = seen.get(n, 0) + 1
            if seen[n] > 1:
                info.name = "%s_%d" % (n, seen[n])
                if "name" in info.row:
                    info.row["name"] = info.name
                for pa in profs:
                    pa.results.meta["name"] = info.name + pa.meta["name"][len(n):]
            self.runs.append(info)
            self.profiles.extend(profs)
        if not self.profiles:
            if self.layout.strict:
                raise ValueError("no profile could be computed: " + "; ".join(self.notes))
            raise ValueError("no run could be analysed: " + "; ".join("%s (%s)" % f for f in self.failed))
        return self.fit(self.profiles)

    def fit(self, profiles):
        """The fits across analysed profiles (compute() calls it; ProfileAnalysis objects, or
        anything with their rheology, scaling, partition_fit, meta, probe): the layout's pooled
        ones through pool_fits.  Returns self."""
        self.profiles = list(profiles)
        self.pooled = [pa for pa in self.profiles if self.layout.pools(getattr(pa, "probe", None))]
        self.pool = pool_fits(self.pooled, self.probe, self.layout.scaling_fits)
        self.fits = self.pool.fits
        return self

    def _one_run(self, path, mapper):
        """(RunInfo, [ProfileAnalysis], notes, failure): a broken run of a non-strict layout is
        (path, reason) and does not stop the study; a strict layout raises its errors (a bad
        position) and notes a probe that could not be analysed."""
        profs, notes, info = [], [], None
        try:
            with open_run(path) as run:
                if run.n_frames == 0:
                    raise ValueError("%s: the run has no complete frame" % path)
                info = RunInfo.of(run, path)
                probes, notes = self.layout.probes(run, self.probe)
                info.row = self.layout.run_row(run, info, probes, self.probe)
                for pb in probes:
                    try:
                        profs.append(analyse_probe(run, info, pb, self.probe, mapper))
                    except (ValueError, RuntimeError) as e:
                        if not self.layout.strict:
                            raise
                        notes.append("%s %s: %s" % (info.name, pb.label, e))
        except Exception as e:
            if self.layout.strict:
                raise
            return (info if profs else None), profs, notes, (os.fspath(path), "%s: %s" % (type(e).__name__, e))
        return info, profs, notes, None

    def select(self, kind="centre", when="steady", run=None):
        """The profiles of one kind and time set (and run)."""
        return [p for p in self.profiles if p.kind == kind and p.when == when and (run is None or p.run == run)]

    @computed_property
    def transitions(self):
        return self.pool.transitions

    @computed_property
    def rheology_points(self):
        return self.pool.rheology_points

    @computed_property
    def rheology_runs(self):
        return self.pool.rheology_runs

    def write_report(self, out):
        """The layout's report in the folder out (markdown, JSON, CSV, PNG); its path."""
        self._require()
        if self.layout.report == "positions":
            from .positions import write_report
            return write_report(self, out)
        return write_study_report(self, out)


# ------------------------------------------------------------------ the study report
def _fmt_est(pa, name):
    """A per-probe fitted constant for the report: value when determined, else its status."""
    f = pa.partition_fit
    if f is None or name not in f.estimates:
        return "-"
    e = f.estimates[name]
    return fmt(e.fit_value) if e.determined else e.status


def _t_window(r):
    return "%s-%s" % (fmt(r["t_window_s"][0]), fmt(r["t_window_s"][1]))


RUN_COLUMNS = [
    Column("run", lambda r: r["name"]), col("f [Hz]", "frequency_hz"), col("a [mm]", "amplitude_m", scale=1e3),
    col("Gamma", "Gamma"), Column("frames", lambda r: "%d" % r["n_frames"]), Column("t window [s]", _t_window),
    col("h/d", "h_over_d"), col("<V> [m/s]", "mean_velocity_m_s"), col("<V>/sqrt(gd)", "scaled_velocity"),
    col("median I", "I_median"), col("median mu", "mu_median"),
    Column("k_t", lambda r: _fmt_est(r["_pa"], "k_t")), Column("k (eq. 4.17)", lambda r: _fmt_est(r["_pa"], "k")),
    col("undersize recovery", "undersize_recovery"), col("Newton eff.", "newton_efficiency"),
    col("passage rate [1/(s m^2)]", "passage_rate_small_per_s_m2"),
]

TRANSITION_COLUMNS = [
    Column("run", lambda r: str(r["name"])), col("f [Hz]", "frequency_hz"), col("a [mm]", "amplitude_m", scale=1e3),
    col("Gamma", "Gamma"), Column("measured I range", lambda r: "%s-%s" % (fmt(r.get("I_min")), fmt(r.get("I_max")))),
    Column("bed share QS / dense / inertial (by phi)", lambda r: " / ".join(
        fmt(r.get(k), ".2f") for k in ("share_quasi_static", "share_dense", "share_inertial"))),
    Column("QS->dense (model, printed)", lambda r: fmt(r["_tr"]["printed"].quasi_static_to_dense)),
    Column("dense->inertial (model, printed)", lambda r: fmt(r["_tr"]["printed"].dense_to_inertial)),
    Column("QS->dense (consistent)", lambda r: fmt(r["_tr"]["consistent"].quasi_static_to_dense)),
    Column("dense->inertial (consistent)", lambda r: fmt(r["_tr"]["consistent"].dense_to_inertial)),
]


def write_study_report(st, out):
    """The study report of whole / x-window layouts: report.md, summary.json, fits.json, PNGs."""
    os.makedirs(out, exist_ok=True)
    probe = {k: ("second half of the run" if k == "t_start_s" else "last frame") if v is None
             and k in ("t_start_s", "t_end_s") else v for k, v in asdict(st.probe).items()}
    L = ["# Study report", "", "Generated by `screenflow post study` (postproc.study). Probe: %s." % (
        ", ".join("%s = %s" % kv for kv in probe.items())), "",
         "Fitted numbers are given as value [%d %% interval] when determined; otherwise the "
         "status says why there is no number: *at a bound* (the fit stopped on a limit of "
         "its range) or *not identifiable* (the data do not fix it). Bootstrap intervals "
         "resample whole runs." % 95, ""]
    if st.failed:
        L += ["**Runs that could not be analysed:**", ""] + ["- `%s`: %s" % f for f in st.failed] + [""]
    unfinished = [pa.meta["name"] for pa in st.profiles if pa.meta.get("status") != "finished"]
    if unfinished:
        L += ["**Not finished (running or failed) when analysed:** " + ", ".join(unfinished), ""]
    rows = [dict(pa.row(), _pa=pa) for pa in st.profiles]
    L += ["## Runs", ""] + table(RUN_COLUMNS, rows)
    L += ["", "## Transition inertial numbers (Tables 5.1 / 5.2 analogues)", "",
          "Measured: the range of I over the bed and the share of bed points in each phi regime "
          "(quasi-static phi >= 0.58, dense 0.4-0.58, inertial < 0.4). Model: the chapter-4 mu(I) "
          "(eq. 4.31, Table 4.1 constants, k_t and the collisional prefactor k of eq. 4.17 fitted per "
          "run to the measured tau(z)). Thesis base case: 0.018 (quasi-static -> dense) and 0.49 (dense -> "
          "inertial). The consistent variant (p_c = tau_c/3) has no maximum with these constants.", ""]
    L += table(TRANSITION_COLUMNS, [dict(r, _tr=st.transitions[r["name"]]) for r in rows
                                    if r["name"] in st.transitions])
    L += fits_table(st)
    L += figure_section(study_figures(st.profiles, st.pool, out))
    path = os.path.join(out, "report.md")
    write_text(path, "\n".join(L) + "\n")
    write_json(os.path.join(out, "summary.json"), [pa.row() for pa in st.profiles], default=float)
    write_json(os.path.join(out, "fits.json"), {
        name: ({"error": str(f)} if isinstance(f, Exception) else f.result.as_dict())
        for name, f in st.fits.items()}, default=float)
    return path


def fits_table(st):
    """The study report's "Fits across runs" section: each parameter as value [interval] when
    determined, else its status; source and published values from the law table."""
    L = ["", "## Fits across runs", ""]
    cells = []
    for name, fit in st.fits.items():
        law = _law_of(name)
        src = law.source if law else ""
        ref = law.reference if law else reference.text(name)
        if isinstance(fit, Exception):
            cells.append([name, "not fitted: %s" % fit, "-", "-", src, ref])
            continue
        ps = ", ".join("%s = %s" % (k, e.text()) for k, e in fit.estimates.items())
        nruns = len(np.unique(st.rheology_runs)) if law else fit.result.n_points
        cells.append([name, ps, fmt(fit.r2), "%d (%d)" % (fit.result.n_points, nruns), src, ref])
    from ._util import markdown_table
    return L + markdown_table(["fit", "parameters: value [95 % interval] or status", "R^2", "points (runs)",
                               "source", "thesis"], cells)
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
