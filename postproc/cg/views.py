"""Views on the coarse-graining: a depth profile, an x-z plane, a 3D grid; one frame, a uniform
time average over frames, or a time-resolved series.

Coordinates are the screen's (x down-slope, y across, z normal = depth above the screen's mean
surface; see postproc.io.Frame.to_screen).  Coordinates a view does not keep are averaged over a
window *exactly* (MercuryDPM's idea of CG "coordinates"): a particle's kernel factor along an
averaged coordinate is replaced by the fraction of its 1D kernel inside the window divided by the
window's length, so a depth profile is the exact x-y average of the 3D field over the window.
Default windows: the periodic cell if the coordinate is periodic, else the particles' extent
(centre +- radius) in the frame.

Time averages are uniform over the frames: the additive fields (density, momentum, stresses,
gradients) are averaged and the derived ones recomputed, so the averaged velocity is the
mass-weighted <momentum> / <density>.
"""
from __future__ import annotations

import numpy as np

from ..compute import Compute, computed_property
from .config import CGConfig
from .fields import CGFields, CoarseGrainer


def time_average(fields_list, weights=None) -> CGFields:
    """Uniform (or weighted) time average of CGFields: additive fields averaged, derived fields
    (velocity, temperature, ...) follow from them."""
    fields_list = list(fields_list)
    if not fields_list:
        raise ValueError("fields_list: no frames to average")
    n = len(fields_list)
    w = np.full(n, 1.0 / n) if weights is None else np.asarray(weights, float) / np.sum(weights)
    return fields_list[0].combine(fields_list, w)


def _frame_parts(frame):
    """(particles, contacts, cell, cell_origin, time) from a Frame (converted to screen
    coordinates) or a (particles, contacts) tuple."""
    if hasattr(frame, "to_screen"):
        fr = frame.to_screen()
        return fr.particles, fr.contacts, fr.cell, fr.cell_origin, fr.time
    if isinstance(frame, tuple) and len(frame) in (2, 3):
        parts, cont = frame[0], frame[1]
        cell = frame[2] if len(frame) == 3 else None
        return parts, cont, cell, None, np.nan
    raise ValueError("frame: expected a postproc.io.Frame or a (particles, contacts[, cell]) tuple")


class _View(Compute):
    axes = (0, 1, 2)
    _results = "_fields"

    def __init__(self, config: CGConfig | None = None, windows=None, **overrides):
        cfg = config or CGConfig()
        self.config = cfg.replace(**overrides) if overrides else cfg
        self._windows = dict(windows or {})
        self._fields = None
        self._partial = None
        self.series = []            # [(time, CGFields, [partial CGFields])] from compute_series
        self.species_diameters = None   # (G,) mean diameter per species index seen [m]
        self.times = np.zeros(0)

    def _windows_for(self, parts, cell, corg):
        win = {}
        pos = np.asarray(parts["pos"], float)
        rad = np.asarray(parts["radius"], float)
        for a in (0, 1, 2):
            if a in self.axes:
                continue
            if self._windows.get(a) is not None:
                win[a] = tuple(self._windows[a])
            elif cell is not None and np.asarray(cell)[a] > 0:
                o = 0.0 if corg is None else float(np.asarray(corg)[a])
                win[a] = (o, o + float(np.asarray(cell)[a]))
            elif pos.shape[0]:
                win[a] = (float(np.min(pos[:, a] - rad)), float(np.max(pos[:, a] + rad)))
            else:
                raise ValueError("windows: coordinate %d has no window and the frame is empty" % a)
        return win

    def compute_frame(self, frame):
        """The per-frame result (time, CGFields, [partial CGFields per species]) of one frame,
        without storing it: what compute_series averages, and what a parallel mapper computes on
        its workers (postproc.parallel) before average() on the client."""
        parts, cont, cell, corg, t = _frame_parts(frame)
        cg = CoarseGrainer(axes=self.axes, windows=self._windows_for(parts, cell, corg), **self.config.kwargs())
        cg.compute(parts, cont, self.points, cell=cell, cell_origin=corg)
        self._last = {"windows": {"xyz"[a]: list(w) for a, w in cg.windows.items()}, "line_rule": cg.line_rule}
        self._note_species(parts)
        return t, cg.fields, cg.partial

    def _note_species(self, parts):
        """species_diameters: the mean diameter of each species index seen so far (NaN: not
        seen), for the local mean diameter of the partial fields (postproc.profiles)."""
        sp, rad = parts.get("species"), parts.get("radius")
        if sp is None or rad is None or len(sp) == 0:
            return
        sp = np.asarray(sp).astype(int)
        n = int(sp.max()) + 1
        s2 = np.bincount(sp, 2.0 * np.asarray(rad, float), minlength=n)
        cnt = np.bincount(sp, minlength=n)
        new = np.where(cnt > 0, s2 / np.maximum(cnt, 1), np.nan)
        old = self.species_diameters
        if old is not None:
            m = max(old.size, new.size)
            old, new = (np.pad(a, (0, m - a.size), constant_values=np.nan) for a in (old, new))
            new = np.where(np.isfinite(old), old, new)
        self.species_diameters = new

    def compute(self, frame):
        """Fields of one frame (a postproc.io.Frame, or (particles, contacts[, cell]) in
        screen coordinates).  Returns self."""
        t, f, p = self.compute_frame(frame)
        self._fields, self._partial = f, p
        self.times = np.array([t])
        self.series = [(t, f, p)]
        return self

    def compute_series(self, frames, keep_series=True):
        """Every frame of an iterable (e.g. run.frames(t0, t1)): the time-resolved series
        (self.series, self.times) and its uniform time average (self.fields).  Returns self."""
        from ..progress import progress
        return self.average((self.compute_frame(fr) for fr in progress(
            frames, type(self).__name__, enabled=self.config.progress, unit="frames")), keep_series)

    def average(self, per_frame, keep_series=True):
        """The uniform time average of per-frame results (compute_frame's, in frame order; e.g.
        computed elsewhere): self.fields, self.partial, self.times (and self.series if
        keep_series).  Returns self."""
        series = list(per_frame)
        if not series:
            raise ValueError("frames: the time window holds no frame")
        self.times = np.array([s[0] for s in series])
        self._fields = time_average([s[1] for s in series])
        G = max(len(s[2]) for s in series)
        self._partial = []
        for g in range(G):
            have = [s[2][g] for s in series if len(s[2]) > g]
            # a constituent absent in some frames contributes zeros there
            zero = series[0][1].zeros_like() if len(have) < len(series) else None
            lst = [s[2][g] if len(s[2]) > g else zero for s in series]
            self._partial.append(time_average(lst))
        self.series = series if keep_series else []
        return self

    @computed_property
    def fields(self) -> CGFields:
        return self._fields

    @computed_property
    def partial(self):
        return self._partial

    @computed_property
    def provenance(self) -> dict:
        """What the fields were computed from: the view, kept axes, the averaging windows (of the
        last frame), the CG settings (line rule resolved), frame count and time span, code
        version; for the output files' metadata (issue 14)."""
        from importlib import metadata
        try:
            version = metadata.version("screenflow")
        except metadata.PackageNotFoundError:
            version = "unknown"
        c = self.config
        t = np.asarray(self.times, float)
        return {"view": type(self).__name__, "axes": "".join("xyz"[a] for a in self.axes),
                "width_m": c.width, "cutoff_w": c.cutoff, "engine": c.engine,
                "kinetic_reference": c.kinetic_reference, **getattr(self, "_last", {}),
                "n_frames": int(t.size), "t_first_s": float(t[0]) if t.size else float("nan"),
                "t_last_s": float(t[-1]) if t.size else float("nan"), "code_version": version}

    def __getattr__(self, name):
        # density, volume_fraction, velocity, stress, shear_rate, ... of the mixture
        if name.startswith("_") or name in ("config", "series", "times", "points", "species_diameters"):
            raise AttributeError(name)
        f = self.__dict__.get("_fields")
        if f is not None and (hasattr(type(f), name) or name in f.__dict__):
            return getattr(f, name)
        raise AttributeError(name)


class DepthProfile(_View):
    """Fields against depth z (the thesis's probe), averaged over x in x_window and over the
    width (y_window; default the full width).  z: (M,) depths [m]."""
    axes = (2,)

    def __init__(self, z, x_window=None, y_window=None, config=None, **overrides):
        super().__init__(config, {0: x_window, 1: y_window}, **overrides)
        self.z = np.asarray(z, float).ravel()
        if self.z.size == 0:
            raise ValueError("z: no depths given")
        self.points = self.z[:, None]


class PlaneXZ(_View):
    """Fields on the x-z plane (x (nx,), z (nz,)), averaged over the width (y_window).
    Field arrays are flat (nx*nz, ...) in 'ij' order; grid(name) reshapes to (nx, nz, ...)."""
    axes = (0, 2)

    def __init__(self, x, z, y_window=None, config=None, **overrides):
        super().__init__(config, {1: y_window}, **overrides)
        self.x = np.asarray(x, float).ravel()
        self.z = np.asarray(z, float).ravel()
        X, Z = np.meshgrid(self.x, self.z, indexing="ij")
        self.points = np.column_stack([X.ravel(), Z.ravel()])
        self.shape = (self.x.size, self.z.size)

    def grid(self, name, fields=None):
        a = np.asarray((fields or self.fields).as_dict()[name])
        return a.reshape(self.shape + a.shape[1:])


class Grid3D(_View):
    """Fields on the rectilinear grid x (nx,) by y (ny,) by z (nz,); grid(name) reshapes a field
    to (nx, ny, nz, ...)."""
    axes = (0, 1, 2)

    def __init__(self, x, y, z, config=None, **overrides):
        super().__init__(config, {}, **overrides)
        self.x, self.y, self.z = (np.asarray(v, float).ravel() for v in (x, y, z))
        X, Y, Z = np.meshgrid(self.x, self.y, self.z, indexing="ij")
        self.points = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])
        self.shape = (self.x.size, self.y.size, self.z.size)

    def grid(self, name, fields=None):
        a = np.asarray((fields or self.fields).as_dict()[name])
        return a.reshape(self.shape + a.shape[1:])
