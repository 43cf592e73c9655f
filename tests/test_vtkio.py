import os

import numpy as np
import pytest
import pyvista as pv

from postproc.testing import random_frame
from postproc import vtkio
from postproc.cg import DepthProfile, Grid3D, PlaneXZ


def test_grid_roundtrip_order_and_tensors(tmp_path):
    x, y, z = np.linspace(0, 1, 4), np.linspace(0, 2, 3), np.linspace(0, 3, 5)
    X, Y, Z = np.meshgrid(x, y, z, indexing="ij")
    T = np.zeros(X.shape + (3, 3)); T[..., 0, 2] = X; T[..., 2, 0] = Z
    p = vtkio.write_grid(tmp_path / "g.vti", x, y, z, {"phi": X + 10 * Y + 100 * Z, "stress": T})
    g = pv.read(p)
    pts = g.points
    assert np.allclose(g["phi"], pts[:, 0] + 10 * pts[:, 1] + 100 * pts[:, 2])
    assert g["stress"].shape == (60, 9)
    assert np.allclose(g["stress"][:, 2], pts[:, 0]) and np.allclose(g["stress"][:, 6], pts[:, 2])
    # non-uniform -> rectilinear
    p2 = vtkio.write_grid(tmp_path / "r.vti", x ** 2, y, z, {"phi": X})
    assert p2.endswith(".vtr") and np.allclose(pv.read(p2)["phi"], pv.read(p2).points[:, 0] ** 0.5)
    assert not [f for f in os.listdir(tmp_path) if ".tmp" in f]
    with pytest.raises(ValueError, match="fields"):
        vtkio.write_grid(tmp_path / "x.vti", x, y, z, {"bad": np.zeros(7)})


def test_series_pvd_and_table(tmp_path):
    x = y = z = np.linspace(0, 1, 3)
    pvd = vtkio.write_series(tmp_path / "s", "cg", [0.0, 0.5], x, y, z,
                             [{"rho": np.full((3, 3, 3), 1.0)}, {"rho": np.full((3, 3, 3), 2.0)}])
    r = pv.get_reader(pvd)
    assert np.allclose(r.time_values, [0.0, 0.5])
    r.set_active_time_value(0.5)
    assert np.allclose(r.read()[0]["rho"], 2.0)
    t = vtkio.write_table(tmp_path / "p.csv", {"z": np.arange(3.0), "u": np.ones((3, 3)),
                                               "s": np.zeros((3, 3, 3))}, meta={"width_m": 0.005})
    data = np.genfromtxt(t, delimiter=",", names=True)   # readers' defaults: one header row
    assert data["z"].tolist() == [0, 1, 2] and "s_xz" in data.dtype.names
    import csv
    import json
    rows = list(csv.DictReader(open(t)))
    assert len(rows) == 3 and float(rows[2]["z"]) == 2.0
    side = json.load(open(vtkio.csv_metadata_path(t)))
    assert side["screenflow"]["width_m"] == 0.005
    assert [c["name"] for c in side["tableSchema"]["columns"]] == list(data.dtype.names)
    with pytest.raises(ValueError, match="path"):
        vtkio.write_table(tmp_path / "p.txt", {"z": np.arange(3.0)})


def test_write_views(tmp_path):
    P, C = random_frame(60, box=(0.01, 0.01, 0.01))
    z = np.linspace(0, 0.01, 6)
    prof = DepthProfile(z, width=2e-3).compute((P, C))
    out = vtkio.write_view(tmp_path / "prof.vtr", prof)
    g = pv.read(out[0])
    assert np.allclose(g["volume_fraction"], prof.fields.volume_fraction)
    assert "volume_fraction_species1" in g.point_data     # no species names given
    assert not [k for k in g.point_data.keys() if k[-2:] in ("_0", "_1")]
    assert os.path.exists(out[1])
    plane = PlaneXZ(np.linspace(0, 0.01, 4), z, width=2e-3).compute((P, C))
    g = pv.read(vtkio.write_view(tmp_path / "plane.vti", plane)[0])
    assert g.dimensions == (4, 1, 6)
    grid = Grid3D(np.linspace(0, 0.01, 3), np.linspace(0, 0.01, 3), z, width=2e-3).compute((P, C))
    g = pv.read(vtkio.write_view(tmp_path / "grid.vti", grid)[0])
    assert np.allclose(g["density"], grid.grid("density").transpose(2, 1, 0).ravel())


# ---------------------------------------------------------------- ParaView-facing conventions
def _components(ds, name):
    a = ds.point_data.GetArray(name)
    return [a.GetComponentName(k) for k in range(a.GetNumberOfComponents())]


def _plane(P, C, species=("small", "large")):
    x, z = np.linspace(0, 0.01, 5), np.linspace(0, 0.01, 6)
    return PlaneXZ(x, z, width=2e-3).compute((P, C)), x, z


def test_plane_components_units_and_species_names(tmp_path):
    P, C = random_frame(60, box=(0.01, 0.01, 0.01))
    plane, x, z = _plane(P, C)
    p = vtkio.write_view(tmp_path / "plane.vti", plane, species=["small", "large"])[0]
    g = pv.read(p)
    names = g.point_data.keys()
    assert "velocity_small" in names and "velocity_large" in names
    for n in names:
        vtkio.check_name(n)                      # nothing ParaView would read as a component
    # the plane's (x, z) gradient becomes a full tensor; component dux_dz is the shear rate
    assert _components(g, "velocity_gradient") == list(vtkio.GRADIENT_COMPONENTS)
    G = np.asarray(g["velocity_gradient"])
    k = vtkio.GRADIENT_COMPONENTS.index("dux_dz")
    assert np.allclose(G[:, k], g["shear_rate"], equal_nan=True)
    assert np.all(G[:, [1, 4, 7]] == 0)          # d/dy of a width-averaged field
    assert _components(g, "stress") == list(vtkio.TENSOR_COMPONENTS)
    assert _components(g, "velocity") == ["X", "Y", "Z"]
    assert _components(g, "density_gradient") == ["d_dx", "d_dy", "d_dz"]
    # the stress XZ component is sigma_xz of the view (row-major, ParaView's tensor order)
    S = plane.grid("stress").transpose(1, 0, 2, 3).reshape(-1, 3, 3)
    assert np.allclose(np.asarray(g["stress"])[:, 2], S[:, 0, 2])
    # every array has a unit and a meaning in the file
    fd = g.field_data
    assert list(fd["array_name"]) == list(names) + list(g.cell_data.keys())
    assert "?" not in list(fd["array_unit"]), dict(zip(fd["array_name"], fd["array_unit"]))
    assert dict(zip(fd["array_name"], fd["array_unit"]))["shear_rate"] == "1/s"
    assert fd["coordinate_frame"][0].startswith("screen")


def test_check_name_refuses_component_like_names():
    for bad in ("velocity_1", "velocity_0", "stress_XZ", "u_Magnitude", "v_x"):
        with pytest.raises(ValueError, match="component"):
            vtkio.check_name(bad)
    assert vtkio.species_suffixes(3, ["small", "large"]) == ["small", "large", "species2"]
    assert vtkio.species_suffixes(1, ["3 mm"]) == ["species0"]


def test_outputs_follow_the_umask(tmp_path):
    old = os.umask(0o027)
    try:
        p = vtkio.write_grid(tmp_path / "g.vti", [0, 1], [0], [0], {"phi": np.zeros(2)})
        t = vtkio.write_table(tmp_path / "t.csv", {"z": np.arange(2.0)})
    finally:
        os.umask(old)
    for f in (p, t, vtkio.csv_metadata_path(t)):
        assert os.stat(f).st_mode & 0o777 == 0o640
    os.umask(0o022)
    try:
        p = vtkio.write_grid(tmp_path / "h.vti", [0, 1], [0], [0], {"phi": np.zeros(2)})
    finally:
        os.umask(old)
    assert os.stat(p).st_mode & 0o777 == 0o644


def test_global_frame_rotates_points_and_components(tmp_path):
    # a screen frame rotated by 30 deg about y: x_g = x_s R + o
    t = np.radians(30)
    R = np.array([[np.cos(t), 0, -np.sin(t)], [0, 1, 0], [np.sin(t), 0, np.cos(t)]])
    o = np.array([0.1, 0.0, 0.2])
    x, y, z = np.linspace(0, 1, 3), [0.0], np.linspace(0, 1, 2)
    u = np.zeros((3, 1, 2, 3)); u[..., 0] = 1.0           # unit velocity down the slope
    T = np.zeros((3, 1, 2, 3, 3)); T[..., 2, 2] = 5.0      # normal stress only
    p = vtkio.write_grid(tmp_path / "g.vti", x, y, z, {"velocity": u, "stress": T}, to_global=(R, o))
    assert p.endswith(".vts")
    g = pv.read(p)
    assert np.allclose(g.points[0], o)
    assert np.allclose(g["velocity"], R[0])                # the screen's x axis in global coordinates
    Tg = np.asarray(g["stress"]).reshape(-1, 3, 3)
    assert np.allclose(Tg, 5.0 * np.outer(R[2], R[2]))     # R^T T R
    assert g.field_data["coordinate_frame"][0].startswith("global")
    # identity axes: a shifted uniform grid stays .vti
    q = vtkio.write_grid(tmp_path / "h.vti", x, y, z, {"velocity": u}, to_global=(np.eye(3), o))
    assert q.endswith(".vti") and np.allclose(pv.read(q).origin, o)


def test_float32_costs_only_rounding(tmp_path):
    P, C = random_frame(60, box=(0.01, 0.01, 0.01))
    z = np.linspace(0, 0.01, 6)
    grid = Grid3D(np.linspace(0, 0.01, 3), np.linspace(0, 0.01, 3), z, width=2e-3).compute((P, C))
    a = pv.read(vtkio.write_view(tmp_path / "a.vti", grid)[0])
    b = pv.read(vtkio.write_view(tmp_path / "b.vti", grid, dtype=np.float32)[0])
    assert b["density"].dtype == np.float32
    assert np.allclose(b["density"], a["density"], rtol=1e-6, atol=0)
    assert os.path.getsize(tmp_path / "b.vti") < 0.75 * os.path.getsize(tmp_path / "a.vti")


@pytest.mark.parametrize("surface", ["boxes", "facets"])
def test_screen_geometry_is_the_scenes_plate(surface):
    from screenlib import config as C
    from screenlib import scene
    cfg = C.load(os.path.join(os.path.dirname(__file__), "..", "examples", "small_strip.toml"),
                 {"screen.surface": surface})
    geom = vtkio.screen_geometry(cfg.to_dict())
    poly = vtkio.screen_polydata(geom, (0, 0, 1e-3))
    lay = scene.layout(cfg)
    s = cfg.screen
    normals = poly.compute_normals(cell_normals=True, point_normals=False, split_vertices=False,
                                   consistent_normals=False, auto_orient_normals=False)
    assert normals.n_cells == poly.n_cells
    n = np.asarray(normals.cell_data["Normals"])
    cz = np.asarray(normals.cell_centers().points)[:, 2]
    plate = np.asarray(normals.cell_data["part"]) == 0
    upward = plate & (np.abs(n[:, 2]) > 0.99) & np.isclose(cz, lay.oz + 1e-3)
    area = normals.compute_cell_sizes(length=False, volume=False)["Area"][upward].sum()
    from screenlib import geometry as geo
    holes = geo.hole_rectangles(lay.plate_length, lay.plate_width, s.aperture_m, s.bar_m,
                                lay.periodic_x, lay.periodic_y)
    expect = lay.plate_length * lay.plate_width - len(holes) * s.aperture_m ** 2
    assert area == pytest.approx(expect, rel=1e-9)        # the plate minus its holes, displaced


@pytest.mark.parametrize("case", ["uniform", "rectilinear", "rotated", "float32"])
def test_grid_files_are_what_pyvista_writes(tmp_path, case):
    # write_grid builds and writes with bare VTK (no pyvista import: start-up); pyvista reading
    # the file and saving it again must give the same bytes (arrays, active scalars, component
    # names, field data, binary + zlib)
    x, y, z = np.linspace(0, 0.01, 4), np.linspace(0, 0.02, 3), np.linspace(0, 0.005, 5)
    X, Y, Z = np.meshgrid(x, y, z, indexing="ij")
    T = np.random.default_rng(1).normal(size=X.shape + (3, 3))
    fields = {"volume_fraction": X, "stress": T, "velocity": np.stack([X, Y, Z], -1)}
    t = np.radians(20)
    R = np.array([[np.cos(t), 0, -np.sin(t)], [0, 1, 0], [np.sin(t), 0, np.cos(t)]])
    kw = {"uniform": dict(time=0.5, provenance={"view": "Grid3D"}, species=["small", "large"]),
          "rectilinear": {}, "rotated": dict(to_global=(R, np.array([0.01, 0.0, 0.02]))),
          "float32": dict(dtype=np.float32)}[case]
    p = vtkio.write_grid(tmp_path / "g.vti", x ** 2 if case == "rectilinear" else x, y, z, fields, **kw)
    assert p.endswith({"rectilinear": ".vtr", "rotated": ".vts"}.get(case, ".vti"))
    g = pv.read(p)
    q = str(tmp_path / ("again" + os.path.splitext(p)[1]))
    g.save(q, binary=True)
    assert open(p, "rb").read() == open(q, "rb").read()
    assert g.point_data.active_scalars_name == "volume_fraction"
    assert g.point_data.GetArray("stress").GetComponentName(1) == "XY"
    if case == "uniform":
        assert list(g.field_data["species_names"]) == ["small", "large"] and g.field_data["TimeValue"][0] == 0.5
