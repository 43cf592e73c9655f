"""Coarse-graining a frame whose beads have left the deck (Gamma > 1): no screen contacts, and
the contacts there are beyond every probe point's reach.  Regression: the contact sum crashed
(`zero-size array to reduction operation maximum`) when no contact segment reached the grid."""
import numpy as np

from postproc.cg import coarse_grain


def _pair(z):
    """Two touching 4 mm beads at height z [m], pressed together by 1 mm/s along x."""
    r = 2e-3
    pos = np.array([[0.045 - r, 0.01, z], [0.045 + r, 0.01, z]])
    particles = {"id": np.array([1, 2]), "species": np.array([1, 1]), "radius": np.full(2, r),
                 "mass": np.full(2, 2678 * 4 / 3 * np.pi * r ** 3), "pos": pos,
                 "vel": np.array([[1e-3, 0, 0], [-1e-3, 0, 0]]), "angvel": np.zeros((2, 3))}
    contacts = {"id1": np.array([1]), "id2": np.array([2]), "point": np.array([[0.045, 0.01, z]]),
                "force": np.array([[-1e-3, 0, 0]]), "branch1": np.array([[r, 0, 0]]),
                "branch2": np.array([[-r, 0, 0]])}
    return particles, contacts


def test_airborne_pair_beyond_reach_gives_empty_fields_near_the_deck():
    particles, contacts = _pair(0.03)               # 30 mm above the deck
    z = np.linspace(0.0, 0.003, 7)                  # probe 0-3 mm; reach 3 x 3 mm = 9 mm
    pts = np.column_stack([np.full_like(z, 0.045), np.full_like(z, 0.01), z])
    res = coarse_grain(particles, contacts, pts, width=3e-3, cutoff=3.0)
    assert np.all(res.density == 0) and np.all(res.stress == 0)


def test_airborne_pair_within_reach_has_its_contact_stress():
    particles, contacts = _pair(0.004)
    pts = np.array([[0.045, 0.01, 0.004]])
    res = coarse_grain(particles, contacts, pts, width=3e-3, cutoff=3.0)
    # compression along x from the contact (Love-Weber: sigma_xx = f b psi > 0), nothing along z
    s = res.contact_stress[0]
    assert s[0, 0] > 0 and abs(s[2, 2]) < 1e-12 * s[0, 0]
