"""The real client: every output kind (.vti, .vtr, .vtp, .pvd, .xdmf, .csv) opened by ParaView's
own readers under pvbatch (tests/paraview_check.py), array names, component names and ranges
checked, a Calculator on component names, one frame rendered.  Skipped (reason shown) where
ParaView is absent: `apt-get install paraview python3-paraview xvfb xauth`, or
./setup.sh (unless SCREENFLOW_PARAVIEW=0)."""
import json
import os
import shutil
import subprocess

import numpy as np
import pytest

from postproc import vtkio
from postproc.testing import GAMMA, R
from postproc.testing import SCREEN_LIFT as DISP      # the screen's displacement (conftest.small_strip_run)

PVBATCH = shutil.which("pvbatch")
XVFB = shutil.which("xvfb-run")
pytestmark = [pytest.mark.timeout(900), pytest.mark.skipif(
    PVBATCH is None or (XVFB is None and not os.environ.get("DISPLAY")),
    reason="ParaView's pvbatch (and xvfb-run, without a display) not installed: "
           "apt-get install paraview python3-paraview xvfb xauth, or ./setup.sh without SCREENFLOW_PARAVIEW=0")]


@pytest.fixture(scope="module")
def report(tmp_path_factory, small_strip_run, screenflow):
    d = tmp_path_factory.mktemp("pv")
    p, _ = small_strip_run(d / "run.h5", n_frames=2)
    for args in (("post", "particles", p, "--out", d / "p"),
                 ("post", "plane", p, "--out", d / "pl", "--t0", "0", "--width", "2e-3"),
                 ("post", "profile", p, "--out", d / "cg", "--t0", "0", "--width", "2e-3")):
        r = screenflow(*args)
        assert r.returncode == 0, r.stderr
    T = np.zeros((3, 1, 2, 3, 3))
    T[..., 0, 2] = 7.0                                    # sigma_xz only
    vtkio.write_grid(d / "r.vtr", [0.0, 1e-3, 3e-3], [0.0], [0.0, 1e-3], {"stress": T})
    spec = {"time": 0.2, "png": str(d / "frame.png"), "files": {
        "particles_pvd": str(d / "p" / "particles.pvd"), "plane_pvd": str(d / "pl" / "plane.pvd"),
        "profile_vti": str(d / "cg" / "profile.vti"), "vtr": str(d / "r.vtr"),
        "vtp": str(d / "p" / "particles_000001.vtp"), "xdmf": str(d / "run.xdmf"),
        "csv": str(d / "cg" / "profile.csv")}}
    (d / "spec.json").write_text(json.dumps(spec))
    cmd = [PVBATCH, os.path.join(os.path.dirname(__file__), "paraview_check.py"), str(d / "spec.json"),
           str(d / "out.json")]
    # ParaView's own Python with a plain environment (nothing of the venv or of pytest)
    env = {k: os.environ[k] for k in ("PATH", "HOME", "LANG", "TMPDIR", "DISPLAY", "XAUTHORITY")
           if k in os.environ}
    r = None
    for attempt in range(6):
        full = cmd
        if XVFB and not os.environ.get("DISPLAY"):
            # a display number of our own (two `xvfb-run -a` at once can both pick :99)
            n = 100 + (os.getpid() * 7 + attempt * 131) % 30000
            full = [XVFB, "-a", "-n", str(n), "-s", "-screen 0 1280x1024x24"] + cmd
        try:
            r = subprocess.run(full, capture_output=True, text=True, timeout=150, env=env)
        except subprocess.TimeoutExpired:
            continue
        # on this machine about 1 start in 6 of pvbatch under Xvfb aborts at once with "bad X
        # server connection" (a trivial sphere script too): start again
        if r.returncode == 0 or "X server connection" not in r.stderr:
            break
    assert r is not None, "pvbatch did not finish in 150 s, 6 times"
    assert r.returncode == 0 and (d / "out.json").exists(), (r.stdout[-2000:], r.stderr[:3000])
    rep = json.loads((d / "out.json").read_text())
    rep["stderr"] = r.stderr
    return rep


def _only(entry):
    (b,) = entry["blocks"].values()
    return b


def test_every_kind_opens_with_times(report):
    f = report["files"]
    assert set(f) == {"particles_pvd", "plane_pvd", "profile_vti", "vtr", "vtp", "xdmf", "csv"}
    for k in ("particles_pvd", "plane_pvd", "xdmf"):
        assert np.allclose(f[k]["times"], [0.1, 0.2]), k
    assert np.allclose(f["vtp"]["times"], [0.2])          # TimeValue in the file's field data


def test_plane_components_as_paraview_names_them(report):
    b = _only(report["files"]["plane_pvd"])
    arr = b["arrays"]
    assert arr["velocity_gradient"]["components"] == list(vtkio.GRADIENT_COMPONENTS)
    assert arr["stress"]["components"] == list(vtkio.TENSOR_COMPONENTS)
    assert arr["density_gradient"]["components"] == ["d_dx", "d_dy", "d_dz"]
    assert {"velocity_small", "velocity_large", "shear_rate"} <= set(arr)
    k = vtkio.GRADIENT_COMPONENTS.index("dux_dz")
    lo, hi = arr["velocity_gradient"]["range"][k]
    assert 0.9 * GAMMA < hi < 1.1 * GAMMA                 # the shear rate of the sheared bed
    # the width average over the bed's own extent loses the kernel tails at its sides (~2 w / 16 mm)
    assert 0.85 * np.pi / 6 < arr["volume_fraction"]["range"][0][1] <= np.pi / 6 * 1.001
    # ParaView's Calculator reads the component by its name and finds it equal to shear_rate
    assert report["calculator"]["range"] == [0.0, 0.0]
    assert report["calculator_mag"]["range"] is not None  # mag(velocity_small) parses
    assert "naming conflict" not in report["stderr"].lower()
    units = dict(zip(b["field"]["array_name"], b["field"]["array_unit"]))
    assert units["shear_rate"] == "1/s" and units["stress"] == "Pa" and "?" not in units.values()


def test_particles_and_screen_line_up_in_paraview(report):
    blocks = list(report["files"]["particles_pvd"]["blocks"].values())
    parts = [b for b in blocks if "radius" in b["arrays"]]
    screen = [b for b in blocks if "part" in b["arrays"]]
    assert len(parts) == 1 and len(screen) == 1
    P, S = parts[0], screen[0]
    assert P["arrays"]["radius"]["range"][0] == pytest.approx([R, R])
    # the bed on the deck: plate boxes one bar (1 mm) thick below their top face at z = DISP_z
    assert P["bounds"][4] - R == pytest.approx(DISP[2], abs=1e-12)
    assert S["bounds"][4] == pytest.approx(DISP[2] - 1e-3, abs=1e-12)
    plane = _only(report["files"]["plane_pvd"])
    assert plane["bounds"][4] == pytest.approx(0.0) and plane["bounds"][5] > P["bounds"][5]
    assert P["arrays"]["velocity"]["components"] == ["X", "Y", "Z"]


def test_xdmf_particles_and_contacts(report):
    blocks = report["files"]["xdmf"]["blocks"].values()
    P = [b for b in blocks if "radius" in b["arrays"]][0]
    C = [b for b in blocks if "force" in b["arrays"]][0]
    assert P["points"] == 20 * 8 * 10 and set(P["arrays"]) >= {"velocity", "radius", "species", "id"}
    assert C["points"] == 4 and C["arrays"]["force"]["range"][2] == pytest.approx([2e-3, 2e-3])


def test_vtr_tensor_and_csv(report):
    b = _only(report["files"]["vtr"])
    assert b["class"] == "vtkRectilinearGrid"
    st = b["arrays"]["stress"]
    assert st["components"][2] == "XZ" and st["range"][2] == [7.0, 7.0] and st["range"][6] == [0.0, 0.0]
    c = report["files"]["csv"]
    assert c["columns"][0] == "z" and "velocity_small_x" in c["columns"] and "stress_xz" in c["columns"]
    assert c["rows"] > 10 and c["z_range"][0] == 0.0


def test_a_frame_is_rendered(report):
    png = report["png"]
    assert os.path.getsize(png) > 5000
