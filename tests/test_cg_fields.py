"""The two fields added as single FIELDS entries (postproc/cg/fields.py), against physics stated
independently of the code: the rotational (spin) kinetic energy density and its temperature,
the contact fabric tensor and the coordination number."""
import math
import os
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(__file__))
from test_cg_synth import column, grid, lattice, random_frame  # noqa: E402

from postproc.cg import CoarseGrainer, DepthProfile, coarse_grain  # noqa: E402

IRR = np.array([math.sqrt(2), math.sqrt(3), math.sqrt(5)]) * 1e-5   # keeps points off the cut-off surface


def _periodic_lattice(n=8, a=2e-3, checker=False):
    """Simple cubic lattice of touching spheres (r = a/2), periodic, with its contacts: each
    sphere touches its 6 neighbours along +-x, +-y, +-z (each contact listed once)."""
    P = lattice(n=(n, n, n), a=a, r=a / 2)
    idx = np.stack(np.meshgrid(*[np.arange(n)] * 3, indexing="ij"), -1).reshape(-1, 3)
    if checker:
        P["species"] = idx.sum(1) % 2
    lin = lambda ijk: (ijk[:, 0] * n + ijk[:, 1]) * n + ijk[:, 2]       # noqa: E731
    id1, id2, b1 = [], [], []
    for k in range(3):
        nb = idx.copy()
        nb[:, k] = (nb[:, k] + 1) % n
        e = np.zeros(3)
        e[k] = a / 2
        id1.append(lin(idx)); id2.append(lin(nb)); b1.append(np.tile(e, (idx.shape[0], 1)))
    b1 = np.concatenate(b1)
    C = dict(id1=np.concatenate(id1), id2=np.concatenate(id2), branch1=b1, branch2=-b1,
             force=-50.0 * b1 / (a / 2))                                # compressive, 50 N
    return P, C, (n * a,) * 3


# -- rotational energy ------------------------------------------------------------------------
def test_spinning_lattice_rotational_energy_and_spin_temperature():
    """Equal solid spheres all spinning at omega: E = n (1/2)(2/5) m r^2 |omega|^2 = rho r^2
    |omega|^2 / 5 at every point (the same energy per unit mass in every particle), so
    T_spin = 2 E / (3 rho) = (2/15) r^2 |omega|^2; with rho = rho_s pi/6 on the touching
    lattice."""
    a, r = 2e-3, 1e-3
    omega = np.array([40.0, -25.0, 90.0])
    P, C, cell = _periodic_lattice(a=a)
    P["angvel"] = np.tile(omega, (P["pos"].shape[0], 1))
    pts = np.random.default_rng(1).uniform(0, cell[0], (60, 3))
    f = coarse_grain(P, C, pts, width=a, cell=cell)
    w2 = omega @ omega
    assert np.allclose(f.rotational_energy, f.density * r ** 2 * w2 / 5, rtol=1e-12, atol=0)
    assert np.allclose(f.rotational_energy, 2500 * np.pi / 6 * r ** 2 * w2 / 5, rtol=5e-3)
    assert np.allclose(f.spin_temperature, 2 / 15 * r ** 2 * w2, rtol=1e-12, atol=0)
    # no spin, no energy; a translation does not enter
    P["angvel"][:] = 0.0
    P["vel"][:] = [1.0, 2.0, 3.0]
    assert np.all(coarse_grain(P, C, pts, width=a, cell=cell).rotational_energy == 0)


@pytest.fixture(scope="module")
def spun():
    """The random bidisperse frame with each constituent spinning at its own omega_s plus a random
    part, on a grid covering every kernel (cut at 6w: the Riemann sum is the integral)."""
    P, C = random_frame(150, seed=4)
    rng = np.random.default_rng(2)
    P["angvel"] = np.where(P["species"][:, None] == 0, [300.0, 0, -100.0], [0, 50.0, 0]) \
        + rng.normal(0, 20.0, (P["pos"].shape[0], 3))
    h = 2.5e-3
    pts, _ = grid((-0.032,) * 3, (0.062,) * 3, h)
    cg = CoarseGrainer(5e-3, 6.0, gradients=False).compute(P, C, pts + IRR)
    return P, C, cg, h ** 3


def test_rotational_energy_integrates_to_the_total_per_constituent(spun):
    """int E dV = sum_i (1/2)(2/5) m_i r_i^2 |omega_i|^2 (the kernel integrates to 1), for the
    mixture and for each constituent's partial field; the partials add up to the mixture."""
    P, C, cg, dV = spun
    e = 0.2 * P["mass"] * P["radius"] ** 2 * (P["angvel"] ** 2).sum(1)
    assert cg.fields.rotational_energy.sum() * dV == pytest.approx(e.sum(), rel=1e-6)
    for s in (0, 1):
        assert cg.partial[s].rotational_energy.sum() * dV == pytest.approx(e[P["species"] == s].sum(), rel=1e-6)
    assert np.allclose(cg.partial[0].rotational_energy + cg.partial[1].rotational_energy,
                       cg.fields.rotational_energy, rtol=1e-12, atol=0)
    # the mixture's spin temperature is the mass-weighted mean of the constituents'
    rho = [cg.partial[s].density for s in (0, 1)]
    ok = cg.fields.density > 1e-6 * cg.fields.density.max()
    mean = sum(rho[s][ok] * np.nan_to_num(cg.partial[s].spin_temperature[ok]) for s in (0, 1)) / cg.fields.density[ok]
    assert np.allclose(cg.fields.spin_temperature[ok], mean, rtol=1e-9)


def test_spin_temperature_equals_temperature_at_equipartition():
    """Free spheres with v' and omega drawn so that each rotational degree of freedom holds the
    energy of a translational one on average, (1/2) I <omega_k^2> = (1/2) m <v_k^2> (equipartition),
    give T_spin = T within the sampling error (on 8000 spheres, a 3 % band)."""
    P = lattice(n=(20, 20, 20), a=2e-3, r=0.8e-3)
    N = P["pos"].shape[0]
    rng = np.random.default_rng(7)
    sv = 0.05                                       # m/s per component
    I = 0.4 * P["mass"] * P["radius"] ** 2
    P["vel"] = rng.normal(0, sv, (N, 3))
    P["angvel"] = rng.normal(0, 1, (N, 3)) * (sv * np.sqrt(P["mass"] / I))[:, None]
    pr = DepthProfile(np.linspace(0.01, 0.03, 5), width=4e-3, kinetic_reference="point").compute((P, None))
    T, Ts = pr.fields.temperature, pr.fields.spin_temperature
    assert np.allclose(Ts, T, rtol=0.03)
    assert np.allclose(T, sv ** 2, rtol=0.05)


# -- fabric and coordination number -----------------------------------------------------------
def test_cubic_lattice_fabric_is_isotropic_with_six_contacts():
    """Simple cubic packing (Satake 1982's fabric F = sum over a particle's contacts of n n):
    the 6 normals +-e_k give F = 2 I per particle, so the volume-weighted CG fabric is
    phi 2 I (phi = pi/6 when touching) and the coordination number 6, at every point, for the
    mixture and for each constituent of a checkerboard (each sphere's 6 neighbours are of the
    other one)."""
    P, C, cell = _periodic_lattice(checker=True)
    pts = np.random.default_rng(3).uniform(0, cell[0], (60, 3))
    cg = CoarseGrainer(2e-3, 3.0).compute(P, C, pts, cell=cell)
    for f in [cg.fields] + cg.partial:
        assert np.allclose(f.fabric, 2 * f.volume_fraction[:, None, None] * np.eye(3), rtol=1e-12, atol=1e-15)
        assert np.allclose(f.coordination_number, 6.0, rtol=1e-12, atol=0)
    assert np.allclose(cg.fields.fabric, np.pi / 3 * np.eye(3), rtol=5e-3, atol=1e-15)
    assert np.allclose(cg.partial[0].fabric + cg.partial[1].fabric, cg.fields.fabric, rtol=1e-12, atol=1e-15)


def test_vertical_chain_fabric_is_zz_with_two_contacts():
    """A static chain on the screen: every sphere but the top one has 2 contacts, both along z
    (the lowest one's second is the screen), so below the top's reach F = 2 phi e_z e_z and the
    coordination number is 2."""
    P, C = column(n=12, r=1e-3)
    z = np.linspace(0.5e-3, 19e-3, 40)                      # the top sphere at 23 mm, reach 3 mm
    pr = DepthProfile(z, x_window=(-2e-3, 2e-3), y_window=(-2e-3, 2e-3), width=1e-3).compute((P, C))
    f = pr.fields
    zz = np.zeros((3, 3))
    zz[2, 2] = 1.0
    assert np.allclose(f.fabric, 2 * f.volume_fraction[:, None, None] * zz, rtol=1e-12, atol=1e-18)
    assert np.allclose(f.coordination_number, 2.0, rtol=1e-12, atol=0)


def test_fabric_integrates_to_the_sum_over_contact_halves(spun):
    """int F dV = sum over particles V_i sum over their contacts n n, walls included, with n the
    unit vector from the centre to the contact point (computed here from the contact list); each
    constituent's partial integrates to its own particles' halves."""
    P, C, cg, dV = spun
    row = {i: k for k, i in enumerate(P["id"])}
    V = 4 / 3 * np.pi * P["radius"] ** 3
    expect = np.zeros((2, 3, 3))
    for i1, i2, b1, b2 in zip(C["id1"], C["id2"], C["branch1"], C["branch2"]):
        for i, b in ((i1, b1), (i2, b2)) if i2 >= 0 else ((i1, b1),):
            n = b / np.linalg.norm(b)
            expect[P["species"][row[i]]] += V[row[i]] * np.outer(n, n)
    for s in (0, 1):
        assert np.allclose(cg.partial[s].fabric.sum(0) * dV, expect[s], rtol=1e-6, atol=1e-6 * expect.max())
    assert np.allclose(cg.fields.fabric.sum(0) * dV, expect.sum(0), rtol=1e-6, atol=1e-6 * expect.max())
