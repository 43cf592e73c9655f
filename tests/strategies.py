"""Hypothesis strategies for the coarse-graining: random frames and random point sets, shared by
the property tests (tests/test_cg_properties.py) and the benchmarks (as freud.data /
xarray.testing.strategies).  The deterministic synthetic systems with known physics (lattice,
static column, random bidisperse frame) are in tests/test_cg_synth.py and re-exported here.

A frame is (particles, contacts, cell): 0..N beads of up to three species (labels may have
gaps: a species may be absent), contacts between overlapping or nearly touching beads with a
contact point on the line of centres (branch1 - branch2 = centre-to-centre vector), wall
contacts of beads near the screen z = 0, and a periodic cell along x and / or y or none.
"""
from __future__ import annotations

import os
import sys

import numpy as np
from hypothesis import strategies as st

sys.path.insert(0, os.path.dirname(__file__))
from test_cg_synth import column, grid, lattice, random_frame  # noqa: E402,F401

BOX = np.array([0.024, 0.018, 0.02])        # the bed's box [m]
RADII = np.array([0.86e-3, 1.43e-3, 1.1e-3])


def make_frame(n, seed, n_species=2, contacts=True, walls=True, periodic=(False, False),
               species_offset=0, box=BOX):
    """A random frame (particles, contacts or None, cell (3,)), in screen coordinates."""
    rng = np.random.default_rng(seed)
    box = np.asarray(box, float)
    sp = rng.integers(0, n_species, n) + species_offset
    r = RADII[sp % RADII.size]
    pos = rng.uniform(0, 1, (n, 3)) * (box - 2 * r[:, None]) + r[:, None]
    if n:
        pos[: max(1, n // 5), 2] = r[: max(1, n // 5)] * rng.uniform(0.9, 1.0)   # some on the screen
    m = 2500.0 * 4 / 3 * np.pi * r ** 3
    vel = rng.normal(0, 0.1, (n, 3))
    vel[:, 0] += 2.0 * pos[:, 2]                                                 # a mean shear
    ids = rng.permutation(10 * n + 1)[:n] + 7
    parts = dict(id=ids, species=sp.astype(np.int64), radius=r, mass=m, pos=pos, vel=vel,
                 angvel=np.zeros((n, 3)))
    cell = np.array([box[0] if periodic[0] else 0.0, box[1] if periodic[1] else 0.0, 0.0])
    rows = []
    if contacts and n > 1:
        d = pos[None, :, :] - pos[:, None, :]
        for k in range(2):                      # minimum image across a periodic cell
            if cell[k] > 0:
                d[..., k] -= cell[k] * np.round(d[..., k] / cell[k])
        dist = np.linalg.norm(d, axis=2)
        i, j = np.nonzero(np.triu(dist < 1.15 * (r[:, None] + r[None, :]), 1))
        for a, b in zip(i, j):
            dij = d[a, b]
            b1 = dij * r[a] / (r[a] + r[b])
            f = -dij / dist[a, b] * rng.uniform(0.1, 5.0) + rng.normal(0, 1.0, 3)
            rows.append((ids[a], ids[b], f, b1, b1 - dij))
    if walls and n:
        for a in np.flatnonzero(pos[:, 2] < 1.2 * r):
            f = np.array([rng.normal(0, 0.5), rng.normal(0, 0.5), rng.uniform(0.1, 5.0)])
            rows.append((ids[a], -1, f, np.array([0.0, 0.0, -pos[a, 2]]), np.zeros(3)))
    if not rows:
        cont = None if not contacts else dict(id1=np.zeros(0, np.int64), id2=np.zeros(0, np.int64),
                                              force=np.zeros((0, 3)), branch1=np.zeros((0, 3)),
                                              branch2=np.zeros((0, 3)))
    else:
        cont = dict(id1=np.array([q[0] for q in rows], np.int64), id2=np.array([q[1] for q in rows], np.int64),
                    force=np.array([q[2] for q in rows]), branch1=np.array([q[3] for q in rows]),
                    branch2=np.array([q[4] for q in rows]))
    return parts, cont, cell


@st.composite
def frames(draw, max_beads=40):
    """Random frames: 0..max_beads beads, 1-3 species (possibly with a gap), with or without
    contacts and wall contacts, periodic along x / y or not."""
    return make_frame(draw(st.integers(0, max_beads)), draw(st.integers(0, 2 ** 31 - 1)),
                      n_species=draw(st.integers(1, 3)), contacts=draw(st.booleans()),
                      walls=draw(st.booleans()), periodic=(draw(st.booleans()), draw(st.booleans())),
                      species_offset=draw(st.sampled_from([0, 0, 1])))


VIEWS = {"profile": (2,), "plane": (0, 2), "grid": (0, 1, 2), "scattered": (0, 1, 2)}


@st.composite
def point_sets(draw, kinds=tuple(VIEWS)):
    """(axes, points (M, D), windows {axis: (lo, hi)}): a depth profile, an x-z plane, a 3D grid
    or scattered points, inside the bed or wholly outside it (above the free surface, beyond the
    strip's end: no kernel reaches), windows over the bed or off it."""
    kind = draw(st.sampled_from(kinds))
    axes = VIEWS[kind]
    where = draw(st.sampled_from(["inside", "inside", "above", "beyond"]))
    lo = np.array([-0.005, -0.005, -0.004])
    hi = BOX + 0.005
    if where == "above":
        lo, hi = lo + [0, 0, 0.1], hi + [0, 0, 0.1]
    elif where == "beyond":
        lo, hi = lo + [0.2, 0, 0], hi + [0.2, 0, 0]
    n = draw(st.integers(1, 7))
    seed = draw(st.integers(0, 2 ** 31 - 1))
    rng = np.random.default_rng(seed)
    irr = np.array([np.sqrt(2), np.sqrt(3), np.sqrt(5)]) * 1e-5      # off the cut-off surface
    if kind == "scattered":
        pts = rng.uniform(lo, hi, (n * 3, 3))
    else:
        axs = [np.linspace(lo[a], hi[a], n if a != 2 else n + 3) + irr[a] for a in axes]
        if draw(st.booleans()):                                      # a non-uniform grid
            axs = [np.sort(rng.uniform(lo[a], hi[a], u.size)) for a, u in zip(axes, axs)]
            axs = [np.unique(u) for u in axs]
        X = np.meshgrid(*axs, indexing="ij")
        pts = np.column_stack([x.ravel() for x in X])
    windows = {}
    for a in (0, 1, 2):
        if a not in axes:
            off = draw(st.sampled_from([0.0, 0.0, 0.3]))               # a window off the bed
            windows[a] = (float(-0.002 + off), float(BOX[a] + 0.002 + off))
    return axes, pts, windows
