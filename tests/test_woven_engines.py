"""The woven wire-mesh deck (screen.surface = "woven") on the real engines: a 5 mm bead's impact on
a wire's crest (restitution and contact count) and its seat in an aperture, and a small strip run
that passes fines and writes a valid file, on YADE and on LIGGGHTS (small scenes: seconds to a
minute each); and the round wires (screen.weave_wires = "cylinders", YADE only, a non-periodic
deck): one contact and the pair's restitution, the seat on four wires, the hand-over clean-up,
why a periodic cell is refused, and a small deck run."""
import json
import os
import subprocess
import sys

import h5py
import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SMALL = os.path.join(ROOT, "examples", "small_strip.toml")
HAVE_LIGGGHTS = any(os.path.exists(os.path.join(d, "libliggghts.so.3"))
                    for d in ("/usr/lib/x86_64-linux-gnu", "/usr/lib/aarch64-linux-gnu", "/usr/lib"))
# the strip: 27 mm of the small strip, 27 mm wide (3 weave periods: 7008 triangles), an initial bed
# of 40 beads falling onto the vibrating weave (the frame method: 3.4-3.8x cheaper than moving the
# triangles, docs/scene.md), 0.09 s (the first fines pass after ~0.06 s)
STRIP_SETS = ("surface=woven", "strip_length_m=0.027", "initial_particles=40", "rate_per_s=0",
              "duration_s=0.09", "every_s=0.03", "checkpoint_every_frames=0", "method=frame")


def _validate(h5):
    p = subprocess.run([sys.executable, "-m", "screenflow.cli", "validate", str(h5)], capture_output=True,
                       text=True, timeout=120, cwd=ROOT)
    assert p.returncode == 0 and ": ok" in p.stdout, p.stdout + p.stderr


def _passed_fines_only(h5):
    with h5py.File(h5, "r") as f:
        kind, sp = f["passage"]["kind"][...], f["passage"]["species"][...]
        last = f["frames"][sorted(f["frames"])[-1]]
        o = f.attrs["screen_origin"]
        length = json.loads(f.attrs["config"])["scene"]["strip_length_m"]
        pos = last["particles"]["pos"][...] - o
        r = last["particles"]["radius"][...]
        big = (last["particles"]["species"][...] == 1) & (pos[:, 0] > r) & (pos[:, 0] < length - r)
    assert np.sum(kind == 0) > 0 and np.all(sp[kind == 0] == 0)      # fines through, no large bead
    # every large bead over the deck has its centre above the top of the weave (a seated one:
    # 1.10 mm above it)
    assert big.sum() > 0 and np.all(pos[big, 2] > 0)


def _check_impacts_and_seat(w):
    for k in ("crest", "crest_1m_s"):
        # the known artefact of the triangulated wires (docs/scene.md, "The woven deck"): a bead
        # on a wire touches several triangles at once, each with its own contact, and rebounds
        # below the pair's restitution (Table 3.1: 0.2); this test fails when that is fixed
        assert w[k]["contacts"] >= 2 and w[k]["e"] < 0.9 * 0.2, (k, w[k])
    seat = w["seat"]
    assert seat["speed"] < 1e-3
    # at rest where the geometry says (the static overlap is ~1 um), 0.7 mm deeper than in a plate
    assert seat["z"] == pytest.approx(seat["mesh_seat"], abs=1e-5)
    assert abs(seat["mesh_seat"] - seat["round_wire_seat"]) < 2e-5
    assert seat["plate_seat"] - seat["z"] > 0.6e-3


@pytest.mark.yade
def test_woven_deck_on_yade(yade_driver, run_screen, tmp_path):
    res = yade_driver("restitution.py", "0.5", "woven", timeout=600)
    _check_impacts_and_seat(res["woven"])
    p = run_screen(SMALL, tmp_path, *STRIP_SETS, timeout=900)
    assert p.returncode == 0, p.stderr[-2000:]
    h5 = tmp_path / "small_strip.h5"
    _validate(h5)
    _passed_fines_only(h5)


@pytest.mark.liggghts
@pytest.mark.skipif(not HAVE_LIGGGHTS, reason="LIGGGHTS (libliggghts3) is not installed")
def test_woven_deck_on_liggghts(tmp_path):
    from screenlib import result
    from screenflow.launcher import SYSTEM_PYTHON, clean_env
    p = subprocess.run([SYSTEM_PYTHON, "-s", "-m", "screenlib.liggghts.probes", "--only", "woven"],
                       env=clean_env(1), capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert p.returncode == 0, p.stderr[-2000:]
    _check_impacts_and_seat(result.parse(p.stdout)["woven"])
    run = subprocess.run([sys.executable, "-m", "screenflow.cli", "run", SMALL, "--out", str(tmp_path),
                          "--set", "engine=liggghts", *sum((["--set", s] for s in STRIP_SETS), [])],
                         capture_output=True, text=True, timeout=900, cwd=ROOT)
    assert run.returncode == 0, run.stderr[-2000:]
    h5 = tmp_path / "small_strip.h5"
    _validate(h5)
    _passed_fines_only(h5)


# the round-wire deck needs a non-periodic scene: a 27 x 27 mm "full" deck (side and back walls)
ROUND_SETS = ("kind=full", "length_m=0.027", "width_m=0.027", "surface=woven", "weave_wires=cylinders",
              "initial_particles=40", "rate_per_s=0", "duration_s=0.09", "every_s=0.03",
              "checkpoint_every_frames=0", "method=frame")


@pytest.mark.yade
def test_round_wires_on_yade(yade_driver, run_screen, tmp_path):
    res = yade_driver("restitution.py", "0.5", "woven", "weave_wires=cylinders", "surface=woven",
                      "method=frame", "kind=full", timeout=300)
    w = res["woven"]
    for k in ("crest", "crest_1m_s", "side", "side_1m_s"):
        # one sphere-cylinder contact, the pair's restitution (Table 3.1: 0.2; 0.194 on the plate
        # at this dt), against 0.05-0.12 on 2-10 triangles of the facet tubes
        assert w[k]["contacts"] == 1 and abs(w[k]["e"] - 0.2) < 0.012, (k, w[k])
        # YADE's Hertz radius: R1 R2 / (R1 + R2) of bead and wire (Ip2_FrictMat_FrictMat_MindlinPhys)
        assert w[k]["kn_radius_m"] == pytest.approx(2.5e-3 * 0.5e-3 / 3.0e-3, rel=1e-9)
    seat = w["seat"]
    assert seat["contacts"] == 4 and seat["speed"] < 1e-3
    assert seat["z"] == pytest.approx(seat["round_wire_seat"], abs=1e-5)      # 1.095 mm
    r = yade_driver("round_wires.py", timeout=300)
    # a bead sliding along two wires keeps 2 contacts (+ at most the hand-overs since the last
    # clean-up); without the clean-up the stale ones pile up
    assert r["slide_clean"]["contacts_max"] <= 4 and r["slide_raw"]["contacts_max"] >= 6
    assert r["slide_clean"]["x_travel_m"] > 3e-3
    # through a periodic image a spinning bead's rebound is wrong (hence the refusal of strips)
    assert abs(r["image_direct"]["e"] - 0.2) < 0.012 and r["image_1_cell"]["e"] > 0.4
    p = run_screen(SMALL, tmp_path, *ROUND_SETS, timeout=600)
    assert p.returncode == 0, p.stderr[-2000:]
    h5 = tmp_path / "small_strip.h5"
    _validate(h5)
    with h5py.File(h5, "r") as f:
        kind, sp = f["passage"]["kind"][...], f["passage"]["species"][...]
        last = f["frames"][sorted(f["frames"])[-1]]
        n_particles = len(last["particles"]["id"][...])
        radius = last["particles"]["radius"][...]
        c = last["contacts"]
        deck = c["id2"][...] == -1                  # schema.WALL_ID: a contact with the screen
    assert np.sum(kind == 0) > 0 and np.all(sp[kind == 0] == 0)      # fines through, no large bead
    # the wires are the deck, not particles: only the beads are exported
    assert n_particles > 0 and np.all(np.isin(radius, (1.5e-3, 2.5e-3)))
    assert deck.sum() > 0
