"""An XDMF (version 2) index next to a run file: ParaView opens the raw run with no copy.

    write_xdmf("runs/small/small_strip.h5")     # -> runs/small/small_strip.xdmf
    screenflow xdmf runs/small/small_strip.h5   # the same from the shell (existing runs)

The .xdmf file is plain XML that points into the HDF5 file (datasets referenced by path, read
in place).  It holds two time series (temporal collections), one grid per complete frame:

* particles: points at `pos`, with velocity, angular_velocity, radius, mass, species, id;
* contacts: points at the contact `point`, with force, branch1, branch2, id1, id2 (only if
  the run exported contacts; frames without contacts are left out of that series).

Coordinates are the run file's own, the *global* frame (no copy means no transform); the VTK
outputs of `screenflow post` are in the screen frame, so open those with --frame global to
overlay them (docs/outputs.md).  Frames without particles are left out of the particle series
(an XDMF grid cannot be empty).  ParaView: File > Open > RUN.xdmf, reader "Xdmf Reader";
set HDF5_USE_FILE_LOCKING=FALSE to open a run while it is being written.

Standard library + h5py only: the YADE side writes this (schema.RunWriter(xdmf=True)) as the
run goes and at its end.
"""
from __future__ import annotations

import os
import tempfile
import xml.sax.saxutils as su

# name in the XDMF file -> (dataset in the frame group, unit, meaning)
PARTICLE_ARRAYS = {
    "velocity": ("particles/vel", "m/s", "particle velocity (lab frame)"),
    "angular_velocity": ("particles/angvel", "rad/s", "particle angular velocity"),
    "radius": ("particles/radius", "m", "particle radius"),
    "mass": ("particles/mass", "kg", "particle mass"),
    "species": ("particles/species", "1", "species index (row of /species: 0 small, 1 large)"),
    "id": ("particles/id", "1", "YADE body id"),
}
CONTACT_ARRAYS = {
    "force": ("contacts/force", "N", "force on particle id1 from id2 (or from the screen, id2 = -1)"),
    "branch1": ("contacts/branch1", "m", "vector from id1's centre to the contact point"),
    "branch2": ("contacts/branch2", "m", "vector from id2's centre to the contact point (0 for a wall)"),
    "id1": ("contacts/id1", "1", "body id of the first particle"),
    "id2": ("contacts/id2", "1", "body id of the second particle, -1 = screen or wall"),
}


def xdmf_path(h5_path):
    """RUN.h5 -> RUN.xdmf (same folder)."""
    return os.path.splitext(os.fspath(h5_path))[0] + ".xdmf"


def frame_entries(f):
    """(name, time, n_particles, n_contacts, {array: (dtype kind, itemsize, trailing shape)})
    for every complete frame of an open h5py File, in order."""
    out = []
    frames = f["frames"]
    for name in sorted(frames.keys()):
        g = frames[name]
        if not g.attrs.get("complete", 0):
            break
        out.append(entry(name, g))
    return out


def entry(name, g):
    """One frame group's description for xdmf_text."""
    types = {}
    for sub in ("particles", "contacts"):
        for k in g[sub].keys():
            d = g[sub][k]
            types["%s/%s" % (sub, k)] = (d.dtype.kind, d.dtype.itemsize, tuple(d.shape[1:]))
    return (name, float(g.attrs["time"]), int(g["particles"]["pos"].shape[0]),
            int(g["contacts"]["point"].shape[0]), types)


def _item(h5name, frame, ds, n, types):
    kind, size, trail = types.get(ds, ("f", 8, ()))
    dims = " ".join(str(v) for v in (n,) + tuple(trail))
    nt = "Float" if kind == "f" else ("UInt" if kind == "u" else "Int")
    return ('<DataItem Dimensions="%s" NumberType="%s" Precision="%d" Format="HDF">%s:/frames/%s/%s</DataItem>'
            % (dims, nt, size, su.escape(h5name), frame, ds))


def _grid(h5name, frame, t, n, types, pos_ds, arrays, ind):
    i = " " * ind
    L = ['%s<Grid Name="frame_%s" GridType="Uniform">' % (i, frame),
         '%s  <Time Value="%.17g"/>' % (i, t),
         '%s  <Topology TopologyType="Polyvertex" NumberOfElements="%d" NodesPerElement="1"/>' % (i, n),
         '%s  <Geometry GeometryType="XYZ">%s</Geometry>' % (i, _item(h5name, frame, pos_ds, n, types))]
    for name, (ds, unit, meaning) in arrays.items():
        if ds not in types:
            continue
        trail = types[ds][2]
        at = "Vector" if trail == (3,) else "Scalar"
        L.append('%s  <Attribute Name="%s" AttributeType="%s" Center="Node">' % (i, name, at))
        L.append('%s    <Information Name="unit" Value=%s/>' % (i, su.quoteattr(unit)))
        L.append('%s    <Information Name="meaning" Value=%s/>' % (i, su.quoteattr(meaning)))
        L.append('%s    %s' % (i, _item(h5name, frame, ds, n, types)))
        L.append('%s  </Attribute>' % i)
    L.append('%s</Grid>' % i)
    return L


def xdmf_text(h5name, entries, species=None):
    """The XDMF document for frames `entries` (frame_entries) of the file h5name (a path
    relative to the .xdmf file)."""
    L = ['<?xml version="1.0" ?>', '<!DOCTYPE Xdmf SYSTEM "Xdmf.dtd" []>', '<Xdmf Version="2.0">',
         '  <Domain>',
         '    <Information Name="coordinates" Value="global: the run file\'s frame, as stored '
         '(see screen_origin and screen_axes in the HDF5 root attributes); SI units"/>']
    if species:
        L.append('    <Information Name="species" Value=%s/>' % su.quoteattr(
            ", ".join("%d = %s" % (k, s) for k, s in enumerate(species))))
    L.append('    <Grid Name="particles" GridType="Collection" CollectionType="Temporal">')
    for name, t, n, m, types in entries:
        if n > 0:
            L += _grid(h5name, name, t, n, types, "particles/pos", PARTICLE_ARRAYS, 6)
    L.append('    </Grid>')
    if any(m > 0 for _, _, _, m, _ in entries):
        L.append('    <Grid Name="contacts" GridType="Collection" CollectionType="Temporal">')
        for name, t, n, m, types in entries:
            if m > 0:
                L += _grid(h5name, name, t, m, types, "contacts/point", CONTACT_ARRAYS, 6)
        L.append('    </Grid>')
    L += ['  </Domain>', '</Xdmf>', '']
    return "\n".join(L)


def atomic_write(path, write):
    """write(tmp) to a temporary file beside path (same extension, so writers that pick the
    format by it work), then os.replace; the file gets the mode a plain open() would (0666
    minus the umask, not mkstemp's 0600).  Nothing is left behind on failure.  The one
    atomic-write helper of both sides (postproc.vtkio uses it too)."""
    path = os.fspath(path)
    d = os.path.dirname(os.path.abspath(path))
    stem, ext = os.path.splitext(os.path.basename(path))
    if ext.lower() == ".gz":
        stem, e2 = os.path.splitext(stem)
        ext = e2 + ext
    fd, tmp = tempfile.mkstemp(prefix="." + stem + ".", suffix=".tmp" + ext, dir=d)
    os.close(fd)
    try:
        write(tmp)
        os.chmod(tmp, 0o666 & ~current_umask())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise
    return path


def write_text_atomic(path, text):
    """Write text to path atomically (atomic_write)."""
    def w(tmp):
        with open(tmp, "w") as fh:
            fh.write(text)
    return atomic_write(path, w)


def current_umask():
    """The process umask (read without changing it for longer than one call)."""
    m = os.umask(0o022)
    os.umask(m)
    return m


def species_names(f):
    try:
        return [n.decode() if isinstance(n, bytes) else str(n) for n in f["species"]["name"][...]]
    except (KeyError, OSError):
        return None


def write_xdmf(h5_path, out=None):
    """Write the XDMF index of a run file (default RUN.xdmf next to it); returns its path.
    Raises ValueError (one line) if the file is not a readable run file."""
    import h5py
    h5_path = os.fspath(h5_path)
    out = out or xdmf_path(h5_path)
    try:
        f = h5py.File(h5_path, "r", locking=False)
    except OSError as e:
        raise ValueError("%s: not a readable HDF5 file (%s)" % (h5_path, str(e).splitlines()[0])) from None
    with f:
        if "frames" not in f:
            raise ValueError("%s: no /frames group: not a screenflow run file" % h5_path)
        entries = frame_entries(f)
        sp = species_names(f)
    rel = os.path.relpath(os.path.abspath(h5_path), os.path.dirname(os.path.abspath(out)))
    return write_text_atomic(out, xdmf_text(rel, entries, sp))


def add_parser(sub):
    """`screenflow xdmf RUN.h5 [...]` (screenflow.cli)."""
    q = sub.add_parser("xdmf", help="write RUN.xdmf next to run files: open the raw run in ParaView")
    q.add_argument("files", nargs="+")
    q.set_defaults(func=lambda a: main(a.files))


def main(argv=None):
    """Write RUN.xdmf next to each run file; one line per file, exit 2 if any failed."""
    import sys
    args = list(sys.argv[1:] if argv is None else argv)
    if not args:
        print("usage: screenflow xdmf RUN.h5 [RUN.h5 ...]", file=sys.stderr)
        return 2
    code = 0
    for p in args:
        try:
            print("%s -> %s" % (p, write_xdmf(p)))
        except (ValueError, OSError) as e:
            print("screenflow: error: %s" % e, file=sys.stderr)
            code = 2
    return code
