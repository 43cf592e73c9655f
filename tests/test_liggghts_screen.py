"""LIGGGHTS's own messages reach its screen file even when it aborts (error->one calls
MPI_Abort before stdio flushes a file: screenlib.liggghts.lib.tty_screen), and plate meshes of
long thin triangles are accepted (the curvature rule of screenlib.liggghts.mesh)."""
import os
import shutil
import subprocess
import textwrap

import numpy as np
import pytest

from screenlib.liggghts import mesh

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
HAVE = shutil.which("liggghts") is not None or os.path.exists("/usr/lib/x86_64-linux-gnu/libliggghts.so.3")


def _needle(length, width):
    return np.array([[[0, 0, 0], [length, 0, 0], [length, width, 0]]], float)


def test_min_angle_of_a_right_triangle():
    # a right triangle with legs L and w: its smallest angle is atan(w / L)
    assert mesh.min_angle_deg(_needle(450e-3, 1e-3)) == pytest.approx(np.degrees(np.arctan(1 / 450)), rel=1e-9)
    assert mesh.min_angle_deg(np.zeros((0, 3, 3))) == 180.0


def test_curvature_keyword_only_where_the_default_refuses_the_mesh():
    assert mesh.curvature_keyword(_needle(112.5e-3, 1e-3)) == ""           # 0.51 deg > 0.256 deg
    kw = mesh.curvature_keyword(_needle(450e-3, 1e-3))                     # 0.127 deg
    assert kw.startswith(" curvature ") and float(kw.split()[1]) < mesh.min_angle_deg(_needle(450e-3, 1e-3))
    assert mesh.curvature_keyword(_needle(450e-3, 1e-3), tolerant=True) == " curvature_tolerant yes"


@pytest.mark.skipif(not HAVE, reason="LIGGGHTS (libliggghts3) is not installed: ./setup.sh installs it")
def test_an_aborting_error_reaches_the_screen_file(tmp_path):
    """A needle triangle at LIGGGHTS's default curvature: "Bad mesh" is error->one (MPI_Abort).
    Without the pseudo-terminal the screen file ends before the ERROR lines."""
    stl = tmp_path / "bad.stl"
    mesh.write_stl(str(stl), _needle(0.45, 1e-3) + np.array([0.01, 0.01, 0.01]), "bad")
    screen = tmp_path / "screen.txt"
    script = textwrap.dedent("""
        import sys
        sys.path.insert(0, %r)
        from screenlib.liggghts import lib
        lm = lib.Liggghts(%r)
        lm.commands('''atom_style granular
        atom_modify map array sort 0 0
        boundary f f f
        newton off
        communicate single vel yes
        units si
        region box block 0 0.5 0 0.05 0 0.05 units box
        create_box 1 box
        neighbor 0.001 bin
        fix m1 all property/global youngsModulus peratomtype 5e6
        fix m2 all property/global poissonsRatio peratomtype 0.3
        fix m3 all property/global coefficientRestitution peratomtypepair 1 0.5
        fix m4 all property/global coefficientFriction peratomtypepair 1 0.5
        pair_style gran model hertz tangential history
        pair_coeff * *
        timestep 1e-6
        fix mesh all mesh/surface file %s type 1
        fix wall all wall/gran model hertz tangential history mesh n_meshes 1 meshes mesh
        run 1'''.splitlines())
        print("no abort")
    """) % (ROOT, str(screen), str(stl))
    out = subprocess.run(["/usr/bin/python3", "-s", "-c", script], capture_output=True, text=True,
                         timeout=120, env={"PATH": "/usr/bin:/bin", "HOME": str(tmp_path),
                                           "OMPI_MCA_btl": "self,vader"})
    assert "no abort" not in out.stdout, out.stdout + out.stderr
    # the copier ends when the aborted engine's last handle on the terminal closes
    import time
    for _ in range(100):
        if os.path.exists(str(screen) + ".done"):
            break
        time.sleep(0.05)
    text = screen.read_text(errors="replace")
    assert "Bad mesh" in text, text[-2000:]
