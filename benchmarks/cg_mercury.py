"""Our CG views against MercuryCG (MercuryDPM's CG tool) on the same real frame (issue 20).
Writes the generated section of docs/cg-mercury.md and docs/cg-mercury.json.

    .venv/bin/python benchmarks/cg_mercury.py RUN.h5 --mercury PATH/TO/MercuryCG \\
        [--frame -1] [--tile 1 3] [--width 2e-3] [--repeats 5] [--views profile plane grid]

MercuryCG is built as the project's MercuryCG anchor notes say (kuwt/MercuryDPM_fork, `make MercuryCG`,
Release).  For each tiling (1: the frame; 3: the frame tiled 3 x 3 in x-y, by the periodic length
along a periodic axis, by the particles' extent along an open one) the frame is written twice: as
a one-frame run file (schema screenflow/1, screen coordinates, the periodic cell kept) and as
MercuryCG's NAME.restart (domain, one species' density), NAME.data (particles) and NAME.fstat
(contacts, each once between the nearest copies, wall contacts with index -1).  Both average over
the same box: the periodic cell along a periodic axis, the particles' extent + 3w along an open
one.  The depth profile (MercuryCG `-coordinates Z`) and the plane (`XZ`) average y out and need no
periodic images; for the grid (`XYZ`) the .data file holds the explicit images within 3w of the
cell (MercuryCG adds none), with their contacts.

Timed per view, alternating, `--repeats` times after one warm-up of each:
  * MercuryCG: the whole process (`MercuryCG NAME -coordinates ... -function Gauss -w W ...`),
    wall time from outside.
  * ours, in one process (imports done): open the run file, read the frame, coarse-grain it
    (`DepthProfile` / `PlaneXZ` / `Grid3D` at MercuryCG's own evaluation points: its cell centres,
    checked against its .stat file), with the defaults (kinetic_reference "view", which needs the CG velocity at
    every particle) and with "point" (thesis eq. 5.7, MercuryCG's definition).
The ratio is median(ours) / median(MercuryCG) (< 1: ours faster), by wall time and by CPU time (user +
sys of MercuryCG's child process, `time.process_time` of ours: on a shared machine a process's wall
time includes its waits for a core).  The fields are checked too:
density and the contact stress of ours ("point") against MercuryCG's 6-digit output.
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time

import numpy as np

from _harness import ROOT, machine, machine_header, shown, write_page

DOC = os.path.join(ROOT, "docs", "cg-mercury.md")
JSON = os.path.join(ROOT, "docs", "cg-mercury.json")
MERCURY_COORDS = {"profile": "Z", "plane": "XZ", "grid": "XYZ"}


# ------------------------------------------------------------------ the frame
def load_frame(path, index):
    """(particles, contacts, cell, density) of frame `index` in screen coordinates, the
    positions folded into the periodic cell [0, L) along its periodic axes."""
    from postproc.io import open_run
    with open_run(path) as run:
        fr = run.frame(index).to_screen()
        dens = np.asarray(run.species["density"], float)
        P = {k: np.asarray(v).copy() for k, v in fr.particles.items()}
        C = {k: np.asarray(v).copy() for k, v in fr.contacts.items() if k != "point"}
        cell, corg = np.asarray(fr.cell, float), np.asarray(fr.cell_origin, float)
    for a in (0, 1):
        if cell[a] > 0:
            P["pos"][:, a] = np.mod(P["pos"][:, a] - corg[a], cell[a])
    return P, C, cell, dens


def tile(P, C, cell, n):
    """The frame repeated n x n times in x-y: by the periodic length along a periodic axis, by
    the particles' extent along an open one (ids offset per copy; the cell grows with it)."""
    if n == 1:
        return P, C, cell.copy()
    N = P["id"].size
    ext = (P["pos"][:, :2] + P["radius"][:, None]).max(0) - (P["pos"][:, :2] - P["radius"][:, None]).min(0)
    step = np.where(cell[:2] > 0, cell[:2], ext)
    idmax = int(P["id"].max()) + 1 if N else 0
    Ps, Cs = [], []
    for k, (i, j) in enumerate((i, j) for i in range(n) for j in range(n)):
        p = {kk: v.copy() for kk, v in P.items()}
        p["pos"][:, 0] += i * step[0]
        p["pos"][:, 1] += j * step[1]
        p["id"] = P["id"] + k * idmax
        c = {kk: v.copy() for kk, v in C.items()}
        c["id1"] = C["id1"] + k * idmax
        c["id2"] = np.where(C["id2"] >= 0, C["id2"] + k * idmax, C["id2"])
        Ps.append(p); Cs.append(c)
    cat = lambda ds: {kk: np.concatenate([d[kk] for d in ds]) for kk in ds[0]}   # noqa: E731
    P2, C2 = cat(Ps), cat(Cs)
    # a contact across the frame's periodic boundary: its partner is the neighbouring copy's
    order = np.argsort(P2["id"])
    at = lambda ids: order[np.searchsorted(P2["id"][order], ids)]   # noqa: E731
    part = C2["id2"] >= 0
    i1, i2 = at(C2["id1"][part]), at(C2["id2"][part])
    expect = P2["pos"][i1] + C2["branch1"][part] - C2["branch2"][part]
    copy = C2["id2"][part] // idmax
    ci, cj = copy // n, copy % n
    for a, cc in ((0, ci), (1, cj)):
        if cell[a] > 0:
            s_ = np.rint((expect[:, a] - P2["pos"][i2, a]) / cell[a]).astype(np.int64)
            cc += s_
    ci, cj = np.mod(ci, n), np.mod(cj, n)
    id2 = C2["id2"].copy()
    id2[part] = C2["id2"][part] % idmax + (ci * n + cj) * idmax
    C2["id2"] = id2
    return P2, C2, np.where(cell > 0, n * cell, 0.0)


def domain(P, cell, w):
    """The x-y-z box both tools average over: the periodic cell along a periodic axis, the
    particles' extent + 3w along an open one (so that no kernel is clipped there)."""
    lo = (P["pos"] - P["radius"][:, None]).min(0) - 3 * w
    hi = (P["pos"] + P["radius"][:, None]).max(0) + 3 * w
    for a in (0, 1):
        if cell[a] > 0:
            lo[a], hi[a] = 0.0, cell[a]
    return lo, hi


def write_run(path, P, C, cell, dens):
    """A one-frame run file of (P, C) in screen coordinates (origin 0, axes = identity)."""
    from screenlib import schema
    ns = int(P["species"].max()) + 1
    rad = [float(np.mean(P["radius"][P["species"] == s])) if np.any(P["species"] == s) else 1e-3 for s in range(ns)]
    species = [{"name": "s%d" % s, "radius": rad[s], "density": float(dens[s])} for s in range(ns)]
    w = schema.RunWriter(path, dt=1e-6, species=species, screen_origin=(0.0, 0.0, 0.0), cell=cell, overwrite=True)
    try:
        c = dict(C)
        c["point"] = P["pos"][np.searchsorted(P["id"], C["id1"])] + C["branch1"]
        w.write_frame(1.0, 1, P, c, screen={"displacement": np.zeros(3), "velocity": np.zeros(3)})
        w.set_status("finished")
    finally:
        w.close()


# ------------------------------------------------------------------ MercuryCG's input files
def mercury_files(folder, name, P, C, cell, dens, lo, hi, reach=None):
    """NAME.restart / .data / .fstat in folder, domain [lo, hi].  reach: add the periodic
    images within reach (3w) of the cell along its periodic x-y axes, with their contacts (the
    XYZ view; MercuryCG adds none); else the particles only, each contact between the nearest
    copies (Z and XZ average y out)."""
    N = P["id"].size
    order = np.argsort(P["id"])
    sid = P["id"][order]
    idx_of = lambda ids: order[np.searchsorted(sid, ids)]   # noqa: E731
    pos, L = P["pos"], cell[:2]
    per = L > 0
    images = reach is not None
    rows = [(i, 0, 0) for i in range(N)]                  # data rows: (particle, shift x, shift y)
    key = {(i, 0, 0): i for i in range(N)}
    if images:
        for sx in ((-1, 0, 1) if per[0] else (0,)):
            for sy in ((-1, 0, 1) if per[1] else (0,)):
                if sx == sy == 0:
                    continue
                q = pos[:, :2] + np.array([sx, sy]) * L
                near = np.all(((q > -reach) & (q < L + reach)) | ~per, axis=1)
                for i in np.flatnonzero(near):
                    key[(int(i), sx, sy)] = len(rows); rows.append((int(i), sx, sy))
    nsrc = len(rows)
    i1 = idx_of(C["id1"])
    wall = C["id2"] < 0
    i2 = np.where(wall, 0, idx_of(np.where(wall, C["id1"], C["id2"])))

    def partner_row(j, expect):
        """The data row of the copy of particle j nearest to `expect` (added if missing)."""
        d = expect[:2] - pos[j, :2]
        s_ = [int(np.rint(d[a] / L[a])) if per[a] else 0 for a in (0, 1)]
        if not images:
            return j, s_
        k = (int(j), s_[0], s_[1])
        if k not in key:
            key[k] = len(rows); rows.append(k)
        return key[k], (0, 0)

    by_owner = {}
    for c in range(i1.size):
        by_owner.setdefault(int(i1[c]), []).append(c)
        if not wall[c]:
            by_owner.setdefault(int(i2[c]), []).append(~c)      # the same contact seen from id2
    lines = []
    for r in range(nsrc):
        i, sx, sy = rows[r]
        pi = pos[i] + np.array([sx * L[0], sy * L[1], 0.0])
        for c in by_owner.get(i, []):
            other = c < 0
            c = ~c if other else c
            if wall[c]:
                b, f = C["branch1"][c], C["force"][c]
                n = b / np.linalg.norm(b)
                fw = -f                                    # MercuryCG reads -(fn n + ft t) for walls
                fn = float(fw @ n)
                lines.append((r, -1, pi + b, 2 * (P["radius"][i] - np.linalg.norm(b)), fn, fw - fn * n, n))
                continue
            if other:          # particle i is id2: its branch is branch2, the force on it -F
                b_me, b_ot, f, j = C["branch2"][c], C["branch1"][c], -C["force"][c], i1[c]
            else:
                b_me, b_ot, f, j = C["branch1"][c], C["branch2"][c], C["force"][c], i2[c]
            expect = pi + b_me - b_ot
            jr, _ = partner_row(int(j), expect)
            if jr < r:
                continue                               # written from the partner's row
            dvec = pi - expect                         # I -> P: MercuryCG's normal
            n = dvec / np.linalg.norm(dvec)
            fn = float(f @ n)
            lines.append((r, jr, pi + b_me, 2 * (P["radius"][i] - np.linalg.norm(b_me)), fn, f - fn * n, n))
    with open(os.path.join(folder, name + ".data"), "w") as fh:
        fh.write("%d 1 %.10g %.10g %.10g %.10g %.10g %.10g\n" % (len(rows), *lo, *hi))
        for (i, sx, sy) in rows:
            x = pos[i] + np.array([sx * L[0], sy * L[1], 0.0])
            fh.write("%.12g %.12g %.12g %.12g %.12g %.12g %.12g 0 0 0 %.12g %.12g %.12g 0\n" % (
                *x, *P["vel"][i], P["radius"][i], *P["angvel"][i]))
    with open(os.path.join(folder, name + ".fstat"), "w") as fh:
        fh.write("# 1 0\n# %.10g %.10g %.10g %.10g %.10g %.10g\n# 0 0 0 0 0 0\n" % (*lo, *hi))
        for (r, jr, cp, delta, fn, ft_v, n) in lines:
            ft = float(np.linalg.norm(ft_v))
            t = ft_v / ft if ft > 0 else np.array([1.0, 0.0, 0.0])
            fh.write("1 %d %d %.12g %.12g %.12g %.12g 0 %.12g %.12g %.12g %.12g %.12g %.12g %.12g %.12g\n" % (
                r, jr, *cp, delta, fn, ft, *n, *t))
    with open(os.path.join(folder, name + ".restart"), "w") as fh:
        fh.write("restart_version 3\nname %s\n" % name)
        fh.write("xmin %.10g xmax %.10g ymin %.10g ymax %.10g zmin %.10g zmax %.10g\n" % (
            lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]))
        fh.write("dt 1e-06 t 1 tmax 2 save_count_data 1 save_count_ene 1 save_count_stat 1 save_count_fstat 1\n")
        fh.write("dim 3 gravity 0 0 -9.81\noptions_fstat 1 options_data 1 options_ene 1 options_restart 1\n")
        fh.write("Species 1\nk 1000 disp 0 kt 0 dispt 0 mu 0 rho %.10g dim_particle 3\n" % float(dens[0]))
        fh.write("Walls 0\nBoundaries 0\nParticles 0\n")
    return len(rows), len(lines)


def run_mercury(exe, folder, name, view, w, n, zlim, lo, hi, out):
    coords = MERCURY_COORDS[view]
    args = [exe, name, "-coordinates", coords, "-function", "Gauss", "-w", repr(w),
            "-z", repr(zlim[0]), repr(zlim[1]), "-o", out]
    if "X" in coords:
        args += ["-x", repr(float(lo[0])), repr(float(hi[0])), "-nx", str(n[0])]
    if "Y" in coords:
        args += ["-y", repr(float(lo[1])), repr(float(hi[1])), "-ny", str(n[1])]
    args += ["-nz", str(n[2])]
    u0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    r = subprocess.run(args, cwd=folder, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    dt = time.perf_counter() - t0
    u1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if r.returncode != 0:
        raise SystemExit("MercuryCG failed (%d): %s" % (r.returncode, r.stderr[-2000:]))
    return dt, (u1.ru_utime + u1.ru_stime) - (u0.ru_utime + u0.ru_stime)


def read_stat(path):
    """MercuryCG's .stat: ({name: columns}, rows (M, ncol)).  The header line "time x z
    3:VolumeFraction 4:Density 5-7:Momentum ..." names the columns (1-based; a range for a
    vector or tensor); the coordinates follow time."""
    cols, rows = None, []
    with open(path) as fh:
        for line in fh:
            s = line.split()
            if not s:
                continue
            if s[0] == "time" and cols is None:
                cols = {"time": [0]}
                for k, tok in enumerate(s[1:], start=1):
                    if ":" in tok:
                        rng, name = tok.split(":", 1)
                        a, _, b = rng.partition("-")
                        cols[name] = list(range(int(a) - 1, int(b or a)))
                    else:
                        cols[tok] = [k]
                continue
            if cols is not None and _isnum(s[0]):
                rows.append([float(v) for v in s])
    return cols or {}, np.array(rows)


def _isnum(s):
    try:
        float(s)
        return True
    except ValueError:
        return False


# ------------------------------------------------------------------ ours
def make_view(view, pts, lo, hi, cfg):
    from postproc.cg import DepthProfile, Grid3D, PlaneXZ
    if view == "profile":
        return DepthProfile(pts[2], x_window=(lo[0], hi[0]), y_window=(lo[1], hi[1]), config=cfg)
    if view == "plane":
        return PlaneXZ(pts[0], pts[2], y_window=(lo[1], hi[1]), config=cfg)
    return Grid3D(pts[0], pts[1], pts[2], config=cfg)


def ours_once(path, view, pts, lo, hi, cfg):
    from postproc.io import open_run
    t0, c0 = time.perf_counter(), time.process_time()
    with open_run(path) as run:
        fr = run.frame(0)
        v = make_view(view, pts, lo, hi, cfg).compute(fr)
    return time.perf_counter() - t0, time.process_time() - c0, v


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run")
    ap.add_argument("--mercury", required=True, help="the MercuryCG executable")
    ap.add_argument("--frame", type=int, default=-1)
    ap.add_argument("--tile", type=int, nargs="+", default=[1, 3])
    ap.add_argument("--width", type=float, default=2e-3, help="kernel standard deviation w [m]")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--views", nargs="+", choices=list(MERCURY_COORDS), default=list(MERCURY_COORDS))
    ap.add_argument("--nz", type=int, default=100)
    ap.add_argument("--h", type=float, default=None, help="plane/grid spacing [m] (default 2w)")
    ap.add_argument("--no-write", action="store_true", help="print only")
    a = ap.parse_args(argv)
    from postproc.cg import CGConfig
    from postproc.cg.separable import single_threaded_blas
    start = machine()
    P0, C0, cell0, dens = load_frame(a.run, a.frame)
    w = a.width
    h = a.h or 2 * w
    results = []
    tmpdir = tempfile.TemporaryDirectory(prefix="cgmercury_")      # removed when the script ends
    tmp = tmpdir.name
    for nt in a.tile:
        P, C, cell = tile(P0, C0, cell0, nt)
        lo, hi = domain(P, cell, w)
        zlim = (0.0, float((P["pos"][:, 2] + P["radius"]).max()))
        folder = os.path.join(tmp, "t%d" % nt)
        os.makedirs(folder, exist_ok=True)
        h5 = os.path.join(folder, "frame.h5")
        write_run(h5, P, C, cell, dens)
        for view in a.views:
            name = "f_%s" % view
            nrows, ncont = mercury_files(folder, name, P, C, cell, dens, lo, hi,
                                         reach=3 * w if view == "grid" else None)
            n = (max(2, int(round((hi[0] - lo[0]) / h))), max(2, int(round((hi[1] - lo[1]) / h))),
                 a.nz if view == "profile" else max(2, int(round((zlim[1] - zlim[0]) / h))))
            out = name + ".stat"
            run_mercury(a.mercury, folder, name, view, w, n, zlim, lo, hi, out)       # warm-up
            names, stat = read_stat(os.path.join(folder, out))
            # MercuryCG's points: cell centres min + (i + 1/2) (max - min) / n (spaceEvenly),
            # exact here (its .stat has 6 digits); checked against what it wrote
            rng = [(lo[0], hi[0]), (lo[1], hi[1]), zlim]
            pts = [rng[k][0] + (np.arange(n[k]) + 0.5) * (rng[k][1] - rng[k][0]) / n[k] if c in names else None
                   for k, c in enumerate("xyz")]
            for k, c in enumerate("xyz"):
                if c in names:
                    got = np.unique(stat[:, names[c][0]])
                    assert got.size == pts[k].size and np.allclose(got, pts[k], rtol=1e-5, atol=1e-5 * np.ptp(rng[k])), c
            cfgs = {"view": CGConfig(width=w, cutoff=3.0, gradients=True),
                    "point": CGConfig(width=w, cutoff=3.0, gradients=True, kinetic_reference="point")}
            tm, to = [], {k: [] for k in cfgs}
            cm, co = [], {k: [] for k in cfgs}             # CPU times (user + sys)
            fields = {}
            with single_threaded_blas():
                for k, cfg in cfgs.items():
                    ours_once(h5, view, pts, lo, hi, cfg)                             # warm-up
                for _ in range(a.repeats):
                    dt, dc = run_mercury(a.mercury, folder, name, view, w, n, zlim, lo, hi, out)
                    tm.append(dt); cm.append(dc)
                    for k, cfg in cfgs.items():
                        dt, dc, v = ours_once(h5, view, pts, lo, hi, cfg)
                        to[k].append(dt); co[k].append(dc)
                        fields[k] = v
            check = compare_fields(names, stat, fields["point"], view)
            row = {"tile": nt, "view": view, "particles": int(P["id"].size), "contacts": int(C["id1"].size),
                   "mercury_rows": nrows, "mercury_contacts": ncont, "points": [int(v.size) for v in pts if v is not None],
                   "mercury_s": float(np.median(tm)), "ours_view_s": float(np.median(to["view"])),
                   "ours_point_s": float(np.median(to["point"])),
                   "ratio_view": float(np.median(to["view"]) / np.median(tm)),
                   "ratio_point": float(np.median(to["point"]) / np.median(tm)),
                   "mercury_all": tm, "ours_view_all": to["view"], "ours_point_all": to["point"],
                   "mercury_cpu_s": float(np.median(cm)), "ours_view_cpu_s": float(np.median(co["view"])),
                   "ours_point_cpu_s": float(np.median(co["point"])),
                   "cpu_ratio_view": float(np.median(co["view"]) / np.median(cm)),
                   "cpu_ratio_point": float(np.median(co["point"]) / np.median(cm)), **check}
            results.append(row)
            print("tile %d %-7s N=%6d  MercuryCG %.3f s  ours(view) %.3f s (%.2fx)  ours(point) %.3f s (%.2fx)"
                  "  CPU: %.2fx / %.2fx  %s" % (
                      nt, view, row["particles"], row["mercury_s"], row["ours_view_s"], row["ratio_view"],
                      row["ours_point_s"], row["ratio_point"], row["cpu_ratio_view"], row["cpu_ratio_point"], check),
                  flush=True)
    if a.no_write:
        return 0
    cmd = "benchmarks/cg_mercury.py %s --mercury MercuryCG --frame %d --tile %s --width %g --repeats %d --views %s" % (
        shown(a.run), a.frame, " ".join(map(str, a.tile)), w, a.repeats, " ".join(a.views))
    from screenlib.xdmf import write_text_atomic
    write_text_atomic(JSON, json.dumps({"machine": start, "command": cmd, "rows": results}, indent=1) + "\n")
    write_page(DOC, "mercury", page(results, start, cmd, a))
    print("written: %s, %s" % (os.path.relpath(DOC, ROOT), os.path.relpath(JSON, ROOT)))
    return 0


def compare_fields(cols, stat, view, kind):
    """max |ours - MercuryCG| / max |MercuryCG| of the density and the contact stress zz at
    MercuryCG's points (ours: kinetic_reference "point"; |values|: the sign conventions of the
    stress differ)."""
    if not cols:
        return {}
    f = view.fields
    keys = [c for c in ("x", "y", "z") if c in cols]
    coord = [stat[:, cols[c][0]] for c in keys]
    ix = [np.searchsorted(np.unique(v), v) for v in coord]
    shape = tuple(np.unique(v).size for v in coord)
    out = {}
    for cname, ours, comp in (("Density", np.asarray(f.density), None),
                              ("ContactStress", np.asarray(f.contact_stress)[..., 2, 2], 8)):
        if cname not in cols:
            continue
        ref = stat[:, cols[cname][0 if comp is None else comp]]
        o = ours.reshape(shape)[tuple(ix)] if len(shape) > 1 else ours[ix[0]]
        scale = np.max(np.abs(ref)) or 1.0
        out["maxdiff_" + cname] = float(np.max(np.abs(np.abs(o) - np.abs(ref))) / scale)
    return out


def page(rows, start, cmd, a):
    lines = [machine_header(start, __file__), "",
             "Command: `%s` (MercuryCG built as the project's MercuryCG anchor says: kuwt/MercuryDPM_fork, "
             "Release).  Kernel: Gaussian, w = %g mm, cut at 3w; medians of %d alternating repeats after a "
             "warm-up.  MercuryCG: the whole process; ours: open the run file + read the frame + the CG, in one "
             "process.  ratio = ours / MercuryCG (< 1: ours faster), by wall time and by CPU time (user + sys: "
             "MercuryCG's child process, ours `time.process_time`; medians)." % (cmd, 1e3 * a.width, a.repeats), "",
             "| frame | view | particles | points | MercuryCG [s] | ours, default (`view`) [s] | ratio | ours, `point` (eq. 5.7) [s] | ratio | CPU ratio: default / `point` | density, contact stress zz: max diff / max |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        pts = " x ".join(map(str, r["points"]))
        chk = "%.1e, %.1e" % (r.get("maxdiff_Density", np.nan), r.get("maxdiff_ContactStress", np.nan))
        lines.append("| %s | %s | %d | %s | %.4f | %.4f | **%.2f** | %.4f | **%.2f** | %.2f / %.2f | %s |" % (
            "as run" if r["tile"] == 1 else "tiled %dx%d" % (r["tile"], r["tile"]), r["view"], r["particles"], pts,
            r["mercury_s"], r["ours_view_s"], r["ratio_view"], r["ours_point_s"], r["ratio_point"],
            r["cpu_ratio_view"], r["cpu_ratio_point"], chk))
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
