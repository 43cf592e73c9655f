"""Position-resolved analysis of a run open along the flow, as the thesis did (ch. 3-5).

The thesis took its averages at positions along the deck (Fig. 3.2a) across the width (Fig. 3.5),
at t = 1.5 s (Fig. 4.3) and at steady flow.  `PositionStudy(PositionsConfig(...)).compute(paths)`
does that for one or more run files (the full screen, the open strip):

- depth profiles at positions x along the screen, each a CG average over a window of length
  `x_length_m` along x and, across, over the central `central_width_m` of the width (away from
  the side walls; the whole cell if the run is periodic across), plus one profile in a band of
  `wall_band_m` at the y = 0 side wall; each at one instant (frames within +-dt of `t_instant_s`)
  and time-averaged over the steady part (t >= t0);
- per profile: phi(z) and u(z) of the mixture and per constituent, I(z), mu(I), the regime layers
  by phi and by I (thesis thresholds), the stress partition fit (postproc.partition), h, <V>,
  the passage rate through the deck under the window (from /passage) and the segregation of the
  two sizes; the profile rheology is postproc.study.RunAnalysis.analyse_view, the same as
  `screenflow study`;
- pooled over positions (and runs): the scaling fits of Figs 3.6-3.7, phi(I) eq. 4.10 and mu(I),
  each with its interval and a status (determined / at a bound / not identifiable);
- `compare_scenes`: the open strip against the full screen's centre at the same x, differences
  against the scatter of the time-block means (or of repeated runs when several files are given).

Screen coordinates throughout (x down-slope from the feed end, y across from the y = 0 side wall,
z normal to the deck), lab frame, SI units.
"""
from __future__ import annotations

import json
import math
import os
import warnings
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from . import figures, partition, reference, rheology, scaling, screening
from . import probes as layouts
from .io import open_run
from screenlib.schema import PASSAGE_THROUGH
from .report import cfg_get, figure_section, fmt, json_default, jsonable, write_csv, write_text
from .study import ProbeConfig, RunAnalysis, pool_fits, scaling_fits, study_figures
from .study_config import PositionsConfig, parse_positions  # noqa: F401 (parse_positions: re-exported)

REGIMES = ("quasi-static", "dense", "inertial")



# PositionsConfig: the layout's settings, their flags and checks (postproc/study_config.py)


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


def passage_rate(passage, t0, t1, x_window=None, y_window=None, n_species=2):
    """Passage through the apertures (/passage rows of kind PASSAGE_THROUGH) in t0 <= t <= t1
    removed under the window (screen coordinates): rate per deck area [1/(s m^2)] per species
    (the local screening rate).  passage: Run.screen_passage (the stored log is in the lab
    frame, 20 mm off along x on the open strip: refused)."""
    if passage is None or t1 <= t0:
        return np.full(n_species, np.nan)
    if passage.get("frame") != "screen":
        raise ValueError("passage_rate: the passage positions must be in screen coordinates "
                         "(Run.screen_passage), not the stored lab-frame log (Run.passage)")
    t, sp, kind, pos = (np.asarray(passage[k]) for k in ("time", "species", "kind", "pos"))
    sel = (t >= t0) & (t <= t1) & (kind == PASSAGE_THROUGH)
    area = 1.0
    for a, w in ((0, x_window), (1, y_window)):
        if w is not None:
            sel &= (pos[:, a] >= w[0]) & (pos[:, a] < w[1]) if len(pos) else sel
            area *= w[1] - w[0]
    return np.array([np.sum(sel & (sp == s)) for s in range(n_species)], float) / ((t1 - t0) * area)


# ------------------------------------------------------------------ one profile
@dataclass
class PositionProfile:
    """One depth profile at one position and time set (analysis in .analysis, a RunAnalysis)."""
    run: str
    label: str
    kind: str               # "centre" or "wall"
    when: str               # "steady" or "instant"
    x_m: float
    x_window: tuple
    y_window: tuple
    analysis: RunAnalysis
    extras: dict
    block_values: list      # [(h, <V>, phi_bed_mean)] per time block (steady only)

    @property
    def name(self):
        return str(self.analysis.meta["name"])

    def row(self):
        """The profile's numbers (dict, SI units) for the tables and summary.json."""
        s = self.analysis.summary()
        r = {"run": self.run, "label": self.label, "kind": self.kind, "when": self.when,
             "x_m": self.x_m, "x_window_m": list(self.x_window), "y_window_m": list(self.y_window),
             "n_frames": s["n_frames"], "t_window_s": list(s["t_window_s"]), "d_mean_m": s["d_mean_m"]}
        for k in ("h_m", "h_over_d", "mean_velocity_m_s", "scaled_velocity", "q_star", "I_min", "I_max",
                  "I_median", "mu_median", "phi_max_measured", "share_quasi_static", "share_dense",
                  "share_inertial", "k_t", "k_t_stderr", "k", "k_stderr"):
            r[k] = s.get(k, float("nan"))
        r["sqrt_q_star"] = math.sqrt(r["q_star"]) if np.isfinite(r["q_star"]) and r["q_star"] > 0 else float("nan")
        r.update({k: v for k, v in self.extras.items() if not k.startswith("_")})
        if len(self.block_values) >= 2:
            b = np.asarray(self.block_values, float)
            with warnings.catch_warnings():      # blocks without a bed: NaN
                warnings.simplefilter("ignore", RuntimeWarning)
                se = np.nanstd(b, axis=0, ddof=1) / math.sqrt(len(b))
            r["h_m_se"], r["mean_velocity_m_s_se"], r["phi_bed_mean_se"] = (float(v) for v in se)
        return r

    def table(self):
        """Columns of the per-position CSV: name -> (M,) array."""
        p, ra = self.analysis.profile, self.analysis
        z = np.asarray(p["z"])
        cols = {"z_m": z, "z_over_d": z / ra.meta["d_mean_m"], "phi": p["phi"]}
        for g, nm in enumerate(self.extras["_species"]):
            cols["phi_" + nm] = self.extras["_phi_s"][:, g]
            cols["u_x_" + nm + "_m_s"] = self.extras["_u_s"][:, g]
        cols["u_x_m_s"] = p["u"][:, 0]
        cols["shear_rate_1_s"] = p["shear_rate"] if np.ndim(p["shear_rate"]) == 1 else np.full(z.size, np.nan)
        P, tau = rheology.pressure_and_shear_stress(np.nan_to_num(p["stress"]))
        cols["pressure_Pa"], cols["shear_stress_Pa"] = P, tau
        I = np.full(z.size, np.nan)
        mu = np.full(z.size, np.nan)
        if ra.rheology is not None:
            idx = np.searchsorted(z, ra.rheology.z)
            I[idx], mu[idx] = ra.rheology.inertial_number, ra.rheology.effective_friction
        cols["I"], cols["mu"] = I, mu
        cols["regime_by_phi"] = np.where(p["phi"] > ra.probe.min_phi,
                                         partition.regime_by_volume_fraction(p["phi"]), -1)
        cols["regime_by_I"] = np.where(np.isfinite(I), partition.regime_by_inertial_number(np.nan_to_num(I, nan=1.0)), -1)
        return cols


def _z_grid(run, idx, xw, yw, probe):
    """Depths 0 .. (highest particle centre in the window over the first/last frames + a large
    diameter), spaced probe.dz_m; probe.z_max_m > 0 fixes the top."""
    rmax = float(np.max(run.species["radius"]))
    top = probe.z_max_m
    if top <= 0:
        top = 0.0
        for i in (idx[0], idx[len(idx) // 2], idx[-1]):
            p = np.asarray(run.frame(int(i)).to_screen().particles["pos"])
            if p.size:
                m = (p[:, 0] >= xw[0]) & (p[:, 0] <= xw[1]) & (p[:, 1] >= yw[0]) & (p[:, 1] <= yw[1])
                if m.any():
                    top = max(top, float(np.max(p[m, 2])))
        top += 2 * rmax
    return np.arange(0.0, max(top, 8 * probe.dz_m), probe.dz_m)


def profile_at(run, idx, x_window, y_window, probe, name, n_blocks=1, frame_map=None):
    """CG depth profile of frames idx over the window x_window x y_window, analysed as
    `screenflow study` does (RunAnalysis.analyse_view).  frame_map(path, view, idx): the
    per-frame CG computed elsewhere (postproc.cluster, Dask workers), None: here.  Returns
    (RunAnalysis, extras, blocks)."""
    from .cg import DepthProfile, time_average
    z = _z_grid(run, idx, x_window, y_window, probe)
    view = DepthProfile(z, x_window=tuple(x_window), y_window=tuple(y_window), config=probe.cg)
    nsp = len(run.species["radius"])
    solid = np.zeros(nsp)      # particle volume with the centre in the window, summed over frames

    def frames():
        for i in idx:
            fr = run.frame(int(i)).to_screen()
            pp = fr.particles
            pos = np.asarray(pp["pos"], float)
            m = ((pos[:, 0] >= x_window[0]) & (pos[:, 0] < x_window[1]) & (pos[:, 1] >= y_window[0])
                 & (pos[:, 1] < y_window[1])) if pos.size else np.zeros(0, bool)
            vol = 4.0 / 3.0 * np.pi * np.asarray(pp["radius"], float)[m] ** 3
            solid[:] += np.bincount(np.asarray(pp["species"])[m].astype(int), vol, minlength=nsp)[:nsp]
            yield fr
    if frame_map is None:
        view.compute_series(frames(), keep_series=n_blocks > 1)
    else:   # the CG on the workers; the particles' solid volume (cheap) read here
        for _ in frames():
            pass
        view.average(frame_map(run.path, view, idx), keep_series=n_blocks > 1)
    ra = RunAnalysis(probe)
    ra.analyse_view(run.path, z, view, run.species, run.config, status=run.status,
                    screen_area=float(x_window[1] - x_window[0]) * float(y_window[1] - y_window[0]))
    ra.meta["name"] = name
    names = [("small", "large")[g] if nsp == 2 else str(run.species["name"][g]) for g in range(nsp)]
    phi_s = np.zeros((z.size, nsp))
    u_s = np.full((z.size, nsp), np.nan)
    for g, pf in enumerate(view.partial[:nsp]):
        phi_s[:, g] = pf.volume_fraction
        u_s[:, g] = np.where(pf.volume_fraction > 1e-3, np.nan_to_num(pf.velocity[:, 0]), np.nan)
    ex = {"_species": names, "_phi_s": phi_s, "_u_s": u_s}
    phi = view.fields.volume_fraction
    bed = phi > probe.min_phi
    ex["h_integral_m"] = float(np.trapezoid(phi, z) / 0.55)   # CG solid depth at phi = 0.55 (z >= 0)
    # the particles' solid volume over the window area at phi = 0.55 (issue 11's first look)
    ex["h_particles_m"] = float(solid.sum() / len(idx) / ra.screen_area / 0.55)
    ex["small_volume_share_particles"] = float(solid[0] / solid.sum()) if solid.sum() > 0 else float("nan")
    s = ra.scaling
    hb = s.h if s is not None else float("nan")
    ex["phi_bed_mean"] = float(np.trapezoid(phi[z <= hb], z[z <= hb]) / hb) if np.isfinite(hb) and hb > 0 and np.sum(z <= hb) >= 2 else float("nan")
    for g, nm in enumerate(names):   # depth-averaged constituent velocity, weighted by its phi
        w = phi_s[bed, g]
        ex["mean_velocity_%s_m_s" % nm] = float(np.sum(w * np.nan_to_num(u_s[bed, g])) / np.sum(w)) if w.sum() > 0 else float("nan")
    if nsp >= 2:
        ex.update(segregation(z, phi_s[:, 0], phi_s[:, 1]))
    codes = partition.regime_by_volume_fraction(phi[bed])
    ex["layers_by_phi"] = regime_layers(z[bed], codes)
    ex["thickness_by_phi_m"] = layer_thickness(ex["layers_by_phi"])
    r = ra.rheology
    if r is not None and np.any(r.valid):
        v = r.valid
        ex["layers_by_I"] = regime_layers(r.z[v], partition.regime_by_inertial_number(r.inertial_number[v]))
    else:
        ex["layers_by_I"] = []
    ex["thickness_by_I_m"] = layer_thickness(ex["layers_by_I"])
    if ra.partition_fit is not None:
        ex["partition_status"] = dict(ra.partition_fit.status)
    if ra.partition is not None:
        ex["dominant_shear"] = {k: [list(map(float, seg)) for seg in v] for k, v in
                                ra.partition.dominance_ranges("shear").items()}
    blocks = []
    if n_blocks > 1 and len(view.series) >= n_blocks:
        for part in np.array_split(np.arange(len(view.series)), n_blocks):
            f = time_average([view.series[i][1] for i in part])
            try:
                sp = scaling.scaling_from_profile({"z": z, "phi": f.volume_fraction,
                                                   "u": np.nan_to_num(f.velocity)}, ra.meta["d_mean_m"],
                                                  method=probe.bed_method)
                pm = f.volume_fraction[z <= sp.h]
                blocks.append((sp.h, sp.mean_velocity, float(np.trapezoid(pm, z[z <= sp.h]) / sp.h)
                               if pm.size >= 2 and sp.h > 0 else float("nan")))
            except ValueError:
                blocks.append((np.nan, np.nan, np.nan))
        view.series = []
    return ra, ex, blocks


# ------------------------------------------------------------------ the study
class PositionStudy:
    """Profiles at positions along the screen of one or more runs, pooled fits, report."""

    def __init__(self, config: PositionsConfig | None = None):
        self.config = (config or PositionsConfig()).check()

    def compute(self, paths, progress=True, mapper=None):
        """mapper: None (serial) or a postproc.cluster.ClusterMap: each profile's frames are
        coarse-grained on the Dask workers (runs one after the other); the same numbers."""
        from tqdm.auto import tqdm
        self.profiles, self.runs, self.notes = [], [], []
        paths = list(paths)
        frame_map = None
        if mapper is not None:
            mapper.n_runs = 1          # one profile's frames at a time: spread over every worker
            frame_map = mapper.frame_map
        for p in tqdm(paths, desc="runs", disable=not progress):
            self._one_run(p, progress, frame_map)
        if not self.profiles:
            raise ValueError("no profile could be computed: " + "; ".join(self.notes))
        self._pool()
        return self

    def _one_run(self, path, progress, frame_map=None):
        from tqdm.auto import tqdm
        c, pr = self.config, self.config.probe
        with open_run(path) as run:
            if run.n_frames == 0:
                raise ValueError("%s: the run has no complete frame" % path)
            times = np.asarray(run.times)
            probes, notes = layouts.positions(run, c)      # the layout: errors for bad positions first
            self.notes.extend(notes)
            L, W, _ = run.deck
            y0, y1 = 0.0, W
            yc = layouts.central_band(run, c)
            idx_s = [p.frames for p in probes if p.when == "steady"][0]
            rname = str(cfg_get(run.config, "name", default=os.path.splitext(os.path.basename(os.fspath(path)))[0]))
            names = [r["name"] for r in self.runs]
            if rname in names:
                rname = "%s_%d" % (rname, len(names) + 1)
            passage = run.screen_passage
            fed = run.fed(int(idx_s[-1]))
            nsp = len(run.species["radius"])
            rinfo = {"name": rname, "path": os.fspath(path), "status": run.status,
                     "scene": cfg_get(run.config, "scene", "kind", default="?"),
                     "frequency_hz": float(cfg_get(run.config, "vibration", "frequency_hz", default=np.nan)),
                     "amplitude_m": float(cfg_get(run.config, "vibration", "amplitude_m", default=np.nan)),
                     "deck_length_m": L, "deck_width_m": W, "central_band_m": list(yc),
                     "t_steady_s": [float(times[idx_s[0]]), float(times[idx_s[-1]])],
                     "n_frames_steady": int(len(idx_s)), "t_last_frame_s": float(times[-1]),
                     "fed": None if fed is None else [int(v) for v in fed]}
            ts0, ts1 = rinfo["t_steady_s"]
            if passage is not None and fed is not None and len(fed) >= 2 and min(fed[:2]) > 0:
                rinfo.update(asdict(screening.screening_summary(passage, fed)))
            # passage along the whole deck (full width): 10 bins of L/10
            edges = np.linspace(0.0, L, 11)
            rinfo["passage_along_x"] = {
                "x_edges_m": edges.tolist(),
                "rate_per_s_m2": [passage_rate(passage, ts0, ts1, (a, b), (y0, y1), nsp).tolist()
                                  for a, b in zip(edges[:-1], edges[1:])]}
            self.runs.append(rinfo)
            bar = tqdm(total=len(probes), desc="profiles", disable=not progress, leave=False)
            for pb in probes:
                try:
                    ra, ex, blocks = profile_at(run, pb.frames, pb.x_window, pb.y_window, pr,
                                                "%s_%s" % (rname, pb.label),
                                                n_blocks=c.n_blocks if pb.when == "steady" else 1,
                                                frame_map=frame_map)
                except (ValueError, RuntimeError) as e:
                    self.notes.append("%s %s: %s" % (rname, pb.label, e))
                    bar.update()
                    continue
                t0, t1 = pb.passage_span or ra.meta["t_window_s"]
                rate = passage_rate(passage, t0, t1, pb.x_window, pb.y_window, nsp)
                ex["passage_rate_small_per_s_m2"] = float(rate[0])
                if nsp > 1:
                    ex["passage_rate_large_per_s_m2"] = float(rate[1])
                self.profiles.append(PositionProfile(rname, pb.label, pb.kind, pb.when, pb.x_m, pb.x_window,
                                                     pb.y_window, ra, ex, blocks))
                bar.update()
            bar.close()

    def select(self, kind="centre", when="steady", run=None):
        return [p for p in self.profiles if p.kind == kind and p.when == when and (run is None or p.run == run)]

    def _pool(self):
        """Fits across the steady centre profiles of all runs (study.pool_fits, the same fits as
        `screenflow study`), plus the scaling against h_part; statuses: fitting.Estimate."""
        self.pool = pool_fits([p.analysis for p in self.select()], self.config.probe)
        self.fits = self.pool.fits
        self.phi_I_data = None
        if not self.select():
            return
        # the same scaling with h_part (solid volume / area / 0.55): the threshold h of a sparse
        # layer of beads is its one-bead thickness whatever its coverage, h_part is not
        rows = [dict(r, h_part_over_d=r["h_particles_m"] / r["d_mean_m"]) for r in
                (p.row() for p in self.select() if p.analysis.scaling is not None)]
        self.fits.update(scaling_fits(rows, ("scaling_velocity_h_part", "scaling_flow_rate_h_part")))
        if self.pool.rheology_points is not None:
            I, mu, phi = self.pool.rheology_points
            info = {"n_points": int(I.size)}
            if I.size:
                info.update(I_min=float(I.min()), I_max=float(I.max()),
                            I_decades=float(np.log10(I.max() / I.min())) if I.min() > 0 else float("nan"),
                            phi_min=float(phi.min()), phi_max=float(phi.max()))
            f = self.fits.get("phi_exponential")
            if f is not None and not isinstance(f, Exception):
                cov = f.result.covariance
                sd = np.sqrt(np.clip(np.diag(cov), 1e-300, None))
                with np.errstate(invalid="ignore", divide="ignore"):
                    corr = cov / np.outer(sd, sd)
                info["corr_b_c"] = float(corr[1, 2]) if np.all(np.isfinite(corr)) else float("nan")
                info["corr_phi_max_b"] = float(corr[0, 1]) if np.all(np.isfinite(corr)) else float("nan")
            self.phi_I_data = info

    # ------------------------------------------------------------------ output
    def summary(self):
        return {"config": jsonable(asdict(self.config)), "runs": self.runs, "notes": self.notes,
                "profiles": [jsonable(p.row()) for p in self.profiles],
                "fits": {k: {n: dict(e.as_dict(), thesis=reference.value(k, n)) for n, e in f.estimates.items()}
                         for k, f in self.fits.items() if not isinstance(f, Exception)},
                "fits_failed": {k: str(f) for k, f in self.fits.items() if isinstance(f, Exception)},
                "phi_of_I_data": getattr(self, "phi_I_data", None)}

    def write_report(self, out):
        os.makedirs(out, exist_ok=True)
        c = self.config
        d_ref = 4e-3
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
                 c.t_instant_s, c.instant_half_window_s, fmt(c.probe.t_start_s), c.probe.width_m * 1e3,
                 c.probe.cg.cutoff, c.probe.dz_m * 1e3, c.probe.bed_method,
                 100 * c.probe.width_m / (c.wall_band_m * math.sqrt(2 * math.pi))), ""]
        if self.notes:
            L += ["**Notes:**", ""] + ["- " + n for n in self.notes] + [""]
        L += ["## Runs", "", "| run | scene | status | f [Hz] | a [mm] | steady window [s] | frames | last frame [s] | undersize recovery | Newton eff. |",
              "|---|---|---|---|---|---|---|---|---|---|"]
        for r in self.runs:
            L.append("| %s | %s | %s | %s | %s | %s-%s | %d | %s | %s | %s |" % (
                r["name"], r["scene"], r["status"], fmt(r["frequency_hz"]), fmt(r["amplitude_m"] * 1e3),
                fmt(r["t_steady_s"][0]), fmt(r["t_steady_s"][1]), r["n_frames_steady"], fmt(r["t_last_frame_s"]),
                fmt(r.get("undersize_recovery")), fmt(r.get("newton_efficiency"))))
        for when in ("steady", "instant"):
            rows = [p.row() for p in self.profiles if p.when == when]
            if not rows:
                continue
            L += ["", "## Along x, %s (centre band; wall band last)" % (
                "time-averaged over the steady window" if when == "steady" else "at t = %g s" % c.t_instant_s), "",
                "| run | profile | x [mm] | frames | h [mm] | h_int [mm] | h_part [mm] | h/d | <V> [m/s] | <V> small / large [m/s] | "
                "<V>/sqrt(gd) | sqrt(Q*) | mean phi in bed | max phi | passage small [1/(s m^2)] | z_c small / large [mm] | "
                "segregation S | small share | median I | median mu |",
                "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
            rows.sort(key=lambda r: (r["run"], r["kind"] != "centre", r["x_m"]))
            for r in rows:
                L.append("| %s | %s | %s | %d | %s | %s | %s | %s | %s | %s / %s | %s | %s | %s | %s | %s | %s / %s | %s | %s | %s | %s |" % (
                    r["run"], r["kind"], fmt(r["x_m"] * 1e3), r["n_frames"], _pm(r["h_m"], r.get("h_m_se"), 1e3),
                    fmt(r["h_integral_m"] * 1e3), fmt(r["h_particles_m"] * 1e3), fmt(r["h_over_d"]), _pm(r["mean_velocity_m_s"], r.get("mean_velocity_m_s_se")),
                    fmt(r.get("mean_velocity_small_m_s")), fmt(r.get("mean_velocity_large_m_s")),
                    fmt(r["scaled_velocity"]), fmt(r["sqrt_q_star"]), fmt(r.get("phi_bed_mean")),
                    fmt(r["phi_max_measured"]), fmt(r.get("passage_rate_small_per_s_m2")),
                    fmt(_mm(r.get("z_com_small"))), fmt(_mm(r.get("z_com_large"))), fmt(r.get("segregation_index"), ".2f"),
                    fmt(r.get("small_volume_share"), ".2f"), fmt(r["I_median"]), fmt(r["mu_median"])))
        L += ["", "Values +- are the standard error of the mean over %d time blocks of the steady window." % c.n_blocks,
              "", "## Regime layers (steady; thesis thresholds: phi >= 0.58 quasi-static, 0.4-0.58 dense, < 0.4 "
              "inertial; I <= 0.018 quasi-static, 0.018-0.5 dense, > 0.5 inertial)", "",
              "| run | profile | x [mm] | by phi: QS / dense / inertial [mm] | layers by phi (from the deck) | by I: QS / dense / inertial [mm] | layers by I |",
              "|---|---|---|---|---|---|---|"]
        for p in self.profiles:
            if p.when != "steady":
                continue
            e = p.extras
            L.append("| %s | %s | %s | %s | %s | %s | %s |" % (
                p.run, p.kind, fmt(p.x_m * 1e3), _thick(e["thickness_by_phi_m"]), _layers(e["layers_by_phi"]),
                _thick(e["thickness_by_I_m"]), _layers(e["layers_by_I"])))
        L += ["", "## Stress partition (eq. 4.16-4.31, k_t and k fitted per profile; Figs 5.1-5.3)", "",
              "| run | profile | x [mm] | k_t | k (eq. 4.17) | dominant shear component (z ranges, mm) |", "|---|---|---|---|---|---|"]
        for p in self.profiles:
            if p.when != "steady":
                continue
            r = p.row()
            dom = p.extras.get("dominant_shear")
            L.append("| %s | %s | %s | %s | %s | %s |" % (
                p.run, p.kind, fmt(p.x_m * 1e3), _pm(r.get("k_t"), r.get("k_t_stderr")) + _st(p, "k_t"),
                _pm(r.get("k"), r.get("k_stderr")) + _st(p, "k"),
                "not fitted (too few sheared bed points below phi_c)" if p.analysis.partition_fit is None else
                "; ".join("%s %s" % (k, ", ".join("%.1f-%.1f" % (a * 1e3, b * 1e3) for a, b in v)) for k, v in (dom or {}).items()) or "-"))
        L += ["", "## Pooled fits (steady centre profiles of all positions and runs)", "",
              "Status (fitting.parameter_status, the one rule of every table and figure): 'at a bound' = "
              "the value sits on a bound of the fit; 'not identifiable' = its 95 % interval is not finite "
              "or its half-width reaches |value|.", "",
              "| fit | parameter | value | 95 % interval | stderr | status | thesis |", "|---|---|---|---|---|---|---|"]
        for k, f in self.fits.items():
            if isinstance(f, Exception):
                continue
            for n, e in f.estimates.items():
                L.append("| %s | %s | %s | %s .. %s | %s | %s | %s |" % (
                    k, n, fmt(e.fit_value, ".4g"), fmt(e.ci[0], ".4g"), fmt(e.ci[1], ".4g"), fmt(e.stderr),
                    e.status, fmt(reference.value(k, n))))
        for k, f in self.fits.items():
            if isinstance(f, Exception):
                L.append("| %s | - | not fitted: %s | | | | %s |" % (k, f, reference.text(k)))
        pi = getattr(self, "phi_I_data", None)
        if pi:
            L += ["", "phi(I) data: %d dense points (phi > %g, z > w), I = %s..%s (%s decades), phi = %s..%s%s. "
                  "The thesis's fit spans I ~ 1e-3..1 (3 decades); b and c are separated only if I spans "
                  "well over one decade (their correlation is given)." % (
                      pi["n_points"], c.probe.fit_min_phi, fmt(pi.get("I_min")), fmt(pi.get("I_max")),
                      fmt(pi.get("I_decades"), ".2f"), fmt(pi.get("phi_min")), fmt(pi.get("phi_max")),
                      "; corr(b, c) = %s, corr(phi_max, b) = %s" % (fmt(pi.get("corr_b_c"), ".3f"), fmt(pi.get("corr_phi_max_b"), ".3f"))
                      if "corr_b_c" in pi else "")]
        L += ["", "## Passage through the deck along x (full width, steady window)", "",
              "| run | x [mm] | small [1/(s m^2)] | large [1/(s m^2)] |", "|---|---|---|---|"]
        for r in self.runs:
            pa = r["passage_along_x"]
            e = pa["x_edges_m"]
            for i, rate in enumerate(pa["rate_per_s_m2"]):
                L.append("| %s | %s-%s | %s | %s |" % (r["name"], fmt(e[i] * 1e3), fmt(e[i + 1] * 1e3),
                                                      fmt(rate[0]), fmt(rate[1] if len(rate) > 1 else None)))
        L += figure_section(self._figures(out))
        csvs = self._csvs(out)
        L += ["## Files", "", "Per-profile CSV (z, phi, phi and u_x per constituent, shear rate, P, tau, I, mu, "
              "regime codes 0/1/2 = quasi-static/dense/inertial, -1 = outside the bed): " +
              ", ".join("`%s`" % os.path.basename(f) for f in csvs), ""]
        path = os.path.join(out, "report.md")
        write_text(path, "\n".join(L) + "\n")
        write_text(os.path.join(out, "summary.json"), json.dumps(self.summary(), indent=1, default=json_default))
        return path

    def _csvs(self, out):
        return [write_csv(os.path.join(out, "profile_%s.csv" % p.name), p.table()) for p in self.profiles]

    def _figures(self, out):
        """Per position (study.study_figures: phi, u, stresses; plus per-constituent u), the along-x
        figure, the position overlays, the scaling plots (Figs 3.6-3.7), phi(I) and mu(I)."""
        figs = study_figures([p.analysis for p in self.select()], self.pool, out) if self.select() else []
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
        for p in self.profiles:
            if p.when != "steady":
                continue
            ra = p.analysis
            d = ra.meta["d_mean_m"]
            fn = os.path.join(out, "velocity_species_%s.png" % p.name)
            try:
                figures.velocity_profile_figure(ra.profile["z"], ra.profile["u"][:, 0], d, species={
                    nm: p.extras["_u_s"][:, g] for g, nm in enumerate(p.extras["_species"])}, path=fn)
                figs.append(("u_x per constituent, %s" % p.name, fn))
            except (ValueError, RuntimeError) as e:
                self.notes.append("figure %s: %s" % (fn, e))
        for run in [r["name"] for r in self.runs]:
            for when in ("steady", "instant"):
                ps = [p for p in self.profiles if p.run == run and p.when == when]
                if not ps:
                    continue
                fig = Figure(figsize=(8, 3.6), layout="constrained")
                FigureCanvasAgg(fig)
                ax1, ax2 = fig.subplots(1, 2, sharey=True)
                for k, p in enumerate(ps):
                    pr = p.analysis.profile
                    st = "--" if p.kind == "wall" else "-"
                    lab = "%s x = %g mm" % (p.kind, p.x_m * 1e3)
                    ax1.plot(pr["phi"], pr["z"] * 1e3, st, color="C%d" % k, label=lab)
                    ax2.plot(pr["u"][:, 0], pr["z"] * 1e3, st, color="C%d" % k, label=lab)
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
        for k, r in enumerate(self.runs):
            ps = sorted(self.select(run=r["name"]), key=lambda p: p.x_m)
            if ps:
                rows = [p.row() for p in ps]
                x = [q["x_m"] * 1e3 for q in rows]
                axs[0].plot(x, [q["h_m"] * 1e3 for q in rows], "o-", color="C%d" % k, label="%s h" % r["name"])
                axs[0].plot(x, [q["h_integral_m"] * 1e3 for q in rows], "s--", color="C%d" % k, label="h_int")
                axs[1].plot(x, [q["mean_velocity_m_s"] for q in rows], "o-", color="C%d" % k, label=r["name"])
                axs[3].plot(x, [q.get("segregation_index", np.nan) for q in rows], "o-", color="C%d" % k)
            pa = r["passage_along_x"]
            e = np.asarray(pa["x_edges_m"]) * 1e3
            axs[2].step(e[:-1], [v[0] for v in pa["rate_per_s_m2"]], where="post", color="C%d" % k, label=r["name"])
        axs[0].set_ylabel("h [mm]"); axs[1].set_ylabel(r"$\langle V\rangle$ [m/s]")
        axs[2].set_ylabel("small passage [1/(s m$^2$)]"); axs[3].set_ylabel("segregation S")
        axs[2].set_xlabel("x [mm]"); axs[3].set_xlabel("x [mm]")
        axs[0].legend(fontsize=6); axs[1].legend(fontsize=6)
        fn = os.path.join(out, "along_x.png")
        figures.save_figure(fig, fn)
        figs.append(("h(x), <V>(x), passage along x, segregation (steady)", fn))
        # Fig. 3.6 (flow rate) with the run as group; study_figures gives Fig. 3.7
        ps = [p for p in self.select() if p.analysis.scaling is not None]
        if len(ps) >= 2:
            rows = [p.row() for p in ps]
            f = self.fits.get("scaling_flow_rate")
            fn = os.path.join(out, "scaling_flow_rate.png")
            try:
                figures.scaling_figure([q["h_over_d"] for q in rows], [q["sqrt_q_star"] for q in rows],
                                       fit=None if isinstance(f, Exception) else f, kind="flow_rate",
                                       groups=[q["run"] for q in rows], path=fn)
                figs.append(("sqrt(Q*) against h/d (Fig. 3.6)", fn))
            except (ValueError, RuntimeError, TypeError) as e:
                self.notes.append("figure %s: %s" % (fn, e))
            for kind, key in (("velocity", "scaled_velocity"), ("flow_rate", "sqrt_q_star")):
                f = self.fits.get("scaling_%s_h_part" % kind)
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
                    self.notes.append("figure %s: %s" % (fn, e))
        return [f for f in figs if f[1]]


# ------------------------------------------------------------------ section 4: strip vs full screen
def compare_scenes(full: PositionStudy, strip: PositionStudy, n_sigma=2.0):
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
            vf = np.array([p.row()[key] for p in pf], float)
            vs = np.array([p.row()[key] for p in ps], float)
            sf, ss = (_scatter(v, [p.row().get(se_key, np.nan) if se_key else _poisson_se(p) for p in g])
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
    r = p.row()
    rate = r.get("passage_rate_small_per_s_m2", np.nan)
    tw = r["t_window_s"]
    area = (p.x_window[1] - p.x_window[0]) * (p.y_window[1] - p.y_window[0])
    n = rate * (tw[1] - tw[0]) * area
    return float(rate / math.sqrt(n)) if n > 0 else float("nan")


def _on_common_z(pa, pb, fld):
    za, zb = pa.analysis.profile["z"], pb.analysis.profile["z"]
    top = min(za[-1], zb[-1])
    z = za[za <= top]
    ga = pa.analysis.profile[fld]
    gb = pb.analysis.profile[fld]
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
    st = p.extras.get("partition_status", {}).get(name)
    return "" if st is None else " (%s)" % st


def _thick(t):
    return " / ".join("%.1f" % (t[r] * 1e3) for r in REGIMES)


def _layers(layers):
    return "; ".join("%s %.1f-%.1f" % (r, lo * 1e3, hi * 1e3) for r, lo, hi in layers) or "-"


# ------------------------------------------------------------------ CLI glue (postproc.cli)
def run_cli(a, probe, mapper=None):
    """`screenflow study RUN.h5 ... --positions ...` (a: argparse namespace, probe: ProbeConfig,
    mapper: None or a postproc.cluster.ClusterMap for --cluster/--scheduler)."""
    import sys
    from .options import given
    if probe.t_start_s is None:       # --t0 left out: the layout's steady window (PositionsConfig)
        probe = probe.replace(t_start_s=PositionsConfig().probe.t_start_s)
    cfg = PositionsConfig(probe=probe, **given(PositionsConfig, a))   # the flags given (postproc.cli._guard)
    st = PositionStudy(cfg).compute(a.runs, mapper=mapper)
    path = st.write_report(a.out)
    print("report: %s (%d runs, %d profiles)" % (path, len(st.runs), len(st.profiles)))
    for r in st.select():
        q = r.row()
        print("  %s x = %5.0f mm  h = %.2f mm (h/d %.2f)  <V> = %.3f m/s" % (
            r.run, q["x_m"] * 1e3, q["h_m"] * 1e3, q["h_over_d"], q["mean_velocity_m_s"]))
    if a.compare_strip:
        strip = PositionStudy(replace(cfg, wall_x_m=float("nan"))).compute(a.compare_strip, mapper=mapper)
        strip.write_report(os.path.join(a.out, "strip"))
        cp = write_comparison(a.out, compare_scenes(st, strip), [r["name"] for r in st.runs],
                              [r["name"] for r in strip.runs])
        print("comparison: %s" % cp)
    for n in st.notes:
        print("note: %s" % n, file=sys.stderr)
    return 0
