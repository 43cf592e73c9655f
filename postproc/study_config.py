"""The study's settings and their defaults, in one place: `ProbeConfig` (where and how a run is
probed: every layout of postproc.study.Study) and `PositionsConfig` (the positions along the
screen: `screenflow study --positions`, the layout postproc.probes.positions).  Each field carries its help, its
bounds and its flag (postproc.options.opt): the dataclass checks itself on construction (one
line naming the bad field), and `screenflow study`'s flags are generated from these tables
(postproc.cli).  Standard library only, as postproc/cg/config.py: the CLI imports it to build
its parser.

Adding a setting: one field here with `metadata=opt(help, bounds...)`; with the CLI marked
(the default) it is a flag of `screenflow study` (`x_length_m` -> `--x-length`), checked and
passed into the dataclass with no other edit."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from . import options
from .cg.config import CGConfig
from .options import opt


def _x_range(v):
    try:
        x0, x1 = v
    except (TypeError, ValueError):
        return "two numbers X0 < X1 [m]"
    if not (options._real(x0) and options._real(x1) and math.isfinite(x0) and math.isfinite(x1) and x0 < x1):
        return "two finite numbers X0 < X1 [m]"
    return None


def _is(cls):
    return lambda v: None if isinstance(v, cls) else "a %s" % cls.__name__


@dataclass
class ProbeConfig:
    """Where and how a run is probed.  Times in s, lengths in m (screen coordinates)."""
    t_start_s: float | None = field(default=None, metadata=opt(
        "start of the steady window [s] (default: the second half of the run; with --positions "
        "1.5 s)", flag="--t0", type=float, finite=True))     # None: io.Run.window's second half
    t_end_s: float | None = field(default=None, metadata=opt(
        "end of the time window [s] (default: the last frame)", flag="--t1", type=float, finite=True))
    stride: int = field(default=1, metadata=opt("every n-th frame of the window", at_least=1))
    x_window_m: tuple | None = field(default=None, metadata=opt(     # None: the whole strip
        "probe the range X0 <= x <= X1 along the flow [m] (default: the whole strip)",
        flag="--x-range", aliases=("--x-window",), type=float, nargs=2, metavar=("X0", "X1"),
        convert=tuple, check=_x_range))
    # > 1: runs not periodic along x are probed in this many windows along the plate (h and <V>
    # vary along the screen)
    n_x_windows: int = field(default=1, metadata=opt(
        "probe open (non-periodic) strips in N windows along x", flag="--x-windows", metavar="N",
        at_least=1))
    dz_m: float = field(default=0.5e-3, metadata=opt(
        "depth-profile spacing [m], as post profile's --spacing", flag="--spacing", aliases=("--dz",),
        positive=True))
    z_max_m: float = field(default=0.0, metadata=opt(
        "top of the profile [m] (0: the highest particle + one large diameter)", cli=False, at_least=0.0))
    min_phi: float = field(default=0.05, metadata=opt(
        "rheology only where the bed is (phi above this)", cli=False, between=(0.0, 1.0)))
    # fits across runs: dense points only, and z > width_m (the screen's half-empty kernels
    # bias phi there, docs/coarse-graining.md)
    fit_min_phi: float = field(default=0.2, metadata=opt(
        "fits across runs: points with phi above this only", cli=False, between=(0.0, 1.0)))
    bed_method: str = field(default="threshold", metadata=opt(
        "bed depth definition (postproc.scaling.bed_depth)", cli=False, choices=("threshold", "integral")))
    fit_partition: bool = field(default=True, metadata=opt(
        "fit k_t of the chapter-4 model to tau(z)", cli=False, boolean=True))
    # the CG settings (postproc.cg.config): kernel width 5 mm (the large diameter), cut-off
    # RHEOLOGY_CUTOFF = 4w (shear rates: 0.2 % bias, 4 % at the views' 3w), kinetic reference
    # "view", line rule "auto" (the exact split rule on profiles); docs/coarse-graining.md;
    # their flags: postproc.cli.add_cg_options
    cg: CGConfig = field(default_factory=CGConfig.for_rheology, metadata=opt(
        "the CG settings", cli=False, check=_is(CGConfig)))

    def __post_init__(self):
        options.check_fields(self)

    def replace(self, **kw):
        """dataclasses.replace, an unknown setting named (one line)."""
        return options.replace(self, **kw)

    @property
    def width_m(self):
        """The CG kernel width [m] (cg.width)."""
        return self.cg.width


def parse_positions(text):
    """'0.05,0.15,0.25' -> (0.05, 0.15, 0.25); ValueError naming the bad item."""
    out = []
    for s in str(text).split(","):
        s = s.strip()
        if not s:
            continue
        try:
            v = float(s)
        except ValueError:
            raise ValueError("--positions: %r is not a number (give x in m, comma-separated)" % s) from None
        if not math.isfinite(v):
            raise ValueError("--positions: %r is not a finite number" % s)
        out.append(v)
    if not out:
        raise ValueError("--positions: no position given")
    return tuple(out)


def _finite_xs(v):
    try:
        ok = len(v) > 0 and all(options._real(x) and math.isfinite(x) for x in v)
    except TypeError:
        ok = False
    return None if ok else "one or more finite x [m]"


def _none_if_negative(x):
    """--wall-x < 0: no near-wall profile (NaN)."""
    return float("nan") if x < 0 else x


def _real_or_nan(v):
    return None if options._real(v) and not math.isinf(v) else "a number [m] (NaN: no wall profile)"


@dataclass
class PositionsConfig:
    """Where and when a run is probed along the screen.  Lengths in m, times in s."""
    positions_m: tuple = field(default=(0.05, 0.15, 0.25, 0.35), metadata=opt(   # from the feed end
        "window centres along x [m], e.g. 0.05,0.15,0.25,0.35: position-resolved report",
        metavar="X,X,...", type=str, convert=parse_positions, check=_finite_xs, show_default=False))
    x_length_m: float = field(default=0.04, metadata=opt(       # 8 large diameters
        "window length along x [m]", positive=True))
    across: str = field(default="central", metadata=opt(
        "average across the central band or the whole width", choices=("central", "full")))
    central_width_m: float = field(default=0.2, metadata=opt(   # thesis screen 308 mm: 54 mm from each wall
        "central band width [m]", positive=True))
    wall_band_m: float = field(default=0.025, metadata=opt(     # 5 large diameters
        "near-wall band from y = 0 [m]", positive=True))
    wall_x_m: float | None = field(default=None, metadata=opt(  # None: the first position; NaN: none
        "x of the near-wall profile [m] (default: the first position; < 0: none)", type=float,
        convert=_none_if_negative, check=_real_or_nan))
    t_instant_s: float = field(default=1.5, metadata=opt(       # the thesis's instant (Fig. 4.3)
        "the instant of the instantaneous profiles [s]", flag="--t", finite=True))
    instant_half_window_s: float = field(default=0.03, metadata=opt(
        "frames within +- dt of --t [s]", flag="--dt", positive=True))
    n_blocks: int = field(default=3, metadata=opt(
        "time blocks of the steady window for the scatter", flag="--blocks", at_least=1))
    # the steady window's start when --t0 is not given (the thesis's steady flow from 1.5 s);
    # the other layouts start at Run.window's default (the second half of the run)
    t_steady_s: float = field(default=1.5, metadata=opt(
        "start of the steady window without --t0 [s]", cli=False, finite=True))

    def __post_init__(self):
        options.check_fields(self)

    def check(self):
        """The settings checked again (a field set after construction); returns self."""
        return options.check_fields(self)

    def replace(self, **kw):
        """dataclasses.replace, an unknown setting named (one line)."""
        return options.replace(self, **kw)
