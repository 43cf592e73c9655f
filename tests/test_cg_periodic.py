"""Periodic cells shorter than the kernel reach (narrow strips): several image layers."""
import numpy as np

from postproc.cg import CGConfig, DepthProfile
from screenlib import schema
from postproc.testing import lattice


def _tile_y(p, n, L):
    out = {k: np.concatenate([v] * n) for k, v in p.items()}
    out["pos"] = out["pos"].copy()
    for j in range(n):
        out["pos"][j * len(p["id"]):(j + 1) * len(p["id"]), 1] += j * L
    out["id"] = np.arange(len(out["id"]))
    return out


def test_narrow_cell_equals_explicit_copies():
    a, r = 2e-3, 1e-3
    p = lattice((10, 3, 30), a=a, r=r)             # 6 mm periodic in y, reach 15 mm at w=5mm, 3w
    p["vel"][:, 0] = 3.0 * p["pos"][:, 2]
    z = np.linspace(0.0, 0.06, 31)
    cfg = CGConfig(width=5e-3, cutoff=3.0)
    narrow = DepthProfile(z, config=cfg).compute((p, schema.empty_contacts(0), np.array([20e-3, 6e-3, 0.0])))
    wide_p = _tile_y(p, 6, 6e-3)                   # the same bed, 36 mm wide: one image layer
    wide = DepthProfile(z, config=cfg).compute((wide_p, schema.empty_contacts(0), np.array([20e-3, 36e-3, 0.0])))
    assert np.allclose(narrow.fields.density, wide.fields.density, rtol=1e-9, atol=1e-9)
    assert np.allclose(narrow.fields.velocity[:, 0], wide.fields.velocity[:, 0], rtol=1e-9, atol=1e-12)
    # bulk volume fraction: the simple-cubic lattice of touching spheres, pi/6 (within the kernel
    # truncation error at 3w)
    mid = (z > 0.026) & (z < 0.034)
    assert np.allclose(narrow.fields.volume_fraction[mid], np.pi / 6, rtol=0.01)
