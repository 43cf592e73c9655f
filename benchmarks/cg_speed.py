"""Speed against accuracy of postproc.cg (issue 4).  Writes docs/cg-performance.md and docs/cg_*.png.

    .venv/bin/python benchmarks/cg_speed.py [--quick]

Case (the MercuryCG anchor): 20k spheres (radii 0.86 / 1.43 mm, phi ~ 0.5) in 0.10 x 0.05 x 0.06 m,
~40k contacts, Gaussian w = 5 mm cut at 3w; a 100-point depth profile and a 50 x 25 x 40 grid.
Direct all-pairs sums are timed on a subset of points and scaled (they are O(N M)).
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time

import numpy as np
from scipy.ndimage import gaussian_filter
from scipy.spatial import cKDTree

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
import matplotlib  # noqa: E402
matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from postproc.cg import CoarseGrainer, DepthProfile, GaussianKernel  # noqa: E402
from postproc.io import open_run  # noqa: E402
from screenlib import schema  # noqa: E402

BOX = np.array([0.10, 0.05, 0.06])
RADII = (0.86e-3, 1.43e-3)


def frame(n, seed=0):
    rng = np.random.default_rng(seed)
    box = BOX * (n / 20000) ** (1 / 3)
    sp = rng.integers(0, 2, n)
    r = np.asarray(RADII)[sp]
    pos = rng.uniform(0, 1, (n, 3)) * (box - 2 * r[:, None]) + r[:, None]
    m = 2500.0 * 4 / 3 * np.pi * r ** 3
    vel = rng.normal(0, 0.05, (n, 3)); vel[:, 0] += 0.3 * pos[:, 2] / box[2]
    pairs = cKDTree(pos).query_pairs(2 * RADII[1], output_type="ndarray")
    i, j = pairs[:, 0], pairs[:, 1]
    dist = np.linalg.norm(pos[j] - pos[i], axis=1)
    ov = r[i] + r[j] - dist
    k = ov > 0
    i, j, dist, ov = i[k], j[k], dist[k], ov[k]
    nrm = (pos[j] - pos[i]) / dist[:, None]
    b1 = nrm * (r[i] - ov / 2)[:, None]; b2 = -nrm * (r[j] - ov / 2)[:, None]
    f = -nrm * (1e4 * ov)[:, None] + rng.normal(0, 3e3, (i.size, 3)) * ov[:, None]
    P = dict(id=np.arange(n), species=sp, radius=r, mass=m, pos=pos, vel=vel, angvel=np.zeros((n, 3)))
    C = dict(id1=i, id2=j, point=pos[i] + b1, force=f, branch1=b1, branch2=b2)
    return P, C, box


def direct(P, C, pts, k):
    """All-pairs numpy reference (no neighbour search): density, momentum, contact stress."""
    pos, m, v = P["pos"], P["mass"], P["vel"]
    rho = np.zeros(len(pts)); mom = np.zeros((len(pts), 3)); sig = np.zeros((len(pts), 3, 3))
    i1 = C["id1"]; B = C["branch1"] - C["branch2"]
    T = -(C["force"][:, :, None] * B[:, None, :])
    for a in range(0, len(pts), 64):
        d = pts[a:a + 64, None, :] - pos[None]
        psi = k.psi(d)
        rho[a:a + 64] = psi @ m
        mom[a:a + 64] = psi @ (m[:, None] * v)
        dc = pts[a:a + 64, None, :] - pos[i1][None]
        L = k.line(dc, np.broadcast_to(B, dc.shape))
        sig[a:a + 64] = np.einsum("pc,cij->pij", L, T)
    return rho, mom, sig


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="5k particles, smaller grid")
    ap.add_argument("--timing", action="store_true",
                    help="only re-time the headline tasks (best of 5) and rewrite the 'Re-timed' section")
    args = ap.parse_args()
    n = 5000 if args.quick else 20000
    P, C, box = frame(n)
    if args.timing:
        return retime(P, C, box)
    k = GaussianKernel(5e-3, 3.0)
    print("frame: %d particles, %d contacts, phi %.3f" % (n, C["id1"].size,
          (4 / 3 * np.pi * P["radius"] ** 3).sum() / box.prod()))
    res = {"n": n, "contacts": int(C["id1"].size), "load0": os.getloadavg()[0]}

    # reading floor: the same frame from HDF5
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "run.h5")
        with schema.RunWriter(path, dt=1e-5, species=[{"name": "s", "radius": RADII[0], "density": 2500},
                                                      {"name": "l", "radius": RADII[1], "density": 2500}]) as w:
            w.write_frame(0.0, 0, P, C)
        t = time.perf_counter()
        with open_run(path) as run:
            fr = run.frame(0)
        res["read"] = time.perf_counter() - t
    print("read frame from HDF5 (incl. schema validation): %.3f s" % res["read"])

    # depth profile, 100 points, averaged over the full box in x and y
    z = np.linspace(0, box[2], 100)
    win = dict(x_window=(0, box[0]), y_window=(0, box[1]))
    res["profile"], prof = best(lambda: DepthProfile(z, **win).compute((P, C)))
    res["profile_1w"], _ = best(lambda: DepthProfile(z, workers=2, **win).compute((P, C)))
    res["profile_l3"], prof_l3 = best(lambda: DepthProfile(z, kinetic_reference="local3d", **win).compute((P, C)))
    t = time.perf_counter()
    prof_ref = DepthProfile(z, engine="pairs", **win).compute((P, C))
    res["profile_ref"] = time.perf_counter() - t
    res["profile_g4"], prof_g4 = best(lambda: DepthProfile(z, line_rule="gauss4", **win).compute((P, C)))
    res["profile_err"] = fields_err(prof.fields, prof_ref.fields)
    res["profile_g4_err"] = rel(prof_g4.fields.contact_stress, prof_ref.fields.contact_stress)
    bulk = prof.fields.density > 0.5 * prof.fields.density.max()
    res["T_ratio"] = float(np.median(prof.fields.temperature[bulk] / prof_l3.fields.temperature[bulk]))
    print("depth profile (100 points, all fields): %.3f s (2 workers %.3f s; kinetic about the 3D velocity %.3f s; "
          "reference pair engine %.2f s, gauss4 %.3f s); max rel. difference %s; T(view) / T(local3d) = %.3f"
          % (res["profile"], res["profile_1w"], res["profile_l3"], res["profile_ref"], res["profile_g4"],
             res["profile_err"], res["T_ratio"]))

    # 3D grid 50 x 25 x 40 (scaled with --quick)
    s = (n / 20000) ** (1 / 3)
    nx, ny, nz = (max(4, int(round(50 * s))), max(4, int(round(25 * s))), max(4, int(round(40 * s))))
    x = (np.arange(nx) + 0.5) * box[0] / nx; y = (np.arange(ny) + 0.5) * box[1] / ny
    zz = (np.arange(nz) + 0.5) * box[2] / nz
    X, Y, Z = np.meshgrid(x, y, zz, indexing="ij")
    pts = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])
    res["grid"], cg = best(lambda: CoarseGrainer(5e-3, 3.0).compute(P, C, pts), 2)
    res["grid_1w"], _ = best(lambda: CoarseGrainer(5e-3, 3.0, workers=2).compute(P, C, pts), 2)
    res["grid_g4"], cg4 = best(lambda: CoarseGrainer(5e-3, 3.0, line_rule="gauss4").compute(P, C, pts), 1)
    res["grid_split"], cgs = best(lambda: CoarseGrainer(5e-3, 3.0, line_rule="split").compute(P, C, pts), 2)
    t = time.perf_counter()
    cgp = CoarseGrainer(5e-3, 3.0).compute(P, None, pts)
    res["grid_particles"] = time.perf_counter() - t
    t = time.perf_counter()
    cgp_ref = CoarseGrainer(5e-3, 3.0, engine="pairs").compute(P, None, pts)
    res["grid_particles_ref"] = time.perf_counter() - t
    res["grid_particles_err"] = fields_err(cgp.fields, cgp_ref.fields)
    print("grid %dx%dx%d: %.2f s (2 workers %.2f s, gauss4 %.2f s); particles only %.2f s (reference pair engine %.1f s, "
          "max rel. difference %s)" % (nx, ny, nz, res["grid"], res["grid_1w"], res["grid_g4"], res["grid_particles"],
                                       res["grid_particles_ref"], res["grid_particles_err"]))
    res["grid_shape"] = (nx, ny, nz)

    # direct all-pairs reference on a subset of grid points, scaled to the whole grid
    sub = np.random.default_rng(1).choice(len(pts), 200 if not args.quick else 100, replace=False)
    t = time.perf_counter()
    rho_d, mom_d, sig_d = direct(P, C, pts[sub], k)
    td = (time.perf_counter() - t) * len(pts) / len(sub)
    res["direct"] = td
    f = cg.fields
    res["direct_err_rho_mom"] = max(rel(f.density[sub], rho_d), rel(f.momentum[sub], mom_d))
    res["direct_err_sig"] = rel(f.contact_stress[sub], sig_d)
    res["direct_err_sig_g4"] = rel(cg4.fields.contact_stress[sub], sig_d)
    res["direct_err_sig_split"] = rel(cgs.fields.contact_stress[sub], sig_d)
    t = time.perf_counter()
    sig_x = CoarseGrainer(5e-3, 3.0, line_rule="exact", gradients=False).compute(P, C, pts[sub]).fields.contact_stress
    res["exact_sub"] = time.perf_counter() - t
    res["direct_err_sig_exact"] = rel(sig_x, sig_d)
    res["direct_err"] = res["direct_err_rho_mom"]
    print("direct all-pairs (scaled from %d points): %.0f s -> speed-up %.0fx; max rel. difference density/momentum %.1e, "
          "contact stress %.1e (gauss2), %.1e (gauss4), %.1e (split, %.2f s), %.1e (exact rule)"
          % (len(sub), td, td / res["grid"], res["direct_err_rho_mom"], res["direct_err_sig"], res["direct_err_sig_g4"],
             res["direct_err_sig_split"], res["grid_split"], res["direct_err_sig_exact"]))

    # cut-off 2w..5w: error of the profile against 8w, and time
    cut_rows = []
    ref8 = DepthProfile(z, x_window=(0, box[0]), y_window=(0, box[1]), cutoff=8.0).compute((P, C)).fields
    for c in (2.0, 3.0, 4.0, 5.0):
        t = time.perf_counter()
        fc = DepthProfile(z, x_window=(0, box[0]), y_window=(0, box[1]), cutoff=c).compute((P, C)).fields
        dt = time.perf_counter() - t
        e_phi = np.abs(fc.volume_fraction - ref8.volume_fraction).max() / ref8.volume_fraction.max()
        e_sig = np.abs(fc.stress[:, 2, 2] - ref8.stress[:, 2, 2]).max() / np.abs(ref8.stress[:, 2, 2]).max()
        cut_rows.append((c, dt, e_phi, e_sig, shear_bias(c)))
        print("cutoff %.0fw: %.2f s, phi err %.1e, sigma_zz err %.1e, lattice shear-rate bias %.1e" % cut_rows[-1])
    res["cut"] = cut_rows

    # kernel width w = 1..3 large diameters: noise (spread between x-windows) against resolution
    w_rows = []
    d = 2 * RADII[1]
    for wd in (1.0, 1.5, 2.0, 3.0):
        w = wd * d
        phis = []
        t = time.perf_counter()
        nwin = 4
        for q in range(nwin):
            x0, x1 = box[0] * q / nwin, box[0] * (q + 1) / nwin
            phis.append(DepthProfile(z, x_window=(x0, x1), y_window=(0, box[1]), width=w,
                                     gradients=False).compute((P, None, (box[0], box[1], 0))).fields.volume_fraction)
        dt = time.perf_counter() - t
        phis = np.array(phis)
        bulk = (z > 2.5 * w) & (z < box[2] - 2.5 * w)
        noise = phis[:, bulk].std(0).mean() / phis[:, bulk].mean() if bulk.any() else np.nan
        w_rows.append((wd, w, dt / nwin, noise, 2.5 * w))
        print("w = %.1f d (%.1f mm): %.2f s/profile, noise %.3f, boundary layer ~%.1f mm" % (wd, w * 1e3, dt / nwin, noise, 2.5 * w * 1e3))
    res["w"] = w_rows

    # fast approximation: deposit on a fine grid, gaussian_filter, against the exact grid density
    fa_rows = []
    exact = f.density.reshape(nx, ny, nz)
    for h in (2e-3, 1e-3, 0.5e-3):
        t = time.perf_counter()
        edges = [np.arange(0, box[a] + h, h) for a in range(3)]
        H, _ = np.histogramdd(P["pos"], bins=edges, weights=P["mass"])
        dens = gaussian_filter(H / h ** 3, sigma=5e-3 / h, mode="constant", truncate=3.0)
        cen = [0.5 * (e[1:] + e[:-1]) for e in edges]
        from scipy.interpolate import RegularGridInterpolator
        approx = RegularGridInterpolator(cen, dens, bounds_error=False, fill_value=None)(pts).reshape(nx, ny, nz)
        dt = time.perf_counter() - t
        e = np.abs(approx - exact).max() / exact.max()
        fa_rows.append((h, dt, e))
        print("deposit + gaussian_filter, h = %.1f mm: %.2f s, density err %.1e" % (h * 1e3, dt, e))
    res["fast"] = fa_rows
    charts(res)
    write_doc(res)


def retime(P, C, box):
    """Best of 5 for the headline rows, written as the 'Re-timed' section of the doc (run it on
    an idle machine: the full benchmark's absolute times suffer from shared vCPUs)."""
    load0 = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "run.h5")
        with schema.RunWriter(path, dt=1e-5, species=[{"name": "s", "radius": RADII[0], "density": 2500},
                                                      {"name": "l", "radius": RADII[1], "density": 2500}]) as w:
            w.write_frame(0.0, 0, P, C)

        def read():
            with open_run(path) as run:
                return run.frame(0)
        t_read, _ = best(read, 5)
    z = np.linspace(0, box[2], 100)
    win = dict(x_window=(0, box[0]), y_window=(0, box[1]))
    x = (np.arange(50) + 0.5) * box[0] / 50; y = (np.arange(25) + 0.5) * box[1] / 25
    zz = (np.arange(40) + 0.5) * box[2] / 40
    X, Y, Z = np.meshgrid(x, y, zz, indexing="ij")
    pts = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])
    rows = [("read the frame from HDF5 (the floor)", t_read, "0.2 (ASCII)", "")]
    t_p, _ = best(lambda: DepthProfile(z, **win).compute((P, C)), 5)
    rows.append(("100-point depth profile, all fields (defaults: 1 worker)", t_p, "0.37",
                 "within 3x of the read: %.1fx" % (t_p / t_read)))
    t_p1, _ = best(lambda: DepthProfile(z, workers=2, **win).compute((P, C)), 5)
    rows.append(("same, 2 workers", t_p1, "", ""))
    t_pl, _ = best(lambda: DepthProfile(z, kinetic_reference="local3d", **win).compute((P, C)), 3)
    rows.append(("same, kinetic about the local 3D velocity", t_pl, "", ""))
    t_g, _ = best(lambda: CoarseGrainer(5e-3, 3.0).compute(P, C, pts), 3)
    rows.append(("50x25x40 grid, all fields (defaults: 1 worker, gauss2)", t_g, "9.4", "<= 2 s"))
    t_g1, _ = best(lambda: CoarseGrainer(5e-3, 3.0, workers=2).compute(P, C, pts), 3)
    rows.append(("same, 2 workers", t_g1, "", ""))
    t_gs, _ = best(lambda: CoarseGrainer(5e-3, 3.0, line_rule="split").compute(P, C, pts), 3)
    rows.append(("same, line rule `split` (exact cut-off)", t_gs, "", ""))
    load1 = os.getloadavg()[0]
    lines = ["## Re-timed (`benchmarks/cg_speed.py --timing`, best of 3-5; load average %.2f at the start, %.2f at the end)"
             % (load0, load1), "", "| task | time [s] | MercuryCG [s] | goal |", "|---|---|---|---|"]
    lines += ["| %s | %.3f | %s | %s |" % r for r in rows]
    for line in lines:
        print(line)
    path = os.path.join(ROOT, "docs", "cg-performance.md")
    old = open(path).read()
    head = old[:old.index("## Re-timed")] if "## Re-timed" in old else old.rstrip() + "\n\n"
    rest = old[old.index("## Re-timed"):] if "## Re-timed" in old else ""
    nxt = rest.find("\n## ", 5)
    tail = rest[nxt + 1:] if nxt >= 0 else ""
    open(path, "w").write(head + "\n".join(lines) + "\n\n" + tail)


def best(fn, repeat=3):
    """(min wall time over repeats, last result): the machine is shared and noisy."""
    ts = []
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t)
    return min(ts), out


def rel(a, b):
    return float(np.abs(np.asarray(a) - np.asarray(b)).max() / max(np.abs(b).max(), 1e-300))


def fields_err(a, b):
    """Max relative difference (to each field's max) over the particle fields, and of the
    contact stress separately: "particles e / contacts e"."""
    names = ("density", "volume_fraction", "momentum", "kinetic_stress", "density_gradient", "momentum_gradient")
    e = max(rel(getattr(a, n), getattr(b, n)) for n in names)
    return "%.1e / %.1e" % (e, rel(a.contact_stress, b.contact_stress))


def shear_bias(c):
    """Relative shear-rate error on a lattice in linear shear (w = spacing)."""
    a, gam = 2e-3, 10.0
    idx = np.stack(np.meshgrid(np.arange(12), np.arange(12), np.arange(30), indexing="ij"), -1).reshape(-1, 3)
    pos = (idx + 0.5) * a
    N = len(pos)
    P = dict(pos=pos, vel=np.column_stack([gam * pos[:, 2], np.zeros(N), np.zeros(N)]), mass=np.ones(N),
             radius=np.full(N, a / 2))
    rng = np.random.default_rng(0)
    pts = np.column_stack([rng.uniform(0, 0.024, 30), rng.uniform(0, 0.024, 30), rng.uniform(0.025, 0.035, 30)])
    f = CoarseGrainer(a, c).compute(P, None, pts, cell=(0.024, 0.024, 0)).fields
    return float(np.abs(f.shear_rate / gam - 1).max())


def charts(res):
    docs = os.path.join(ROOT, "docs")
    os.makedirs(docs, exist_ok=True)
    c = np.array(res["cut"])
    fig, ax = plt.subplots(figsize=(5, 3.6))
    ax.semilogy(c[:, 1], c[:, 2], "o-", label="phi (vs 8w)")
    ax.semilogy(c[:, 1], c[:, 3], "s-", label="sigma_zz (vs 8w)")
    ax.semilogy(c[:, 1], c[:, 4], "^-", label="shear-rate bias (lattice)")
    for row in c:
        ax.annotate("%gw" % row[0], (row[1], row[4]), textcoords="offset points", xytext=(4, 4), fontsize=8)
    ax.set_xlabel("time per depth profile [s]"); ax.set_ylabel("max relative error")
    ax.set_title("cut-off 2w..5w"); ax.legend(fontsize=8); fig.tight_layout()
    fig.savefig(os.path.join(docs, "cg_cutoff.png"), dpi=120); plt.close(fig)
    w = np.array(res["w"])
    fig, ax = plt.subplots(figsize=(5, 3.6))
    ax.plot(w[:, 0], w[:, 3], "o-", label="noise: spread of phi between x-windows")
    ax2 = ax.twinx(); ax2.plot(w[:, 0], w[:, 4] * 1e3, "s--", color="C1", label="boundary layer 2.5w [mm]")
    ax.set_xlabel("kernel width w / large diameter"); ax.set_ylabel("relative noise"); ax2.set_ylabel("resolution loss [mm]")
    ax.set_title("kernel width: noise against resolution"); fig.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, 0.85))
    fig.tight_layout(); fig.savefig(os.path.join(docs, "cg_width.png"), dpi=120); plt.close(fig)
    fa = np.array(res["fast"])
    fig, ax = plt.subplots(figsize=(5, 3.6))
    ax.loglog(fa[:, 1], fa[:, 2], "o-", label="deposit + gaussian_filter")
    for row in fa:
        ax.annotate("h=%gmm" % (row[0] * 1e3), (row[1], row[2]), textcoords="offset points", xytext=(4, 4), fontsize=8)
    ax.loglog([res["grid_particles"]], [max(res["direct_err"], 1e-16)], "r*", ms=12, label="exact (ours), particle fields")
    ax.set_xlabel("time for the grid density [s]"); ax.set_ylabel("max relative error vs exact")
    ax.legend(fontsize=8); fig.tight_layout(); fig.savefig(os.path.join(docs, "cg_fast.png"), dpi=120); plt.close(fig)


def write_doc(res):
    nx, ny, nz = res["grid_shape"]
    lines = ["# Coarse-graining performance (benchmarks/cg_speed.py)", "",
             "Generated by `benchmarks/cg_speed.py`%s on this machine (2 vCPUs; load average %.2f at the start, "
             "%.2f at the end: timings are the best of 1-3 repeats, compare ratios within the table)."
             % (" --quick" if res["n"] != 20000 else "", res["load0"], os.getloadavg()[0]), "",
             "Case: %d spheres (radii 0.86 / 1.43 mm, phi ~ 0.5), %d contacts, Gaussian w = 5 mm cut at 3w." % (res["n"], res["contacts"]), "",
             "| task | ours [s] | MercuryCG anchor [s] | goal | max rel. difference vs reference (particle fields / contact stress) |",
             "|---|---|---|---|---|",
             "| read the frame from HDF5 (floor) | %.2f | 0.2 (ASCII) | | |" % res["read"],
             "| 100-point depth profile, all fields (default: kinetic about the profile's velocity, line rule `split`, 1 worker) | %.3f | 0.37 | within 3x of the read | %s |"
             % (res["profile"], res["profile_err"]),
             "| same profile, 2 workers | %.3f | | | |" % res["profile_1w"],
             "| same profile, kinetic about the 3D velocity at each particle (`kinetic_reference=\"local3d\"`, the definition before) | %.3f | | | T(view) / T(local3d) = %.3f in the bulk |" % (res["profile_l3"], res["T_ratio"]),
             "| same profile, line rule `gauss4` | %.3f | | | contact stress %.1e |" % (res["profile_g4"], res["profile_g4_err"]),
             "| same profile, reference pair engine (`engine=\"pairs\"`) | %.2f | | | (reference) |" % res["profile_ref"],
             "| %dx%dx%d grid, all fields (default: 1 worker, line rule `gauss2`) | %.2f | 9.4 | <= 2 | %.1e / %.1e (vs direct) |"
             % (nx, ny, nz, res["grid"], res["direct_err_rho_mom"], res["direct_err_sig"]),
             "| same grid, 2 workers | %.2f | | | |" % res["grid_1w"],
             "| same grid, line rule `gauss4` | %.2f | | | contact stress %.1e (vs direct) |" % (res["grid_g4"], res["direct_err_sig_g4"]),
             "| same grid, line rule `split` (exact in the cut-off) | %.2f | | | contact stress %.1e (vs direct) |" % (res["grid_split"], res["direct_err_sig_split"]),
             "| same grid, particle fields only | %.2f | 1.6 | | %s |" % (res["grid_particles"], res["grid_particles_err"].split(" / ")[0]),
             "| same, reference pair engine | %.1f | | | (reference) |" % res["grid_particles_ref"],
             "| direct all-pairs numpy, same grid (scaled) | %.0f | | | |" % res["direct"], "",
             "Separable grid path vs direct all-pairs: **%.0fx** faster (all fields; particle fields only: %.0fx); max relative "
             "difference %.1e for density and momentum, %.1e for the contact stress with the default `gauss2` nodes "
             "(%.1e with `gauss4`, %.1e with `split` at %.0fx, %.1e with the exact rule; goal >= 20x at 1e-6)."
             % (res["direct"] / res["grid"], res["direct"] / res["grid_particles"], res["direct_err_rho_mom"],
                res["direct_err_sig"], res["direct_err_sig_g4"], res["direct_err_sig_split"],
                res["direct"] / res["grid_split"], res["direct_err_sig_exact"]), "",
             "## Cut-off 2w..5w", "", "![cutoff](cg_cutoff.png)", "",
             "| cut-off | time/profile [s] | phi err (vs 8w) | sigma_zz err | shear-rate bias (lattice, w = spacing) |",
             "|---|---|---|---|---|"]
    for c, dt, ep, es, sb in res["cut"]:
        lines.append("| %gw | %.2f | %.1e | %.1e | %.1e |" % (c, dt, ep, es, sb))
    lines += ["", "## Kernel width w = 1..3 large diameters", "", "![width](cg_width.png)", "",
              "| w / d_large | w [mm] | time/profile [s] | noise (spread between 4 x-windows, periodic x-y) | boundary layer ~2.5w [mm] |",
              "|---|---|---|---|---|"]
    for wd, w, dt, nz_, bl in res["w"]:
        lines.append("| %.1f | %.1f | %.2f | %.3f | %.1f |" % (wd, w * 1e3, dt, nz_, bl * 1e3))
    lines += ["", "## Fast approximation: deposit on a fine grid + scipy.ndimage.gaussian_filter", "",
              "![fast](cg_fast.png)", "", "| deposit spacing [mm] | time [s] | density err vs exact |", "|---|---|---|"]
    for h, dt, e in res["fast"]:
        lines.append("| %.1f | %.2f | %.1e |" % (h * 1e3, dt, e))
    # the hand-written verdict below the tables is kept across runs
    path = os.path.join(ROOT, "docs", "cg-performance.md")
    old = open(path).read() if os.path.exists(path) else ""
    verdict = old[old.index("## Verdict"):] if "## Verdict" in old else "## Verdict\n(write by hand after the run)\n"
    open(path, "w").write("\n".join(lines) + "\n\n" + verdict)


if __name__ == "__main__":
    main()
