"""Synthetic frames with known physics for the coarse-graining tests (no simulation needed)."""
import numpy as np
from scipy.spatial import cKDTree


def lattice(n=(14, 14, 14), a=2e-3, r=1e-3, density=2500.0, vel=(0.0, 0.0, 0.0), offset=(0, 0, 0)):
    """Simple cubic lattice of spheres (solid fraction (4/3) pi r^3 / a^3; pi/6 when touching)."""
    idx = np.stack(np.meshgrid(*[np.arange(k) for k in n], indexing="ij"), -1).reshape(-1, 3)
    pos = (idx + 0.5) * a + np.asarray(offset, float)
    N = pos.shape[0]
    m = density * 4 / 3 * np.pi * r ** 3
    return dict(id=np.arange(N), species=np.zeros(N, np.int64), radius=np.full(N, r),
                mass=np.full(N, m), pos=pos, vel=np.tile(np.asarray(vel, float), (N, 1)),
                angvel=np.zeros((N, 3)))


def random_frame(n=300, box=(0.03, 0.03, 0.03), seed=0, radii=(0.86e-3, 1.43e-3), walls=True):
    """Random bidisperse spheres with overlap contacts (normal + tangential forces), and wall
    contacts at z = 0 for particles touching the floor."""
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
    weight above it, the screen carries the whole column."""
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
    axes = [np.arange(l, u + h / 2, h) for l, u in zip(lo, hi)]
    X = np.meshgrid(*axes, indexing="ij")
    return np.column_stack([x.ravel() for x in X]), axes
