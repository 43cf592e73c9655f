"""The slip at the deck (issue 19, item 3): basal and seated beads against the deck's velocity.

The basal layer's and the seated beads' velocity against the deck's, per x window and species,
frame by frame; and the base roughness of a deck.

    screenflow slip RUN.h5 [--positions X,X,... | --x-windows N] [--t0 T0] [--t1 T1] [--json OUT]
    s = Slip().compute(run)          # an open postproc.io.Run; s.result is a SlipResult

Frame (deck-relative).  Every frame is taken to screen coordinates (Frame.to_screen: x down the
slope from the plate's feed end, y across, z normal from the plate's mean top surface), then
the screen's rigid motion in the file (schema.SCREEN_FIELDS) is subtracted: positions minus
`screen/displacement`, velocities minus `screen/velocity`.  Both vibration methods store lab
positions and velocities and the screen's true motion (docs/scene.md, Motion: "moving" moves
the plate bodies; "frame" keeps them still, adds the inertial force to gravity and adds the
screen's displacement and velocity back on export), so the same subtraction gives the motion
relative to the deck in both.  After it the deck's top surface is z = 0 (the grid layout's
cross bars 2e-5 m lower) and the holes are where screenlib.geometry.hole_layout put them.

Definitions (SlipConfig holds every default):

* basal layer: beads whose centre is above the deck top (z >= 0: beads deeper than that are
  falling through an aperture; only the fines fit) and whose lowest point is within
  `basal_height` (default one small diameter) of it: z - r <= basal_height.  Per window and
  species: their number per deck area, their projected-area coverage n pi r^2 / area, and their
  mean x velocity relative to the deck u_base;
* surface layer: beads of the window whose top z + r is within `surface_depth` (default one
  large diameter) of the window's bed top, the `surface_quantile` (95 %) quantile of z + r
  (a quantile, so a lone bouncing bead does not define the surface); u_surface is their mean
  x velocity relative to the deck, all species; the slip ratio is u_base / u_surface (window
  means; 0 = the base moves with the deck, 1 = the bed slides as a plug);
* seated beads: a bead of radius r > a/2 over a square hole of side a resting on its four
  edges has its centre sqrt(r^2 - (a/2)^2) above the deck top (seat_height; the edges' contact
  points are the edge midpoints, a/2 from the centre).  A bead is seated when its centre lies
  over a hole's footprint and at most `seat_tolerance` above that height (Hertz overlaps: ~1e-6
  m at rest, 1e-5 - 5e-5 m in impacts of 0.2-1 m/s, geometry.plate_grid_boxes).  Per window: the
  fraction of its holes (centre in the window) holding one, the seated beads' x velocity
  relative to the deck, and their residence: episodes of one bead in one hole in consecutive
  frames (by particle id), resolved to the frame spacing; and how deep the basal beads whose
  centre is over a hole sit (`over_hole`: quantiles of their centre heights, against the seat);
* every per-frame quantity is a time series over the window (`series`); its window mean carries
  a standard error that allows for lag-1 autocorrelation (steady.mean_se), and its drift over
  the window (steady.drift, with the vibration terms when the frames resolve them) says how it
  changes in time.

Base roughness (`base_roughness`): R = sin(theta), theta the angle between the deck normal and
the contact normal of a bead resting in the deepest seat of the base (see roughness_sphere_base
for the reading of Jing, Kwok & Leung 2016 it rests on, and the assumption for a plate).
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import asdict, dataclass, field

import numpy as np

from ._util import json_default
from . import options
from .compute import Compute, computed_property
from .options import opt

# rest overlap of a seated bead, from the Hertz overlaps noted at geometry.plate_grid_boxes
SEAT_TOLERANCE = 1e-4          # [m]
SURFACE_QUANTILE = 0.95
# how deep the basal beads over a hole sink: these quantiles of their centre heights (a seated
# 5 mm bead at 1.785 mm, one resting on the bar beside the hole at up to r)
OVER_HOLE_QUANTILES = (0.01, 0.05, 0.25, 0.5)


def _positions(v):
    from .study_config import parse_positions
    return parse_positions(v)


def _finite_xs(v):
    from .study_config import _finite_xs as f
    return f(v)


@dataclass
class SlipConfig:
    """Where, when and how the slip at the deck is measured (lengths in m, times in s).  None:
    the default named in the help, read from the run or from the study's settings."""
    t_start_s: float | None = field(default=None, metadata=opt(
        "start of the time window [s] (default: the second half of the run, Run.window)",
        flag="--t0", type=float, finite=True))
    t_end_s: float | None = field(default=None, metadata=opt(
        "end of the time window [s] (default: the last frame)", flag="--t1", type=float, finite=True))
    stride: int = field(default=1, metadata=opt("every n-th frame of the window", at_least=1))
    n_x_windows: int | None = field(default=None, metadata=opt(
        "N equal windows along the plate (postproc.probes.x_windows) instead of the positions; "
        "1: the whole plate", flag="--x-windows", metavar="N", type=int, at_least=1))
    positions_m: tuple | None = field(default=None, metadata=opt(
        "window centres along x [m], e.g. 0.05,0.15,0.25,0.35 (default: the study's positions, "
        "study_config.PositionsConfig; with a near-wall band at the first)", metavar="X,X,...",
        type=str, convert=_positions, check=_finite_xs))
    x_length_m: float | None = field(default=None, metadata=opt(
        "window length along x [m] (default: PositionsConfig's)", type=float, positive=True))
    across: str | None = field(default=None, metadata=opt(
        "the positions' windows across the central band or the full width (default: "
        "PositionsConfig's)", choices=("central", "full")))
    basal_height_m: float | None = field(default=None, metadata=opt(
        "basal layer: lowest point at most this above the deck top [m] (default: one small "
        "diameter of the run)", type=float, positive=True))
    seat_tolerance_m: float = field(default=SEAT_TOLERANCE, metadata=opt(
        "a seated bead's centre is at most this above its seat height [m]", at_least=0.0))
    surface_depth_m: float | None = field(default=None, metadata=opt(
        "surface layer: top within this of the bed top [m] (default: one large diameter)",
        type=float, positive=True))
    surface_quantile: float = field(default=SURFACE_QUANTILE, metadata=opt(
        "the bed top: this quantile of the beads' tops z + r", cli=False, between=(0.5, 1.0)))

    def __post_init__(self):
        options.check_fields(self)
        if self.n_x_windows is not None and (self.positions_m is not None or self.x_length_m is not None
                                             or self.across is not None):
            raise ValueError("--x-windows and --positions/--x-length/--across are two window layouts: "
                             "give one")

    def replace(self, **kw):
        return options.replace(self, **kw)


DEFAULTS = SlipConfig()


# ---------------------------------------------------------------- geometry (pure)
def seat_height(radius, aperture):
    """Height of the centre of a sphere of radius r resting on the four edges of a square hole
    of side a above the edges' plane: sqrt(r^2 - (a/2)^2) (Pythagoras: the contacts are the
    edge midpoints, a/2 from the axis); nan where r <= a/2 (the sphere passes)."""
    r = np.asarray(radius, float)
    h2 = r ** 2 - (0.5 * aperture) ** 2
    return np.where(h2 > 0, np.sqrt(np.where(h2 > 0, h2, 0.0)), np.nan)


def mesh_seat_height(radius, aperture, wire):
    """Height above the wires' top of the centre of a sphere of radius r resting on the four
    round wires (diameter w, pitch p = a + w) around a square mesh opening of side a, crimp
    left out: sqrt((r + w/2)^2 - (p/2)^2) - w/2 (the contact normals run through the wires'
    axes, p/2 from the opening's centre); nan where the sphere passes (2r <= a)."""
    r = np.asarray(radius, float)
    p = aperture + wire
    h2 = (r + 0.5 * wire) ** 2 - (0.5 * p) ** 2
    ok = (2 * r > aperture) & (h2 > 0)
    return np.where(ok, np.sqrt(np.where(ok, h2, 0.0)) - 0.5 * wire, np.nan)


def roughness_sphere_base(d, d_base, gap):
    """R = sin(theta) = (d_b + s) / (d + d_b) of a base of fixed spheres of diameter d_b whose
    surfaces are s apart, felt by a flowing sphere of diameter d resting on two of them: theta
    is the angle between the base normal and the line of centres, R = 0 on a flat base and
    -> 1 as the flowing sphere sinks to the level of the base spheres' centres.  This is the
    geometric roughness of Jing, Kwok & Leung 2016 (Phys. Rev. E 94, 052901) as we read it:
    slip below R ~ 0.45, no slip above ~0.6 (Wang, Jing, Kwok et al. 2025, arXiv 2506.17920);
    the formula was not checked against the paper here (it was not in the library), see
    docs/slip.md.  nan where the flowing sphere falls between the base spheres (s >= d)."""
    d, d_base, gap = (np.asarray(v, float) for v in (d, d_base, gap))
    R = (d_base + gap) / (d + d_base)
    return np.where(gap < d, R, np.nan)


def roughness_plate(d, aperture):
    """R of a flat plate with square holes of side a for a sphere of diameter d seated in a hole
    (resting on its four sharp edges): sin(theta) = (a/2) / (d/2) = a / d, the sphere-base
    formula with d_b -> 0 (a sharp edge) and s = a (Jing et al. 2016 as read in
    roughness_sphere_base); nan where d <= a (the sphere passes)."""
    d = np.asarray(d, float)
    return np.where(d > aperture, aperture / d, np.nan)


def roughness_mesh(d, aperture, wire):
    """R of a woven mesh of round wires (diameter w, aperture a, pitch a + w; crimp left out):
    the wire's cross-section through the seated sphere's contact is a disk of diameter w, so
    the sphere-base formula with d_b = w and s = a: (a + w) / (d + w); nan where d <= a."""
    d = np.asarray(d, float)
    return np.where(d > aperture, (aperture + wire) / (d + wire), np.nan)


def base_roughness(diameters, aperture, bar):
    """The roughness table of a plate with square holes (aperture a, bars b) and of a woven
    mesh of round wires of diameter b at the same pitch, per bead diameter: rows of dict
    (base, d, R at the seat, seat height, sink depth r - seat height, open area (a / p)^2, and
    R_area = open area x R, the seat's roughness weighted by the share of positions over a
    hole: on the plate a bead centred over a bar sits flat (R = 0) and can slide along the
    full-length bar rows without meeting an edge, which a base of glued spheres never allows;
    an estimate, not a published definition)."""
    p = aperture + bar
    open_area = (aperture / p) ** 2
    rows = []
    for d in diameters:
        r = 0.5 * d
        for base, R, h in (("plate", roughness_plate(d, aperture), seat_height(r, aperture)),
                           ("woven mesh", roughness_mesh(d, aperture, bar),
                            mesh_seat_height(r, aperture, bar))):
            R, h = float(R), float(h)
            rows.append(dict(base=base, d=float(d), aperture=float(aperture), bar_or_wire=float(bar),
                             R_seat=_num(R), seat_height=_num(h), sink=_num(r - h),
                             open_area=open_area, R_area=_num(open_area * R),
                             passes=bool(d <= aperture)))
    return rows


@dataclass(frozen=True)
class Deck:
    """The holes of the deck a run was built with, in the screen frame (geometry.hole_layout
    along each axis, as the scene built them): hx, hy (n, 2) hole intervals; L, W, periodic."""
    length: float
    width: float
    periodic_x: bool
    periodic_y: bool
    aperture: float
    bar: float
    hx: np.ndarray
    hy: np.ndarray
    surface: str = "boxes"

    @classmethod
    def build(cls, length, width, aperture, bar, periodic_x=False, periodic_y=False, surface="boxes"):
        from screenlib.geometry import hole_layout
        _, hx = hole_layout(length, aperture, bar, periodic_x)
        _, hy = hole_layout(width, aperture, bar, periodic_y)
        return cls(float(length), float(width), bool(periodic_x), bool(periodic_y), float(aperture),
                   float(bar), np.array(hx, float).reshape(-1, 2), np.array(hy, float).reshape(-1, 2),
                   surface)

    @classmethod
    def of_run(cls, run):
        """The deck of an open run (its stored configuration through geometry.plate_extent);
        ValueError for a surface whose seats this module does not know."""
        from screenlib.config import SURFACES
        s = run.run_config.screen
        if s.surface not in SURFACES:
            raise ValueError("%s: screen.surface = %r: the seat geometry of that surface is not known "
                             "here (plate surfaces: %s)" % (run.path, s.surface, ", ".join(SURFACES)))
        L, W, px, py = run.plate
        return cls.build(L, W, s.aperture_m, s.bar_m, px, py, s.surface)

    @property
    def n_holes(self):
        return len(self.hx) * len(self.hy)

    def hole_of(self, x, y):
        """Index (ix * ny + iy) of the hole whose footprint holds each point (x, y), -1 over a
        bar or off the plate; x, y deck-relative, wrapped along periodic axes."""
        x = np.asarray(x, float)
        y = np.asarray(y, float)
        if self.periodic_x:
            x = np.mod(x, self.length)
        if self.periodic_y:
            y = np.mod(y, self.width)
        ix = _interval(x, self.hx)
        iy = _interval(y, self.hy)
        return np.where((ix >= 0) & (iy >= 0), ix * len(self.hy) + iy, -1)

    def holes_in(self, x_window, y_window):
        """Number of holes whose centre lies in [x0, x1) x [y0, y1)."""
        cx, cy = self.hx.mean(axis=1), self.hy.mean(axis=1)
        nx = int(np.sum((cx >= x_window[0]) & (cx < x_window[1])))
        ny = int(np.sum((cy >= y_window[0]) & (cy < y_window[1])))
        return nx * ny


def _interval(v, iv):
    """Index of the interval [a, b) of iv (sorted, disjoint) holding each v, -1 if none."""
    if len(iv) == 0:
        return np.full(np.shape(v), -1)
    k = np.searchsorted(iv[:, 0], v, side="right") - 1
    kc = np.clip(k, 0, len(iv) - 1)
    return np.where((k >= 0) & (v < iv[kc, 1]), kc, -1)


def deck_relative(pos, vel, displacement, velocity, cell=(0.0, 0.0, 0.0)):
    """Positions and velocities relative to the deck: pos - displacement (wrapped into [0, L)
    along the periodic axes of `cell`), vel - velocity (screen coordinates, all (n, 3))."""
    p = np.asarray(pos, float).reshape(-1, 3) - np.asarray(displacement, float)
    v = np.asarray(vel, float).reshape(-1, 3) - np.asarray(velocity, float)
    for k in (0, 1):
        if cell[k] > 0:
            p[:, k] = np.mod(p[:, k], cell[k])
    return p, v


def basal_mask(z, radius, height):
    """Beads of the basal layer: centre above the deck top and lowest point within `height` of it."""
    z = np.asarray(z, float)
    return (z >= 0) & (z - np.asarray(radius, float) <= height)


def seated_mask(z, radius, hole, aperture, tolerance):
    """Beads seated in a hole: centre over a hole's footprint (hole >= 0), radius > a/2, centre
    at least at the deck top and at most `tolerance` above seat_height(r, a)."""
    z = np.asarray(z, float)
    h = seat_height(radius, aperture)
    with np.errstate(invalid="ignore"):
        return (np.asarray(hole) >= 0) & np.isfinite(h) & (z >= 0) & (z <= h + tolerance)


def surface_mask(z, radius, depth, quantile=SURFACE_QUANTILE):
    """Beads of the surface layer: top z + r within `depth` of the `quantile` of the tops."""
    top = np.asarray(z, float) + np.asarray(radius, float)
    if top.size == 0:
        return np.zeros(0, bool)
    return top >= np.quantile(top, quantile) - depth


def _mean(v, m):
    return float(np.mean(v[m])) if np.any(m) else math.nan


def frame_slip(particles, screen, deck, windows, n_species, basal_height, surface_depth,
               seat_tolerance=SEAT_TOLERANCE, quantile=SURFACE_QUANTILE, cell=(0.0, 0.0, 0.0)):
    """The slip measures of one frame (particles, screen: dicts of a frame in screen
    coordinates; deck: a Deck; windows: [(x0, x1, y0, y1)] deck-relative).  Returns a dict:
    per window and species (W, S) basal_n, basal_u, seated_n, seated_u; per window (W,)
    surface_n, surface_u, basal_u_all; deck_u (the deck's x velocity); seated: per window the
    (ids, holes) of its seated beads; over_hole_z: per window and species the heights of the
    basal beads whose centre is over a hole."""
    P = particles
    pos, vel = deck_relative(P["pos"], P["vel"], screen["displacement"], screen["velocity"], cell)
    r = np.asarray(P["radius"], float)
    sp = np.asarray(P["species"], np.int64)
    ids = np.asarray(P["id"], np.int64)
    x, y, z, u = pos[:, 0], pos[:, 1], pos[:, 2], vel[:, 0]
    on = z >= 0
    basal = basal_mask(z, r, basal_height)
    hole = deck.hole_of(x, y)
    seated = seated_mask(z, r, hole, deck.aperture, seat_tolerance)
    nw = len(windows)
    out = {k: np.zeros((nw, n_species)) for k in ("basal_n", "seated_n")}
    out.update({k: np.full((nw, n_species), math.nan) for k in ("basal_u", "seated_u")})
    out.update(surface_n=np.zeros(nw), surface_u=np.full(nw, math.nan), basal_u_all=np.full(nw, math.nan))
    out["deck_u"] = float(np.asarray(screen["velocity"], float)[0])
    out["seated"] = []
    out["over_hole_z"] = []
    for w, (x0, x1, y0, y1) in enumerate(windows):
        inw = (x >= x0) & (x < x1) & (y >= y0) & (y < y1) & on
        surf = np.zeros_like(inw)
        surf[inw] = surface_mask(z[inw], r[inw], surface_depth, quantile)
        out["surface_n"][w] = int(surf.sum())
        out["surface_u"][w] = _mean(u, surf)
        out["basal_u_all"][w] = _mean(u, inw & basal)
        for s in range(n_species):
            b = inw & basal & (sp == s)
            q = inw & seated & (sp == s)
            out["basal_n"][w, s] = int(b.sum())
            out["basal_u"][w, s] = _mean(u, b)
            out["seated_n"][w, s] = int(q.sum())
            out["seated_u"][w, s] = _mean(u, q)
        q = inw & seated
        out["seated"].append((ids[q], hole[q]))
        oh = inw & basal & (hole >= 0)
        out["over_hole_z"].append([z[oh & (sp == s)] for s in range(n_species)])
    return out


def residence(times, seated, spacing=None):
    """Seated episodes of one window: seated[k] = (ids, holes) in frame k at times[k].  An
    episode is one bead in one hole over consecutive frames; its duration is the frames' span
    plus one spacing (the frame spacing: the resolution).  Returns a dict: episodes, ended
    (whose end was seen before the last frame), complete (start and end both seen), mean of
    the complete ones, and the exponential estimate total time / ended with its standard error
    mean / sqrt(ended) (the maximum-likelihood mean of right-censored exponential durations,
    Lawless 2003, Statistical Models and Methods for Lifetime Data, sec. 2.2), max observed."""
    t = np.asarray(times, float)
    n = t.size
    if spacing is None:
        spacing = float(np.median(np.diff(t))) if n > 1 else math.nan
    open_ = {}
    done = []                                  # (start, end, left_censored, right_censored)
    for k in range(n):
        ids, holes = seated[k]
        cur = set(zip(np.asarray(ids).tolist(), np.asarray(holes).tolist()))
        for key in list(open_):
            if key not in cur:
                done.append((open_.pop(key), k - 1, False))
        for key in cur:
            if key not in open_:
                open_[key] = k
    done = [(s, e, s == 0, False) for s, e, _ in done] + [(s, n - 1, s == 0, True) for s in open_.values()]
    dur = np.array([t[e] - t[s] + spacing for s, e, _, _ in done], float)
    ended = np.array([not rc for _, _, _, rc in done], bool)
    complete = np.array([not lc and not rc for _, _, lc, rc in done], bool)
    n_end = int(ended.sum())
    mle = float(dur.sum() / n_end) if n_end else math.nan
    return dict(episodes=len(done), ended=n_end, complete=int(complete.sum()),
                mean_complete=_num(float(dur[complete].mean()) if complete.any() else math.nan),
                mean_exponential=_num(mle), mean_exponential_se=_num(mle / math.sqrt(n_end) if n_end else math.nan),
                longest=_num(float(dur.max()) if dur.size else math.nan),
                spacing=_num(spacing))


def _num(v):
    """A float for JSON: None for nan / inf."""
    v = float(v)
    return v if math.isfinite(v) else None


def _v(x):
    """None (a JSON nan) -> nan."""
    return math.nan if x is None else float(x)


def ratio_se(a, se_a, b, se_b):
    """a / b and its first-order standard error |a/b| sqrt((se_a/a)^2 + (se_b/b)^2) (the delta
    method, the two taken as independent)."""
    if not (math.isfinite(a) and math.isfinite(b)) or b == 0:
        return math.nan, math.nan
    R = a / b
    if a == 0:
        return 0.0, abs(se_a / b) if math.isfinite(se_a) else math.nan
    return R, abs(R) * math.sqrt((se_a / a) ** 2 + (se_b / b) ** 2)


# ---------------------------------------------------------------- windows
def layout(run, config=DEFAULTS):
    """The x windows of a run: ([dict(label, kind, x_window, y_window, x_m)], frame indices,
    notes).  Default: the study's position layout (postproc.probes.positions with
    study_config.PositionsConfig, steady probes only); --x-windows N: probes.x_windows (N = 1,
    or a run periodic along x: the whole plate).  The time window is Run.window's."""
    from . import probes
    from .study_config import PositionsConfig, ProbeConfig
    c = config
    idx = run.window(c.t_start_s, c.t_end_s, c.stride)
    # the probes' start: --t0, else Run.window's (not the positions layout's t_steady_s)
    t0 = c.t_start_s if c.t_start_s is not None or not len(idx) else float(run.times[idx[0]])
    probe = ProbeConfig(t_start_s=t0, t_end_s=c.t_end_s, stride=c.stride)
    L, W = run.plate[0], run.plate[1]
    notes = []
    out = []
    if c.n_x_windows is None and (run.cell[0] <= 0 or c.positions_m is not None):
        # given positions on a run periodic along x: probes.positions says why not (one line)
        kw = {k: v for k, v in dict(positions_m=c.positions_m, x_length_m=c.x_length_m,
                                   across=c.across).items() if v is not None}
        if c.positions_m is None:     # the study's positions that lie on this deck (given ones must)
            xs = PositionsConfig().positions_m
            on = tuple(x for x in xs if 0 <= x <= L)
            if len(on) < len(xs):
                notes.append("%s: the default positions %s m off the %.0f mm deck left out" % (
                    run.path, ", ".join("%g" % x for x in xs if x not in on), 1e3 * L))
            kw["positions_m"] = on or (0.5 * L,)
        pc = PositionsConfig(**kw)
        found, more = probes.positions(pc).probes(run, probe)
        found = [p for p in found if p.when == "steady"]
        for p in found:
            out.append(dict(label=p.label, kind=p.kind, x_window=tuple(p.x_window),
                            y_window=tuple(p.y_window), x_m=p.x_m))
        notes += [n for n in more if "instant" not in n]
    else:
        n = c.n_x_windows or 1
        if c.n_x_windows is None:
            notes.append("%s: periodic along x: one window over the whole plate" % run.path)
        found, more = probes.x_windows(n).probes(run, probe)
        if not found:
            found, more = probes.whole().probes(run, probe)
        notes += list(more)
        for p in found:
            xw = p.x_window if p.x_window is not None else (0.0, L)
            out.append(dict(label=p.label or "whole", kind=p.kind, x_window=tuple(xw),
                            y_window=(0.0, W), x_m=0.5 * (xw[0] + xw[1])))
    # the time window is Run.window's for every layout (the positions layout's own steady start,
    # PositionsConfig.t_steady_s, is the study's; here --t0 or the run's second half)
    idx = idx if out else ()
    return out, tuple(int(i) for i in idx), notes


# ---------------------------------------------------------------- the measurement
QUANTITIES = {   # name -> (unit, what); window means and drifts of these are reported
    "basal_per_area": ("1/m^2", "basal beads per deck area"),
    "basal_coverage": ("1", "projected area of the basal beads / deck area"),
    "u_base": ("m/s", "mean x velocity of the basal beads relative to the deck"),
    "seated_fraction": ("1", "seated beads / holes of the window"),
    "u_seated": ("m/s", "mean x velocity of the seated beads relative to the deck"),
}


@dataclass
class SlipResult:
    """What Slip measured on one run (to_dict() for JSON)."""
    path: str
    scene: str
    method: str
    times: list
    frame_spacing: float
    settings: dict
    deck: dict
    windows: list          # per window: label, x_window, y_window, area, holes, surface, species
    series: dict           # per frame: deck_u, and per window the per-species series
    roughness: list
    notes: list

    def to_dict(self):
        return json.loads(json.dumps(asdict(self), default=json_default), parse_constant=lambda c: None)


def _stat(t, y, T, omega):
    """Window mean +- SE (steady.mean_se) and drift +- SE over T (steady.drift) of a series."""
    from .steady import drift, mean_se
    m, se, n = mean_se(y)
    d, dse, _ = drift(t, y, T, omega) if n >= 2 else (math.nan, math.nan, n)
    return dict(mean=_num(m), se=_num(se), drift=_num(d), drift_se=_num(dse), frames=int(n))


class Slip(Compute):
    """The slip at the deck of one run: configure, compute(run), read `result`.

        s = Slip(positions_m=(0.05, 0.15)).compute(run)
        s.result.windows[0]["species"]["large"]["u_base"]["mean"]
    """

    _results = "_result"

    def __init__(self, config=None, **settings):
        self.config = (config or DEFAULTS).replace(**settings) if settings else (config or DEFAULTS)
        self._result = None

    def compute(self, run):
        from .steady import vibration_omega
        c = self.config
        deck = Deck.of_run(run)
        wins, idx, notes = layout(run, c)
        names = list(run.species["name"])
        radii = np.asarray(run.species["radius"], float)
        S = len(names)
        h_basal = c.basal_height_m if c.basal_height_m is not None else 2 * float(radii.min())
        depth = c.surface_depth_m if c.surface_depth_m is not None else 2 * float(radii.max())
        rects = [(w["x_window"][0], w["x_window"][1], w["y_window"][0], w["y_window"][1]) for w in wins]
        rows = []
        for i in idx:
            fr = run.frame(i).to_screen()
            rows.append(frame_slip(fr.particles, fr.screen, deck, rects, S, h_basal, depth,
                                   c.seat_tolerance_m, c.surface_quantile, tuple(fr.cell)))
        t = np.asarray(run.times, float)[list(idx)]
        T = float(t[-1] - t[0]) if t.size > 1 else 0.0
        spacing = float(np.median(np.diff(t))) if t.size > 1 else math.nan
        rc = run.run_config
        omega = vibration_omega(t, rc.vibration.frequency_hz, T) if T > 0 else None
        stack = (lambda k: np.array([r[k] for r in rows], float).reshape((len(rows),) + np.shape(rows[0][k]))
                 if rows else np.zeros((0, len(wins), S)))
        B, BU = stack("basal_n"), stack("basal_u")
        Q, QU = stack("seated_n"), stack("seated_u")
        SU = np.array([r["surface_u"] for r in rows], float).reshape(len(rows), len(wins))
        SN = np.array([r["surface_n"] for r in rows], float).reshape(len(rows), len(wins))
        BA = np.array([r["basal_u_all"] for r in rows], float).reshape(len(rows), len(wins))
        out_w, series = [], {"times": t.tolist(), "deck_u": [r["deck_u"] for r in rows], "windows": {}}
        for w, win in enumerate(wins):
            xw, yw = win["x_window"], win["y_window"]
            area = (xw[1] - xw[0]) * (yw[1] - yw[0])
            holes = deck.holes_in(xw, yw)
            st = _stat(t, SU[:, w], T, omega)
            surf = dict(u_surface=st, beads_mean=_num(SN[:, w].mean()) if len(rows) else 0.0)
            allb = dict(u_base=_stat(t, BA[:, w], T, omega))
            ra, rse = ratio_se(_v(allb["u_base"]["mean"]), _v(allb["u_base"]["se"]), _v(st["mean"]), _v(st["se"]))
            allb["slip_ratio"] = dict(value=_num(ra), se=_num(rse))
            per = {}
            sw = {}
            for s, name in enumerate(names):
                r_s = float(radii[s])
                qs = dict(basal_n=B[:, w, s], basal_per_area=B[:, w, s] / area,
                          basal_coverage=B[:, w, s] * math.pi * r_s ** 2 / area, u_base=BU[:, w, s],
                          seated_n=Q[:, w, s],
                          seated_fraction=Q[:, w, s] / holes if holes else np.full(len(rows), math.nan),
                          u_seated=QU[:, w, s])
                d = {k: _stat(t, qs[k], T, omega) for k in QUANTITIES}
                d["basal_n_total"] = int(B[:, w, s].sum())
                d["seated_n_total"] = int(Q[:, w, s].sum())
                ub = d["u_base"]
                ra, rse = ratio_se(_v(ub["mean"]), _v(ub["se"]), _v(st["mean"]), _v(st["se"]))
                d["slip_ratio"] = dict(value=_num(ra), se=_num(rse))
                d["seat_height"] = _num(float(seat_height(r_s, deck.aperture)))
                zo = np.concatenate([r["over_hole_z"][w][s] for r in rows]) if rows else np.zeros(0)
                d["over_hole"] = dict(beads=int(zo.size), quantiles=list(OVER_HOLE_QUANTILES),
                                      z=[_num(v) for v in (np.quantile(zo, OVER_HOLE_QUANTILES) if zo.size
                                                           else np.full(len(OVER_HOLE_QUANTILES), np.nan))])
                per[name] = d
                sw[name] = {k: [_num(v) for v in qs[k]] for k in ("basal_n", "u_base", "seated_n", "u_seated")}
            # residence of the seated beads of every species (one bead, one hole)
            seated = [r["seated"][w] for r in rows]
            res = residence(t, seated, spacing) if len(rows) else residence(np.zeros(0), [], math.nan)
            out_w.append(dict(label=win["label"], kind=win["kind"], x_m=win["x_m"], x_window=list(xw),
                              y_window=list(yw), area=area, holes=holes, surface=surf, all_species=allb,
                              species=per, residence=res))
            sw["u_surface"] = [_num(v) for v in SU[:, w]]
            series["windows"][win["label"]] = sw
        settings = dict(asdict(c), basal_height_m=h_basal, surface_depth_m=depth)
        deck_d = dict(length=deck.length, width=deck.width, aperture=deck.aperture, bar=deck.bar,
                      periodic_x=deck.periodic_x, periodic_y=deck.periodic_y, holes=deck.n_holes,
                      surface=deck.surface, box_layout=rc.screen.box_layout)
        rough = base_roughness(sorted(set((2 * radii).tolist())), deck.aperture, deck.bar)
        self._result = SlipResult(path=run.path, scene=str(run.config.get("name", "")),
                                  method=rc.vibration.method, times=t.tolist(), frame_spacing=spacing,
                                  settings=settings, deck=deck_d, windows=out_w, series=series,
                                  roughness=rough, notes=list(notes))
        return self

    @computed_property
    def result(self) -> SlipResult:
        return self._result


def slip_from(path, config=None, **settings):
    """The SlipResult of a run file."""
    from . import io as pio
    with pio.open_run(path) as run:
        return Slip(config, **settings).compute(run).result


# ---------------------------------------------------------------- command
def _f(v, fmt="%.3f"):
    return "-" if v is None else fmt % v


def _pm(d, fmt="%.3f"):
    if d is None or d.get("mean") is None:
        return "-"
    return "%s +- %s" % (fmt % d["mean"], _f(d["se"], "%.2g"))


def report_lines(res):
    """The text report of a SlipResult."""
    out = ["%s (%s, vibration.method = %s): %d frames, t = %s-%s s every %s s" % (
        res.path, res.scene or "?", res.method, len(res.times), _f(res.times[0] if res.times else None, "%.3g"),
        _f(res.times[-1] if res.times else None, "%.3g"), _f(res.frame_spacing, "%.3g"))]
    s = res.settings
    out.append("basal layer: centre above the deck top and lowest point <= %.2f mm above it; surface: top "
               "within %.1f mm of the %g quantile of the tops; seated: centre over a hole, <= %.2f mm "
               "above sqrt(r^2 - (a/2)^2); velocities relative to the deck" % (
                   1e3 * s["basal_height_m"], 1e3 * s["surface_depth_m"], s["surface_quantile"],
                   1e3 * s["seat_tolerance_m"]))
    out.append("  %-24s %-6s %10s %7s %15s %15s %15s %12s %15s %14s" % (
        "window (x mm, y mm)", "sp", "basal/cm2", "cover", "u_base m/s", "u_surface m/s", "slip ratio",
        "seated frac", "u_seated m/s", "residence s (n)"))
    for w in res.windows:
        lab = "%s %.0f-%.0f, %.0f-%.0f" % (w["label"], 1e3 * w["x_window"][0], 1e3 * w["x_window"][1],
                                           1e3 * w["y_window"][0], 1e3 * w["y_window"][1])
        rz = w["residence"]
        if not rz["episodes"]:
            rtxt = "-"
        elif rz["mean_exponential"] is None:          # none ended in the window: a lower bound
            rtxt = "> %s (%d)" % (_f(rz["longest"], "%.3g"), rz["episodes"])
        else:
            rtxt = "%s (%d)" % (_f(rz["mean_exponential"], "%.3g"), rz["episodes"])
        for k, (name, d) in enumerate(w["species"].items()):
            sr = d["slip_ratio"]
            out.append("  %-24s %-6s %10s %7s %15s %15s %15s %12s %15s %14s" % (
                lab if k == 0 else "", name, _f(d["basal_per_area"]["mean"] and 1e-4 * d["basal_per_area"]["mean"], "%.2f"),
                _f(d["basal_coverage"]["mean"], "%.2f"), _pm(d["u_base"]), _pm(w["surface"]["u_surface"]) if k == 0 else "",
                "%s +- %s" % (_f(sr["value"], "%.2f"), _f(sr["se"], "%.2f")) if sr["value"] is not None else "-",
                _f(d["seated_fraction"]["mean"], "%.3f"), _pm(d["u_seated"]), rtxt if k == len(w["species"]) - 1 else ""))
    T = (res.times[-1] - res.times[0]) if len(res.times) > 1 else 0.0
    for w in res.windows:
        dr = ["%s %s +- %s m/s" % (name, _f(d["u_base"]["drift"], "%.3f"), _f(d["u_base"]["drift_se"], "%.2g"))
              for name, d in w["species"].items()]
        su = w["surface"]["u_surface"]
        out.append("  %s in time: change of u_base over the %.3g s window (steady.drift) %s; u_surface %s +- %s m/s" % (
            w["label"], T, ", ".join(dr), _f(su["drift"], "%.3f"), _f(su["drift_se"], "%.2g")))
        for name, d in w["species"].items():
            oh = d.get("over_hole") or {}
            if d["seat_height"] is not None and oh.get("beads"):
                out.append("  %s %s over a hole (%d bead-frames): centre height quantiles %s: %s mm "
                           "(seated at %.3f mm)" % (
                               w["label"], name, oh["beads"], "/".join("%g" % (100 * q) for q in oh["quantiles"]),
                               " / ".join(_f(v and 1e3 * v, "%.2f") for v in oh["z"]), 1e3 * d["seat_height"]))
    out.append("base roughness R = sin(theta) at the seat (Jing, Kwok & Leung 2016 as read in docs/slip.md; "
               "no slip above ~0.6):")
    for r in res.roughness:
        out.append("  %-10s d = %.1f mm: %s" % (
            r["base"], 1e3 * r["d"], "passes (d <= aperture)" if r["passes"] else
            "R_seat %.2f, seat %.2f mm above the top (sunk %.2f mm), open area %.2f, R_area %.2f" % (
                r["R_seat"], 1e3 * r["seat_height"], 1e3 * r["sink"], r["open_area"], r["R_area"])))
    for n in res.notes:
        out.append("note: %s" % n)
    return out


def add_parser(sub):
    """`screenflow slip RUN.h5` (screenflow.cli's command table)."""
    q = sub.add_parser("slip", help="the slip at the deck: basal and seated beads against the deck's velocity",
                       description=__doc__.splitlines()[0])
    q.add_argument("run", metavar="RUN.h5")
    options.add_options(q, SlipConfig)
    q.add_argument("--json", default=None, metavar="OUT", help="also write the result (and the series) to this JSON file")
    q.set_defaults(func=cmd_slip)


def cmd_slip(a):
    import os
    import warnings
    from screenlib.schema import SchemaError
    from . import io as pio
    try:
        options.check_args(a)
        cfg = SlipConfig(**options.given(SlipConfig, a))
        if not os.path.exists(a.run):
            raise ValueError("%s does not exist" % a.run)
        with warnings.catch_warnings(record=True) as rec:
            warnings.simplefilter("always", RuntimeWarning)
            with pio.open_run(a.run) as run:
                res = Slip(cfg).compute(run).result
        for w in rec:
            print("screenflow slip: warning: %s" % w.message, file=sys.stderr)
    except (ValueError, OSError, KeyError, SchemaError) as e:
        print("screenflow slip: error: %s" % e, file=sys.stderr)
        return 2
    print("\n".join(report_lines(res)))
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(res.to_dict(), fh, indent=1)
    return 0


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m postproc.slip", description=__doc__.splitlines()[0])
    ap.add_argument("run", metavar="RUN.h5")
    options.add_options(ap, SlipConfig)
    ap.add_argument("--json", default=None, metavar="OUT")
    return cmd_slip(ap.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
