"""Reading run files (HDF5 contract of screenlib/schema.py) lazily, frame by frame.

    run = open_run("run.h5")                   # checked; refuses a broken file, naming the problem (a frame's tables: when it is read)
    run.config, run.species, run.gravity, run.screen_origin, run.screen_axes, run.cell
    for fr in run.frames(t0=1.0, t1=2.0):      # lazy: one frame in memory at a time
        s = fr.to_screen()                     # x down-slope, y across, z normal (depth)

Files are opened with HDF5 locking off so that a run being written can be read (frames appear
as the writer flushes them, see docs/resilience.md).  A run killed mid-write (last frame without
complete=1) or a file cut short is opened up to its last complete frame with a RuntimeWarning
naming it.
"""
from __future__ import annotations

import json
import os
import warnings
from dataclasses import dataclass, field, replace

import numpy as np

from screenlib import schema

_VECTORS_P = ("pos", "vel", "angvel")
_VECTORS_C = ("force", "branch1", "branch2")


@dataclass
class Frame:
    """One frame: time [s], iteration, particles / contacts / screen (dicts of arrays, schema
    names).  `coords` is "global" as stored or "screen" after to_screen(); `cell` (3,) are the
    periodic lengths along the frame's axes and `cell_origin` where the periodic box starts."""
    time: float
    iteration: int
    particles: dict
    contacts: dict
    screen: dict
    index: int = -1
    coords: str = "global"
    screen_origin: np.ndarray = field(default_factory=lambda: np.zeros(3))
    screen_axes: np.ndarray = field(default_factory=lambda: np.eye(3))
    cell: np.ndarray = field(default_factory=lambda: np.zeros(3))
    cell_origin: np.ndarray = field(default_factory=lambda: np.zeros(3))
    gravity: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, -9.81]))

    @property
    def n_particles(self):
        return int(np.shape(self.particles["pos"])[0])

    def to_screen(self) -> "Frame":
        """The frame in screen-aligned coordinates: x down-slope, y across, z normal to the
        screen into the bed, origin on the screen's mean surface (so z is the depth above the
        mean surface; the vibration's displacement is not subtracted).  Positions are
        translated and rotated, vectors (velocities, forces, branches, gravity) rotated.
        Periodicity along a global axis carries over if that axis is parallel to a screen axis."""
        if self.coords == "screen":
            return self
        R = np.asarray(self.screen_axes, float)       # rows: screen axes in global coordinates
        o = np.asarray(self.screen_origin, float)
        p = dict(self.particles)
        p["pos"] = (np.asarray(p["pos"], float) - o) @ R.T
        for k in ("vel", "angvel"):
            p[k] = np.asarray(p[k], float) @ R.T
        c = dict(self.contacts)
        if "point" in c:
            c["point"] = (np.asarray(c["point"], float) - o) @ R.T
        for k in _VECTORS_C:
            if k in c:
                c[k] = np.asarray(c[k], float) @ R.T
        s = {k: np.asarray(v, float) @ R.T for k, v in self.screen.items()}
        cell = np.zeros(3)
        corg = np.zeros(3)
        gcell = np.asarray(self.cell, float)
        for g in np.nonzero(gcell > 0)[0]:
            a = np.nonzero(np.abs(np.abs(R[:, g]) - 1) < 1e-9)[0]
            if a.size != 1:
                raise ValueError("cell: periodic along global axis %d, which is not parallel to a "
                                 "screen axis; coarse-grain in global coordinates instead" % g)
            a = a[0]
            cell[a] = gcell[g]
            lo = (np.asarray(self.cell_origin, float)[g] - o[g]) * R[a, g]
            corg[a] = lo if R[a, g] > 0 else lo - gcell[g]
        return replace(self, particles=p, contacts=c, screen=s, coords="screen", cell=cell,
                       cell_origin=corg, gravity=R @ np.asarray(self.gravity, float),
                       screen_origin=np.zeros(3), screen_axes=np.eye(3))


def _text(v):
    return v.decode() if isinstance(v, bytes) else str(v)


class Run:
    """An open run file.  Use open_run(path)."""

    def __init__(self, path):
        self.path = os.fspath(path)
        try:
            self._f, self.cut = schema.open_readonly(self.path)
        except schema.SchemaError as e:
            raise schema.SchemaError("%s: %s" % (self.path, e)) from None
        try:   # one handle for checking and reading: a file being written changes between opens
            # the header, the passage log and each frame's marks now; each frame's tables when
            # it is read (frame()): a long run opens in a fraction of a full validate()
            info = schema.validate_open(self._f, self.cut, allow_incomplete_last=True, tables=False)
            self._load(info)
        except Exception as e:                 # noqa: BLE001
            self._f.close()
            if isinstance(e, schema.SchemaError):
                raise schema.SchemaError("%s: %s" % (self.path, e)) from None
            raise schema.SchemaError("%s: unreadable (%s: %s)" % (self.path, type(e).__name__, e)) from None

    def _load(self, info):
        a = self._f.attrs
        self.config = json.loads(a["config"])
        self.status = info["status"]
        self.dt = float(a["dt"])
        self.gravity = np.asarray(a["gravity"], float)
        self.screen_origin = np.asarray(a["screen_origin"], float)
        self.screen_axes = np.asarray(a["screen_axes"], float)
        self.cell = np.asarray(a["cell"], float)
        sp = self._f["species"]
        self.species = {"name": [_text(n) for n in sp["name"][...]],
                        "radius": sp["radius"][...].astype(float),
                        "density": sp["density"][...].astype(float)}
        names = sorted(self._f["frames"].keys())
        self.incomplete_frame = None
        self.lost_frames = list(info["lost_frames"])
        self._n_passage = info["n_passage"]
        self.passage_lost = info["passage_lost"]
        if self.cut is not None:
            names = names[:info["n_frames"]]
            self.incomplete_frame = self.lost_frames[0] if self.lost_frames else None
            warnings.warn("%s: the file is cut short (%d of %d bytes)%s%s%s; reading its %d complete "
                          "frames up to %s%s" % (
                              self.path, self.cut[0], self.cut[1],
                              ", frames %s lost" % ", ".join(self.lost_frames) if self.lost_frames else "",
                              ", the last %d passage rows lost" % self.passage_lost if self.passage_lost else "",
                              ", its status lost" if self.status == schema.STATUS_LOST else "",
                              len(names), names[-1] if names else "(none)",
                              " (t = %.6g s)" % info["last_time"] if names else ""),
                          RuntimeWarning, stacklevel=4)
        elif info["incomplete"]:
            self.incomplete_frame = self.lost_frames[0]
            names = names[:info["n_frames"]]
            warnings.warn("%s: frame %s is incomplete (the run was killed while writing it%s); "
                          "reading up to frame %s%s" % (
                              self.path, self.incomplete_frame,
                              "" if len(self.lost_frames) == 1 else
                              "; %d frames lost" % len(self.lost_frames),
                              names[-1] if names else "(none)",
                              " (t = %.6g s)" % info["last_time"] if names else ""),
                          RuntimeWarning, stacklevel=4)
        self._names = names
        self.times = np.array(info["times"][:len(names)], float)

    @property
    def run_config(self):
        """The stored configuration as a screenlib.config.RunConfig (missing keys at their
        defaults, not validated: a file may come from an older version)."""
        from screenlib import config as C
        return C.from_dict(self.config, validate_now=False)

    @property
    def plate(self):
        """(length, width, periodic_x, periodic_y) [m] of the plate the run was built with,
        read back through the code that built it (screenlib.geometry.plate_extent)."""
        from screenlib.geometry import plate_extent
        return plate_extent(self.run_config)

    @property
    def deck(self):
        """(length, width, side_walls) of the deck in screen coordinates [m]: the plate
        (run.plate), with the periodic cell's lengths along periodic axes (the lengths the CG
        wraps; for a run the scene built they are the plate's), side walls from the
        configuration (none across a periodic width)."""
        L, W, _, _ = self.plate
        if self.cell[0] > 0:
            L = float(self.cell[0])
        if self.cell[1] > 0:
            W = float(self.cell[1])
        walls = bool(self.run_config.screen.side_walls) and not self.cell[1] > 0
        return float(L), float(W), walls

    @property
    def n_frames(self):
        return len(self._names)

    def frame(self, i) -> Frame:
        """Frame number i (0-based among the complete frames; negative counts from the end)."""
        n = self.n_frames
        if not -n <= i < n:
            raise IndexError("frame index %d out of range (%d complete frames)" % (i, n))
        i = i % n
        where = "frames/%s" % self._names[i]
        try:
            g = self._f["frames"][self._names[i]]
            tables = schema.read_frame_tables(g)
        except (OSError, KeyError, RuntimeError, ValueError) as e:   # damaged, or changed under us
            raise schema.SchemaError("%s: %s: unreadable (%s)" % (self.path, where, e)) from None
        try:   # the contract on what was read (open_run checked the frame's marks only)
            schema.check_frame_tables(where, tables, len(self.species["radius"]))
        except schema.SchemaError as e:
            raise schema.SchemaError("%s: %s" % (self.path, e)) from None
        part, cont, scr = tables["particles"], tables["contacts"], tables["screen"]
        return Frame(float(g.attrs["time"]), int(g.attrs["iteration"]), part, cont, scr, index=i,
                     screen_origin=self.screen_origin, screen_axes=self.screen_axes,
                     cell=self.cell, gravity=self.gravity)

    @property
    def passage(self):
        """The passage log: dict of arrays (time, id, species, radius, pos, kind)."""
        g = self._f["passage"]
        return {k: g[k][:self._n_passage] for k in schema.PASSAGE_FIELDS}

    @property
    def screen_passage(self):
        """The passage log with `pos` in screen coordinates (as Frame.to_screen: x down-slope
        from the plate's feed end, y across, z normal), marked frame = "screen".  The stored
        log (`passage`) is in the lab frame, whose origin is not the screen's on the open
        strip (20 mm apart along x): compare positions with screen windows only through this."""
        p = self.passage
        R = np.asarray(self.screen_axes, float)
        p["pos"] = (np.asarray(p["pos"], float).reshape(-1, 3) - np.asarray(self.screen_origin, float)) @ R.T
        p["frame"] = "screen"
        return p

    def fed(self, i=-1):
        """Particles fed per species up to frame i (None if the writer did not record it)."""
        g = self._f["frames"][self._names[i]]
        return None if "fed" not in g.attrs else np.asarray(g.attrs["fed"], np.int64)

    def indices(self, t0=None, t1=None, stride=1):
        """Indices of the frames with t0 <= time <= t1, every stride-th."""
        if stride < 1:
            raise ValueError("stride must be >= 1, got %r" % (stride,))
        lo = -np.inf if t0 is None else float(t0)
        hi = np.inf if t1 is None else float(t1)
        if hi < lo:
            raise ValueError("time window: t1 (%g) is before t0 (%g)" % (hi, lo))
        return np.nonzero((self.times >= lo) & (self.times <= hi))[0][::stride]

    def around(self, t, dt):
        """Indices of the frames within t +- dt (an instant's frames; empty if none)."""
        return self.indices(float(t) - float(dt), float(t) + float(dt))

    def window(self, t0=None, t1=None, stride=1):
        """Indices of the frames to average over: t0..t1, every stride-th.  The one default
        of every time-averaged result: t0 None = the second half of the run (its steady
        part, midway between the first and last frame), t1 None = the last frame.  ValueError
        naming the frames' span if the window holds none."""
        t = self.times
        if len(t) == 0:
            raise ValueError("%s has no complete frame" % self.path)
        lo = 0.5 * (t[0] + t[-1]) if t0 is None else float(t0)
        hi = t[-1] if t1 is None else float(t1)
        idx = self.indices(lo, hi, stride)
        if len(idx) == 0:
            raise ValueError("%s: no frame in %g..%g s (frames span %g..%g s)" % (
                self.path, lo, hi, t[0], t[-1]))
        return idx

    def frames(self, t0=None, t1=None, stride=1, screen=False):
        """Lazy iteration over the frames in the time window [t0, t1] (each read when reached);
        screen=True yields them in screen coordinates."""
        for i in self.indices(t0, t1, stride):
            fr = self.frame(int(i))
            yield fr.to_screen() if screen else fr

    def __len__(self):
        return self.n_frames

    def close(self):
        if self._f.id.valid:
            self._f.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __repr__(self):
        return "Run(%r, %d frames, status=%r)" % (self.path, self.n_frames, self.status)


def open_run(path) -> Run:
    """Open a run file after checking it against the schema (schema.SchemaError, a ValueError,
    names the problem).  An incomplete last frame is skipped with a RuntimeWarning."""
    return Run(path)
