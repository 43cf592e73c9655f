"""A CG view goes straight into the rheology, the scaling laws and the partition fit (one
vocabulary, postproc.profiles), and the Python quick start of docs/rheology.md runs.

Synthetic bed of known physics: a periodic square array of static vertical chains of touching
spheres (test_cg_synth.column: every contact carries the weight above it), alternating small
(r = 1 mm) and large (r = 1.5 mm) chains, sheared u_x = GAMMA z.  In the bulk of the small
chains' height the pressure is the weight of the beads above per area, the shear rate GAMMA,
the local volume-weighted mean diameter sum phi_s d_s / sum phi_s with phi_s ~ r_s^2 (a chain
of touching spheres has solid volume (4/3 pi r^3) / (2 r) per height), and I follows."""
import math
import os
import re
import subprocess
import sys

import numpy as np
import pytest

from postproc import profiles, rheology, scaling
from postproc.cg import CGConfig, DepthProfile
from test_cg_synth import column

RHO, G_ACC, GAMMA = 2500.0, 9.81, 5.0
S = 4e-3                       # chain spacing [m]; the cell holds 4 x 4 chains
N_SMALL, N_LARGE = 16, 10      # beads per chain: small chains 32 mm, large 30 mm tall
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def chains():
    ps, cs = [], []
    id0 = 0
    for i in range(4):
        for j in range(4):
            big = (i + j) % 2
            r, n = (1.5e-3, N_LARGE) if big else (1e-3, N_SMALL)
            p, c = column(n=n, r=r, density=RHO, g=G_ACC, x=(i + 0.5) * S, y=(j + 0.5) * S, id0=id0)
            p["species"][:] = big
            p["vel"][:, 0] = GAMMA * p["pos"][:, 2]
            c["id2"] = np.where(c["id2"] < 0, -1, c["id2"])
            ps.append(p); cs.append(c)
            id0 += n
    parts = {k: np.concatenate([p[k] for p in ps]) for k in ps[0]}
    cont = {k: np.concatenate([c[k] for c in cs]) for k in cs[0]}
    return parts, cont, np.array([4 * S, 4 * S, 0.0])


@pytest.fixture(scope="module")
def view():
    z = np.arange(0.0, 0.036, 0.25e-3)
    return DepthProfile(z, config=CGConfig(width=3e-3, cutoff=3.0)).compute_series([chains(), chains()])


def test_a_view_goes_straight_into_the_rheology(view):
    r = rheology.rheology_from_profile(view, min_phi=0.05)
    bulk = (r.z > 10e-3) & (r.z < 20e-3)
    m1, m2 = RHO * 4 / 3 * math.pi * 1e-3 ** 3, RHO * 4 / 3 * math.pi * 1.5e-3 ** 3
    # weight above z per area: 8 small and 8 large chains of 2r-spaced beads
    above = lambda n, r, z: np.clip(n - z / (2 * r), 0, None)            # noqa: E731
    P = G_ACC * 8 * (m1 * above(N_SMALL, 1e-3, r.z) + m2 * above(N_LARGE, 1.5e-3, r.z)) / (4 * S) ** 2
    np.testing.assert_allclose(r.pressure[bulk], P[bulk], rtol=0.03)
    # u = <m v> / <m>: the two chains' layerings ripple the local gradient by up to 10 %
    assert np.mean(r.shear_rate[bulk]) == pytest.approx(GAMMA, rel=0.02)
    assert np.all(np.abs(r.shear_rate[bulk] / GAMMA - 1) < 0.12)
    phi1, phi2 = (4 / 3 * math.pi * rr ** 3 / (2 * rr) / S ** 2 / 2 for rr in (1e-3, 1.5e-3))
    np.testing.assert_allclose(r.volume_fraction[bulk], phi1 + phi2, rtol=0.02)
    d = (phi1 * 2e-3 + phi2 * 3e-3) / (phi1 + phi2)
    np.testing.assert_allclose(r.diameter[bulk], d, rtol=1e-3)          # from the partial fields
    assert r.particle_density == pytest.approx(RHO, rel=1e-9)
    np.testing.assert_allclose(r.inertial_number[bulk], r.shear_rate[bulk] * d / np.sqrt(P[bulk] / RHO), rtol=0.03)
    # the whole profile, above the bed included: no solid there, so no I (not an error)
    full = rheology.rheology_from_profile(view)
    assert np.all(np.isnan(full.inertial_number[view.fields.volume_fraction == 0]))
    np.testing.assert_allclose(full.inertial_number[np.isin(view.z, r.z)][bulk], r.inertial_number[bulk],
                               rtol=1e-12)


def test_a_view_goes_straight_into_the_scaling_laws(view):
    s = scaling.scaling_from_profile(view)
    d = profiles.bed_mean_diameter(view)
    assert 2e-3 < d < 3e-3 and s.d == d
    assert s.h == pytest.approx(0.031, abs=2e-3)            # the bed's top (threshold at half the bulk phi)
    assert s.mean_velocity == pytest.approx(GAMMA * s.h / 2, rel=0.05)


def test_a_missing_field_is_one_line_naming_it():
    z = np.linspace(0, 0.01, 10)
    prof = {"z": z, "phi": np.full(10, 0.5), "u": np.zeros((10, 3)), "stress": np.zeros((10, 3, 3))}
    with pytest.raises(ValueError, match=r"^profile has no 'diameter' field \(nor 'd'\)"):
        rheology.rheology_from_profile(prof)
    del prof["u"]
    with pytest.raises(ValueError, match=r"^profile has no 'velocity' field \(nor 'u'\)"):
        rheology.rheology_from_profile(prof, diameter=3e-3)
    prof["velocity"] = np.zeros((10, 3))                   # the CG name works as well as the short one
    prof["stress"] = np.tile(np.diag([1.0, 1.0, 100.0]), (10, 1, 1))
    r = rheology.rheology_from_profile(prof, diameter=3e-3, particle_density=RHO)
    assert np.all(r.effective_friction == 0)


def _quick_start():
    """The Python block under "Python quick start" in docs/rheology.md."""
    text = open(os.path.join(ROOT, "docs", "rheology.md")).read()
    sec = text.split("## Python quick start", 1)[1]
    return re.search(r"```python\n(.*?)```", sec, re.S).group(1)


def test_the_quick_start_is_short():
    code = [ln for ln in _quick_start().splitlines() if ln.strip() and not ln.startswith(("import", "from"))]
    assert len(code) <= 6, code


@pytest.mark.yade
def test_the_quick_start_on_a_real_strip(tmp_path):
    """docs/rheology.md's quick start on a real YADE run (examples/small_strip.toml, 0.3 s):
    it runs, and its numbers are the physics of that loose bed (I > 0, mu below 1, d between
    the two sizes), each fitted parameter with its value and interval or a status."""
    from test_yade_scene import run_screen
    r = run_screen(os.path.join(ROOT, "examples", "small_strip.toml"), tmp_path, "threads=1", timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    code = _quick_start().replace("runs/small/small_strip.h5", str(tmp_path / "small_strip.h5"))
    p = subprocess.run([sys.executable, "-c", code + "\nprint('I', I[ok].min(), I[ok].max(), 'mu', "
                        "r.effective_friction[ok].max(), 'd', r.diameter.min(), r.diameter.max())"],
                       capture_output=True, text=True, timeout=300, cwd=ROOT,
                       env=dict(os.environ, PYTHONPATH=ROOT))
    assert p.returncode == 0, p.stderr[-2000:]
    lines = p.stdout.splitlines()
    assert lines[0].startswith("mu(I) {'mu_s': ") and lines[1].startswith("phi(I) {'phi_max': ")
    for ln in lines[:2]:                       # every parameter: "v [lo, hi]", "at a bound (...)" or "not identifiable"
        for v in re.findall(r": '([^']*)'", ln):
            assert re.match(r"^(-?[\d.e+-]+ \[.*\]|at a bound \(.*\)|not identifiable)$", v), v
    nums = lines[2].split()
    I_lo, I_hi, mu_hi, d_lo, d_hi = (float(nums[k]) for k in (1, 2, 4, 6, 7))
    assert 0 < I_lo <= I_hi < 5 and 0 < mu_hi < 1.5 and 3e-3 - 1e-9 <= d_lo <= d_hi <= 5e-3 + 1e-9
