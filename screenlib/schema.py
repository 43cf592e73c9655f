"""The HDF5 contract between the YADE side and postproc: defined here, once.

One run = one HDF5 file, SI units, global coordinates.  Layout (schema "screenflow/1"):

root attributes
    schema          "screenflow/1"
    config          the full run configuration as JSON text
    yade_version    YADE's version string ("" if written without YADE)
    dt              time step [s]
    gravity         (3,) gravitational acceleration [m/s^2]
    screen_origin   (3,) a point of the screen's mean surface [m]
    screen_axes     (3, 3) rows: unit vectors down-slope, across the width, and normal to the
                    screen pointing into the bed
    cell            (3,) periodic cell lengths along the global axes [m], 0 = not periodic
    status          "running", "finished" or "failed: <reason>"
    engine          optional: "yade" or "liggghts", the engine that wrote the file (absent in
                    files written before it was added: they are YADE's)
    engine_version  optional: the engine's version string
/species            name (S,) str, radius (S,) [m], density (S,) [kg/m^3]; a particle's
                    `species` is the row index
/frames/<6-digit index>
    attrs           time [s], iteration, complete (1 once every dataset is written),
                    fed (S,) particles fed so far per species
    particles/      id, species, radius [m], mass [kg], pos (N,3) [m], vel (N,3) [m/s],
                    angvel (N,3) [rad/s]
    contacts/       id1, id2, point (M,3) [m], force (M,3) [N] (force on id1 from id2),
                    branch1 (M,3), branch2 (M,3) [m] (from each centre to the contact point,
                    periodic images resolved); id2 = -1: a contact with the screen or a wall
                    (then branch2 is zero and id1 is the particle)
    screen/         displacement (3,) [m], velocity (3,) [m/s] of the screen's rigid motion
/passage            one row per particle that left: time (K,), id, species, radius, pos (K,3),
                    kind (0 = through the apertures, 1 = over the discharge end), all resizable

This module imports only the standard library, numpy and h5py: both Pythons use it.
"""
from __future__ import annotations

import io
import json
import os
import re

import numpy as np

SCHEMA = "screenflow/1"
FRAME_DIGITS = 6

ROOT_ATTRS = {  # name -> shape (None = scalar or text)
    "schema": None, "config": None, "yade_version": None, "dt": None,
    "gravity": (3,), "screen_origin": (3,), "screen_axes": (3, 3), "cell": (3,), "status": None,
}
# optional root attributes (added within screenflow/1: readers default them when absent)
OPTIONAL_ROOT_ATTRS = {"engine": "yade", "engine_version": ""}
# name -> (dtype kind, trailing shape); leading dimension N (particles) / M (contacts) / K (rows)
PARTICLE_FIELDS = {
    "id": ("i", ()), "species": ("i", ()), "radius": ("f", ()), "mass": ("f", ()),
    "pos": ("f", (3,)), "vel": ("f", (3,)), "angvel": ("f", (3,)),
}
CONTACT_FIELDS = {
    "id1": ("i", ()), "id2": ("i", ()), "point": ("f", (3,)), "force": ("f", (3,)),
    "branch1": ("f", (3,)), "branch2": ("f", (3,)),
}
SCREEN_FIELDS = {"displacement": ("f", (3,)), "velocity": ("f", (3,))}
PASSAGE_FIELDS = {
    "time": ("f", ()), "id": ("i", ()), "species": ("i", ()), "radius": ("f", ()),
    "pos": ("f", (3,)), "kind": ("i", ()),
}
SPECIES_FIELDS = {"name": ("S", ()), "radius": ("f", ()), "density": ("f", ())}
PASSAGE_THROUGH, PASSAGE_DISCHARGE = 0, 1
WALL_ID = -1


class SchemaError(ValueError):
    """A file violates the screenflow HDF5 contract; the message names the item."""


def frame_name(index: int) -> str:
    return "%0*d" % (FRAME_DIGITS, index)


def _dtype(kind):
    return {"i": np.int64, "f": np.float64}[kind]


def empty_particles(n=0):
    return {k: np.zeros((n,) + shp, _dtype(kind)) for k, (kind, shp) in PARTICLE_FIELDS.items()}


def empty_contacts(m=0):
    return {k: np.zeros((m,) + shp, _dtype(kind)) for k, (kind, shp) in CONTACT_FIELDS.items()}


def _check_table(name, table, fields, n=None):
    """Check a dict of arrays against `fields`; returns the common leading length."""
    missing = [k for k in fields if k not in table]
    if missing:
        raise SchemaError("%s: missing dataset %r" % (name, missing[0]))
    for k, (kind, shp) in fields.items():
        a = np.asarray(table[k])
        if a.ndim != 1 + len(shp) or a.shape[1:] != shp:
            raise SchemaError("%s/%s: shape %s, expected (n%s)" % (
                name, k, a.shape, "".join(", %d" % s for s in shp)))
        if kind == "f" and a.dtype.kind not in "fiu":
            raise SchemaError("%s/%s: dtype %s, expected float" % (name, k, a.dtype))
        if kind == "i" and a.dtype.kind not in "iu":
            raise SchemaError("%s/%s: dtype %s, expected integer" % (name, k, a.dtype))
        if kind == "f" and a.size and not np.all(np.isfinite(a)):
            raise SchemaError("%s/%s: non-finite values" % (name, k))
        if n is None:
            n = a.shape[0]
        elif a.shape[0] != n:
            raise SchemaError("%s/%s: length %d, expected %d like the other datasets" % (
                name, k, a.shape[0], n))
    return n if n is not None else 0


class RunWriter:
    """Writes one run file of the contract.  Each frame is flushed to disk when written, so
    a killed run loses at most the frame being written (which stays marked incomplete).

    mode "w" creates (refuses to overwrite unless overwrite=True); mode "a" appends to an
    existing file (resume): the frame numbering continues after the last complete frame and
    an incomplete last frame is deleted.  xdmf=True keeps an XDMF index (screenlib.xdmf,
    RUN.xdmf next to the file) up to date: rewritten as frames arrive (every frame at first,
    then every ~5 % more frames, so the total cost stays linear) and on close.
    """

    def __init__(self, path, *, config=None, yade_version="", dt=None, gravity=None,
                 screen_origin=None, screen_axes=None, species=None, cell=(0.0, 0.0, 0.0),
                 mode="w", overwrite=False, xdmf=False, engine="yade", engine_version=None):
        import h5py
        self.path = os.fspath(path)
        self.xdmf = bool(xdmf)
        self._xdmf_entries = None
        self._xdmf_written = -1
        if mode == "a":
            self.f = h5py.File(self.path, "a")
            if self.f.attrs.get("schema") != SCHEMA:
                self.f.close()
                raise SchemaError("%s: not a %s file, cannot append" % (self.path, SCHEMA))
            frames = self.f["frames"]
            names = sorted(frames.keys())
            while names and not frames[names[-1]].attrs.get("complete", 0):
                del frames[names[-1]]
                names.pop()
            self.next_index = int(names[-1]) + 1 if names else 0
            self.f.attrs["status"] = "running"
            self.f.flush()
            self._xdmf_reset()
            return
        if mode != "w":
            raise ValueError("mode must be 'w' or 'a', got %r" % (mode,))
        if os.path.exists(self.path) and not overwrite:
            raise FileExistsError("%s exists; refusing to overwrite it" % self.path)
        if species is None or dt is None:
            raise ValueError("a new run file needs species and dt")
        self.f = h5py.File(self.path, "w")
        a = self.f.attrs
        a["schema"] = SCHEMA
        a["config"] = config if isinstance(config, str) else json.dumps(config or {}, sort_keys=True)
        a["yade_version"] = str(yade_version)
        a["engine"] = str(engine)
        a["engine_version"] = str(yade_version if engine_version is None else engine_version)
        a["dt"] = float(dt)
        a["gravity"] = np.asarray(gravity if gravity is not None else (0, 0, -9.81), float)
        a["screen_origin"] = np.asarray(screen_origin if screen_origin is not None else (0, 0, 0), float)
        a["screen_axes"] = np.asarray(screen_axes if screen_axes is not None else np.eye(3), float)
        a["cell"] = np.asarray(cell, float)
        a["status"] = "running"
        sp = self.f.create_group("species")
        sp["name"] = np.array([s["name"] for s in species], dtype="S")
        sp["radius"] = np.array([s["radius"] for s in species], float)
        sp["density"] = np.array([s["density"] for s in species], float)
        self.f.create_group("frames")
        pg = self.f.create_group("passage")
        for k, (kind, shp) in PASSAGE_FIELDS.items():
            pg.create_dataset(k, shape=(0,) + shp, maxshape=(None,) + shp, dtype=_dtype(kind),
                              chunks=(1024,) + shp)
        self.next_index = 0
        self.f.flush()
        self._xdmf_reset()

    # ---- the XDMF index (optional)
    def _xdmf_reset(self):
        if self.xdmf:
            from . import xdmf
            self._xdmf_entries = xdmf.frame_entries(self.f)
            self._xdmf_write()

    def _xdmf_write(self, force=True):
        if not self.xdmf or self._xdmf_entries is None:
            return
        n = len(self._xdmf_entries)
        if not force and n - self._xdmf_written < max(1, n // 20):
            return
        from . import xdmf
        try:
            xdmf.write_text_atomic(xdmf.xdmf_path(self.path), xdmf.xdmf_text(
                os.path.basename(self.path), self._xdmf_entries, xdmf.species_names(self.f)))
            self._xdmf_written = n
        except OSError:        # the index is a convenience: never stop a run for it
            pass

    def write_frame(self, time, iteration, particles, contacts, screen=None, fed=None):
        """Write one frame; returns its index.  Arrays are checked against the contract first."""
        _check_table("particles", particles, PARTICLE_FIELDS)
        _check_table("contacts", contacts, CONTACT_FIELDS)
        screen = screen or {"displacement": np.zeros(3), "velocity": np.zeros(3)}
        g = self.f["frames"].create_group(frame_name(self.next_index))
        g.attrs["time"] = float(time)
        g.attrs["iteration"] = int(iteration)
        g.attrs["complete"] = 0
        if fed is not None:
            g.attrs["fed"] = np.asarray(fed, np.int64)
        for grp, table, fields in (("particles", particles, PARTICLE_FIELDS),
                                   ("contacts", contacts, CONTACT_FIELDS)):
            sub = g.create_group(grp)
            for k, (kind, _) in fields.items():
                sub.create_dataset(k, data=np.asarray(table[k], _dtype(kind)))
        sg = g.create_group("screen")
        for k in SCREEN_FIELDS:
            sg.create_dataset(k, data=np.asarray(screen[k], float).reshape(3))
        g.attrs["complete"] = 1
        self.f.flush()
        self.next_index += 1
        if self.xdmf:
            from . import xdmf
            self._xdmf_entries.append(xdmf.entry(g.name.rsplit("/", 1)[-1], g))
            self._xdmf_write(force=False)
        return self.next_index - 1

    def append_passage(self, rows):
        """Append rows (dict of arrays with PASSAGE_FIELDS) to /passage."""
        n = _check_table("passage", rows, PASSAGE_FIELDS)
        if n == 0:
            return
        pg = self.f["passage"]
        for k, (kind, shp) in PASSAGE_FIELDS.items():
            d = pg[k]
            k0 = d.shape[0]
            d.resize((k0 + n,) + shp)
            d[k0:] = np.asarray(rows[k], _dtype(kind))
        self.f.flush()

    def truncate_passage(self, time_max):
        """Drop passage rows later than time_max (used on resume from a checkpoint)."""
        pg = self.f["passage"]
        keep = int(np.sum(pg["time"][...] <= time_max))
        for k, (kind, shp) in PASSAGE_FIELDS.items():
            pg[k].resize((keep,) + shp)
        self.f.flush()

    def truncate_frames(self, time_max):
        """Drop frames later than time_max (used on resume from a checkpoint)."""
        frames = self.f["frames"]
        for name in sorted(frames.keys()):
            if frames[name].attrs["time"] > time_max + 1e-12:
                del frames[name]
        names = sorted(frames.keys())
        self.next_index = int(names[-1]) + 1 if names else 0
        self.f.flush()
        self._xdmf_reset()

    def set_status(self, status):
        self.f.attrs["status"] = str(status)
        self.f.flush()

    def close(self):
        if self.f.id.valid:
            self._xdmf_write()
            self.f.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class _PaddedFile(io.RawIOBase):
    """A read-only view of a truncated file as if it had its stored length, the missing tail
    read as zeros: HDF5 refuses a file shorter than its superblock's end-of-file address, yet
    the frames written before the cut are intact.  What lies in the missing tail is detected
    by validate() (objects that fail to open, datasets whose storage ends past the real size)."""

    def __init__(self, path, length):
        super().__init__()
        self._fh = open(path, "rb")
        self.real_size = os.fstat(self._fh.fileno()).st_size
        self.length = int(length)
        self._pos = 0

    def readable(self):
        return True

    def seekable(self):
        return True

    def seek(self, offset, whence=0):
        base = {0: 0, 1: self._pos, 2: self.length}[whence]
        self._pos = base + offset
        return self._pos

    def tell(self):
        return self._pos

    def readinto(self, b):
        mv = memoryview(b).cast("B")
        n = max(0, min(len(mv), self.length - self._pos))
        got = 0
        if self._pos < self.real_size:
            self._fh.seek(self._pos)
            got = self._fh.readinto(mv[:min(n, self.real_size - self._pos)]) or 0
        mv[got:n] = bytes(n - got)
        self._pos += n
        return n

    def close(self):
        self._fh.close()
        super().close()


def open_readonly(path):
    """Open a run file read-only without HDF5 file locking (a run being written can be read).

    Returns (h5py.File, cut): cut is None for a whole file, or (real size, stored size) in
    bytes for a file cut short (killed or disk full during a write), which is then opened
    through a zero-padded view.  Raises SchemaError (one line) if the file is not HDF5."""
    import h5py
    path = os.fspath(path)
    if not os.path.exists(path):
        raise SchemaError("%s: no such file" % path)
    if os.path.isdir(path):
        raise SchemaError("%s: is a folder, not a run file" % path)
    try:
        return h5py.File(path, "r", locking=False), None
    except OSError as e:
        msg = str(e)
        m = re.search(r"truncated file: eof = (\d+).*stored_eof = (\d+)", msg)
        if not m:
            raise SchemaError("%s: not a readable HDF5 file (%s)" % (path, msg)) from None
    real, stored = int(m.group(1)), int(m.group(2))
    try:
        view = _PaddedFile(path, stored)
        f = h5py.File(view, "r", locking=False)
    except (OSError, ValueError) as e:
        raise SchemaError("%s: the file is cut short (%d of %d bytes) and its index is in the lost "
                          "part: nothing can be read (%s)" % (path, real, stored, e)) from None
    f._screenflow_view = view           # keeps the view alive as long as the file
    return f, (real, stored)


def _storage_end(d):
    """Largest byte offset (exclusive) of a dataset's raw data in the file (0 if none/compact)."""
    end = 0
    try:
        off = d.id.get_offset()
    except Exception:                      # noqa: BLE001 - chunked layouts have no single offset
        off = None
    if off is not None:
        return off + d.id.get_storage_size()
    try:
        for k in range(d.id.get_num_chunks()):
            ci = d.id.get_chunk_info(k)
            end = max(end, ci.byte_offset + ci.size)
    except Exception:                      # noqa: BLE001 - contiguous unallocated / compact
        pass
    return end


def validate(path, allow_incomplete_last=False, details=False):
    """Check a run file against the contract.

    Returns a summary dict if the file conforms: n_frames (complete, readable frames),
    n_passage, status, incomplete (frames were lost at the end); with details=True also
    lost_frames (their names), last_complete / last_time (the last good frame) and cut (None,
    or (real, stored) bytes of a file cut short).  Raises SchemaError with the first violation in words otherwise.  Frames
    damaged at the end (the last one killed while being written, or all those in the lost
    part of a file cut short) are a violation unless allow_incomplete_last; then only the
    frames before them count.
    """
    f, cut = open_readonly(path)
    try:
        info = validate_open(f, cut, allow_incomplete_last)
    finally:
        f.close()
    if not details:
        info = {k: info[k] for k in ("n_frames", "n_passage", "status", "incomplete")}
    else:
        info.pop("times")
    return info


def validate_open(f, cut=None, allow_incomplete_last=False, tables=True):
    """validate() on a file already opened by open_readonly (f, cut): a reader that checks and
    then reads through the same handle sees one state of a file that is being written.
    Returns the detailed summary (with "times": the complete frames' times).

    tables=False checks everything but the frames' particle and contact tables (their
    datasets' shapes, dtypes, finiteness, species range): the header, the passage log and each
    frame's marks (complete, time increasing, groups present, not in the lost part of a cut
    file).  A reader that checks each frame's tables when it reads them (check_frame_tables)
    then opens a long run in a fraction of the time (1002 frames: ~0.3 s instead of ~5 s)."""
    try:
        return _validate(f, cut, allow_incomplete_last, tables)
    except SchemaError:
        raise
    except Exception as e:                     # noqa: BLE001 - damaged or foreign HDF5 content
        raise SchemaError("unreadable HDF5 content (%s: %s)%s" % (
            type(e).__name__, str(e).splitlines()[0] if str(e) else "", _cut_words(cut))) from None


STATUS_LOST = "unknown (the file is cut short; its status was in the lost part)"


def _root_status(f, cut):
    """The status attribute as text.  A writer rewrites it last ("finished"), and HDF5 then
    stores it at the end of the file: a finished file cut short (an interrupted copy, a full
    disk) has lost it, yet its frames are intact, so it reads as STATUS_LOST."""
    if "status" not in f.attrs:
        if cut is not None:
            return STATUS_LOST
        raise SchemaError("root attribute 'status' is missing")
    st = f.attrs["status"]
    return st.decode() if isinstance(st, bytes) else str(st)


def _validate(f, cut, allow_incomplete_last, tables=True):
    for k, shp in ROOT_ATTRS.items():
        if k == "status":
            status = _root_status(f, cut)
            continue
        if k not in f.attrs:
            raise SchemaError("root attribute %r is missing" % k)
        if shp is not None and np.shape(f.attrs[k]) != shp:
            raise SchemaError("root attribute %r: shape %s, expected %s" % (
                k, np.shape(f.attrs[k]), shp))
    schema = f.attrs["schema"]
    schema = schema.decode() if isinstance(schema, bytes) else str(schema)
    if schema != SCHEMA:
        raise SchemaError("root attribute 'schema' is %r, expected %r" % (schema, SCHEMA))
    eng = read_engine(f)[0]
    if eng not in ("yade", "liggghts"):
        raise SchemaError("root attribute 'engine' is %r, expected 'yade' or 'liggghts'" % eng)
    try:
        json.loads(f.attrs["config"])
    except (TypeError, ValueError) as e:
        raise SchemaError("root attribute 'config' is not JSON: %s" % e) from None
    if not (np.isfinite(f.attrs["dt"]) and f.attrs["dt"] > 0):
        raise SchemaError("root attribute 'dt' must be a positive number, got %r" % f.attrs["dt"])
    axes = np.asarray(f.attrs["screen_axes"], float)
    if not np.allclose(axes @ axes.T, np.eye(3), atol=1e-6):
        raise SchemaError("root attribute 'screen_axes' is not orthonormal")
    for grp in ("species", "frames", "passage"):
        if grp not in f:
            raise SchemaError("group /%s is missing" % grp)
    missing = [k for k in SPECIES_FIELDS if k not in f["species"]]
    if missing:
        raise SchemaError("species: missing dataset %r" % missing[0])
    ns = _check_table("species", {k: f["species"][k][...] for k in ("radius", "density")},
                      {k: SPECIES_FIELDS[k] for k in ("radius", "density")})
    if len(f["species"]["name"]) != ns:
        raise SchemaError("species/name: length %d, expected %d" % (len(f["species"]["name"]), ns))
    names = sorted(f["frames"].keys())
    incomplete = False
    lost = []
    last_time = -np.inf
    last_name = None
    times = []
    for i, name in enumerate(names):
        where = "frames/%s" % name
        if len(name) != FRAME_DIGITS or not name.isdigit():
            raise SchemaError("%s: frame names must be %d digits" % (where, FRAME_DIGITS))
        try:
            problem, t = _check_frame(f, name, ns, last_time, cut, tables)
        except SchemaError:
            raise
        except Exception as e:             # noqa: BLE001 - damaged HDF5 objects
            problem = "unreadable (%s: %s)" % (type(e).__name__, str(e).splitlines()[0] if str(e) else "")
        if problem is None:
            last_time, last_name = t, name
            times.append(float(t))
            continue
        # a damaged frame: acceptable only as the tail of a killed or cut run
        tail = cut is not None or i == len(names) - 1
        if allow_incomplete_last and tail:
            incomplete = True
            lost = names[i:]
            break
        hint = ("; the last complete frame is %s (t = %.6g s)" % (last_name, last_time)
                if last_name else "; there is no complete frame before it")
        if tail:
            hint += "; accept the cut with allow_incomplete_last (validate --allow-incomplete)"
        raise SchemaError("%s: %s%s%s" % (where, problem, hint, _cut_words(cut)))
    passage = {k: f["passage"][k] for k in PASSAGE_FIELDS if k in f["passage"]}
    n_stored = min((d.shape[0] for d in passage.values()), default=0)
    n_kept = n_stored
    if cut is not None:
        n_kept = min((_intact_rows(d, cut[0]) for d in passage.values()), default=0)
        if n_kept < n_stored and not allow_incomplete_last:
            raise SchemaError("passage: rows %d..%d lie in the lost part of the file; accept the cut "
                              "with allow_incomplete_last (validate --allow-incomplete)%s" % (
                                  n_kept, n_stored - 1, _cut_words(cut)))
        incomplete = incomplete or n_kept < n_stored
    try:
        passage = {k: d[:n_kept] for k, d in passage.items()}
    except Exception as e:                 # noqa: BLE001
        raise SchemaError("passage: unreadable (%s)%s" % (e, _cut_words(cut))) from None
    npass = _check_table("passage", passage, PASSAGE_FIELDS)
    return {"n_frames": len(names) - len(lost), "n_passage": npass,
            "passage_lost": n_stored - npass,
            "status": status, "incomplete": incomplete, "lost_frames": lost,
            "last_complete": last_name, "last_time": float(last_time) if last_name else None,
            "cut": cut, "times": times}


def _intact_rows(d, real_size):
    """How many leading rows of a chunked 1-row-major dataset lie wholly inside the first
    real_size bytes of a file cut short (the rest read as zeros through _PaddedFile)."""
    n = d.shape[0]
    if n == 0:
        return 0
    if d.chunks is None:
        return n if _storage_end(d) <= real_size else 0
    rows = d.chunks[0]
    good = {}
    try:
        for k in range(d.id.get_num_chunks()):
            ci = d.id.get_chunk_info(k)
            good[ci.chunk_offset[0] // rows] = ci.byte_offset + ci.size <= real_size
    except Exception:                      # noqa: BLE001 - unreadable chunk index
        return 0
    kept = 0
    while kept < n and good.get(kept // rows, False):
        kept = min(n, (kept // rows + 1) * rows)
    return kept


def _cut_words(cut):
    return "" if cut is None else " (the file is cut short: %d of %d bytes)" % cut


FRAME_TABLES = (("particles", PARTICLE_FIELDS), ("contacts", CONTACT_FIELDS), ("screen", SCREEN_FIELDS))


def _check_frame(f, name, ns, last_time, cut, tables=True):
    """(None, time) if frame `name` is complete and conforms; (a short reason, None) if it is
    damaged (killed or cut while written); raises SchemaError for a frame that violates the
    contract.  tables=False: the marks only (complete, time, groups, the lost part of a cut file)."""
    where = "frames/%s" % name
    g = f["frames"][name]
    a = g.attrs
    if not a.get("complete", 0):
        return "incomplete frame (the run was killed while writing it)", None
    for k in ("time", "iteration"):
        if k not in a:
            raise SchemaError("%s: attribute %r is missing" % (where, k))
    t = a["time"]
    if not t > last_time:
        raise SchemaError("%s: time %g does not increase (previous %g)" % (where, t, last_time))
    for grp, fields in FRAME_TABLES:
        if grp not in g:
            raise SchemaError("%s/%s is missing" % (where, grp))
        if cut is not None:
            sub = g[grp]
            for k in fields:
                if k in sub and _storage_end(sub[k]) > cut[0]:
                    return "%s/%s lies in the lost part of the file" % (grp, k), None
    if tables:
        check_frame_tables(where, read_frame_tables(g), ns)
    return None, t


def read_frame_tables(g):
    """{group: {dataset: array}} of one frame group's particles, contacts and screen (the
    datasets present; check_frame_tables names a missing one), read through read_whole."""
    out = {}
    for grp, fields in FRAME_TABLES:
        sub = g[grp]
        present = set(sub)
        out[grp] = {k: read_whole(sub, k) for k in fields if k in present}
    return out


def check_frame_tables(where, tables, ns):
    """Check one frame's tables {"particles": {...}, "contacts": {...}, "screen": {...}} (the
    arrays as read) against the contract; raises SchemaError naming `where` and the dataset."""
    for grp, fields in FRAME_TABLES:
        table = tables[grp]
        if grp == "screen":
            for k in fields:
                if k not in table:
                    raise SchemaError("%s/screen: missing dataset %r" % (where, k))
                if table[k].shape != (3,):
                    raise SchemaError("%s/screen/%s: shape %s, expected (3,)" % (
                        where, k, table[k].shape))
            continue
        n = _check_table("%s/%s" % (where, grp), table, fields)
        if grp == "particles" and n:
            sp = table["species"]
            if sp.min() < 0 or sp.max() >= ns:
                raise SchemaError("%s/particles/species: index out of range 0..%d" % (where, ns - 1))


def read_whole(group, name):
    """The whole dataset `name` of an h5py group as a new array, through h5py's low-level API
    (h5d.open + read): the same array as group[name][...] at a fraction of the high-level
    wrappers' cost per dataset (a reader and validate() touch ~15 per frame)."""
    import h5py
    did = h5py.h5d.open(group.id, name.encode())
    a = np.empty(did.shape, did.dtype)
    if a.size:
        did.read(h5py.h5s.ALL, h5py.h5s.ALL, a)
    return a


def read_engine(f):
    """(engine, engine_version) of an open run file (YADE for files older than the attribute)."""
    a = f.attrs
    eng = a.get("engine", OPTIONAL_ROOT_ATTRS["engine"])
    ver = a.get("engine_version", a.get("yade_version", ""))
    dec = (lambda v: v.decode() if isinstance(v, bytes) else str(v))
    return dec(eng), dec(ver)


def read_config(path):
    """The run configuration (dict) stored in a run file."""
    import h5py
    with h5py.File(os.fspath(path), "r", locking=False) as f:
        return json.loads(f.attrs["config"])


def read_status(path):
    """The run status stored in a run file ("running", "finished", "failed: ..."), or None if
    the file cannot be read or has none."""
    try:
        import h5py
        with h5py.File(os.fspath(path), "r", locking=False) as f:
            st = f.attrs.get("status")
    except Exception:          # noqa: BLE001 - a missing, damaged or cut file
        return None
    return None if st is None else (st.decode() if isinstance(st, bytes) else str(st))
