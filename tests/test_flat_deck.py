"""screen.surface = "flat": a deck without holes, the same plane on both engines (issue 18's
tangential-law check).  The configuration and the geometry here; a bead on the incline on both
real engines at the end (benchmarks/flat_deck.py measures the same)."""
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from screenlib import config as C
from screenlib import geometry as geo
from screenlib import scene_spec
from conftest import load_benchmark  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
STUDY = os.path.join(ROOT, "examples", "study_strip.toml")


def test_flat_is_a_surface_and_implies_no_screening():
    # beads larger than any aperture, and the small ones too: meaningless with holes, fine without
    cfg = C.from_flat({"surface": "flat", "d_small_m": 0.004, "d_large_m": 0.006})
    assert cfg.screen.surface == "flat"
    with pytest.raises(C.ConfigError, match="feed.d_small_m"):
        C.from_flat({"surface": "boxes", "d_small_m": 0.004, "d_large_m": 0.006})


def test_flat_with_the_grid_layout_is_a_one_line_error():
    with pytest.raises(C.ConfigError) as e:
        C.from_flat({"surface": "flat", "box_layout": "grid"})
    msg = str(e.value)
    assert "screen.box_layout" in msg and "flat" in msg and "\n" not in msg


@pytest.mark.parametrize("L, W, cx, cy", [(0.09, 0.0225, math.inf, math.inf), (0.09, 0.0225, 0.036, 0.009),
                                          (0.45, 0.308, 0.1, 0.1)])
def test_flat_deck_covers_the_plate_once(L, W, cx, cy):
    r = geo.flat_deck_rects(L, W, cx, cy)
    assert np.all(r[:, 2] - r[:, 0] <= cx * (1 + 1e-12)) and np.all(r[:, 3] - r[:, 1] <= cy * (1 + 1e-12))
    assert abs(np.sum((r[:, 2] - r[:, 0]) * (r[:, 3] - r[:, 1])) - L * W) < 1e-12 * L * W
    assert r[:, 0].min() == 0.0 and r[:, 1].min() == 0.0
    assert abs(r[:, 2].max() - L) < 1e-12 and abs(r[:, 3].max() - W) < 1e-12


def test_the_study_strip_deck_on_each_engine():
    from screenlib.liggghts import mesh
    cfg = C.load(STUDY, {"surface": "flat"})
    lay = scene_spec.layout(cfg)
    c, h, n_plate = scene_spec.screen_boxes(cfg, lay)
    # YADE: box tops at the deck plane, each below 0.4 of the periodic cell, together the cell
    assert np.allclose(c[:n_plate, 2] + h[:n_plate, 2], lay.oz)
    assert np.all(2 * h[:n_plate, 0] <= 0.4 * lay.cell[0] + 1e-12)
    assert abs(np.sum(4 * h[:n_plate, 0] * h[:n_plate, 1]) - lay.plate_length * lay.plate_width) < 1e-12
    # LIGGGHTS: two triangles, the same plane and area
    tris = mesh.plate_triangles(cfg, lay)
    assert len(tris) == 2 and np.allclose(tris[:, :, 2], lay.oz)
    assert abs(geo.triangle_areas(tris).sum() - lay.plate_length * lay.plate_width) < 1e-12


def _flat_deck_bench():
    return load_benchmark("flat_deck")


def _have_liggghts():
    return any(os.path.exists(os.path.join(d, "libliggghts.so.3"))
               for d in ("/usr/lib/x86_64-linux-gnu", "/usr/lib", "/usr/local/lib"))


@pytest.mark.yade
@pytest.mark.liggghts
@pytest.mark.parametrize("engine", ["yade", "liggghts"])
@pytest.mark.parametrize("angle, regime", [(65.0, "slide"), (20.0, "roll")])
def test_a_bead_on_the_flat_incline_accelerates_as_coulomb_and_rolling_say(engine, angle, regime, tmp_path):
    """Sliding (65 deg > atan(3.5 mu_ps)): g (sin a - mu cos a); rolling without slip (20 deg):
    (5/7) g (sin a - mu_r cos a).  A wrong friction limit, a stuck tangential spring or a deck
    the bead falls through fails it."""
    if engine == "liggghts" and not _have_liggghts():
        pytest.skip("libliggghts3 is not installed")
    fd = _flat_deck_bench()
    out = tmp_path / engine
    p = subprocess.run(fd.run_cmd(engine, str(out), fd.incline_sets(angle)), cwd=ROOT, capture_output=True,
                       text=True, timeout=300, env=dict(os.environ, PYTHONPATH=ROOT))
    assert p.returncode == 0, p.stderr[-2000:]
    acc, se, cfg = fd.bead_acceleration(str(out / "run.h5"))
    exp = fd.expected_acceleration(cfg, angle, regime)
    assert abs(acc - exp) < 0.025 * exp + 3 * se, (acc, se, exp)
