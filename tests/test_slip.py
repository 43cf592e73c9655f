"""postproc.slip: the slip at the deck (issue 19, item 3).  Synthetic runs (postproc.testing.
make_run, stored with a non-zero screen origin and a screen displacement) whose answers follow
from stated physics, two hypothesis properties, and one small real run through the command."""
import json
import math
import os

import numpy as np
import pytest

from postproc import io, slip, testing
from postproc.testing import make_run

PITCH, APERTURE, BAR = 4.5e-3, 3.5e-3, 1.0e-3     # the default plate (screenlib.config.ScreenConfig)
LIFT = (2e-4, 0.0, 4e-4)                           # the screen's displacement in every frame [m]


def _whole(path, **kw):
    with io.open_run(path) as run:
        return slip.Slip(n_x_windows=1, **kw).compute(run).result


def _sp(res, name, w=0):
    return res.windows[w]["species"][name]


# ---------------------------------------------------------------- slip
def test_a_bed_moving_rigidly_with_the_deck_has_no_slip(tmp_path):
    """Every bead and the deck move at 0.03 m/s along x (a plug riding on the deck): the basal
    and surface velocities relative to the deck are 0, where the lab velocities are 0.03."""
    V = 0.03
    p = make_run(tmp_path / "rigid.h5", "full", bed=(30, 20, 4), u0=V, shear=0.0, slow_wall=None,
                 screen_velocity=(V, 0.0, 0.0), displacement=LIFT)
    r = _whole(p)
    d = _sp(r, "small")
    assert d["basal_n_total"] > 0
    assert abs(d["u_base"]["mean"]) < 1e-12
    assert abs(r.windows[0]["surface"]["u_surface"]["mean"]) < 1e-12
    # the same bed over a still deck slides at V: the deck's velocity is what was subtracted
    p2 = make_run(tmp_path / "still.h5", "full", bed=(30, 20, 4), u0=V, shear=0.0, slow_wall=None,
                  displacement=LIFT)
    assert _sp(_whole(p2), "small")["u_base"]["mean"] == pytest.approx(V, rel=1e-9)


def test_the_basal_layer_is_the_bottom_layer_and_the_slip_ratio_follows_the_shear(tmp_path):
    """A simple-cubic bed (spacing 2 mm, r = 1 mm) whose bottom beads' lowest points are 0.3 mm
    above the deck: only the bottom layer is within one small diameter (2 mm; the next layer's
    lowest point is at 2.3 mm), 1 / a^2 beads per deck area.  u_x = u0 + shear z, so u_base =
    u0 + shear z_1 and the surface layer (tops within one large diameter, 3.2 mm, of the top)
    is the top two layers."""
    a, r, u0, g, nz = 2e-3, 1e-3, 0.01, 5.0, 6
    p = make_run(tmp_path / "shear.h5", "full", bed=(30, 20, nz), u0=u0, shear=g, slow_wall=None,
                 size_ratio=1.6, split="none", bed_offset=(0.0, 0.0, 0.3e-3), displacement=LIFT)
    res = _whole(p)
    d = _sp(res, "small")
    n_frames = len(res.times)
    assert d["basal_n_total"] == 30 * 20 * n_frames
    assert d["basal_per_area"]["mean"] == pytest.approx(1 / a ** 2, rel=1e-9)
    z1 = 0.3e-3 + r
    zs = [z1 + k * a for k in range(nz)]
    u_surface = u0 + g * 0.5 * (zs[-1] + zs[-2])
    assert d["u_base"]["mean"] == pytest.approx(u0 + g * z1, rel=1e-9)
    assert res.windows[0]["surface"]["u_surface"]["mean"] == pytest.approx(u_surface, rel=1e-9)
    assert d["slip_ratio"]["value"] == pytest.approx((u0 + g * z1) / u_surface, rel=1e-9)


def test_beads_far_above_the_deck_are_not_basal(tmp_path):
    """The same bed lifted 10 mm off the deck (beads in flight): no basal bead, no seat."""
    p = make_run(tmp_path / "high.h5", "full", bed=(30, 20, 3), slow_wall=None, split="none",
                 bed_offset=(0.0, 0.0, 0.01), displacement=LIFT)
    d = _sp(_whole(p), "small")
    assert d["basal_n_total"] == 0 and d["seated_n_total"] == 0
    assert d["u_base"]["mean"] is None


# ---------------------------------------------------------------- seats
def _seat_run(path, r=2.5e-3, lift=0.0, n=(12, 4), u=0.0, deck_u=0.0, n_frames=4):
    """One layer of beads of radius r on a lattice of the plate's pitch, one over the centre of
    every hole of the open strip (holes at x = 4.5 (k + 1) mm, y = 2.75 + 4.5 k mm on this
    layout: geometry.hole_layout), the centres `lift` above the seat height of a 5 mm bead."""
    nx, ny = n
    z_seat = math.sqrt(2.5e-3 ** 2 - (APERTURE / 2) ** 2)
    species = [{"name": "bead", "radius": r, "density": 2500.0}]
    return make_run(path, "strip", bed=(nx, ny, 1), a=PITCH, r=r, species=species, split="none",
                    periodic=(False, True), bed_offset=(PITCH / 2, 0.5e-3, z_seat + lift - PITCH / 2),
                    displacement=LIFT, u0=u, shear=0.0, screen_velocity=(deck_u, 0.0, 0.0),
                    passage=[], fed=None, n_frames=n_frames)


def test_beads_at_the_seat_height_in_holes_are_seated(tmp_path):
    """5 mm beads centred over the holes at sqrt(r^2 - (a/2)^2) = 1.785 mm above the deck top
    (after the screen's 0.4 mm lift is taken off): every hole under the bed holds one, they
    move with the deck (deck and beads at 0.02 m/s), and each stays seated the whole window."""
    p = _seat_run(tmp_path / "seated.h5", u=0.02, deck_u=0.02)
    with io.open_run(p) as run:
        L, W, px, py = run.plate
        assert (px, py) == (False, True) and W == pytest.approx(4 * PITCH)
    res = _whole(p)
    w = res.windows[0]
    d = w["species"]["bead"]
    holes = 11 * 4                                   # (L - bar) // pitch holes along x, 4 across
    assert w["holes"] == holes
    assert d["seated_fraction"]["mean"] == pytest.approx(1.0)
    assert d["seated_n_total"] == holes * len(res.times)
    assert abs(d["u_seated"]["mean"]) < 1e-12
    assert d["seat_height"] == pytest.approx(1.7854e-3, abs=1e-7)
    assert d["over_hole"]["beads"] == holes * len(res.times)
    assert d["over_hole"]["z"] == pytest.approx([d["seat_height"]] * 4, abs=1e-9)
    rz = w["residence"]
    assert rz["episodes"] == holes and rz["ended"] == 0            # seated throughout: censored
    assert rz["longest"] == pytest.approx(res.times[-1] - res.times[0] + res.frame_spacing)


def test_beads_above_the_seat_or_small_enough_to_pass_are_not_seated(tmp_path):
    """Lifted by 0.3 mm (> the 0.1 mm tolerance) they rest on nothing a hole provides; 3 mm beads
    (r < a/2) have no seat: they pass.  Both are still basal."""
    up = _sp(_whole(_seat_run(tmp_path / "up.h5", lift=0.3e-3)), "bead")
    assert up["seated_n_total"] == 0 and up["basal_n_total"] > 0
    fine = _sp(_whole(_seat_run(tmp_path / "fine.h5", r=1.5e-3)), "bead")
    assert fine["seated_n_total"] == 0 and fine["seat_height"] is None


def test_residence_of_episodes():
    """A bead seated in frames 1-2 (seen to start and end) lasts 2 frame spacings; one seated
    from the first frame to the last is censored at both ends; a bead that changes hole starts
    a new episode.  The exponential estimate is the total seated time / episodes that ended."""
    t = np.array([0.0, 0.02, 0.04, 0.06, 0.08])
    e = (np.zeros(0, np.int64), np.zeros(0, np.int64))
    s = [(np.array([5]), np.array([0])), (np.array([5, 7]), np.array([0, 3])),
         (np.array([5, 7]), np.array([0, 3])), (np.array([5, 7]), np.array([0, 4])),
         (np.array([5]), np.array([0]))]
    r = slip.residence(t, s)
    assert r["episodes"] == 3 and r["ended"] == 2 and r["complete"] == 2
    assert r["mean_complete"] == pytest.approx(0.5 * (0.04 + 0.02))
    assert r["mean_exponential"] == pytest.approx((0.10 + 0.04 + 0.02) / 2)
    assert r["longest"] == pytest.approx(0.10)
    assert slip.residence(t, [e] * 5)["episodes"] == 0


def test_a_run_periodic_along_x_is_one_window_and_refuses_positions(tmp_path):
    p = make_run(tmp_path / "periodic.h5", "strip", bed=(20, 14, 3), periodic=(True, True))
    with io.open_run(p) as run:
        res = slip.Slip().compute(run).result
        assert [w["label"] for w in res.windows] == ["whole"]
        assert any("periodic along x" in n for n in res.notes)
        with pytest.raises(ValueError, match="periodic along x"):
            slip.Slip(positions_m=(0.01,)).compute(run)


# ---------------------------------------------------------------- empty windows, roughness
def test_an_empty_window_gives_zero_counts(tmp_path):
    p = make_run(tmp_path / "empty.h5", "full", bed=(30, 20, 3), present=lambda t: 0.0)
    res = _whole(p)
    d = _sp(res, "small")
    assert d["basal_n_total"] == 0 and d["seated_n_total"] == 0
    assert d["basal_per_area"]["mean"] == 0.0 and d["u_base"]["mean"] is None
    assert res.windows[0]["residence"]["episodes"] == 0
    json.dumps(res.to_dict())                        # no nan: JSON nulls


def test_base_roughness_geometry():
    """The plate's seat: sin(theta) = (a/2) / r (contacts at the edge midpoints); the mesh's:
    the contact normal runs through the wire's axis, (p/2) / (r + w/2); a sphere base of equal
    touching spheres in the plane through the centres: sin(theta) = 1/2."""
    rows = {(q["base"], q["d"]): q for q in slip.base_roughness([3e-3, 5e-3], APERTURE, BAR)}
    assert rows[("plate", 5e-3)]["R_seat"] == pytest.approx(0.7)
    assert rows[("woven mesh", 5e-3)]["R_seat"] == pytest.approx(0.75)
    assert rows[("plate", 3e-3)]["passes"] and rows[("plate", 3e-3)]["R_seat"] is None
    assert rows[("plate", 5e-3)]["sink"] == pytest.approx(2.5e-3 - math.sqrt(2.5e-3 ** 2 - 1.75e-3 ** 2))
    assert rows[("woven mesh", 5e-3)]["sink"] > rows[("plate", 5e-3)]["sink"]     # deeper seats
    assert float(slip.roughness_sphere_base(1.0, 1.0, 0.0)) == pytest.approx(0.5)
    # the seated sphere's centre is at distance r from each edge midpoint / r + w/2 from each axis
    h = float(slip.seat_height(2.5e-3, APERTURE))
    assert math.hypot(APERTURE / 2, h) == pytest.approx(2.5e-3)
    hm = float(slip.mesh_seat_height(2.5e-3, APERTURE, BAR))
    assert math.hypot(PITCH / 2, hm + BAR / 2) == pytest.approx(2.5e-3 + BAR / 2)


# ---------------------------------------------------------------- properties
hyp = pytest.importorskip("hypothesis")
from hypothesis import given, settings, strategies as st  # noqa: E402

DECK = slip.Deck.build(0.024, 0.018, APERTURE, BAR)
WINDOWS = [(0.0, 0.012, 0.0, 0.018), (0.012, 0.024, 0.0, 0.018)]


@settings(max_examples=40, deadline=None)
@given(testing.frames(), st.tuples(*[st.floats(-0.01, 0.01)] * 3), st.tuples(*[st.floats(-1.0, 1.0)] * 3))
def test_moving_beads_and_deck_together_changes_nothing(frame, shift, vel):
    """Galilean invariance: the same beads with the deck displaced by D and every velocity and
    the deck's raised by U give the same slip measures (they are relative to the deck)."""
    parts, _, _ = frame
    still = {"displacement": np.zeros(3), "velocity": np.zeros(3)}
    moved = dict(parts, pos=np.asarray(parts["pos"]) + shift, vel=np.asarray(parts["vel"]) + vel)
    a = slip.frame_slip(parts, still, DECK, WINDOWS, 3, 2e-3, 3e-3)
    b = slip.frame_slip(moved, {"displacement": np.array(shift), "velocity": np.array(vel)},
                        DECK, WINDOWS, 3, 2e-3, 3e-3)
    for k in ("basal_n", "seated_n", "surface_n"):
        np.testing.assert_array_equal(a[k], b[k])
    for k in ("basal_u", "surface_u", "seated_u"):
        np.testing.assert_allclose(a[k], b[k], atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 40), st.integers(0, 2 ** 31 - 1))
def test_seated_beads_are_basal_and_sit_on_a_hole(n, seed):
    """Random 3 and 5 mm beads near the holes: every seated bead is a basal bead of its species,
    its centre over a hole and no higher than its seat + tolerance; no 3 mm bead is seated."""
    rng = np.random.default_rng(seed)
    r = rng.choice([1.5e-3, 2.5e-3], n)
    hx, hy = DECK.hx.mean(axis=1), DECK.hy.mean(axis=1)
    pos = np.column_stack([rng.choice(hx, n) + rng.normal(0, 1e-3, n), rng.choice(hy, n) + rng.normal(0, 1e-3, n),
                           rng.uniform(-1e-3, 4e-3, n)])
    parts = dict(id=np.arange(n), species=(r > 2e-3).astype(np.int64), radius=r, pos=pos,
                 vel=rng.normal(0, 0.1, (n, 3)))
    screen = {"displacement": np.zeros(3), "velocity": np.zeros(3)}
    out = slip.frame_slip(parts, screen, DECK, [(0.0, 0.024, 0.0, 0.018)], 2, 3e-3, 5e-3)
    assert np.all(out["seated_n"] <= out["basal_n"])
    assert out["seated_n"][0, 0] == 0
    ids, holes = out["seated"][0]
    assert np.all(holes >= 0)
    z = pos[ids, 2]
    assert np.all(z >= 0) and np.all(z <= slip.seat_height(2.5e-3, APERTURE) + slip.SEAT_TOLERANCE)


# ---------------------------------------------------------------- the command
def test_the_command_reports_and_writes_json(tmp_path, screenflow):
    p = _seat_run(tmp_path / "cmd.h5", u=0.02, deck_u=0.02)
    out = tmp_path / "slip.json"
    r = screenflow("slip", p, "--positions", "0.02,0.04", "--x-length", "0.01", "--json", out, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "centre_x020" in r.stdout and "R_seat 0.70" in r.stdout
    d = json.loads(out.read_text())
    assert [w["label"] for w in d["windows"]] == ["centre_x020", "centre_x040"]
    assert d["windows"][0]["species"]["bead"]["seated_fraction"]["mean"] == pytest.approx(1.0)
    assert len(d["series"]["times"]) == len(d["series"]["windows"]["centre_x020"]["bead"]["u_base"])


@pytest.mark.parametrize("args, says", [
    (["--x-windows", "0"], "--x-windows must be an integer >= 1"),
    (["--seat-tolerance", "-1"], "--seat-tolerance must be a number >= 0"),
    (["--positions", "0.02,abc"], "--positions: 'abc' is not a number"),
    (["--x-windows", "2", "--positions", "0.02"], "two window layouts"),
    (["--positions", "0.5"], "off the deck"),
    (["--t0", "0.35", "--t1", "0.38"], "no frame in"),
])
def test_bad_options_give_one_line(tmp_path, screenflow, args, says):
    p = _seat_run(tmp_path / "bad.h5")
    r = screenflow("slip", p, *args, timeout=120)
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and says in r.stderr, r.stderr
    assert "Traceback" not in r.stderr


def test_a_missing_file_gives_one_line(tmp_path, screenflow):
    r = screenflow("slip", tmp_path / "nope.h5", timeout=120)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "does not exist" in r.stderr


@pytest.mark.yade
def test_a_small_real_run_through_the_command(tmp_path, run_screen, screenflow, project_root):
    """examples/small_strip.toml (0.3 s, YADE): the command runs on a real file; the basal beads
    are there and slide slower than the surface, and the deck's velocity is the file's."""
    cfg = os.path.join(project_root, "examples", "small_strip.toml")
    p = run_screen(cfg, tmp_path, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    h5 = tmp_path / "small_strip.h5"
    out = tmp_path / "slip.json"
    r = screenflow("slip", h5, "--x-windows", "2", "--t0", "0.1", "--json", out, timeout=300)
    assert r.returncode == 0, r.stderr
    d = json.loads(out.read_text())
    with io.open_run(h5) as run:
        idx = run.window(0.1)
        deck_u = [float(run.frame(int(i)).screen["velocity"][0]) for i in idx]
    assert d["series"]["deck_u"] == pytest.approx(deck_u)
    assert any(abs(v) > 1e-4 for v in deck_u)        # a vertical stroke moves the deck along x too
    n = sum(w["species"][s]["basal_n_total"] for w in d["windows"] for s in w["species"])
    assert n > 0
