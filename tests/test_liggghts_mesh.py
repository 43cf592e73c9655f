"""The LIGGGHTS plate meshes (screenlib/liggghts/mesh.py) against the plate they stand for:
the open area of the thesis's plate, no triangle over a hole, every hole's four edges present,
the STL written as read back (pure geometry: no LIGGGHTS needed)."""
import numpy as np
import pytest

from screenlib import config as C
from screenlib import geometry as geo
from screenlib.liggghts import mesh
from screenlib.scene_spec import layout


def _tris(**over):
    cfg = C.from_flat({"engine": "liggghts", **over})
    lay = layout(cfg)
    return cfg, lay, mesh.plate_triangles(cfg, lay) - np.array([lay.ox, 0.0, lay.oz])


def _area(t):
    return 0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1)


@pytest.mark.parametrize("over", [{"surface": "boxes", "box_layout": "pieces"}, {"surface": "facets"},
                                  {"surface": "boxes", "box_layout": "pieces", "kind": "full"}])
def test_coplanar_meshes_cover_the_plate_minus_the_holes(over):
    cfg, lay, t = _tris(**over)
    s = cfg.screen
    holes = geo.hole_rectangles(lay.plate_length, lay.plate_width, s.aperture_m, s.bar_m, lay.periodic_x, lay.periodic_y)
    open_area = len(holes) * s.aperture_m ** 2
    assert np.allclose(t[:, :, 2], 0.0)
    assert _area(t).sum() == pytest.approx(lay.plate_length * lay.plate_width - open_area, rel=1e-9)
    c = t.mean(axis=1)
    inside = ((c[:, None, 0] > holes[None, :, 0]) & (c[:, None, 0] < holes[None, :, 2])
              & (c[:, None, 1] > holes[None, :, 1]) & (c[:, None, 1] < holes[None, :, 3]))
    assert not inside.any()                                  # no triangle over a hole


def test_the_grid_mesh_is_the_grid_plate_and_its_crossings_belong_to_the_rows():
    cfg, lay, t = _tris(surface="boxes", box_layout="grid", kind="full")
    s = cfg.screen
    top, low = t[np.all(t[:, :, 2] == 0, axis=1)], t[np.all(t[:, :, 2] == -s.grid_step_m, axis=1)]
    assert len(top) + len(low) == len(t) and len(low) > 0
    rows, cross = geo.plate_grid_rects(lay.plate_length, lay.plate_width, s.aperture_m, s.bar_m,
                                       max_x=cfg.liggghts.mesh_max_pitches * (s.aperture_m + s.bar_m),
                                       max_y=cfg.liggghts.mesh_max_pitches * (s.aperture_m + s.bar_m))
    holes = geo.hole_rectangles(lay.plate_length, lay.plate_width, s.aperture_m, s.bar_m)
    geo.check_grid(rows, cross, holes, lay.plate_length, lay.plate_width)     # the union is the plate
    assert _area(top).sum() == pytest.approx(np.sum((rows[:, 2] - rows[:, 0]) * (rows[:, 3] - rows[:, 1])))
    assert _area(low).sum() == pytest.approx(np.sum((cross[:, 2] - cross[:, 0]) * (cross[:, 3] - cross[:, 1])))
    # the 450 x 308 mm plate with a bar at every edge: (450 - 1) // 4.5 = 99 by (308 - 1) // 4.5 = 68 holes
    assert len(holes) == 99 * 68


@pytest.mark.parametrize("pitches", [1, 5, 25, 1000])
def test_no_triangle_is_longer_than_the_cap(pitches):
    cfg, lay, t = _tris(surface="boxes", box_layout="grid", kind="full", **{"liggghts.mesh_max_pitches": pitches})
    p = cfg.screen.aperture_m + cfg.screen.bar_m
    ext = t.max(axis=1) - t.min(axis=1)
    assert ext[:, :2].max() <= max(pitches * p, lay.plate_width if pitches >= 1000 else 0) + 1e-12


def test_stl_round_trip(tmp_path):
    _, _, t = _tris(surface="boxes", box_layout="grid")
    n = mesh.write_stl(str(tmp_path / "p.stl"), t)
    v = [list(map(float, ln.split()[1:])) for ln in open(tmp_path / "p.stl") if ln.strip().startswith("vertex")]
    assert n == len(t) and np.allclose(np.array(v).reshape(-1, 3, 3), t, atol=1e-12)
    nrm = [ln for ln in open(tmp_path / "p.stl") if "facet normal" in ln]
    assert all(abs(float(ln.split()[-1]) - 1.0) < 1e-9 for ln in nrm)        # all face up (+z)


def test_beads_liggghts_drops_on_its_own_are_logged_as_discharged():
    """A bead that left LIGGGHTS's box between two ticks (LIGGGHTS drops it as a lost atom) is
    counted as discharged at its last known place, so the mass balance still closes; a bead the
    driver itself moved out (_bury) is not counted twice."""
    from screenlib.liggghts.session import Session
    cfg = C.from_flat({"engine": "liggghts", "kind": "full", "duration_s": 0.1})
    s = Session(cfg, "/nonexistent/run.h5", quiet=True)
    tags = np.array([1, 2, 3, 4])
    rad = np.array([1.5e-3, 2.5e-3, 1.5e-3, 1.5e-3])
    pos = np.array([[0.1, 0.1, 0.002], [0.46, 0.2, 0.003], [0.2, 0.1, 0.0015], [0.3, 0.1, 0.0015]])
    s._prev, s._buried_last = (tags, rad, pos), {4}
    s._lost(np.array([1, 3]))                 # 2 vanished on its own, 4 was buried by the driver
    assert s.state.discharged == [0, 1]
    row = s.passage_buf[-1]
    assert row["id"].tolist() == [2] and row["species"].tolist() == [1]
    assert np.allclose(row["pos"], pos[[1]]) and row["kind"].tolist() == [1]
    # the box leaves room past the discharge cut for 5 m/s over one tick
    lo, hi = s._box()
    assert hi[0] - s.lay.discharge_x >= 5.0 * cfg.guard.check_every_steps * s.dt - 1e-12


def test_the_woven_mesh_is_the_yade_woven_deck_and_faces_outward(tmp_path):
    """screen.surface = "woven": LIGGGHTS's plate mesh is the same weave YADE builds of facets
    (scene_spec.screen_triangles), its apertures the plate's holes, its STL normals outward."""
    from screenlib.scene_spec import screen_triangles
    cfg, lay, t = _tris(surface="woven", strip_length_m=0.045)
    s = cfg.screen
    yade_tris, n_deck = screen_triangles(cfg, lay)
    assert np.allclose(t + np.array([lay.ox, 0.0, lay.oz]), yade_tris[:n_deck])
    holes = geo.hole_rectangles(lay.plate_length, lay.plate_width, s.aperture_m, s.bar_m, lay.periodic_x, lay.periodic_y)
    assert geo.check_weave(t, holes, lay.plate_length, lay.plate_width, s.aperture_m, s.bar_m,
                           lay.periodic_x, lay.periodic_y, samples=8) == pytest.approx((3.5 / 4.5) ** 2)
    n = mesh.write_stl(str(tmp_path / "w.stl"), t)
    rows = [ln.split() for ln in open(tmp_path / "w.stl") if "facet normal" in ln]
    nrm = np.array([[float(v) for v in r[2:5]] for r in rows])
    assert n == len(t) == len(nrm)
    # outward: the normal points away from the nearest wire centre line (at the triangle's
    # centroid's position along that wire; periodic across the strip)
    c = t.mean(axis=1)
    p = s.aperture_m + s.bar_m
    W = lay.plate_width
    best, vec = np.full(len(t), np.inf), np.zeros((len(t), 3))
    for axis, pos, sign, s0 in geo.weave_wires(lay.plate_length, W, s.aperture_m, s.bar_m,
                                               lay.periodic_x, lay.periodic_y):
        lat = 1 if axis == 0 else 0
        z, _ = geo.crimp_centre(c[:, axis], s0, p, s.bar_m, sign)
        d = np.zeros((len(t), 3))
        d[:, lat] = c[:, lat] - pos
        if lat == 1:
            d[:, 1] -= W * np.round(d[:, 1] / W)
        d[:, 2] = c[:, 2] - z
        r = np.linalg.norm(d, axis=1)
        m = r < best
        best[m], vec[m] = r[m], d[m]
    frac = np.mean(np.einsum("ij,ij->i", nrm, vec) > 0)
    assert frac > 0.999
