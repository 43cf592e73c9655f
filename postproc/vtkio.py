"""Writing coarse-grained fields for ParaView / pyvista, atomically.

* write_grid(path, x, y, z, fields): .vti (uniform spacing) or .vtr (rectilinear), every field a
  named point array (vectors 3 components, tensors 9, row-major xx xy xz yx ...); a plane or a
  profile is a grid with one point along the averaged axes.
* write_pvd(path, entries): a ParaView collection [(time, file)] for time-resolved output.
* write_series(folder, stem, times, x, y, z, fields_list): one grid file per time + stem.pvd.
* write_table(path, columns): profiles as a plain table, .csv or .h5.
* write_view(path, view): a postproc.cg view (DepthProfile / PlaneXZ / Grid3D) in one call.

    import pyvista as pv; pv.read("grid.vti").plot(scalars="volume_fraction")

Every file is written under a temporary name in the same folder and moved into place with
os.replace, so a reader never sees a half-written file.
"""
from __future__ import annotations

import os
import tempfile
import xml.sax.saxutils as su

import numpy as np


def _tmp(path):
    d = os.path.dirname(os.path.abspath(path)) or "."
    base = os.path.basename(path)
    stem, ext = os.path.splitext(base)
    if ext.lower() == ".gz":
        stem, e2 = os.path.splitext(stem)
        ext = e2 + ext
    fd, tmp = tempfile.mkstemp(prefix="." + stem + ".", suffix=".tmp" + ext, dir=d)
    os.close(fd)
    return tmp


def _atomic(path, write):
    path = os.fspath(path)
    tmp = _tmp(path)
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise
    return path


def _coord(name, v):
    v = np.atleast_1d(np.asarray(v, float)).ravel()
    if v.size == 0 or not np.all(np.isfinite(v)):
        raise ValueError("%s: needs at least one finite coordinate" % name)
    if v.size > 1 and np.any(np.diff(v) <= 0):
        raise ValueError("%s: coordinates must increase" % name)
    return v


def _uniform(v):
    return v.size < 3 or np.ptp(np.diff(v)) <= 1e-9 * max(abs(v[-1] - v[0]), 1e-300)


def make_grid(x, y, z, fields):
    """A pyvista ImageData (uniform) or RectilinearGrid with the fields as point arrays.
    fields: name -> array of shape (nx, ny, nz, ...) or (nx*ny*nz, ...) in 'ij' order."""
    import pyvista as pv
    x, y, z = _coord("x", x), _coord("y", y), _coord("z", z)
    shape = (x.size, y.size, z.size)
    n = x.size * y.size * z.size
    if _uniform(x) and _uniform(y) and _uniform(z):
        sp = [float(v[1] - v[0]) if v.size > 1 else 1.0 for v in (x, y, z)]
        g = pv.ImageData(dimensions=shape, spacing=sp, origin=(x[0], y[0], z[0]))
    else:
        g = pv.RectilinearGrid(x, y, z)
    for name, a in fields.items():
        if a is None:
            continue
        a = np.asarray(a, float)
        if a.shape[:3] != shape:
            if a.shape[0] != n:
                raise ValueError("fields[%r]: shape %s does not match the grid %s" % (name, a.shape, shape))
            a = a.reshape(shape + a.shape[1:])
        comp = int(np.prod(a.shape[3:], dtype=int))
        # VTK point order: x fastest
        flat = np.transpose(a, (2, 1, 0) + tuple(range(3, a.ndim))).reshape(n, comp)
        g.point_data[name] = flat[:, 0] if comp == 1 else flat
    return g


def write_grid(path, x, y, z, fields):
    """Write fields on a rectilinear grid to path (.vti for uniform spacing, else .vtr; the
    extension is corrected to match).  Returns the path written."""
    g = make_grid(x, y, z, fields)
    path = os.fspath(path)
    stem, ext = os.path.splitext(path)
    want = ".vti" if g.__class__.__name__ == "ImageData" else ".vtr"
    if ext.lower() != want:
        path = stem + want
    return _atomic(path, lambda tmp: g.save(tmp, binary=True))


def write_pvd(path, entries):
    """A ParaView .pvd collection of (time, file) entries (files relative to the .pvd)."""
    lines = ['<?xml version="1.0"?>',
             '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">', '  <Collection>']
    base = os.path.dirname(os.path.abspath(path))
    for t, f in entries:
        rel = os.path.relpath(os.path.abspath(f), base)
        lines.append('    <DataSet timestep="%.17g" group="" part="0" file=%s/>' % (float(t), su.quoteattr(rel)))
    lines += ["  </Collection>", "</VTKFile>", ""]
    text = "\n".join(lines)

    def w(tmp):
        with open(tmp, "w") as fh:
            fh.write(text)
    return _atomic(path, w)


def write_series(folder, stem, times, x, y, z, fields_list):
    """One grid file per time (stem_000000.vti ...) and stem.pvd; returns the .pvd path."""
    os.makedirs(folder, exist_ok=True)
    entries = []
    times = list(times)
    fields_list = list(fields_list)
    if len(times) != len(fields_list):
        raise ValueError("times: %d entries for %d field sets" % (len(times), len(fields_list)))
    for i, (t, f) in enumerate(zip(times, fields_list)):
        p = write_grid(os.path.join(folder, "%s_%06d.vti" % (stem, i)), x, y, z, f)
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
                out["%s_%d" % (name, k)] = a2[:, k]
    n = {v.shape[0] for v in out.values()}
    if len(n) > 1:
        raise ValueError("columns: lengths differ %s" % sorted(n))
    return out


def write_table(path, columns, meta=None):
    """Profiles as a plain table: .csv (header row, one column per component) or .h5 (one
    dataset per column, meta as attributes).  Returns the path written."""
    cols = table_columns(columns)
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    if ext == ".csv":
        names = list(cols)
        data = np.column_stack([cols[k] for k in names]) if names else np.zeros((0, 0))

        def w(tmp):  # comment lines (# key: value), the names row, then the data
            with open(tmp, "w") as fh:
                for kv in (meta or {}).items():
                    fh.write("# %s: %s\n" % kv)
                fh.write(",".join(names) + "\n")
                np.savetxt(fh, data, delimiter=",", fmt="%.10g")
        return _atomic(path, w)
    if ext in (".h5", ".hdf5"):
        import h5py

        def w(tmp):
            with h5py.File(tmp, "w") as f:
                for k, v in cols.items():
                    f[k] = v
                for k, v in (meta or {}).items():
                    f.attrs[k] = v
        return _atomic(path, w)
    raise ValueError("path: the table format is chosen by the extension, .csv or .h5; got %r" % ext)


def view_fields(view, fields=None, partial=True):
    """name -> array of a view's mixture fields, plus each constituent's as name_<species>."""
    f = fields or view.fields
    out = dict(f.as_dict())
    if partial:
        for g, pf in enumerate(view.partial):
            for k, v in pf.as_dict().items():
                out["%s_%d" % (k, g)] = v
    return out


def write_view(path, view, partial=True):
    """Write a view: Grid3D -> .vti/.vtr; PlaneXZ -> a grid with one point across (y = 0);
    DepthProfile -> a grid along z (x = y = 0) and the same as a table next to it
    (path with .csv).  Returns the list of paths written."""
    from postproc.cg.views import DepthProfile, Grid3D, PlaneXZ
    data = view_fields(view, partial=partial)
    if isinstance(view, Grid3D):
        return [write_grid(path, view.x, view.y, view.z, data)]
    if isinstance(view, PlaneXZ):
        d = {k: np.asarray(v).reshape((view.x.size, 1, view.z.size) + np.shape(v)[1:]) for k, v in data.items()}
        return [write_grid(path, view.x, [0.0], view.z, d)]
    if isinstance(view, DepthProfile):
        d = {k: np.asarray(v).reshape((1, 1, view.z.size) + np.shape(v)[1:]) for k, v in data.items()}
        p1 = write_grid(path, [0.0], [0.0], view.z, d)
        cols = {"z": view.z}
        cols.update({k: v for k, v in data.items() if not k.endswith("_gradient") and "gradient_" not in k})
        p2 = write_table(os.path.splitext(os.fspath(path))[0] + ".csv", cols,
                         meta={"width_m": view.config.width, "cutoff_w": view.config.cutoff})
        return [p1, p2]
    raise ValueError("view: expected a DepthProfile, PlaneXZ or Grid3D")
