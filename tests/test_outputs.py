"""The outputs a researcher opens in ParaView (docs/outputs.md): one frame for particles, plate
and CG fields, the screen moving with the particles, the XDMF index of a raw run, post grid's
size guard, the snapshot picture.  Synthetic run: a simple-cubic bed (phi = pi/6) sheared with
u_x = GAMMA z on the small strip's screen, stored with the strip's screen_origin offset and a
screen displaced by DISP, as the YADE side writes it (conftest.small_strip_run)."""
import json
import os

import numpy as np
import pytest
import pyvista as pv

from postproc.testing import A, GAMMA, R, lattice
from postproc.testing import SCREEN_LIFT as DISP      # the screen's displacement in every frame [m]
from screenlib import schema, xdmf

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


# ---------------------------------------------------------------- XDMF
def _xdmf_read(path, t):
    from vtkmodules.vtkCommonExecutionModel import vtkStreamingDemandDrivenPipeline as S
    from vtkmodules.vtkIOXdmf2 import vtkXdmfReader
    r = vtkXdmfReader()
    r.SetFileName(str(path))
    r.UpdateInformation()
    times = r.GetOutputInformation(0).Get(S.TIME_STEPS())
    r.UpdateTimeStep(t)
    mb = r.GetOutputDataObject(0)
    if not mb.IsA("vtkMultiBlockDataSet"):      # one grid only (no contacts): the grid itself
        return list(times or []), {"particles": pv.wrap(mb)}
    blocks = {mb.GetMetaData(b).Get(mb.NAME()): pv.wrap(mb.GetBlock(b)) for b in range(mb.GetNumberOfBlocks())}
    return list(times or []), blocks


def test_run_writer_keeps_an_xdmf_that_vtk_reads(tmp_path, small_strip_run):
    path, _ = small_strip_run(tmp_path / "run.h5", n_frames=3, empty_first=True)
    x = tmp_path / "run.xdmf"
    assert x.exists() and os.stat(x).st_mode & 0o777 == 0o666 & ~xdmf.current_umask()
    times, blocks = _xdmf_read(x, 0.2)
    assert np.allclose(times, [0.2, 0.3])      # the empty first frame has no particle grid
    import h5py
    with h5py.File(path, "r") as f:
        g = f["frames"]["000001"]
        pos, vel, sp = g["particles/pos"][...], g["particles/vel"][...], g["particles/species"][...]
    P = blocks["particles"]
    assert np.allclose(P.points, pos) and np.allclose(P["velocity"], vel)
    assert np.array_equal(P["species"], sp) and set(P.point_data.keys()) >= {"radius", "id", "mass"}
    Cb = blocks["contacts"]
    assert Cb.n_points == 4 and np.allclose(Cb["force"][:, 2], 2e-3)
    assert np.all(Cb["id2"] == -1)


def test_xdmf_command_for_an_existing_run(tmp_path, small_strip_run, screenflow):
    path, _ = small_strip_run(tmp_path / "run.h5", n_frames=2, contacts=False)
    os.remove(tmp_path / "run.xdmf")
    r = screenflow("xdmf", path)
    assert r.returncode == 0, r.stderr
    times, blocks = _xdmf_read(tmp_path / "run.xdmf", 0.2)
    assert np.allclose(times, [0.1, 0.2]) and "contacts" not in blocks   # no contacts exported
    bad = tmp_path / "bad.h5"
    bad.write_bytes(b"not hdf5")
    r = screenflow("xdmf", bad)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "bad.h5" in r.stderr


def test_xdmf_follows_a_resumed_writer(tmp_path, small_strip_run):
    path, _ = small_strip_run(tmp_path / "run.h5", n_frames=2)
    w = schema.RunWriter(path, mode="a", xdmf=True)
    w.truncate_frames(0.1)
    w.write_frame(0.15, 150, lattice((2, 2, 2)), schema.empty_contacts(0))
    w.close()
    times, _ = _xdmf_read(tmp_path / "run.xdmf", 0.15)
    assert np.allclose(times, [0.1, 0.15])


# ---------------------------------------------------------------- one frame for everything
def _blocks(pvd, t):
    r = pv.get_reader(str(pvd))
    r.set_active_time_value(t)
    return r.read()


def test_particles_plate_and_plane_line_up(tmp_path, small_strip_run, screenflow):
    path, origin = small_strip_run(tmp_path / "run.h5", n_frames=2)
    assert screenflow("post", "particles", path, "--out", tmp_path / "p").returncode == 0
    r = screenflow("post", "plane", path, "--out", tmp_path / "pl", "--t0", "0", "--width", "2e-3")
    assert r.returncode == 0, r.stderr
    parts = _blocks(tmp_path / "p" / "particles.pvd", 0.2)
    assert parts.n_blocks == 2                            # particles + the screen
    P, S = parts[0], parts[1]
    # screen frame: the bed rests on the displaced plate's top face (z = DISP_z), x from the feed end
    top = S.extract_cells(np.flatnonzero(S["part"] == 0)).bounds
    assert top[5] == pytest.approx(DISP[2], abs=1e-12) and top[0] == pytest.approx(0.0, abs=1e-12)
    assert (P.points[:, 2] - P["radius"]).min() == pytest.approx(DISP[2], abs=1e-12)
    assert S.field_data["coordinate_frame"][0].startswith("screen")
    # the CG plane in the same frame: the shear rate ParaView calls dux_dz is GAMMA in the bulk
    g = _blocks(tmp_path / "pl" / "plane.pvd", 0.2)[0]
    comps = g.point_data.GetArray("velocity_gradient")
    k = [comps.GetComponentName(i) for i in range(9)].index("dux_dz")
    pts = g.points
    # > 4 kernel widths (w = 2 mm) from the bed's floor, surface and ends (half-empty kernels there)
    bulk = ((pts[:, 2] > DISP[2] + 8e-3) & (pts[:, 2] < DISP[2] + 12e-3)
            & (pts[:, 0] > 0.022) & (pts[:, 0] < 0.038))
    assert bulk.sum() > 5
    G = np.asarray(g["velocity_gradient"])
    assert np.array_equal(G[:, k], np.asarray(g["shear_rate"]), equal_nan=True)
    # (the CG's analytic gradient of this lattice is within ~3 % of GAMMA at w = a; measured)
    assert np.allclose(G[bulk, k], GAMMA, rtol=0.05)
    assert np.allclose(G[bulk][:, [1, 4, 7]], 0.0)         # no d/dy in a width-averaged plane
    # the CG bed lies where the particles are: a smoothed step of phi = pi/6 between the plate
    # (z = DISP_z) and the lattice's top (DISP_z + 10 a), half height at each edge
    col = np.isclose(pts[:, 0], pts[np.argmin(np.abs(pts[:, 0] - 0.03)), 0])
    zc, phi = pts[col, 2], np.asarray(g["volume_fraction"])[col]
    half = np.pi / 12
    up = np.flatnonzero((phi[:-1] >= half) & (phi[1:] < half))[-1]
    z_top = zc[up] + (half - phi[up]) * (zc[up + 1] - zc[up]) / (phi[up + 1] - phi[up])
    assert z_top == pytest.approx(DISP[2] + 10 * A, abs=0.3e-3)
    assert {"velocity_small", "velocity_large"} <= set(g.point_data.keys())
    prov = json.loads(g.field_data["provenance"][0])
    assert prov["run_file"] == str(path) and prov["frames"] == [1] and prov["width_m"] == 2e-3
    assert prov["line_rule"] == "auto" and prov["kinetic_reference"] == "view" and prov["code_version"]
    # --frame global: the raw run's coordinates, as the XDMF
    assert screenflow("post", "particles", path, "--out", tmp_path / "g", "--frame", "global").returncode == 0
    G = _blocks(tmp_path / "g" / "particles.pvd", 0.2)
    assert np.allclose(G[0].points, P.points + origin)
    assert G[1].extract_cells(np.flatnonzero(G[1]["part"] == 0)).bounds[5] == pytest.approx(origin[2] + DISP[2])


def test_profile_csv_loads_with_defaults(tmp_path, small_strip_run, screenflow):
    import csv
    path, _ = small_strip_run(tmp_path / "run.h5", n_frames=2)
    r = screenflow("post", "profile", path, "--out", tmp_path / "cg", "--t0", "0", "--width", "2e-3")
    assert r.returncode == 0, r.stderr
    csvp = tmp_path / "cg" / "profile.csv"
    d = np.genfromtxt(csvp, delimiter=",", names=True)
    rows = list(csv.DictReader(open(csvp)))
    assert len(rows) == d.shape[0] and "velocity_small_x" in rows[0]
    side = json.load(open(str(csvp) + "-metadata.json"))
    units = {c["name"]: c["unit"] for c in side["tableSchema"]["columns"]}
    assert units["z"] == "m" and units["stress_xz"] == "Pa" and "?" not in units.values()
    assert side["screenflow"]["frames"] == [0, 1]
    g = pv.read(str(tmp_path / "cg" / "profile.vti"))
    assert "?" not in list(g.field_data["array_unit"])


def test_post_grid_estimates_and_refuses_above_the_limit(tmp_path, small_strip_run, screenflow):
    path, _ = small_strip_run(tmp_path / "run.h5", n_frames=2)
    r = screenflow("post", "grid", path, "--out", tmp_path / "g", "--t0", "0", "--max-size", "0.5")
    assert r.returncode == 2 and "over --max-size" in r.stderr and "Traceback" not in r.stderr
    assert not list((tmp_path / "g").glob("*.vt*")) if (tmp_path / "g").exists() else True
    r = screenflow("post", "grid", path, "--out", tmp_path / "g", "--t0", "0", "--max-size", "0.5", "--force")
    assert r.returncode == 0, r.stderr
    est = float(r.stdout.split("up to ")[1].split(" MB")[0])
    files = list((tmp_path / "g").glob("grid_*.vti"))
    written = sum(os.path.getsize(f) for f in files) / 2**20
    g = pv.read(str(files[0]))
    ncomp = sum(g.point_data[k].size for k in g.point_data.keys())   # points x components
    assert len(files) == 2 and written <= est                  # compression only makes it smaller
    assert est == pytest.approx(2 * 4 * ncomp / 2**20, rel=0.02)   # the raw float32 payload
    assert g["density"].dtype == np.float32
    assert g.spacing[0] == pytest.approx(0.5 * 5e-3)           # default spacing: w / 2


def test_snapshot_draws_particles_plate_and_a_field(tmp_path, small_strip_run, screenflow):
    path, _ = small_strip_run(tmp_path / "run.h5", n_frames=2)
    r = screenflow("snapshot", path, "--out", tmp_path / "s.png", "--width", "2e-3")
    assert r.returncode == 0, r.stderr
    img = np.asarray(pv.read(str(tmp_path / "s.png"))["PNGImage"])
    colours = {tuple(c) for c in img[:, :3].tolist()}
    assert len(colours) > 50                                    # shaded spheres + a colour map
    r = screenflow("snapshot", path, "--out", tmp_path / "x.png", "--frame", "7")
    assert r.returncode == 2 and "--frame 7" in r.stderr


def _doc_rows():
    """docs/outputs.md's array tables: name -> the units it is listed with."""
    text = open(os.path.join(ROOT, "docs", "outputs.md")).read()
    rows = {}
    for line in text.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 3 and cells[0].startswith("`"):
            rows.setdefault(cells[0].strip("`"), set()).add(cells[1])
    return rows


def test_docs_list_every_array():
    from postproc import vtkio
    rows = _doc_rows()
    tables = [vtkio.CG_ARRAYS, vtkio.PARTICLE_ARRAYS, vtkio.SCREEN_ARRAYS]
    tables.append({k: (u, m) for k, (_, u, m) in xdmf.CONTACT_ARRAYS.items()})
    tables.append({k: (u, m) for k, (_, u, m) in xdmf.PARTICLE_ARRAYS.items()})
    for t in tables:
        for name, (unit, _) in t.items():
            assert unit in rows.get(name, set()), "docs/outputs.md: %s [%s] missing" % (name, unit)


def test_fields_own_their_units_components_and_doc_rows():
    """postproc.cg.fields.FIELDS <-> what the VTK files say <-> docs/outputs.md: every array
    CGFields writes (FIELDS' outputs) has an SI unit and a meaning, a row in the docs with that
    unit, the unit and meaning in the files' array_unit / array_meaning (also as a species
    field), and the component names its rank gives; what a computed frame writes is exactly
    that list, and post grid's size estimate counts its components."""
    from postproc import vtkio
    from postproc.cg import CoarseGrainer
    from postproc.cg.fields import FIELDS, OUTPUTS, components_per_point
    rows = _doc_rows()
    assert [o.name for o in OUTPUTS] == [n for f in FIELDS for n, want in (
        (f.name, f.output), (f.name + "_gradient", f.gradient_output)) if want]
    for o in OUTPUTS:
        assert o.unit and o.unit != "?" and o.doc, "FIELDS: %s has no unit or no doc" % o.name
        assert o.unit in rows.get(o.name, set()), "docs/outputs.md: no row `%s` | %s |" % (o.name, o.unit)
        assert vtkio.describe(o.name) == (o.unit, o.doc)
        assert vtkio.describe(o.name + "_large")[0] == o.unit
        trail = (3,) * o.rank + ((3,) if o.derivative is not None else ())
        g = vtkio.make_grid([0.0, 1.0], [0.0], [0.0], {o.name: np.zeros((2,) + trail)})
        arr = g.point_data.GetArray(o.name)
        names = [arr.GetComponentName(k) for k in range(arr.GetNumberOfComponents())]
        assert arr.GetNumberOfComponents() == o.ncomp
        assert names == (list(o.component_names) if o.component_names else [None])
        g = vtkio.annotate(g)
        assert dict(zip(g.field_data["array_name"], g.field_data["array_unit"]))[o.name] == o.unit
    # a real frame with every option writes exactly these arrays, with these component counts
    P = lattice((4, 4, 4), a=A, r=R)
    pts = np.stack(np.meshgrid(*[np.linspace(1e-3, 7e-3, 3)] * 3, indexing="ij"), -1).reshape(-1, 3)
    f = CoarseGrainer(A, 3.0, stress_divergence=True).compute(P, None, pts).fields
    assert list(f.as_dict()) == [o.name for o in OUTPUTS]
    assert sum(vtkio.vtk_components(k, v)[0].reshape(len(pts), -1).shape[1]
               for k, v in f.as_dict().items()) == components_per_point(True, True)
    f = CoarseGrainer(A, 3.0).compute(P, None, pts).fields
    assert sum(vtkio.vtk_components(k, v)[0].reshape(len(pts), -1).shape[1]
               for k, v in f.as_dict().items()) == components_per_point()


def test_xdmf_text_for_any_frame_counts():
    """Edge inputs (no frame, empty frames, one particle, contacts only in some frames): the
    index is well-formed XML with one grid per non-empty frame in each series."""
    import xml.etree.ElementTree as ET
    from hypothesis import given, settings
    from hypothesis import strategies as st

    types = {"particles/%s" % k: ("f", 8, (3,) if k in ("pos", "vel", "angvel") else ())
             for k in ("pos", "vel", "angvel", "radius", "mass")}
    types.update({"particles/id": ("i", 8, ()), "particles/species": ("i", 8, ()),
                  "contacts/point": ("f", 8, (3,)), "contacts/force": ("f", 8, (3,))})

    @settings(max_examples=40, deadline=None)
    @given(st.lists(st.tuples(st.integers(0, 3), st.integers(0, 2)), max_size=6))
    def check(counts):
        entries = [("%06d" % k, 0.1 * k, n, m, types) for k, (n, m) in enumerate(counts)]
        root = ET.fromstring(xdmf.xdmf_text("a & b.h5", entries, ["small", "large"]))
        series = {g.get("Name"): g for g in root.iter("Grid") if g.get("GridType") == "Collection"}
        assert len(series["particles"].findall("Grid")) == sum(n > 0 for n, _ in counts)
        if any(m > 0 for _, m in counts):
            assert len(series["contacts"].findall("Grid")) == sum(m > 0 for _, m in counts)
        else:
            assert "contacts" not in series
        for g in series["particles"].findall("Grid"):
            n = int(g.find("Topology").get("NumberOfElements"))
            assert g.find("Geometry/DataItem").get("Dimensions") == "%d 3" % n
            assert g.find("Geometry/DataItem").text.startswith("a & b.h5:/frames/")
    check()
