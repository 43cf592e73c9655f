"""Writing coarse-grained fields, particles and the screen for ParaView / pyvista, atomically.

* write_grid(path, x, y, z, fields): .vti (uniform spacing) or .vtr (rectilinear), every field a
  named point array with ParaView component names (docs/outputs.md): vectors X Y Z, tensors
  XX XY XZ YX YY YZ ZX ZY ZZ (row-major, ParaView's order), velocity gradients dux_dx ...
  (component i*3+j = du_i/dx_j), density gradients d_dx d_dy d_dz; a plane or a profile is a
  grid with one point along the averaged axes (gradients along them are 0: the averaged field
  does not depend on them).  Field data: coordinate_frame, array_name / array_unit /
  array_meaning (one row per point array), TimeValue, provenance (JSON).
* write_pvd(path, entries): a ParaView collection [(time, file[, part])].
* write_series(folder, stem, times, x, y, z, fields_list): one grid file per time + stem.pvd.
* write_table(path, columns): profiles as a plain table, .csv (one header row, metadata in
  path-metadata.json, W3C CSVW style) or .h5 (one dataset per column, unit attributes).
* write_view(path, view): a postproc.cg view (DepthProfile / PlaneXZ / Grid3D) in one call.
* particles_polydata / screen_polydata: particles and the plate + walls as PolyData.

    import pyvista as pv; pv.read("grid.vti").plot(scalars="volume_fraction")

Every file is written under a temporary name in the same folder and moved into place with
os.replace, so a reader never sees a half-written file; it gets the mode of a plain open()
(0666 minus the umask: 0644 by default).
"""
from __future__ import annotations

import functools
import json
import os
import re

import numpy as np

from screenlib.xdmf import atomic_write

from .cg.fields import OUTPUT, OUTPUTS, TENSOR_COMPONENTS, VECTOR_COMPONENTS

_BY_LENGTH = sorted(OUTPUTS, key=lambda o: len(o.name), reverse=True)   # longest name first

# ---------------------------------------------------------------- what every array means
FRAME_SCREEN = ("screen: x down the slope, y across the width, z normal to the screen into the "
                "bed; origin on the screen's mean surface at the feed end (the run file's "
                "screen_origin), not moving with the vibration")
FRAME_GLOBAL = "global: the run file's frame (YADE's), as stored in the HDF5 file"

# CG fields (postproc.cg) -> (unit, meaning), from the field table (postproc.cg.fields.FIELDS:
# every array CGFields.as_dict() writes); species fields (name_<species>) share the entry
CG_ARRAYS = {o.name: (o.unit, o.doc) for o in OUTPUTS}
PARTICLE_ARRAYS = {
    "velocity": ("m/s", "particle velocity (lab frame)"),
    "angular_velocity": ("rad/s", "particle angular velocity"),
    "radius": ("m", "particle radius"),
    "mass": ("kg", "particle mass"),
    "species": ("1", "species index (0 small, 1 large; names in species_names)"),
    "id": ("1", "YADE body id"),
}
SCREEN_ARRAYS = {
    "part": ("1", "0 = plate (boxes or facets), 1 = wall"),
    "body": ("1", "index of the screen body (box or facet) in the order YADE built them"),
}
TABLE_ARRAYS = {"z": ("m", "depth above the screen's mean surface (screen frame)"),
                "x": ("m", "position down the slope (screen frame)"),
                "y": ("m", "position across the width (screen frame)")}

# component names (VECTOR_COMPONENTS, TENSOR_COMPONENTS: postproc.cg.fields), as FIELDS derives them
GRADIENT_COMPONENTS = OUTPUT["velocity_gradient"].component_names          # dux_dx ... duz_dz
SCALAR_GRADIENT_COMPONENTS = OUTPUT["density_gradient"].component_names    # d_dx d_dy d_dz
# names ParaView derives for components: a real array named like this is ambiguous in the Calculator
_CLASH = re.compile(r"_(x|y|z|\d+|magnitude|xx|xy|xz|yx|yy|yz|zx|zy|zz)$", re.IGNORECASE)


def check_name(name):
    """Raise ValueError for an array name that clashes with ParaView's component syntax
    (velocity_1, stress_XZ, ...)."""
    if _CLASH.search(name):
        raise ValueError("array name %r ends like a ParaView component name (_X, _0, "
                         "_Magnitude ...); name species fields by the species" % name)
    return name


def describe(name, table=None):
    """(unit, meaning) of an output array: its own entry, or its base field's for a species
    field (velocity_small -> velocity of the small species)."""
    tabs = [table] if table else [CG_ARRAYS, PARTICLE_ARRAYS, SCREEN_ARRAYS, TABLE_ARRAYS]
    for t in tabs:
        if name in t:
            return t[name]
    # flattened table columns: velocity_x, stress_xz, velocity_small_x
    m = re.match(r"(.+)_(x|y|z|xx|xy|xz|yx|yy|yz|zx|zy|zz|c\d+)$", name)
    if m:
        unit, meaning = describe(m.group(1), table)
        if unit != "?":
            return unit, "%s, component %s" % (meaning, m.group(2))
    for t in tabs:
        for base in sorted(t, key=len, reverse=True):
            if name.startswith(base + "_"):
                unit, meaning = t[base]
                return unit, "%s, species %s only" % (meaning, name[len(base) + 1:])
    return "?", "(no description)"


def _pad(a, axes, name):
    """Gradient arrays with D = len(axes) < 3 derivative columns -> full 3 (zeros along the
    averaged coordinates, along which the view's field is constant)."""
    D = len(axes)
    if D == 3:
        return a
    out = np.zeros(a.shape[:-1] + (3,), a.dtype)
    out[..., list(axes)] = a
    return out


def _output_array(name):
    """The CG output array (postproc.cg.fields.OUTPUTS) `name` is, or a species field of
    (velocity_gradient_small -> velocity_gradient), or None."""
    for o in _BY_LENGTH:
        if name == o.name or name.startswith(o.name + "_"):
            return o
    return None


def vtk_components(name, a, axes=(0, 1, 2)):
    """(array (n, c) or (n,), component names or None) for field `name` of shape (n, ...):
    a derivative of FIELDS (a gradient: last axis over the kept coordinates `axes`) gets its
    full 3 (or 3x3) components, padded with 0 along the averaged ones; otherwise vectors X Y Z,
    tensors flattened row-major."""
    a = np.asarray(a)
    trail = a.shape[1:]
    n = a.shape[0]
    o = _output_array(name)
    if o is not None and o.derivative is not None and trail == (3,) * o.rank + (len(axes),):
        return _pad(a, axes, name).reshape(n, o.ncomp), o.component_names
    if trail == ():
        return a, None
    if trail == (3,):
        return a, VECTOR_COMPONENTS
    if trail == (3, 3):
        return a.reshape(n, 9), TENSOR_COMPONENTS
    a2 = a.reshape(n, -1)
    return a2, tuple("c%d" % k for k in range(a2.shape[1]))


def _set_components(dataset_arrays, name, comps):
    if comps is None:
        return
    arr = dataset_arrays.GetArray(name)
    for k, c in enumerate(comps):
        arr.SetComponentName(k, c)


# ---------------------------------------------------------------- VTK without pyvista
# The grid writers (every `screenflow post profile / plane / grid` output) use vtkmodules
# directly: importing pyvista costs a `post` process ~0.3 s more than the bare VTK classes
# (docs/performance.md).  The datasets they build are plain VTK objects; pyvista's datasets are
# VTK objects too, so annotate() and _add_array() serve both.  The files are byte for byte the
# ones pyvista's `data[name] = array` and `save(binary=True)` wrote (tests/test_vtkio.py).
@functools.lru_cache(maxsize=None)
def _vtk():
    import types

    from vtkmodules.util.numpy_support import numpy_to_vtk
    from vtkmodules.vtkCommonCore import vtkDataArray, vtkStringArray
    from vtkmodules.vtkCommonDataModel import vtkImageData, vtkRectilinearGrid, vtkStructuredGrid
    from vtkmodules.vtkIOXML import (vtkXMLImageDataWriter, vtkXMLRectilinearGridWriter,
                                     vtkXMLStructuredGridWriter)
    return types.SimpleNamespace(
        numpy_to_vtk=numpy_to_vtk, vtkDataArray=vtkDataArray, vtkStringArray=vtkStringArray,
        vtkImageData=vtkImageData, vtkRectilinearGrid=vtkRectilinearGrid,
        writers={vtkImageData: (vtkXMLImageDataWriter, ".vti"),
                 vtkRectilinearGrid: (vtkXMLRectilinearGridWriter, ".vtr"),
                 vtkStructuredGrid: (vtkXMLStructuredGridWriter, ".vts")})


def _array_names(data):
    return [data.GetAbstractArray(i).GetName() for i in range(data.GetNumberOfArrays())]


def _add_array(data, name, values, active=True):
    """Add the named array `values` to a vtkDataSetAttributes (point / cell data, active=True:
    the first data array becomes the active scalars) or a vtkFieldData (active=False); text as a
    vtkStringArray.  As pyvista's `data[name] = values` for a new name."""
    V = _vtk()
    a = np.asarray(values)
    if a.dtype.kind in "US":
        flat = a.reshape(-1).tolist()
        arr = V.vtkStringArray()
        if a.ndim == 2:
            arr.SetNumberOfComponents(a.shape[1])
        arr.SetNumberOfValues(len(flat))
        for i, v in enumerate(flat):
            arr.SetValue(i, v)
    else:
        arr = V.numpy_to_vtk(np.ascontiguousarray(a.reshape(1) if a.ndim == 0 else a), deep=True)
    arr.SetName(name)
    data.AddArray(arr)
    if active and isinstance(arr, V.vtkDataArray) and data.GetScalars() is None:
        data.SetActiveScalars(name)
    return arr


def annotate(ds, frame=FRAME_SCREEN, time=None, provenance=None, species=None, table=None):
    """Field data on a dataset (VTK or pyvista): coordinate_frame, one row per point/cell array
    in array_name, array_unit, array_meaning, TimeValue (time [s]), species_names, provenance
    (JSON text)."""
    names, units, meanings = [], [], []
    for data in (ds.GetPointData(), ds.GetCellData()):
        for k in _array_names(data):
            u, m = describe(k, table)
            names.append(k)
            units.append(u)
            meanings.append(m)
    fd = ds.GetFieldData()
    _add_array(fd, "coordinate_frame", np.array([frame]), active=False)
    if names:
        _add_array(fd, "array_name", np.array(names), active=False)
        _add_array(fd, "array_unit", np.array(units), active=False)
        _add_array(fd, "array_meaning", np.array(meanings), active=False)
    if time is not None and np.isfinite(time):
        _add_array(fd, "TimeValue", np.array([float(time)]), active=False)
    if species:
        _add_array(fd, "species_names", np.array(list(species)), active=False)
    if provenance:
        _add_array(fd, "provenance", np.array([json.dumps(provenance, sort_keys=True, default=_jsonable)]),
                   active=False)
    return ds


def _jsonable(v):
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, (np.integer, np.floating)):
        return v.item()
    return str(v)


_CODE_VERSION = None


def code_version():
    """screenflow's version and, in a git checkout, the commit (+ "-dirty" with local changes)."""
    global _CODE_VERSION
    if _CODE_VERSION is None:
        import subprocess
        try:
            from importlib.metadata import version
            v = version("screenflow")
        except Exception:          # noqa: BLE001
            v = "unknown"
        root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
        try:
            out = subprocess.run(["git", "-C", root, "describe", "--always", "--dirty"],
                                 capture_output=True, text=True, timeout=10)
            if out.returncode == 0 and out.stdout.strip():
                v += "+git." + out.stdout.strip()
        except (OSError, subprocess.SubprocessError):
            pass
        _CODE_VERSION = v
    return _CODE_VERSION


def _atomic(path, write):
    """write(tmp) then os.replace(tmp, path), mode 0666 minus the umask: screenlib.xdmf.atomic_write."""
    return atomic_write(path, write)


def _coord(name, v):
    v = np.atleast_1d(np.asarray(v, float)).ravel()
    if v.size == 0 or not np.all(np.isfinite(v)):
        raise ValueError("%s: needs at least one finite coordinate" % name)
    if v.size > 1 and np.any(np.diff(v) <= 0):
        raise ValueError("%s: coordinates must increase" % name)
    return v


def _uniform(v):
    return v.size < 3 or np.ptp(np.diff(v)) <= 1e-9 * max(abs(v[-1] - v[0]), 1e-300)


def _frame_transform(to_global):
    """(R, o) -> (R, o) arrays, or None: screen -> global is x_g = x_s R + o (rows of R are the
    screen axes in global coordinates, as the run file's screen_axes)."""
    if to_global is None:
        return None
    R, o = to_global
    return np.asarray(R, float).reshape(3, 3), np.asarray(o, float).reshape(3)


def _rotate_field(name, a, comps, R):
    """A field's components in the global frame: vectors v R, tensors R^T T R."""
    if comps in (VECTOR_COMPONENTS, SCALAR_GRADIENT_COMPONENTS):
        return a @ R
    if comps in (TENSOR_COMPONENTS, GRADIENT_COMPONENTS):
        T = a.reshape(-1, 3, 3)
        return np.einsum("ki,nkl,lj->nij", R, T, R).reshape(-1, 9)
    return a


def make_grid(x, y, z, fields, axes=(0, 1, 2), dtype=np.float64, to_global=None):
    """A pyvista ImageData (uniform) or RectilinearGrid with the fields as point arrays, with
    ParaView component names (vtk_components; gradients are with respect to the coordinates
    `axes`).  fields: name -> array of shape (nx, ny, nz, ...) or (nx*ny*nz, ...) in 'ij'
    order.  dtype: float64, or float32 (half the size, relative rounding 6e-8).
    to_global=(R, o): points and components in the run's global frame (a StructuredGrid if
    the screen axes are not the global ones)."""
    import pyvista as pv
    return pv.wrap(_grid(x, y, z, fields, axes=axes, dtype=dtype, to_global=to_global))


def _grid(x, y, z, fields, axes=(0, 1, 2), dtype=np.float64, to_global=None):
    """make_grid's dataset as a plain VTK object (no pyvista, except for a rotated frame)."""
    V = _vtk()
    x, y, z = _coord("x", x), _coord("y", y), _coord("z", z)
    shape = (x.size, y.size, z.size)
    n = x.size * y.size * z.size
    tg = _frame_transform(to_global)
    rotated = tg is not None and not np.allclose(tg[0], np.eye(3))
    off = tg[1] if tg is not None and not rotated else np.zeros(3)
    if _uniform(x) and _uniform(y) and _uniform(z):
        sp = [float(v[1] - v[0]) if v.size > 1 else 1.0 for v in (x, y, z)]
        g = V.vtkImageData()
        g.SetDimensions(shape)
        g.SetSpacing(sp)
        g.SetOrigin((x[0] + off[0], y[0] + off[1], z[0] + off[2]))
    else:
        g = V.vtkRectilinearGrid()
        g.SetDimensions(shape)
        g.SetXCoordinates(V.numpy_to_vtk(x + off[0], deep=True))
        g.SetYCoordinates(V.numpy_to_vtk(y + off[1], deep=True))
        g.SetZCoordinates(V.numpy_to_vtk(z + off[2], deep=True))
    if rotated:                           # rare (--global on a tilted run): pyvista's cast
        import pyvista as pv
        g = pv.wrap(g).cast_to_structured_grid()
        g.points = np.asarray(g.points) @ tg[0] + tg[1]
    pd = g.GetPointData()
    for name, a in fields.items():
        if a is None:
            continue
        check_name(name)
        a = np.asarray(a, float)
        if a.shape[:3] == shape:
            # VTK point order: x fastest
            a = np.transpose(a, (2, 1, 0) + tuple(range(3, a.ndim))).reshape((n,) + a.shape[3:])
        elif a.shape[0] != n:
            raise ValueError("fields[%r]: shape %s does not match the grid %s" % (name, a.shape, shape))
        else:   # flat 'ij' order (x slowest) -> VTK order
            a = np.moveaxis(a.reshape(shape + a.shape[1:]), (0, 1, 2), (2, 1, 0)).reshape((n,) + a.shape[1:])
        flat, comps = vtk_components(name, a, axes)
        if tg is not None:
            flat = _rotate_field(name, flat, comps, tg[0])
        _add_array(pd, name, np.ascontiguousarray(flat, dtype))
        _set_components(pd, name, comps)
    return g


def _save(g, path):
    """Write a VTK dataset as XML: binary, zlib-compressed (pyvista's save(binary=True))."""
    V = _vtk()
    for cls, (writer, _) in V.writers.items():
        if isinstance(g, cls):
            w = writer()
            w.SetFileName(path)
            w.SetInputData(g)
            w.SetDataModeToBinary()
            w.SetCompressorTypeToZLib()
            if not w.Write():
                raise OSError("VTK could not write %s" % path)
            return
    raise TypeError("no XML writer for %s" % type(g).__name__)


def write_grid(path, x, y, z, fields, axes=(0, 1, 2), dtype=np.float64, to_global=None,
               time=None, provenance=None, species=None):
    """Write fields on a rectilinear grid to path (.vti for uniform spacing, else .vtr; .vts
    in a rotated global frame; the extension is corrected to match), annotated (units,
    frame, provenance in field data).  Returns the path written."""
    g = _grid(x, y, z, fields, axes=axes, dtype=dtype, to_global=to_global)
    annotate(g, FRAME_GLOBAL if to_global is not None else FRAME_SCREEN, time, provenance, species)
    path = os.fspath(path)
    stem, ext = os.path.splitext(path)
    want = next(e for cls, (_, e) in _vtk().writers.items() if isinstance(g, cls))
    if ext.lower() != want:
        path = stem + want
    return _atomic(path, lambda tmp: _save(g, tmp))


def write_pvd(path, entries):
    """A ParaView .pvd collection of (time, file) or (time, file, part) entries (files relative
    to the .pvd; several parts at one time load together as blocks)."""
    from xml.sax.saxutils import quoteattr   # here: it imports urllib.request (~50 ms of start-up)
    lines = ['<?xml version="1.0"?>',
             '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">', '  <Collection>']
    base = os.path.dirname(os.path.abspath(path))
    for e in entries:
        t, f = e[0], e[1]
        part = int(e[2]) if len(e) > 2 else 0
        rel = os.path.relpath(os.path.abspath(f), base)
        lines.append('    <DataSet timestep="%.17g" group="" part="%d" file=%s/>' % (float(t), part, quoteattr(rel)))
    lines += ["  </Collection>", "</VTKFile>", ""]
    text = "\n".join(lines)

    def w(tmp):
        with open(tmp, "w") as fh:
            fh.write(text)
    return _atomic(path, w)


def write_series(folder, stem, times, x, y, z, fields_list, **kw):
    """One grid file per time (stem_000000.vti ...) and stem.pvd; returns the .pvd path."""
    os.makedirs(folder, exist_ok=True)
    entries = []
    times = list(times)
    fields_list = list(fields_list)
    if len(times) != len(fields_list):
        raise ValueError("times: %d entries for %d field sets" % (len(times), len(fields_list)))
    for i, (t, f) in enumerate(zip(times, fields_list)):
        p = write_grid(os.path.join(folder, "%s_%06d.vti" % (stem, i)), x, y, z, f, time=t, **kw)
        entries.append((t, p))
    return write_pvd(os.path.join(folder, stem + ".pvd"), entries)


_TN = ["xx", "xy", "xz", "yx", "yy", "yz", "zx", "zy", "zz"]


def table_columns(columns):
    """Flatten name -> (n,), (n,3), (n,3,3) arrays to scalar columns (velocity_x ...,
    stress_xz ...)."""
    out = {}
    for name, a in columns.items():
        if a is None:
            continue
        a = np.asarray(a, float)
        if a.ndim == 1:
            out[name] = a
        elif a.ndim == 2 and a.shape[1] == 3:
            for k, c in enumerate("xyz"):
                out["%s_%s" % (name, c)] = a[:, k]
        elif a.ndim == 3 and a.shape[1:] == (3, 3):
            for k, c in enumerate(_TN):
                out["%s_%s" % (name, c)] = a[:, k // 3, k % 3]
        else:
            a2 = a.reshape(a.shape[0], -1)
            for k in range(a2.shape[1]):
                out["%s_c%d" % (name, k)] = a2[:, k]
    n = {v.shape[0] for v in out.values()}
    if len(n) > 1:
        raise ValueError("columns: lengths differ %s" % sorted(n))
    return out


def csv_metadata_path(path):
    """The sidecar of a CSV table (W3C CSV on the Web naming): profile.csv -> profile.csv-metadata.json."""
    return os.fspath(path) + "-metadata.json"


def write_table(path, columns, meta=None):
    """Profiles as a plain table: .csv (exactly one header row, one column per component; units,
    meanings and meta in the sidecar path-metadata.json, CSVW layout) or .h5 (one dataset per
    column with unit / meaning attributes, meta as file attributes).  Returns the path written."""
    cols = table_columns(columns)
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    meta = dict(meta or {})
    if ext == ".csv":
        names = list(cols)
        data = np.column_stack([cols[k] for k in names]) if names else np.zeros((0, 0))

        def w(tmp):
            with open(tmp, "w") as fh:
                fh.write(",".join(names) + "\n")
                np.savetxt(fh, data, delimiter=",", fmt="%.10g")
        side = {"@context": "http://www.w3.org/ns/csvw", "url": os.path.basename(path),
                "dialect": {"header": True, "headerRowCount": 1, "delimiter": ","},
                "tableSchema": {"columns": [
                    {"name": k, "titles": k, "datatype": "double", "unit": describe(k)[0],
                     "dc:description": describe(k)[1]} for k in names]},
                "screenflow": meta}
        text = json.dumps(side, indent=1, sort_keys=False, default=_jsonable) + "\n"

        def ws(tmp):
            with open(tmp, "w") as fh:
                fh.write(text)
        _atomic(csv_metadata_path(path), ws)
        return _atomic(path, w)
    if ext in (".h5", ".hdf5"):
        import h5py

        def w(tmp):
            with h5py.File(tmp, "w") as f:
                for k, v in cols.items():
                    f[k] = v
                    f[k].attrs["unit"], f[k].attrs["meaning"] = describe(k)
                for k, v in meta.items():
                    f.attrs[k] = v if isinstance(v, (int, float, str)) else json.dumps(v, default=_jsonable)
        return _atomic(path, w)
    raise ValueError("path: the table format is chosen by the extension, .csv or .h5; got %r" % ext)


def species_suffixes(n, species=None):
    """Names for the constituents' fields: the run's species names (velocity_small), or
    species0, species1 ... when unknown (never a bare _0, ParaView's component syntax)."""
    names = list(species or [])
    out = []
    for g in range(n):
        s = re.sub(r"[^A-Za-z0-9]+", "", str(names[g])) if g < len(names) else ""
        out.append(s if s and not s[0].isdigit() else "species%d" % g)
    return out


def view_fields(view, fields=None, partial=True, species=None):
    """name -> array of a view's mixture fields, plus each constituent's as name_<species>
    (velocity_small, velocity_large; species names of the run, else species0 ...)."""
    f = fields or view.fields
    out = dict(f.as_dict())
    if partial:
        suf = species_suffixes(len(view.partial), species)
        for g, pf in enumerate(view.partial):
            for k, v in pf.as_dict().items():
                out["%s_%s" % (k, suf[g])] = v
    return out


def cg_provenance(view, run=None, frames=None, **extra):
    """What a CG output was computed from: run file, frames and their times, kernel width,
    cut-off, line rule, kinetic reference, windows, code version."""
    c = view.config
    prov = {"what": type(view).__name__, "width_m": c.width, "cutoff_w": c.cutoff,
            "line_rule": c.line_rule, "kinetic_reference": c.kinetic_reference, "engine": c.engine,
            "gradients": c.gradients,
            "windows_m": {"xyz"[a]: list(w) for a, w in getattr(view, "_windows", {}).items() if w is not None},
            "windows_default": "periodic cell along a periodic coordinate, else the particles' "
                               "extent (centre +- radius) in each frame",
            "code_version": code_version()}
    t = np.asarray(getattr(view, "times", []), float)
    if t.size:
        prov["times_s"] = [float(t.min()), float(t.max())]
        prov["n_frames"] = int(t.size)
    if run is not None:
        prov["run_file"] = os.path.abspath(run.path)
        prov["run_status"] = getattr(run, "status", "")
        prov["run_name"] = (getattr(run, "config", {}) or {}).get("name", "")
    if frames is not None:
        prov["frames"] = [int(i) for i in frames]
    prov.update(extra)
    return prov


def write_view(path, view, partial=True, species=None, provenance=None, dtype=np.float64,
               to_global=None, at=(0.0, 0.0)):
    """Write a view: Grid3D -> .vti/.vtr; PlaneXZ -> a grid with one point across (y = at[1]);
    DepthProfile -> a grid along z (x, y = at) and the same as a table next to it (path with
    .csv, plus its -metadata.json).  Returns the list of paths written."""
    from postproc.cg.views import DepthProfile, Grid3D, PlaneXZ
    data = view_fields(view, partial=partial, species=species)
    prov = provenance if provenance is not None else cg_provenance(view)
    t = view.times[0] if len(getattr(view, "times", [])) == 1 else None
    kw = dict(axes=view.axes, dtype=dtype, to_global=to_global, time=t, provenance=prov,
              species=species)
    if isinstance(view, Grid3D):
        return [write_grid(path, view.x, view.y, view.z, data, **kw)]
    if isinstance(view, PlaneXZ):
        d = {k: np.asarray(v).reshape((view.x.size, 1, view.z.size) + np.shape(v)[1:]) for k, v in data.items()}
        return [write_grid(path, view.x, [float(at[1])], view.z, d, **kw)]
    if isinstance(view, DepthProfile):
        d = {k: np.asarray(v).reshape((1, 1, view.z.size) + np.shape(v)[1:]) for k, v in data.items()}
        p1 = write_grid(path, [float(at[0])], [float(at[1])], view.z, d, **kw)
        cols = {"z": view.z}
        cols.update({k: v for k, v in data.items() if "_gradient" not in k})
        p2 = write_table(os.path.splitext(os.fspath(path))[0] + ".csv", cols, meta=prov)
        return [p1, p2]
    raise ValueError("view: expected a DepthProfile, PlaneXZ or Grid3D")


# ---------------------------------------------------------------- particles and the screen
def particles_polydata(particles, time=None, frame=FRAME_SCREEN, species=None, provenance=None):
    """Particles (schema names: pos, vel, angvel, radius, mass, species, id) as a point cloud
    with velocity, angular_velocity, radius, mass, species, id (glyph by radius in ParaView)."""
    import pyvista as pv
    p = particles
    n = len(p["id"])
    cloud = pv.PolyData(np.asarray(p["pos"], float)) if n else pv.PolyData()
    if n:
        for src, dst in (("vel", "velocity"), ("angvel", "angular_velocity"), ("radius", "radius"),
                         ("mass", "mass"), ("species", "species"), ("id", "id")):
            cloud.point_data[dst] = np.asarray(p[src])
            if np.ndim(p[src]) == 2:
                _set_components(cloud.point_data, dst, VECTOR_COMPONENTS)
    return annotate(cloud, frame, time, provenance, species)


def _box_faces(c, h):
    """Quads (6 per box) of axis-aligned boxes: points (8n, 3), faces (pyvista layout)."""
    c, h = np.asarray(c, float).reshape(-1, 3), np.asarray(h, float).reshape(-1, 3)
    s = np.array([[i, j, k] for k in (-1, 1) for j in (-1, 1) for i in (-1, 1)], float)  # 8 corners
    pts = (c[:, None, :] + s[None, :, :] * h[:, None, :]).reshape(-1, 3)
    quads = np.array([[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]])
    idx = (np.arange(len(c))[:, None, None] * 8 + quads[None]).reshape(-1, 4)
    return pts, np.c_[np.full(len(idx), 4), idx].ravel()


def screen_geometry(config):
    """The screen of a run, built by the same code that built the YADE scene (screenlib.scene
    layout + screen_boxes / screen_triangles over screenlib.geometry), from the run's stored
    configuration (a dict).  Returns (points (P, 3), faces (pyvista layout), part (cells,),
    body (cells,)) in the global frame at rest."""
    from screenlib import config as C
    from screenlib import scene
    d = json.loads(json.dumps(config))
    if isinstance(d.get("screen"), dict):
        d["screen"].setdefault("surface", "facets")     # runs made before boxes existed
    try:
        cfg = C.from_dict(d, validate_now=False)
    except C.ConfigError as e:
        raise ValueError("the run's stored configuration cannot rebuild the screen: %s" % e) from None
    lay = scene.layout(cfg)
    if cfg.screen.surface in ("boxes", "flat"):
        c, h, n_plate = scene.screen_boxes(cfg, lay)
        pts, faces = _box_faces(c, h)
        body = np.repeat(np.arange(len(c)), 6)
    else:
        tris, n_plate = scene.screen_triangles(cfg, lay)
        pts = tris.reshape(-1, 3)
        faces = np.c_[np.full(len(tris), 3), np.arange(3 * len(tris)).reshape(-1, 3)].ravel()
        body = np.arange(len(tris))
    part = (body >= n_plate).astype(np.int64)
    return pts, faces, part, body


def screen_polydata(geometry, displacement=(0.0, 0.0, 0.0), to_frame=None, time=None,
                    frame=FRAME_SCREEN, provenance=None):
    """The screen (screen_geometry) displaced by the screen's rigid motion, as PolyData with
    cell arrays part and body; to_frame=(R, o): into the screen frame x_s = (x_g - o) R^T."""
    import pyvista as pv
    pts, faces, part, body = geometry
    p = np.asarray(pts, float) + np.asarray(displacement, float)
    if to_frame is not None:
        R, o = _frame_transform(to_frame)
        p = (p - o) @ R.T
    poly = pv.PolyData(p, faces)
    poly.cell_data["part"] = part
    poly.cell_data["body"] = body
    return annotate(poly, frame, time, provenance)
