"""Synthetic systems with known physics, for tests and benchmarks (as freud.data and
xarray.testing): no simulation needed.

Frames (dicts of arrays with the schema's names, screen coordinates):
    lattice(...)        simple cubic bed, solid fraction (4/3) pi r^3 / a^3 (pi/6 touching)
    random_frame(...)   random bidisperse spheres with overlap and wall contacts
    column(...)         a static vertical chain: each contact carries the weight above it
    grid(lo, hi, h)     points of a rectilinear grid
    make_frame(...)     the random frame the property tests draw from (periodic cells, gaps)

Run files (HDF5 screenflow/1, as the engine writes them):
    make_run(path, kind="strip" | "full", ...)
        a sheared simple-cubic bed u_x = u0 + shear z, a passage log and the run configuration,
        stored in GLOBAL coordinates with a non-zero screen origin (SCREEN_ORIGIN) by default,
        so that a reader which forgets the screen frame is off by centimetres, not by nothing.

Hypothesis strategies (need the `test` extra): frames(), point_sets().

The child protocol of real-engine drivers and benchmarks (a last stdout line
"RESULT <json>") is screenlib.result.
"""
from __future__ import annotations

import math
import os

import numpy as np

# ---------------------------------------------------------------- frames
A, R, RHO = 2e-3, 1e-3, 2678.0     # lattice spacing, radius, density: touching spheres, phi = pi/6
GAMMA = 5.0                        # default shear rate du_x/dz [1/s]
PHI_LATTICE = math.pi / 6
# a point of the screen's mean surface in global coordinates: non-zero along every axis, and
# not a multiple of the lattice spacing, so frame bugs show as offsets
SCREEN_ORIGIN = np.array([0.0137, -0.0052, 0.0071])
SCREEN_LIFT = np.array([0.0, 0.0, 0.4e-3])   # a screen displacement for runs that need one [m]


def lattice(n=(14, 14, 14), a=2e-3, r=1e-3, density=2500.0, vel=(0.0, 0.0, 0.0), offset=(0, 0, 0)):
    """Simple cubic lattice of spheres (solid fraction (4/3) pi r^3 / a^3; pi/6 when touching),
    the first centre at offset + a/2."""
    idx = np.stack(np.meshgrid(*[np.arange(k) for k in n], indexing="ij"), -1).reshape(-1, 3)
    pos = (idx + 0.5) * a + np.asarray(offset, float)
    N = pos.shape[0]
    m = density * 4 / 3 * np.pi * r ** 3
    return dict(id=np.arange(N), species=np.zeros(N, np.int64), radius=np.full(N, r),
                mass=np.full(N, m), pos=pos, vel=np.tile(np.asarray(vel, float), (N, 1)),
                angvel=np.zeros((N, 3)))


def random_frame(n=300, box=(0.03, 0.03, 0.03), seed=0, radii=(0.86e-3, 1.43e-3), walls=True):
    """Random bidisperse spheres with overlap contacts (normal + tangential forces), and wall
    contacts at z = 0 for particles touching the floor.  Returns (particles, contacts)."""
    from scipy.spatial import cKDTree
    rng = np.random.default_rng(seed)
    sp = rng.integers(0, 2, n)
    r = np.asarray(radii)[sp]
    pos = rng.uniform(0, 1, (n, 3)) * (np.asarray(box) - 2 * r[:, None]) + r[:, None]
    pos[: n // 10, 2] = r[: n // 10] * 0.95          # some on the floor
    m = 2500.0 * 4 / 3 * np.pi * r ** 3
    vel = rng.normal(0, 0.1, (n, 3))
    pairs = cKDTree(pos).query_pairs(2 * max(radii), output_type="ndarray")
    i, j = pairs[:, 0], pairs[:, 1]
    dist = np.linalg.norm(pos[j] - pos[i], axis=1)
    ov = r[i] + r[j] - dist
    k = ov > 0
    i, j, dist, ov = i[k], j[k], dist[k], ov[k]
    nrm = (pos[j] - pos[i]) / dist[:, None]
    b1 = nrm * (r[i] - ov / 2)[:, None]
    b2 = -nrm * (r[j] - ov / 2)[:, None]
    f = -nrm * (1e4 * ov)[:, None] + rng.normal(0, 3e3, (i.size, 3)) * ov[:, None]
    ids = np.arange(n) + 100
    cont = dict(id1=ids[i], id2=ids[j], force=f, branch1=b1, branch2=b2, point=pos[i] + b1)
    if walls:
        w = np.nonzero(pos[:, 2] < r)[0]
        bw = np.zeros((w.size, 3)); bw[:, 2] = -pos[w, 2]
        fw = np.zeros((w.size, 3)); fw[:, 2] = 1e4 * (r[w] - pos[w, 2]); fw[:, 0] = 0.3 * fw[:, 2]
        cont = {k2: np.concatenate([cont[k2], v]) for k2, v in dict(
            id1=ids[w], id2=np.full(w.size, -1), force=fw, branch1=bw, branch2=np.zeros((w.size, 3)),
            point=pos[w] + bw).items()}
    parts = dict(id=ids, species=sp, radius=r, mass=m, pos=pos, vel=vel, angvel=np.zeros((n, 3)))
    return parts, cont


def column(n=12, r=1e-3, density=2500.0, g=9.81, x=0.0, y=0.0, id0=0):
    """A static vertical chain of touching spheres on the screen (z = 0): each contact carries the
    weight above it, the screen carries the whole column.  Returns (particles, contacts)."""
    m = density * 4 / 3 * np.pi * r ** 3
    z = r + 2 * r * np.arange(n)
    pos = np.column_stack([np.full(n, x), np.full(n, y), z])
    ids = id0 + np.arange(n)
    parts = dict(id=ids, species=np.zeros(n, np.int64), radius=np.full(n, r), mass=np.full(n, m),
                 pos=pos, vel=np.zeros((n, 3)), angvel=np.zeros((n, 3)))
    k = np.arange(n - 1)
    above = n - 1 - k
    f = np.zeros((n - 1, 3)); f[:, 2] = -above * m * g     # on the lower from the upper
    b1 = np.zeros((n - 1, 3)); b1[:, 2] = r
    b2 = -b1
    fw = np.array([[0.0, 0.0, n * m * g]])
    bw = np.array([[0.0, 0.0, -r]])
    cont = dict(id1=np.concatenate([ids[k], ids[:1]]), id2=np.concatenate([ids[k + 1], [-1]]),
                force=np.concatenate([f, fw]), branch1=np.concatenate([b1, bw]),
                branch2=np.concatenate([b2, np.zeros((1, 3))]))
    cont["point"] = pos[np.searchsorted(ids, cont["id1"])] + cont["branch1"]
    return parts, cont


def grid(lo, hi, h):
    """Points (M, D) of the rectilinear grid lo..hi step h (ends included), and its axes."""
    axes = [np.arange(l, u + h / 2, h) for l, u in zip(lo, hi)]
    X = np.meshgrid(*axes, indexing="ij")
    return np.column_stack([x.ravel() for x in X]), axes


BOX = np.array([0.024, 0.018, 0.02])        # the property tests' bed box [m]
RADII = np.array([0.86e-3, 1.43e-3, 1.1e-3])


def make_frame(n, seed, n_species=2, contacts=True, walls=True, periodic=(False, False),
               species_offset=0, box=BOX):
    """A random frame (particles, contacts or None, cell (3,)), in screen coordinates: n beads
    of n_species species (labels from species_offset: a gap when > 0), contacts between beads
    closer than 1.15 (r_i + r_j) (minimum image across a periodic cell), wall contacts of beads
    near z = 0, a mean shear u_x += 2 z."""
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


# ---------------------------------------------------------------- run files
_KIND_DEFAULTS = {
    # bed (nx, ny, layers): layers an int, or a tuple of layer counts over equal x slices
    "strip": dict(bed=(20, 14, 10), times=None, periodic=(True, True), fed=(100, 40),
                  passage=[((0.01, 0.3), None, None, 30, 0)], split="none", size_ratio=1.6,
                  slow_wall=None),
    "full": dict(bed=(40, 30, (10, 6)), times=(1.5, 1.6, 1.7, 1.8), periodic=(False, False),
                 fed=(20000, 20000), split="layers", size_ratio=1.0, slow_wall=(16e-3, 0.5),
                 passage=[(1.55, 0.02, 0.03, 60, 0), (1.65, 0.02, 0.004, 20, 0),
                          (1.75, 0.06, 0.03, 10, 0), (1.0, 0.02, 0.03, 30, 0)]),
}
_DEFAULT = object()


def make_run(path, kind="strip", *, bed=_DEFAULT, n_frames=4, times=_DEFAULT, a=A, r=R, density=RHO,
             u0=0.0, shear=GAMMA, drift=0.0, slow_wall=_DEFAULT, split=_DEFAULT, size_ratio=_DEFAULT,
             species=None, periodic=_DEFAULT, screen_origin=SCREEN_ORIGIN, displacement=(0.0, 0.0, 0.0),
             bed_offset=(0.0, 0.0, 0.0), wall_contacts=0, passage=_DEFAULT, fed=_DEFAULT, name=None,
             vibration=(4.0, 1e-3), config=None, gravity=(4.15, 0.0, -8.89), dt=1e-6, xdmf=False,
             empty_first=False, status="finished", present=None, ux=None, screen_velocity=(0.0, 0.0, 0.0)):
    """Write a synthetic run file of known physics and return its path (str).

    The bed: a simple-cubic lattice (spacing a, radius r: phi = pi/6 when a = 2r) of
    bed = (nx, ny, layers) spheres; `layers` an int, or a tuple (layer counts over equal slices
    along x: a bed whose depth steps down the deck).  In screen coordinates it starts at
    bed_offset + displacement (the screen's rigid displacement, the same in every frame), its
    velocity is u_x = u0 (1 + drift (k - (n_frames - 1) / 2)) + shear (z - displacement_z) in frame k,
    times slow_wall[1] where y < slow_wall[0] (a slow strip along the y = 0 side wall).
    Species: split="none" all small, "layers" the upper half of each column large,
    "alternate" every other particle large.  Stored in global coordinates: screen + screen_origin
    (screen axes = the global axes).

    kind="strip": a periodic strip (periodic=(along x, along y)), frames at 0.1, 0.2, ... s;
    kind="full": a walled deck, open along x, frames at 1.5 ... 1.8 s.
    passage: rows (t, x, y, n, species) in screen coordinates (x or y None: the bed's centre;
    t a scalar or (t0, t1): n times spread over it), stored at z = -10 mm below the screen, each
    appended before the first frame at or after its time, as a run flushes them.
    wall_contacts=m: the first m particles touch the screen (force (0, 0, 1e-3 (k + 1)) N).
    config: the run configuration (dict) instead of the built one (name, scene, screen,
    vibration, material); species: the species table instead of small r / large size_ratio r.
    present: f(t) in [0, 1], the fraction of the bed in the frame at time t: the first
    round(f N) beads of a fill order that takes the same share of every lattice column along x,
    bottom layer first (a bed that deepens evenly: inventory and h(x) proportional to f, one
    bead per column at most off); ux: g(t) [m/s], added to every bead's x velocity at time t;
    screen_velocity: the screen's rigid velocity stored in every frame (screen/velocity) [m/s]."""
    from screenlib import schema
    if kind not in _KIND_DEFAULTS:
        raise ValueError("kind must be one of %s, got %r" % (sorted(_KIND_DEFAULTS), kind))
    d = dict(_KIND_DEFAULTS[kind])
    for k, v in dict(bed=bed, times=times, periodic=periodic, fed=fed, passage=passage, split=split,
                     size_ratio=size_ratio, slow_wall=slow_wall).items():
        if v is not _DEFAULT:
            d[k] = v
    nx, ny, layers = d["bed"]
    layers = (layers,) if np.ndim(layers) == 0 else tuple(layers)
    L, W = nx * a, ny * a
    origin = np.asarray(screen_origin, float)
    disp = np.asarray(displacement, float)
    times = d["times"] if d["times"] is not None else 0.1 * (np.arange(n_frames) + 1)
    times = np.asarray(times, float)
    per = d["periodic"]
    if config is None:
        config = {"name": name or "synth_%s" % kind,
                  "vibration": {"frequency_hz": vibration[0], "amplitude_m": vibration[1]},
                  "material": {"particle_density_kg_m3": density},
                  "scene": {"kind": kind, "strip_length_m": L if kind == "strip" else 0.0,
                            "strip_width_m": W},
                  "screen": {"length_m": 0.45 if kind == "strip" else L, "width_m": W,
                             "side_walls": kind == "full" or not per[1]}}
    if species is None:
        species = [{"name": "small", "radius": r, "density": density},
                   {"name": "large", "radius": d["size_ratio"] * r, "density": density}]
    # the bed in screen coordinates, one block per x slice
    blocks, n_slices = [], len(layers)
    for s, nz in enumerate(layers):
        p = lattice((nx // n_slices, ny, nz), a=a, r=r, density=density,
                    offset=np.asarray(bed_offset, float) + disp + (s * (nx // n_slices) * a, 0.0, 0.0))
        z = p["pos"][:, 2] - disp[2] - bed_offset[2]
        if d["split"] == "layers":
            p["species"] = (z > 0.5 * nz * a).astype(np.int64)
        blocks.append(p)
    base = {k: np.concatenate([b[k] for b in blocks]) for k in blocks[0]}
    base["id"] = np.arange(len(base["id"]))
    if d["split"] == "alternate":
        base["species"][::2] = 1
    elif d["split"] not in ("none", "layers"):
        raise ValueError("split must be 'none', 'layers' or 'alternate', got %r" % (d["split"],))
    # the passage log, in global coordinates
    rows = []
    for t, x, y, n, sp in d["passage"] or ():
        tt = np.linspace(t[0], t[1], n) if np.ndim(t) else np.full(n, float(t))
        xy = (0.5 * L if x is None else x, 0.5 * W if y is None else y)
        rows.append((tt, np.tile([xy[0], xy[1], -0.01], (n, 1)) + origin, np.full(n, sp, np.int64)))
    if rows:
        pt = np.concatenate([q[0] for q in rows])
        pp = np.concatenate([q[1] for q in rows])
        ps = np.concatenate([q[2] for q in rows])
    else:
        pt, pp, ps = np.zeros(0), np.zeros((0, 3)), np.zeros(0, np.int64)
    if present is not None:          # the fill order: every x column evenly, bottom up
        xq = np.round(base["pos"][:, 0] / (0.5 * a)).astype(np.int64)
        key = np.lexsort((base["pos"][:, 1], base["pos"][:, 2], xq))
        rank = np.empty(len(key))
        _, first, count = np.unique(xq[key], return_index=True, return_counts=True)
        col = np.repeat(np.arange(first.size), count)
        # column c's k-th bead at (k + frac(c golden)) / count: the columns' thresholds spread
        # evenly (a golden-ratio sequence), so every x window gains beads at the same rate
        phase = np.mod(np.arange(first.size) * 0.6180339887498949, 1.0)
        rank[key] = (np.arange(len(key)) - first[col] + phase[col]) / count[col]
        fill = np.argsort(rank, kind="stable")
    radii = np.array([s_["radius"] for s_ in species], float)
    pid = np.arange(pt.size) + 10 ** 6
    done = np.zeros(pt.size, bool)

    def flush(upto):
        k = ~done & (pt <= upto)
        if k.any():
            w.append_passage({"time": pt[k], "id": pid[k], "species": ps[k], "radius": radii[ps[k]],
                              "pos": pp[k], "kind": np.full(int(k.sum()), schema.PASSAGE_THROUGH)})
            done[k] = True

    cell = (L if per[0] else 0.0, W if per[1] else 0.0, 0.0)
    w = schema.RunWriter(path, config=config, dt=dt, species=species, screen_origin=origin,
                         cell=cell, gravity=gravity, xdmf=xdmf)
    try:
        nf = len(times)
        for k, t in enumerate(times):
            flush(t)
            if empty_first and k == 0:
                p = schema.empty_particles(0)
            else:
                p = {kk: v.copy() for kk, v in base.items()}
                zs = p["pos"][:, 2] - disp[2]
                u_x = u0 * (1 + drift * (k - (nf - 1) / 2)) + shear * zs
                if d["slow_wall"] is not None:
                    u_x = np.where(p["pos"][:, 1] - disp[1] < d["slow_wall"][0], d["slow_wall"][1] * u_x, u_x)
                p["vel"][:, 0] = u_x + (0.0 if ux is None else float(ux(t)))
                p["pos"] = p["pos"] + origin
                if present is not None:
                    f = float(np.clip(present(t), 0.0, 1.0))
                    keep = np.sort(fill[:int(round(f * len(fill)))])
                    p = {kk: v[keep] for kk, v in p.items()}
            c = schema.empty_contacts(0)
            m = min(wall_contacts, len(p["id"]))
            if m:
                c = schema.empty_contacts(m)
                c["id1"][:] = p["id"][:m]
                c["id2"][:] = schema.WALL_ID
                c["point"][:] = p["pos"][:m] - (0, 0, r)
                c["force"][:] = (0, 0, 1e-3 * (k + 1))
                c["branch1"][:] = (0, 0, -r)
            screen = {"displacement": disp, "velocity": np.asarray(screen_velocity, float)}
            w.write_frame(float(t), 1000 * (k + 1), p, c, screen=screen,
                          fed=None if d["fed"] is None else list(d["fed"]))
        flush(np.inf)
        w.set_status(status)
    finally:
        w.close()
    return os.fspath(path)


# ---------------------------------------------------------------- hypothesis strategies
try:
    from hypothesis import strategies as st
except ImportError:                     # the `test` extra is not installed: no strategies
    st = None

VIEWS = {"profile": (2,), "plane": (0, 2), "grid": (0, 1, 2), "scattered": (0, 1, 2)}

if st is not None:
    @st.composite
    def frames(draw, max_beads=40):
        """Random frames (make_frame): 0..max_beads beads, 1-3 species (possibly with a gap),
        with or without contacts and wall contacts, periodic along x / y or not."""
        return make_frame(draw(st.integers(0, max_beads)), draw(st.integers(0, 2 ** 31 - 1)),
                          n_species=draw(st.integers(1, 3)), contacts=draw(st.booleans()),
                          walls=draw(st.booleans()), periodic=(draw(st.booleans()), draw(st.booleans())),
                          species_offset=draw(st.sampled_from([0, 0, 1])))

    @st.composite
    def point_sets(draw, kinds=tuple(VIEWS)):
        """(axes, points (M, D), windows {axis: (lo, hi)}): a depth profile, an x-z plane, a 3D
        grid or scattered points, inside the bed or wholly outside it (above the free surface,
        beyond the strip's end: no kernel reaches), windows over the bed or off it."""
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
else:
    def frames(*_, **__):
        raise ImportError("postproc.testing.frames needs hypothesis (pip install screenflow[test])")

    point_sets = frames
