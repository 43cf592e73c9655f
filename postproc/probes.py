"""Where and when a run is probed: the probe layouts of the study (postproc.study.Study).

A `Probe` is one depth profile to compute: an x window and a y window (screen coordinates; None
= the whole extent, the CG's default), a set of frames (`Run.window`, or `Run.around` for an
instant) and the time span over which the passage under it is counted.  A *layout* makes the
probes of one run, `layout.probes(run, probe_config) -> ([Probe], [note])`:

- `whole()`: one probe, the configured x window (default the whole plate) over the steady
  window (`Run.window`);
- `x_windows(n)`: n windows along a plate open along x (the whole run if periodic along x);
- `instant(t, dt)`: one probe over the frames within t +- dt (`Run.around`);
- `positions(config)`: windows centred on positions along the deck, across the central band,
  plus one near-wall band, each over the steady window and at the instant (the thesis's
  Fig. 3.2a layout; the positions report, postproc.positions).

The deck's extent is `Run.deck` (the plate the scene built) and every steady window is
`Run.window`: there is no second default.  `screenflow study` uses whole/x_windows,
`screenflow study --positions` uses positions.  Adding a layout: a class with `name`,
`strict`, `report` and `probes(run, probe)` (docs/architecture.md shows one).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Probe:
    """One depth profile to compute (lengths in m, screen coordinates; times in s)."""
    label: str                      # the name tag ("" for the whole run, "x01", "centre_x025_t1.5")
    kind: str                       # "whole", "window", "centre" or "wall"
    when: str                       # "steady" or "instant"
    frames: tuple                   # frame indices to average over
    x_window: tuple | None = None   # None: the whole length (the CG's default)
    y_window: tuple | None = None   # None: the whole width
    x_m: float | None = None        # the position the window is centred on
    passage_span: tuple | None = None   # (t0, t1) of the passage count; None: the frames' times
    # a position probe (the positions report): per-constituent fields, regime layers, h_part,
    # the passage under the window, the profile top from the particles in the window
    detail: bool = False
    n_blocks: int = 1               # time blocks of the window for the scatter (detail probes)


def _steady(run, probe):
    """The steady frames of a run (Run.window of the probe's t0, t1, stride)."""
    return tuple(int(i) for i in run.window(probe.t_start_s, probe.t_end_s, probe.stride))


class Whole:
    """One probe per run: the configured x window (default the whole plate), steady window."""
    name = "whole"
    strict = False          # an error on one run skips that run (listed), the study goes on
    report = "study"        # the report it is written into (postproc.study.write_study_report)
    scaling_fits = ("scaling_velocity", "scaling_flow_rate")   # of postproc.study.SCALING_FITS

    def probes(self, run, probe):
        return [Probe("", "whole", "steady", _steady(run, probe), x_window=probe.x_window_m)], []

    def pools(self, p):
        """Whether the probe's profile goes into the fits across probes (pool_fits)."""
        return True

    def run_row(self, run, info, probes, probe):
        """The layout's per-run numbers (RunInfo.row; none here)."""
        return {}


class XWindows(Whole):
    """n equal windows along a plate open along x, from the upstream end of the last frame's
    particles over the plate's length (run.plate); the whole run if it is periodic along x, has
    no frame or no particle, or an x window is configured."""
    name = "x_windows"

    def __init__(self, n):
        self.n = int(n)

    def probes(self, run, probe):
        n = self.n
        if n <= 1 or probe.x_window_m is not None or run.cell[0] > 0 or run.n_frames == 0:
            return super().probes(run, probe)
        L = float(run.plate[0])
        x = np.asarray(run.frame(-1).to_screen().particles["pos"])[:, 0]
        if x.size == 0:
            return super().probes(run, probe)
        idx = _steady(run, probe)
        x0 = float(np.min(x))
        edges = np.linspace(x0, x0 + L, n + 1)
        return [Probe("x%02d" % k, "window", "steady", idx, x_window=(float(a), float(b)))
                for k, (a, b) in enumerate(zip(edges[:-1], edges[1:]))], []


def whole():
    """The layout of `screenflow study`: one probe per run."""
    return Whole()


def x_windows(n):
    """The layout of `screenflow study --x-windows N`."""
    return XWindows(n) if n > 1 else Whole()


class Instant(Whole):
    """One probe per run over the frames within t +- dt (Run.around): the whole plate at one
    instant, as the thesis's t = 1.5 s profiles (Fig. 4.3); written into the study report."""
    name = "instant"

    def __init__(self, t, dt):
        self.t, self.dt = float(t), float(dt)

    def probes(self, run, probe):
        idx = tuple(int(i) for i in run.around(self.t, self.dt))
        if not idx:
            raise ValueError("%s: no frame within %g +- %g s" % (run.path, self.t, self.dt))
        return [Probe("t%g" % self.t, "whole", "instant", idx, x_window=probe.x_window_m)], []


def instant(t, dt):
    """The layout of one instant: each run's frames within t +- dt [s]."""
    return Instant(t, dt)


def central_band(run, config):
    """(y0, y1) of the probes across the deck: the central band of config.central_width_m, or
    the whole width (config.across = "full", or a run periodic across)."""
    _, W, _ = run.deck
    if config.across == "central" and run.cell[1] <= 0:
        cw = min(config.central_width_m, W)
        return (0.5 * (W - cw), 0.5 * (W + cw))
    return (0.0, W)


class Positions:
    """Windows centred on positions along the deck (config: a study_config.PositionsConfig),
    across the central band, plus one near-wall band, each over the steady window and at the
    instant (the thesis's Fig. 3.2a layout)."""
    name = "positions"
    strict = True           # a position off the deck is a wrong command line: the study stops
    report = "positions"    # postproc.positions.write_report
    scaling_fits = ("scaling_velocity", "scaling_flow_rate", "scaling_velocity_h_part", "scaling_flow_rate_h_part")

    def __init__(self, config):
        self.config = config.check()

    def pools(self, p):
        """The fits pool the steady centre profiles of every position and run."""
        return p.kind == "centre" and p.when == "steady"

    def run_row(self, run, info, probes, probe):
        """The run's steady window, screening summary and passage along the deck."""
        from .positions import run_row
        return run_row(run, info, probes, self.config)

    def t_start(self, probe):
        """The steady window's start: --t0, else the layout's (PositionsConfig.t_steady_s)."""
        return self.config.t_steady_s if probe.t_start_s is None else probe.t_start_s

    def probes(self, run, probe):
        """([Probe], notes): notes (one line each) say what could not be probed.  ValueError for
        a position off the deck or a run periodic along x."""
        path, c = run.path, self.config
        notes = []
        if run.cell[0] > 0:
            raise ValueError("%s: the run is periodic along x; positions along the screen need a "
                             "run open along the flow (kind = 'full' or the open strip)" % path)
        L, W, walls = run.deck
        bad = [x for x in c.positions_m if not 0 <= x <= L]
        if bad:
            raise ValueError("positions: x = %g m is off the deck of %s (0..%g m)" % (bad[0], path, L))
        yc = central_band(run, c)
        idx_s = tuple(int(i) for i in run.window(self.t_start(probe), probe.t_end_s, probe.stride))
        times = np.asarray(run.times)
        ti, dt = c.t_instant_s, c.instant_half_window_s
        idx_i = tuple(int(i) for i in run.around(ti, dt))
        if not idx_i:
            notes.append("%s: no frame within %g +- %g s (frames %g..%g s): no instant profiles" % (
                path, ti, dt, times[0], times[-1]))

        def xwin(x):
            return (max(0.0, x - 0.5 * c.x_length_m), min(L, x + 0.5 * c.x_length_m))
        windows = [("centre", x, xwin(x), yc) for x in c.positions_m]
        wx = c.positions_m[0] if c.wall_x_m is None else c.wall_x_m
        if wx is not None and np.isfinite(wx):
            if not walls:
                notes.append("%s: no side walls (periodic across or none): no wall profile" % path)
            elif not 0 <= wx <= L:
                raise ValueError("wall_x: x = %g m is off the deck (0..%g m)" % (wx, L))
            else:
                windows.append(("wall", wx, xwin(wx), (0.0, min(c.wall_band_m, W))))
        out = []
        for when, idx, span in (("steady", idx_s, None), ("instant", idx_i, (ti - dt, ti + dt))):
            if not idx:
                continue
            for kind, x, xw, yw in windows:
                label = "%s_x%03d%s" % (kind, int(round(x * 1e3)), "" if when == "steady" else "_t%g" % ti)
                out.append(Probe(label, kind, when, idx, tuple(xw), tuple(yw), float(x), span, detail=True,
                                 n_blocks=c.n_blocks if when == "steady" else 1))
        return out, notes


def positions(config):
    """The layout of `screenflow study --positions` (config: a study_config.PositionsConfig)."""
    return Positions(config)
