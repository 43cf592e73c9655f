"""The scene of a vibrating perforated screen, engine-neutral: where everything is (Layout),
the species, the run state a resumed run needs, the screen's motion in the plate frame, and the
rules both engines apply the same way (what leaves the deck and how, what the run guard stops).
screenlib.scene (YADE) and screenlib.liggghts (LIGGGHTS) build this scene in their engine and
write it through screenlib.schema.RunWriter; nothing here imports an engine.

Frame (global = plate frame): the plate lies flat in the xy plane at z = oz, x runs down the
slope from the feed end (x = ox) to the discharge end (x = ox + L), y across the width, and
gravity is tilted by the inclination instead.  The file's `screen_axes` are therefore the
identity and `gravity` the tilted vector.

Scene kinds:
* full: the whole screen (default 450 x 308 mm), side walls, back wall, open discharge end.
* strip: periodic across the width (a few large diameters); optionally periodic along the
  flow too (scene.periodic_flow), then the particles that pass are re-fed at the top.

Pure standard library + numpy: imported by the engine child and by the venv.
"""
from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field

import numpy as np

from . import geometry as geo
from . import schema

SMALL, LARGE = 0, 1


class GuardStop(RuntimeError):
    """The run guard stopped the run (message names dt and the time)."""


def gravity_period(omega, dt, phase_step):
    """Steps between two g(t) updates of method = "frame": the largest k >= 1 with
    k omega dt <= phase_step (1 when the screen does not vibrate is not needed: then g is
    constant and the runner is not installed)."""
    if omega <= 0 or dt <= 0:
        return 1
    return max(1, int(phase_step / (omega * dt)))


def frame_gravity(g0, amplitude, omega, direction, t0, span):
    """Mean of g(t) = g0 + a w^2 sin(w t) d over [t0, t0 + span] (the screen frame's gravity,
    eq. 5.3 differentiated twice; span = 0: the instantaneous value)."""
    g0 = np.asarray(g0, float)
    d = np.asarray(direction, float)
    if span <= 0 or omega * span < 1e-9:
        s = math.sin(omega * t0)
    else:
        s = (math.cos(omega * t0) - math.cos(omega * (t0 + span))) / (omega * span)
    return g0 + amplitude * omega ** 2 * s * d


# ---------------------------------------------------------------- layout (pure)
@dataclass
class Layout:
    """Where everything is, in the global (= plate) frame.  Pure numbers, no YADE."""
    kind: str
    plate_length: float
    plate_width: float
    ox: float
    oz: float
    periodic_x: bool
    periodic_y: bool
    cell: tuple            # YADE cell size (0, 0, 0) = not periodic
    cell_physical: tuple   # periodic lengths written to the file (0 = not periodic)
    feed_lo: tuple
    feed_hi: tuple
    bed_lo: tuple
    bed_hi: tuple
    below_depth: float     # removal depth below the plate
    discharge_x: float     # removal beyond this x (global); inf if periodic along x
    top_limit: float       # guard: a particle this high above the plate is impossible
    back_x: float          # guard: a particle behind this x passed through the back wall
    rate: float            # feed rate for this scene [1/s]
    back_wall: bool
    side_walls: bool


def layout(cfg) -> Layout:
    s, fd, sc = cfg.screen, cfg.feed, cfg.scene
    dl = fd.d_large_m
    box_h = max(2.0 * dl, 0.01)
    L, W, px, py = geo.plate_extent(cfg)
    if sc.kind == "full":
        ox, oz = 0.0, 0.0
        cell = (0.0, 0.0, 0.0)
        rate = fd.rate_per_s
        back, sides = s.back_wall, s.side_walls
    else:
        rate = fd.rate_per_s * W / s.width_m
        back, sides = (s.back_wall and not px), False
        ox = 0.0 if px else 4.0 * dl
        oz = 0.03
        top = max(s.wall_height_m, fd.feed_height_m + box_h) + 0.03
        lx = L if px else ox + L + 8.0 * dl
        cell = (lx, W, oz + top)
    below = 2.0 * dl
    # Keep new beads clear of the walls by more than the screen's travel: the walls move with
    # the screen (a "vertical" stroke has a -a sin(theta) component along x), and a bead placed
    # tangent to the back wall was overlapped by up to 0.42 mm and shot out at 5 m/s.
    gap = cfg.vibration.amplitude_m + 0.25 * fd.d_small_m
    gx = gap if back else 0.0
    gy = gap if sides else 0.0
    feed_lo = (ox + gx, gy, oz + fd.feed_height_m)
    feed_hi = (ox + min(fd.feed_zone_length_m, L), W - gy, oz + fd.feed_height_m + box_h)
    # initial bed: a loose cloud over the plate, ~15 % solid (denser clouds leave large spheres
    # unplaced and bias the 50/50 split), at least 3 large diameters high
    vs, vl = (4 / 3) * math.pi * (fd.d_small_m / 2) ** 3, (4 / 3) * math.pi * (dl / 2) ** 3
    pn = geo.number_fraction_small(fd.small_volume_fraction, fd.d_small_m / 2, dl / 2)
    vol = fd.initial_particles * (pn * vs + (1 - pn) * vl)
    h = max(3 * dl, vol / (0.15 * L * W))
    bed_lo = (ox + gx, gy, oz + 0.5 * fd.d_small_m)
    bed_hi = (ox + L, W - gy, oz + 0.5 * fd.d_small_m + h)
    if sc.kind != "full":
        need = bed_hi[2] - oz + 0.02
        if px:   # periodic flow: the re-feed box rides on the bed; room for twice its height
            n = fd.initial_particles + (fd.rate_per_s * W / s.width_m * fd.feed_until_s
                                        if fd.feed_until_s > 0 else 0.0)
            h_bed = n * (pn * vs + (1 - pn) * vl) / (0.55 * L * W)
            need = max(need, 2 * h_bed + fd.feed_height_m + box_h + 0.03)
        if need > cell[2] - oz:
            cell = (cell[0], cell[1], oz + need)
    top_limit = (cell[2] - oz - 0.005) if sc.kind != "full" else max(0.2, 2 * (bed_hi[2] - oz))
    return Layout(kind=sc.kind, plate_length=L, plate_width=W, ox=ox, oz=oz, periodic_x=px,
                  periodic_y=py, cell=cell,
                  cell_physical=(L if px else 0.0, W if py else 0.0, 0.0),
                  feed_lo=feed_lo, feed_hi=feed_hi, bed_lo=bed_lo, bed_hi=bed_hi,
                  below_depth=below,
                  discharge_x=math.inf if px else ox + L + 3.0 * dl,
                  top_limit=top_limit, back_x=(ox - dl) if back else -math.inf,
                  rate=rate, back_wall=back, side_walls=sides)


def deck_triangles(cfg, lay: Layout):
    """The deck's triangles (n, 3, 3) in the plate frame (top at z = 0, not yet at the layout's
    origin): the facet plate (geometry.perforated_plate), or with screen.surface = "woven" the
    plain-weave wire mesh (geometry.woven_mesh, 2 wire diameters deep below z = 0)."""
    s = cfg.screen
    if s.surface == "woven":
        return geo.woven_mesh(lay.plate_length, lay.plate_width, s.aperture_m, s.bar_m, s.weave_sides,
                              s.weave_segments, lay.periodic_x, lay.periodic_y)
    return geo.perforated_plate(lay.plate_length, lay.plate_width, s.aperture_m, s.bar_m,
                                lay.periodic_x, lay.periodic_y)


def round_wires(cfg, lay: Layout):
    """screen.weave_wires = "cylinders": the woven deck's wires as polylines of their crimped
    centre lines (geometry.weave_polylines) in the global frame, one (m, 3) array per wire."""
    s = cfg.screen
    o = np.array([lay.ox, 0.0, lay.oz])
    return [w + o for w in geo.weave_polylines(lay.plate_length, lay.plate_width, s.aperture_m, s.bar_m,
                                               s.weave_segments, lay.periodic_x, lay.periodic_y)]


def screen_triangles(cfg, lay: Layout, deck=True):
    """All facets of the screen (plate or woven deck + walls) as triangles (n, 3, 3) in the global
    frame, and the number of deck triangles (they come first); deck=False: the walls only (the
    round-wire deck is not facets)."""
    parts = [deck_triangles(cfg, lay) if deck else np.zeros((0, 3, 3))]
    plate = parts[0]
    s = cfg.screen
    piece = 0.01 if lay.kind == "full" else min(0.01, 0.3 * lay.plate_width)
    if lay.side_walls:
        parts.append(geo.side_walls(lay.plate_length, lay.plate_width, s.wall_height_m, piece))
    if lay.back_wall:
        parts.append(geo.back_wall(lay.plate_width, s.wall_height_m, piece))
    tris = np.concatenate(parts) + np.array([lay.ox, 0.0, lay.oz])
    return tris, len(plate)


def screen_boxes(cfg, lay: Layout):
    """All Box bodies of the screen (screen.surface = "boxes" or "flat") in the global frame: centres
    (n, 3), half-extents (n, 3), and the number of plate boxes (they come first).

    The plate: geometry.plate_box_rects (full-length bar rows plus the pieces between holes),
    top face at z = oz, one bar width thick below it; or, with screen.box_layout = "grid",
    geometry.plate_grid_boxes (the rows plus full-width cross bars, their top a step lower).  The walls: slabs of the same thickness
    outside the domain, their inner face where the facet walls are.  In a periodic cell (every
    YADE axis is periodic there) each box is capped at 0.4 of the cell along every axis: a
    body wider than half the cell aborts YADE (exit 134)."""
    s = cfg.screen
    t = s.bar_m
    # contact: YADE pkg/dem/Ig2_Box_Sphere_ScGeom.cpp (closest point of the box to the sphere
    # centre); size limit: InsertionSortCollider refuses bodies over half a periodic cell
    cap = tuple(0.4 * c for c in lay.cell) if lay.kind != "full" else (math.inf,) * 3
    if s.surface == "flat":        # no holes: the whole deck, cut only where the cell demands
        c, h = geo.flat_deck_boxes(lay.plate_length, lay.plate_width, t, cap[0], cap[1])
    elif s.box_layout == "grid":   # long rows + full-width cross bars a step lower
        c, h = geo.plate_grid_boxes(lay.plate_length, lay.plate_width, s.aperture_m, s.bar_m, t,
                                    s.grid_step_m, lay.periodic_x, lay.periodic_y, cap[0], cap[1])
    else:
        c, h = geo.plate_boxes(lay.plate_length, lay.plate_width, s.aperture_m, s.bar_m, t,
                               lay.periodic_x, lay.periodic_y, cap[0], cap[1])
    cs, hs = [c], [h]
    L, W, H = lay.plate_length, lay.plate_width, s.wall_height_m
    walls = []
    if lay.side_walls:
        walls += [((0.0, -t, 0.0), (L, 0.0, H)), ((0.0, W, 0.0), (L, W + t, H))]
    if lay.back_wall:
        walls.append(((-t, 0.0, 0.0), (0.0, W, H)))
    for lo, hi in walls:
        wc, wh = geo.box_wall(lo, hi, cap)
        cs.append(wc)
        hs.append(wh)
    return np.concatenate(cs) + np.array([lay.ox, 0.0, lay.oz]), np.concatenate(hs), len(c)


def species_table(cfg):
    fd, m = cfg.feed, cfg.material
    return [{"name": "small", "radius": fd.d_small_m / 2, "density": m.particle_density_kg_m3},
            {"name": "large", "radius": fd.d_large_m / 2, "density": m.particle_density_kg_m3}]


# ---------------------------------------------------------------- run state (JSON)
@dataclass
class RunState:
    """Everything a resumed run needs besides YADE's own saved scene."""
    fed: list = field(default_factory=lambda: [0, 0])
    passed: list = field(default_factory=lambda: [0, 0])
    discharged: list = field(default_factory=lambda: [0, 0])
    fed_volume: list = field(default_factory=lambda: [0.0, 0.0])
    feed_acc: float = 0.0
    feed_t_last: float = 0.0
    refeed: list = field(default_factory=lambda: [0, 0])     # periodic flow: queued re-feeds
    placement_failures: int = 0
    wire_duplicates_erased: int = 0    # round wires: stale handed-over contacts erased (Session.wire_duplicates)
    rng_state: dict = field(default_factory=dict)
    frames: int = 0
    last_frame_time: float = -1.0
    screen_ref_id: int = 0
    screen_ref_pos0: list = field(default_factory=lambda: [0.0, 0.0, 0.0])
    guard_message: str = ""
    wall_s: float = 0.0          # wall-clock seconds spent in run() so far, all segments

    def to_json(self):
        return json.dumps(dataclasses.asdict(self), sort_keys=True)

    @classmethod
    def from_json(cls, text):
        return cls(**json.loads(text))



# ---------------------------------------------------------------- rules both engines apply
def gone_from_deck(lay: Layout, pos):
    """(gone, through) masks of particles (pos (n, 3), global frame) that left the scene: below
    the plate by lay.below_depth, or beyond the discharge end; `through` = gone below the plate
    inside its extent (passed through an aperture), the rest were discharged."""
    pos = np.asarray(pos, float).reshape(-1, 3)
    zr = pos[:, 2] - lay.oz
    below = zr < -lay.below_depth
    beyond = pos[:, 0] > lay.discharge_x
    gone = below | beyond
    xr = pos[:, 0] - lay.ox
    if lay.periodic_x:
        xr = np.mod(xr, lay.plate_length)
    inside = (xr >= 0) & (xr <= lay.plate_length)
    if not lay.periodic_y:
        inside &= (pos[:, 1] >= 0) & (pos[:, 1] <= lay.plate_width)
    return gone, below & inside & ~beyond


def guard_reason(guard, lay: Layout, ids, rad, pos, vel):
    """Why the run guard stops the run (a phrase), or None: non-finite state, a speed or a
    kinetic energy per mass above the guard's limits, a particle impossibly high above the
    plate, or one behind the back wall."""
    speed = np.sqrt(np.sum(vel * vel, axis=1))
    vmax = float(np.max(speed))
    w = rad ** 3
    ek = float(0.5 * np.sum(w * speed ** 2) / np.sum(w))
    zr = pos[:, 2] - lay.oz
    if not (np.all(np.isfinite(pos)) and np.isfinite(vmax)):
        return "a particle position or velocity is not finite"
    if not vmax <= guard.max_speed_m_s:
        return "particle speed %.3g m/s exceeds guard.max_speed_m_s = %g" % (vmax, guard.max_speed_m_s)
    if not ek <= guard.max_kinetic_energy_per_mass_j_kg:
        return "kinetic energy per mass %.3g J/kg exceeds guard.max_kinetic_energy_per_mass_j_kg = %g" % (
            ek, guard.max_kinetic_energy_per_mass_j_kg)
    if np.any(zr > lay.top_limit):
        k = int(np.argmax(zr))
        return "particle %d is %.3g m above the plate (impossible: limit %.3g m)" % (ids[k], zr[k], lay.top_limit)
    if np.any(pos[:, 0] < lay.back_x):
        k = int(np.argmin(pos[:, 0]))
        return "particle %d passed through the back wall (x = %.4g m)" % (ids[k], pos[k, 0])
    return None


def plan_feed(cfg, lay: Layout, st, rng, species, v0, t, rad, pos, screen_motion):
    """The particles due since the last call (the feed rate since st.feed_t_last, plus queued
    re-feeds of periodic flow), placed in the feed box without overlap (geometry.place_spheres,
    the run's random stream in st.rng_state); updates the run state's feed bookkeeping (unplaced
    particles stay due).  Returns (species list, positions (k, 3), velocity (3,)) of the
    particles to add, or None when nothing is due.  `screen_motion()` -> (displacement,
    velocity): with vibration.method = "frame" the feed box is fixed in the lab, so it moves in
    the screen's coordinates.  The engine adds them and counts st.fed / st.fed_volume."""
    fd = cfg.feed
    if fd.feed_until_s < 0 or t <= fd.feed_until_s:
        st.feed_acc += lay.rate * max(0.0, t - st.feed_t_last)
    st.feed_t_last = t
    n_rate = int(st.feed_acc)
    if n_rate == 0 and not any(st.refeed):
        return None
    want = []
    vols = list(st.fed_volume)
    for _ in range(n_rate):
        s = geo.next_species(vols, fd.small_volume_fraction)
        vols[s] += species[s]["radius"] ** 3
        want.append(s)
    want += [SMALL] * st.refeed[SMALL] + [LARGE] * st.refeed[LARGE]
    lo, hi = np.array(lay.feed_lo), np.array(lay.feed_hi)
    v_new = v0
    if cfg.vibration.method == "frame":
        disp, svel = screen_motion()
        lo, hi, v_new = lo - disp, hi - disp, v0 - svel
    if lay.periodic_x and len(pos):
        top = float(np.percentile(pos[:, 2] + rad, 90))
        shift = max(0.0, top + fd.d_large_m - lo[2])
        lo[2] += shift
        hi[2] += shift
        if hi[2] > lay.oz + lay.top_limit - 0.01:
            raise GuardStop("the bed is too thick for the periodic cell")
    # others: spheres that may overlap the feed box
    near = (pos[:, 2] + rad > lo[2] - fd.d_large_m) & (pos[:, 0] - rad < hi[0] + fd.d_large_m) \
        if len(pos) else np.zeros(0, bool)
    if lay.periodic_x:
        near = pos[:, 2] + rad > lo[2] - fd.d_large_m if len(pos) else near
    radii = np.array([species[s]["radius"] for s in want])
    period = (lay.plate_length if lay.periodic_x else 0.0, lay.plate_width if lay.periodic_y else 0.0, 0.0)
    rng.bit_generator.state = st.rng_state or rng.bit_generator.state
    new_pos, ok = geo.place_spheres(rng, radii, lo, hi, pos[near] if len(pos) else None,
                                    rad[near] if len(pos) else None, period=period)
    st.rng_state = rng.bit_generator.state
    # bookkeeping: rate particles first, then re-feeds; unplaced ones stay due
    st.feed_acc -= int(np.sum(ok[:n_rate]))
    st.placement_failures += int(len(ok) - ok.sum())
    for s in (SMALL, LARGE):
        placed_refeed = int(np.sum(ok[n_rate:] & (np.array(want[n_rate:], int) == s))) if len(want) > n_rate else 0
        st.refeed[s] -= placed_refeed
    return [want[k] for k in np.flatnonzero(ok)], new_pos, v_new


def guard_message(why, t, iteration, dt, pwave_dt):
    """The run guard's one-line message (both engines)."""
    return ("run guard: %s at t = %.6g s (iteration %d) with dt = %.4g s (%.2f x the P-wave "
            "step): the integration is unstable; reduce time.dt_s or time.dt_safety" % (
                why, t, iteration, dt, dt / pwave_dt))


def wrap_shift(pos, cell_physical):
    """Shift that wraps positions into the cell along the physically periodic axes."""
    shift = np.zeros_like(pos)
    for k, per in enumerate(cell_physical):
        if per > 0:
            shift[:, k] = -np.floor(pos[:, k] / per) * per
    return shift


# ---------------------------------------------------------------- checkpoints (both engines)
def checkpoint_json(out_path):
    """The checkpoint sidecar of a run file (written by Session.checkpoint)."""
    import os
    return os.path.splitext(out_path)[0] + ".ckpt.json"


def perf_truncate(path, t_max):
    """Resume: drop the performance-log rows written after the checkpoint (they are recomputed);
    a torn last line (killed while writing) ends the kept rows."""
    import os
    if not os.path.exists(path):
        return
    keep = []
    with open(path) as fh:
        for ln in fh:
            try:
                if json.loads(ln)["t"] <= t_max + 1e-12:
                    keep.append(ln if ln.endswith("\n") else ln + "\n")
            except (ValueError, KeyError, TypeError):
                break
    with open(path + ".tmp", "w") as fh:
        fh.writelines(keep)
    os.replace(path + ".tmp", path)


def reopen_for_resume(out_path, perf_path, t_ck):
    """Resume, both engines: reopen the run file (mode "a"), drop the frames, passage rows and
    perf rows after the checkpoint time t_ck, and check the file ends at the checkpoint's frame.
    Returns the RunWriter; raises ConfigError (one line) otherwise."""
    from .config import ConfigError
    try:
        w = schema.RunWriter(out_path, mode="a", xdmf=True)
    except (OSError, schema.SchemaError, KeyError) as e:
        raise ConfigError("--resume: the run file %s cannot be continued: %s; move it away and "
                          "run again without --resume" % (out_path, str(e).splitlines()[0])) from None
    w.truncate_frames(t_ck)
    w.truncate_passage(t_ck)
    perf_truncate(perf_path, t_ck)
    times = sorted(float(g.attrs["time"]) for g in w.f["frames"].values())
    if not times or abs(times[-1] - t_ck) > 1e-9:
        w.close()
        raise ConfigError("--resume: the run file %s has no frame at the checkpoint time t = %.6g s "
                          "(last frame %s): it does not belong to this checkpoint" % (
                              out_path, t_ck, "t = %.6g s" % times[-1] if times else "none"))
    return w


def remove_checkpoints(out_path):
    """Delete a finished run's checkpoint sidecar, saved scenes and temporaries (nothing is left
    to resume; the run file holds the result)."""
    import glob
    import os
    stem = os.path.splitext(out_path)[0]
    for p in glob.glob(glob.escape(stem) + ".ckpt.*"):
        try:
            os.remove(p)
        except OSError:
            pass


def config_difference(old, new):
    """None if two configurations (dicts) may continue one run (only time.duration_s,
    time.threads and time.ranks may differ), else the differing keys in words."""
    old, new = json.loads(json.dumps(old)), json.loads(json.dumps(new))
    # runs made before screen.surface existed were built of facets
    if isinstance(old.get("screen"), dict):
        old["screen"].setdefault("surface", "facets")
        # runs made before the woven deck existed: its settings at their defaults (unused there)
        from .config import ScreenConfig
        for k in ("weave_sides", "weave_segments"):
            old["screen"].setdefault(k, getattr(ScreenConfig, k))
    for d in (old, new):       # what happens after the run finishes is no part of its physics
        if isinstance(d.get("export"), dict):
            d["export"].pop("keep_checkpoints", None)
    for d in (old, new):
        d["time"] = {k: v for k, v in d.get("time", {}).items() if k not in ("duration_s", "threads", "ranks")}
        d.setdefault("engine", "yade")     # runs made before the engine key were YADE's
        if d["engine"] != "liggghts":      # LIGGGHTS's own settings are no part of a YADE run
            d.pop("liggghts", None)
    if old == new:
        return None
    if old.get("engine") != new.get("engine"):
        return "engine"
    diff = sorted(["%s.%s" % (sec, k) for sec in new if isinstance(new[sec], dict)
                   for k in new[sec] if (old.get(sec) or {}).get(k) != new[sec][k]]
                  + [k for k in new if k != "name" and not isinstance(new[k], dict) and old.get(k) != new[k]])
    return ", ".join(diff) or "name"


