import os
import sys

import numpy as np
import pytest
import pyvista as pv

sys.path.insert(0, os.path.dirname(__file__))
from test_cg_synth import random_frame  # noqa: E402

from postproc import vtkio  # noqa: E402
from postproc.cg import DepthProfile, Grid3D, PlaneXZ  # noqa: E402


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
    data = np.genfromtxt(t, delimiter=",", names=True, skip_header=1)  # one "# key: value" line
    assert data["z"].tolist() == [0, 1, 2] and "s_xz" in data.dtype.names
    with pytest.raises(ValueError, match="path"):
        vtkio.write_table(tmp_path / "p.txt", {"z": np.arange(3.0)})


def test_write_views(tmp_path):
    P, C = random_frame(60, box=(0.01, 0.01, 0.01))
    z = np.linspace(0, 0.01, 6)
    prof = DepthProfile(z, width=2e-3).compute((P, C))
    out = vtkio.write_view(tmp_path / "prof.vtr", prof)
    g = pv.read(out[0])
    assert np.allclose(g["volume_fraction"], prof.fields.volume_fraction)
    assert "volume_fraction_1" in g.point_data
    assert os.path.exists(out[1])
    plane = PlaneXZ(np.linspace(0, 0.01, 4), z, width=2e-3).compute((P, C))
    g = pv.read(vtkio.write_view(tmp_path / "plane.vti", plane)[0])
    assert g.dimensions == (4, 1, 6)
    grid = Grid3D(np.linspace(0, 0.01, 3), np.linspace(0, 0.01, 3), z, width=2e-3).compute((P, C))
    g = pv.read(vtkio.write_view(tmp_path / "grid.vti", grid)[0])
    assert np.allclose(g["density"], grid.grid("density").transpose(2, 1, 0).ravel())
