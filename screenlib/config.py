"""Run configuration: a tree of dataclasses, read from TOML or a batch-table row, validated
before YADE starts.  Defaults are the thesis base case (Table 3.1).  Every field carries its
unit in its name (``_m``, ``_s``, ``_hz``, ``_deg``, ``_pa``, ``_kg_m3``) or is dimensionless.

Leaf names are unique across sections, so a batch table may name a column by its leaf
(``frequency_hz``) or by its dotted path (``vibration.frequency_hz``).

Pure standard library: imported by both Pythons.
"""
from __future__ import annotations

import dataclasses
import json
import math
import tomllib
from dataclasses import dataclass, field, fields
from typing import Optional


BOX_LAYOUTS = ("pieces", "grid")   # screen.box_layout: geometry.plate_boxes / plate_grid_boxes
SURFACES = ("facets", "boxes", "woven", "flat")   # how the deck (and walls) are built, see screenlib/scene.py
# woven: a plain-weave wire mesh (geometry.woven_mesh) instead of the plate; its triangle count
# grows with the deck's area, the full screen is refused above this many (docs/scene.md)
WOVEN_MAX_TRIANGLES = 400000
# screen.weave_wires: how the woven deck's wires are built on YADE: "facets" (triangulated tubes,
# geometry.woven_mesh) or "cylinders" (round wires: chains of YADE GridConnection cylinders along
# the same crimped centre lines, geometry.weave_polylines; one sphere-cylinder contact per wire)
WEAVE_WIRES = ("facets", "cylinders")
# "flat": a deck without holes (one box slab on YADE, two triangles on LIGGGHTS): a chute, nothing passes
# rolling resistance: "mindlin" = YADE's Law2_ScGeom_MindlinPhys_Mindlin moment (elastic-plastic on
# the pair's relative rotation, |M| <= eta R_mean |F_n|); "cdt" = EDEM's constant directional torque
# on each particle's own spin, T_i = -mu_r R_i |F_n| w_i/|w_i| per contact (Ai et al. 2011, model A)
ROLLING_MODELS = ("mindlin", "cdt")
# the DEM engine that runs the scene: YADE (the reference, default) or LIGGGHTS (the fast engine,
# driven in-process through libliggghts.so.3); one scene description, docs/engines.md
ENGINES = ("yade", "liggghts")


class ConfigError(ValueError):
    """An invalid configuration; the message names the key, the value and the allowed range."""


@dataclass
class ScreenConfig:
    """The perforated plate (thesis ch. 3.1: 450 mm x 308 mm, 3.5 mm square apertures, 25 deg)."""
    length_m: float = 0.450
    width_m: float = 0.308
    aperture_m: float = 3.5e-3
    bar_m: float = 1.0e-3          # bar width between holes: not given by the thesis
    inclination_deg: float = 25.0
    side_walls: bool = True
    back_wall: bool = True
    wall_height_m: float = 0.04
    expect_screening: bool = True  # then the small diameter must be below the aperture
    surface: str = "boxes"         # boxes: Box bodies; facets: triangles (diagonal artefact); woven: wire mesh; flat: no holes, docs/scene.md
    box_layout: str = "pieces"     # boxes: "pieces" (disjoint) or "grid" (long bars, 40x fewer bodies), docs/scene.md
    grid_step_m: float = 2e-5      # grid: the cross bars' top this far below the rows' (hides the crossings)
    weave_sides: int = 8           # woven: flat faces around a wire (a multiple of 4: faces on top and at the sides)
    weave_segments: int = 6        # woven: rings per pitch along a wire
    weave_wires: str = "facets"    # woven on YADE: "facets" (triangulated tubes) or "cylinders" (round wires), docs/scene.md


@dataclass
class MaterialConfig:
    """Hertz-Mindlin (no slip) parameters, thesis Table 3.1; pairs p-p and p-s (p-screen)."""
    particle_shear_modulus_pa: float = 23e6
    particle_poisson: float = 0.3
    particle_density_kg_m3: float = 2678.0
    screen_shear_modulus_pa: float = 79.92e9
    screen_poisson: float = 0.29
    screen_density_kg_m3: float = 7861.0
    restitution_pp: float = 0.1
    restitution_ps: float = 0.2
    friction_pp: float = 0.545
    friction_ps: float = 0.5
    rolling_friction: float = 0.01          # mindlin: YADE's eta; cdt: EDEM's mu_r (all pairs)
    rolling_friction_ps: float = -1.0       # particle-screen pair alone; < 0: rolling_friction (LIGGGHTS only)
    rolling_stiffness: float = 1e-4         # YADE's krot (large values are unstable); mindlin only
    rolling_model: str = "mindlin"          # mindlin | cdt, see ROLLING_MODELS and docs/scene.md
    rolling_every_steps: int = 10           # cdt only: steps between torque updates


@dataclass
class FeedConfig:
    """Continuous binary feed (thesis: 7000 particles/s, v0 = 0.05 m/s downwards)."""
    d_small_m: float = 3e-3
    d_large_m: float = 5e-3
    small_volume_fraction: float = 0.5      # 50 % of the feed volume is small particles
    rate_per_s: float = 7000.0              # for the full width; a strip gets its share
    feed_velocity_m_s: float = 0.05         # downward (vertical) speed at creation
    feed_until_s: float = -1.0              # stop feeding at this time; < 0: feed all run
    feed_zone_length_m: float = 0.03        # extent of the feed zone along the slope
    feed_height_m: float = 0.02             # height of the feed zone's bottom above the plate
    initial_particles: int = 0              # optional bed placed at t = 0 (tests, strips)
    seed: int = 1


@dataclass
class VibrationConfig:
    """Sinusoidal translation y(t) = a sin(2 pi f t) of the rigid screen (eq. 5.3)."""
    frequency_hz: float = 4.0
    amplitude_m: float = 1e-3
    direction: str = "vertical"             # vertical | normal | throw
    throw_angle_deg: float = 45.0           # from the plate, for direction = "throw"
    method: str = "moving"                  # moving: move the facets; frame: plate frame, g(t)
    frame_phase_step_rad: float = 0.01      # frame: g(t) updated every k steps, k*omega*dt <= this


@dataclass
class SceneConfig:
    """`full`: the whole screen with an open discharge end; `strip`: periodic across the width."""
    kind: str = "strip"                     # full | strip
    strip_width_m: float = 0.0225           # strip only: across-width period (~5 holes)
    periodic_flow: bool = False             # strip only: periodic along the flow too
    strip_length_m: float = 0.0             # strip only; 0: the screen length


@dataclass
class TimeConfig:
    """Time step: a fraction of YADE's P-wave estimate (stable with e = 0.1 up to ~1.2x)."""
    duration_s: float = 3.0
    dt_s: float = 0.0                       # 0: dt_safety * PWaveTimeStep
    dt_safety: float = 0.5                  # 0.7 biases e_pp to 0.090 (target 0.1); see docs/stability.md
    force_dt: bool = False                  # accept a dt above the stability limit
    threads: int = 1                        # YADE: OpenMP threads
    ranks: int = 0                          # LIGGGHTS: MPI ranks (screenflow run --ranks N); 0: time.threads
    verlet_fraction: float = 0.25           # collider verletDist / d_small (docs/dem-performance.md)


@dataclass
class ExportConfig:
    """The HDF5 export hook (a PyRunner) and progress output."""
    every_s: float = 0.01                   # simulated time between frames
    every_steps: int = 0                    # > 0: use an iteration period instead
    contacts: bool = True
    vtk: bool = False                       # also write particle .vtu + .pvd for ParaView
    checkpoint_every_frames: int = 1        # O.save every K frames (resume recomputes < K periods); 0: never
    keep_checkpoints: bool = False          # keep the last checkpoint of a finished run (to extend it with --resume)
    progress_every_s: float = 10.0          # wall-clock seconds between progress lines
    perf_log: bool = True                   # <file>.perf.jsonl: wall time, beads, engine times per frame
    file_name: str = "run.h5"


@dataclass
class GuardConfig:
    """The run guard: stop cleanly when the integration blows up."""
    max_speed_m_s: float = 20.0
    max_kinetic_energy_per_mass_j_kg: float = 50.0
    check_every_steps: int = 200
    speed_check_steps: int = 10             # the cheap kinetic-energy check between ticks


@dataclass
class LiggghtsConfig:
    """Settings of the LIGGGHTS engine alone (engine = "liggghts"); docs/engines.md."""
    mesh_max_pitches: int = 25              # plate mesh: no triangle longer than this many pitches
    skin_fraction: float = 0.5              # neighbour skin / d_small (YADE's verletDist is time.verlet_fraction)
    limit_force: bool = False               # hertz limitForce: cut the damped normal force at 0 (breaks e of Table 3.1: docs/engines.md)
    curvature_tolerant: bool = False        # fix mesh/surface curvature_tolerant (coplanar plate: not needed)
    library: str = "libliggghts.so.3"       # the shared library (Debian libliggghts3)


@dataclass
class RunConfig:
    name: str = "run"
    engine: str = "yade"                    # yade | liggghts (ENGINES)
    screen: ScreenConfig = field(default_factory=ScreenConfig)
    material: MaterialConfig = field(default_factory=MaterialConfig)
    feed: FeedConfig = field(default_factory=FeedConfig)
    vibration: VibrationConfig = field(default_factory=VibrationConfig)
    scene: SceneConfig = field(default_factory=SceneConfig)
    time: TimeConfig = field(default_factory=TimeConfig)
    export: ExportConfig = field(default_factory=ExportConfig)
    guard: GuardConfig = field(default_factory=GuardConfig)
    liggghts: LiggghtsConfig = field(default_factory=LiggghtsConfig)

    # ---- conversion ----
    def to_dict(self):
        return dataclasses.asdict(self)

    def to_json(self):
        return json.dumps(self.to_dict(), sort_keys=True)

    def validate(self):
        """Raise ConfigError naming the first invalid value; returns self."""
        validate(self)
        return self


TOP_KEYS = ("name", "engine")    # plain keys at the top of the file (not sections)
SECTIONS = {f.name: f.type for f in fields(RunConfig) if f.name not in TOP_KEYS}
_SECTION_CLASSES = {f.name: f.default_factory for f in fields(RunConfig) if f.name not in TOP_KEYS}


def _leaf_index():
    idx = {}
    for sec, cls in _SECTION_CLASSES.items():
        for f in fields(cls):
            if f.name in idx:
                raise RuntimeError("leaf name %r is not unique" % f.name)
            idx[f.name] = sec
    return idx


LEAVES = _leaf_index()


def _coerce(key, value, default):
    """Convert value to the type of default, refusing anything that does not fit."""
    if isinstance(default, bool):
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.strip().lower() in ("true", "false", "1", "0", "yes", "no"):
            return value.strip().lower() in ("true", "1", "yes")
        if isinstance(value, int) and value in (0, 1):
            return bool(value)
        raise ConfigError("%s = %r: expected true or false" % (key, value))
    if isinstance(default, int):
        if isinstance(value, bool):
            raise ConfigError("%s = %r: expected an integer" % (key, value))
        if isinstance(value, int):
            return value
        if isinstance(value, float) and value.is_integer():
            return int(value)
        if isinstance(value, str):
            try:
                return int(value.strip())
            except ValueError:
                pass
        raise ConfigError("%s = %r: expected an integer" % (key, value))
    if isinstance(default, float):
        if isinstance(value, bool):
            raise ConfigError("%s = %r: expected a number" % (key, value))
        if isinstance(value, (int, float)):
            return float(value)
        if isinstance(value, str):
            try:
                return float(value.strip())
            except ValueError:
                pass
        raise ConfigError("%s = %r: expected a number" % (key, value))
    if isinstance(default, str):
        if isinstance(value, str):
            return value
        raise ConfigError("%s = %r: expected a string" % (key, value))
    raise ConfigError("%s: unsupported type" % key)


def rolling_pairs(m):
    """(particle-particle, particle-screen) rolling friction of a MaterialConfig
    (rolling_friction_ps < 0: the one rolling_friction for both)."""
    return m.rolling_friction, (m.rolling_friction if m.rolling_friction_ps < 0 else m.rolling_friction_ps)


def from_dict(d, base: Optional[RunConfig] = None, validate_now=True) -> RunConfig:
    """Build a RunConfig from a nested dict (TOML layout); unknown keys are refused."""
    cfg = base if base is not None else RunConfig()
    if not isinstance(d, dict):
        raise ConfigError("configuration must be a table of sections, got %r" % type(d).__name__)
    for key, val in d.items():
        if key in TOP_KEYS:
            setattr(cfg, key, _coerce(key, val, ""))
            continue
        if key not in _SECTION_CLASSES:
            raise ConfigError("unknown key %r (allowed: %s, sections %s)" % (
                key, ", ".join(TOP_KEYS), ", ".join(_SECTION_CLASSES)))
        if not isinstance(val, dict):
            raise ConfigError("[%s] must be a table, got %r" % (key, val))
        sec = getattr(cfg, key)
        names = {f.name for f in fields(sec)}
        for k, v in val.items():
            if k not in names:
                raise ConfigError("unknown key %s.%s (allowed: %s)" % (key, k, ", ".join(sorted(names))))
            setattr(sec, k, _coerce("%s.%s" % (key, k), v, getattr(sec, k)))
    if validate_now:
        validate(cfg)
    return cfg


def from_flat(params, base: Optional[RunConfig] = None, validate_now=True) -> RunConfig:
    """Build from flat key/value pairs (a batch-table row): keys are leaf names or dotted
    paths; values may be strings (parsed as numbers/booleans by the field's type, never
    evaluated as Python)."""
    nested = {}
    for key, val in params.items():
        key = str(key).strip()
        if key in ("name", "description"):
            nested["name"] = str(val)
            continue
        if key == "engine":
            nested["engine"] = str(val).strip()
            continue
        if "." in key:
            sec, leaf = key.split(".", 1)
        elif key in LEAVES:
            sec, leaf = LEAVES[key], key
        else:
            raise ConfigError("unknown key %r" % key)
        nested.setdefault(sec, {})[leaf] = val
    return from_dict(nested, base=base, validate_now=validate_now)


def load(path, overrides=None) -> RunConfig:
    """Read a TOML file (and optional flat overrides), validate, return the RunConfig."""
    try:
        with open(path, "rb") as fh:
            d = tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError("configuration file %s does not exist" % path) from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError("%s: not valid TOML: %s" % (path, e)) from None
    except UnicodeDecodeError:
        raise ConfigError("%s: not valid TOML: the file is not UTF-8 text" % path) from None
    except OSError as e:
        raise ConfigError("cannot read the configuration %s: %s" % (path, e.strerror or e)) from None
    cfg = from_dict(d, validate_now=not overrides)
    if overrides:
        cfg = from_flat(overrides, base=cfg)
    return cfg


def with_ranks(cfg: RunConfig) -> RunConfig:
    """time.ranks = 0 (the default) means "the run's cores, time.threads": MPI ranks on LIGGGHTS,
    1 on YADE (which uses its threads).  Applied once, after every override, so that
    `--set threads=1` gives one rank."""
    if cfg.time.ranks == 0:
        cfg.time.ranks = cfg.time.threads if cfg.engine == "liggghts" else 1
    return cfg


def parse_sets(items):
    """`--set KEY=VALUE` arguments -> {key: value}; ConfigError naming one without '='."""
    out = {}
    for item in items or ():
        if "=" not in item:
            raise ConfigError("--set expects key=value, got %r" % item)
        k, v = item.split("=", 1)
        out[k.strip()] = v.strip()
    return out


def resolve(path, sets=(), threads=None, ranks=None) -> RunConfig:
    """The one place a run's configuration is read: the TOML file, then the `--set KEY=VALUE`
    overrides, then `threads` (None: keep time.threads of the file, as every CLI flag whose
    value is None keeps the configured value), validated once.  The YADE child gets the result
    as JSON (to_json / from_json) and does not read the TOML again."""
    overrides = parse_sets(sets)
    if threads is not None:
        overrides["time.threads"] = threads
    if ranks is not None:
        overrides["time.ranks"] = ranks
    return with_ranks(load(path, overrides or None))


def from_json(text) -> RunConfig:
    return from_dict(json.loads(text))


# ---------------------------------------------------------------- validation
def _need(cond, key, value, allowed):
    if not cond:
        raise ConfigError("%s = %r is invalid: allowed %s" % (key, value, allowed))


def _finite(key, v):
    _need(isinstance(v, (int, float)) and math.isfinite(v), key, v, "a finite number")


def validate(cfg: RunConfig):
    """Raise ConfigError for the first invalid value (key, value, allowed range)."""
    for sec in _SECTION_CLASSES:
        obj = getattr(cfg, sec)
        for f in fields(obj):
            v = getattr(obj, f.name)
            if isinstance(v, float):
                _finite("%s.%s" % (sec, f.name), v)
    _need(cfg.engine in ENGINES, "engine", cfg.engine, "one of " + ", ".join(ENGINES))
    s, m, fd, v, sc, t, e, g = (cfg.screen, cfg.material, cfg.feed, cfg.vibration, cfg.scene,
                                cfg.time, cfg.export, cfg.guard)
    _need(s.aperture_m > 0, "screen.aperture_m", s.aperture_m, "> 0")
    _need(s.bar_m > 0, "screen.bar_m", s.bar_m, "> 0")
    _need(s.length_m >= s.aperture_m + 2 * s.bar_m, "screen.length_m", s.length_m,
          ">= one aperture plus two bars")
    _need(s.width_m >= s.aperture_m + 2 * s.bar_m, "screen.width_m", s.width_m,
          ">= one aperture plus two bars")
    _need(0 <= s.inclination_deg < 90, "screen.inclination_deg", s.inclination_deg, "0 <= x < 90")
    _need(s.wall_height_m > 0, "screen.wall_height_m", s.wall_height_m, "> 0")
    _need(s.surface in SURFACES, "screen.surface", s.surface, "one of " + ", ".join(SURFACES))
    _need(s.box_layout in BOX_LAYOUTS, "screen.box_layout", s.box_layout, "one of " + ", ".join(BOX_LAYOUTS))
    _need(0 < s.grid_step_m < s.bar_m, "screen.grid_step_m", s.grid_step_m,
          "0 < x < screen.bar_m (the plate is one bar width thick)")
    _need(4 <= s.weave_sides <= 64 and s.weave_sides % 4 == 0, "screen.weave_sides", s.weave_sides,
          "a multiple of 4 from 4 to 64")
    _need(2 <= s.weave_segments <= 64, "screen.weave_segments", s.weave_segments, "2..64")
    _need(s.weave_wires in WEAVE_WIRES, "screen.weave_wires", s.weave_wires, "one of " + ", ".join(WEAVE_WIRES))
    if s.weave_wires == "cylinders":
        _need(s.surface == "woven", "screen.weave_wires", s.weave_wires,
              "\"facets\" unless screen.surface = \"woven\" (round wires are the woven deck's)")
        _need(cfg.engine == "yade", "screen.weave_wires", s.weave_wires,
              "\"facets\" with engine = \"liggghts\" (LIGGGHTS's primitive cylinders are infinite and "
              "straight; its woven deck is the triangulated mesh)")
        _need(cfg.scene.kind == "full", "screen.weave_wires", s.weave_wires,
              "\"facets\" with scene.kind = \"strip\" (a periodic cell: YADE 2023.02a's sphere-cylinder "
              "contact puts the contact point at the wire's periodic image, and Hertz-Mindlin's relative "
              "velocity then gets a lever arm of whole cells, docs/scene.md; use scene.kind = \"full\")")
        _need(cfg.vibration.method == "frame", "screen.weave_wires", s.weave_wires,
              "\"facets\" with vibration.method = \"moving\" (the round-wire deck is static in the "
              "screen frame: use vibration.method = \"frame\")")
    for k in ("particle_shear_modulus_pa", "screen_shear_modulus_pa",
              "particle_density_kg_m3", "screen_density_kg_m3"):
        _need(getattr(m, k) > 0, "material." + k, getattr(m, k), "> 0")
    for k in ("particle_poisson", "screen_poisson"):
        _need(-1 < getattr(m, k) < 0.5, "material." + k, getattr(m, k), "-1 < x < 0.5")
    for k in ("restitution_pp", "restitution_ps"):
        _need(0 < getattr(m, k) <= 1, "material." + k, getattr(m, k), "0 < e <= 1")
    for k in ("friction_pp", "friction_ps", "rolling_friction", "rolling_stiffness"):
        _need(getattr(m, k) >= 0, "material." + k, getattr(m, k), ">= 0")
    _need(m.rolling_friction_ps < 0 or m.rolling_friction_ps == m.rolling_friction or cfg.engine == "liggghts",
          "material.rolling_friction_ps", m.rolling_friction_ps,
          "< 0 (= material.rolling_friction) with engine = \"yade\" (YADE's rolling friction is one value "
          "for all pairs; a per-pair value needs engine = \"liggghts\")")
    _need(m.rolling_model in ROLLING_MODELS, "material.rolling_model", m.rolling_model,
          "one of " + ", ".join(ROLLING_MODELS))
    _need(1 <= m.rolling_every_steps <= 1000, "material.rolling_every_steps",
          m.rolling_every_steps, "1..1000")
    _need(fd.d_small_m > 0, "feed.d_small_m", fd.d_small_m, "> 0")
    _need(fd.d_large_m > fd.d_small_m, "feed.d_large_m", fd.d_large_m,
          "> feed.d_small_m (%g)" % fd.d_small_m)
    flat = s.surface == "flat"       # no holes: expect_screening is implied false
    _need(not (flat and s.box_layout == "grid"), "screen.box_layout", s.box_layout,
          "\"pieces\" with screen.surface = \"flat\" (a flat deck has no bars to lay out)")
    if s.expect_screening and not flat:
        _need(fd.d_small_m < s.aperture_m, "feed.d_small_m", fd.d_small_m,
              "< screen.aperture_m (%g) when screen.expect_screening" % s.aperture_m)
    _need(flat or fd.d_large_m > s.aperture_m, "feed.d_large_m", fd.d_large_m,
          "> screen.aperture_m (%g): large particles must not pass" % s.aperture_m)
    _need(0 <= fd.small_volume_fraction <= 1, "feed.small_volume_fraction",
          fd.small_volume_fraction, "0 <= x <= 1")
    _need(fd.rate_per_s >= 0, "feed.rate_per_s", fd.rate_per_s, ">= 0")
    _need(fd.feed_velocity_m_s >= 0, "feed.feed_velocity_m_s", fd.feed_velocity_m_s, ">= 0")
    _need(fd.feed_zone_length_m > fd.d_large_m, "feed.feed_zone_length_m", fd.feed_zone_length_m,
          "> feed.d_large_m")
    _need(fd.feed_height_m > 0, "feed.feed_height_m", fd.feed_height_m, "> 0")
    _need(fd.initial_particles >= 0, "feed.initial_particles", fd.initial_particles, ">= 0")
    _need(v.frequency_hz > 0, "vibration.frequency_hz", v.frequency_hz, "> 0")
    _need(v.amplitude_m >= 0, "vibration.amplitude_m", v.amplitude_m, ">= 0")
    _need(v.direction in ("vertical", "normal", "throw"), "vibration.direction", v.direction,
          "one of vertical, normal, throw")
    _need(0 < v.throw_angle_deg < 180, "vibration.throw_angle_deg", v.throw_angle_deg, "0 < x < 180")
    _need(v.method in ("moving", "frame"), "vibration.method", v.method, "one of moving, frame")
    _need(0 < v.frame_phase_step_rad <= 0.1, "vibration.frame_phase_step_rad",
          v.frame_phase_step_rad, "0 < x <= 0.1")
    _need(sc.kind in ("full", "strip"), "scene.kind", sc.kind, "one of full, strip")
    pitch = s.aperture_m + s.bar_m
    if sc.kind == "strip":
        _need(sc.strip_width_m >= 2 * fd.d_large_m and sc.strip_width_m >= pitch,
              "scene.strip_width_m", sc.strip_width_m,
              ">= 2 large diameters and >= one pitch (%g m)" % pitch)
        _need(sc.strip_length_m >= 0, "scene.strip_length_m", sc.strip_length_m, ">= 0")
    if s.surface == "woven":
        _woven_feasible(cfg)
    _need(t.duration_s > 0, "time.duration_s", t.duration_s, "> 0")
    _need(t.dt_s >= 0, "time.dt_s", t.dt_s, ">= 0 (0 = automatic)")
    _need(0 < t.dt_safety <= 4, "time.dt_safety", t.dt_safety, "0 < x <= 4")
    _need(1 <= t.threads <= 256, "time.threads", t.threads, "1..256")
    _need(0 <= t.ranks <= 4096, "time.ranks", t.ranks, "0..4096 (0: time.threads)")
    _need(t.ranks <= 1 or cfg.engine == "liggghts", "time.ranks", t.ranks,
          "1 with engine = \"yade\" (MPI ranks are LIGGGHTS's; YADE uses time.threads)")
    lg = cfg.liggghts
    _need(1 <= lg.mesh_max_pitches <= 10000, "liggghts.mesh_max_pitches", lg.mesh_max_pitches, "1..10000")
    _need(0 < lg.skin_fraction <= 2, "liggghts.skin_fraction", lg.skin_fraction, "0 < x <= 2")
    _need(0 < t.verlet_fraction <= 2, "time.verlet_fraction", t.verlet_fraction, "0 < x <= 2")
    _need(e.every_s >= 0 and e.every_steps >= 0 and (e.every_s > 0 or e.every_steps > 0),
          "export.every_s", e.every_s, "> 0 (or export.every_steps > 0)")
    _need(e.checkpoint_every_frames >= 0, "export.checkpoint_every_frames",
          e.checkpoint_every_frames, ">= 0")
    _need(e.progress_every_s > 0, "export.progress_every_s", e.progress_every_s, "> 0")
    _need(e.file_name.endswith(".h5") and "/" not in e.file_name and not e.file_name.startswith("."),
          "export.file_name", e.file_name, "a plain file name ending in .h5")
    _need(g.max_speed_m_s > 0, "guard.max_speed_m_s", g.max_speed_m_s, "> 0")
    _need(g.max_kinetic_energy_per_mass_j_kg > 0, "guard.max_kinetic_energy_per_mass_j_kg",
          g.max_kinetic_energy_per_mass_j_kg, "> 0")
    _need(g.check_every_steps >= 1, "guard.check_every_steps", g.check_every_steps, ">= 1")
    _need(g.speed_check_steps >= 1, "guard.speed_check_steps", g.speed_check_steps, ">= 1")
    return cfg


def _woven_feasible(cfg):
    """screen.surface = "woven": the weave (2 wire diameters deep) must lie above the removal
    depth (2 large diameters, scene_spec.layout), and the deck's triangles must stay below
    WOVEN_MAX_TRIANGLES (the full screen is ~1.3 million: a strip only; round wires,
    screen.weave_wires = "cylinders", have no such limit)."""
    from . import geometry as geo        # numpy: imported only when a woven deck is asked for
    s, fd = cfg.screen, cfg.feed
    _need(2 * s.bar_m < 2 * fd.d_large_m, "screen.bar_m", s.bar_m,
          "< feed.d_large_m with screen.surface = \"woven\" (the weave is 2 wires deep, beads are "
          "removed 2 large diameters below the deck)")
    if s.weave_wires == "cylinders":     # round wires: no triangles (docs/scene.md: bodies and cost)
        return
    L, W, px, py = geo.plate_extent(cfg)
    n = geo.woven_triangle_count(L, W, s.aperture_m, s.bar_m, s.weave_sides, s.weave_segments, px, py)
    if n > WOVEN_MAX_TRIANGLES:
        raise ConfigError(
            "screen.surface = \"woven\" on a %.4g x %.4g m deck is %d triangles (limit %d): too many "
            "for either engine; use scene.kind = \"strip\" (a shorter scene.strip_length_m) or fewer "
            "screen.weave_sides / screen.weave_segments" % (L, W, n, WOVEN_MAX_TRIANGLES))


def dump_toml(cfg: RunConfig) -> str:
    """The configuration as TOML text (round-trips through load)."""
    def fmt(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return json.dumps(v)
        return repr(v)
    lines = ["name = %s" % fmt(cfg.name), "engine = %s" % fmt(cfg.engine)]
    for sec in _SECTION_CLASSES:
        lines.append("\n[%s]" % sec)
        obj = getattr(cfg, sec)
        for f in fields(obj):
            lines.append("%s = %s" % (f.name, fmt(getattr(obj, f.name))))
    return "\n".join(lines) + "\n"
