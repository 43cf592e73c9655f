"""The facet-edge artefact (issue 3): measured for screen.surface = "facets" and "boxes".

    /usr/bin/python3 benchmarks/facet_artefact.py [--quick] [--out docs/facet-artefact.md]

(run with PYTHONPATH=<project>; every YADE measurement runs in its own clean child process with
one thread and a timeout.)  It measures, with real YADE:

1. the restitution of a 3 mm bead hitting the plate at 1 m/s (tests/yade_drivers/restitution.py)
   on a bar, on the facets' diagonal and on a seam where two bodies meet, for both surfaces,
   with the largest number of simultaneous contacts;
2. the area-averaged normal restitution: the same impact at random points of the solid part
   of one pitch cell (the same points for both surfaces);
3. a flowing bed: examples/small_strip.toml run with each surface (alternately, twice each,
   same session): the fraction of sphere-screen contacts that are duplicates (a sphere touching
   two screen bodies with normals within 2 degrees) and the wall and CPU time per step;
4. the geometry: internal edge (seam) length per pitch cell and the solid area within the
   measured contact band of a seam (pure numpy).

It prints its figures and writes the markdown table and verdict to docs/facet-artefact.md.
"""
import argparse
import json
import math
import os
import sys
import tempfile
import time

import numpy as np

from _harness import ROOT, emit, machine, yade_child
SMALL = os.path.join(ROOT, "examples", "small_strip.toml")
DUP_DEG = 2.0          # two screen contacts of one sphere closer than this in normal: a duplicate


def run_child(args, timeout):
    """One YADE measurement in its own clean child process with one thread."""
    return yade_child(args, threads=1, timeout=timeout)


# ---------------------------------------------------------------- child: random impacts
def impacts_main(n, seed):
    """Random impact points on the solid part of an interior pitch cell, both surfaces."""
    sys.path.insert(0, ROOT)
    from screenlib import config as C
    from screenlib import geometry as geo
    from screenlib import scene
    from screenlib.yadeenv import import_yade
    yade = import_yade(threads=1)
    from yade import utils
    W = yade.wrapper
    O = W.Omega()
    cfg = C.from_flat({"dt_safety": 0.5})
    R = cfg.feed.d_small_m / 2
    a, b = cfg.screen.aperture_m, cfg.screen.bar_m
    p = a + b
    L = 5 * p + b
    bars, _ = geo.hole_layout(L, a, b)
    x0, y0 = bars[2][0], bars[2][0]
    rng = np.random.default_rng(seed)
    pts = []
    while len(pts) < n:                     # uniform on the cell minus its hole
        q = rng.random(2) * p
        if not (q[0] > b and q[1] > b):
            pts.append((x0 + q[0], y0 + q[1]))

    def one(xy, surface):
        O.reset()
        mp, ms, ip2 = scene.materials(cfg, yade)
        collider, loop = scene.contact_engines(cfg, yade, ip2, verlet=0.25 * cfg.feed.d_small_m)
        O.engines = [W.ForceResetter(), collider, loop, W.NewtonIntegrator(damping=0.0, gravity=(0, 0, 0))]
        if surface == "boxes":
            cen, half = geo.plate_boxes(L, L, a, b, b)
            O.bodies.append([utils.box(tuple(map(float, c)), tuple(map(float, h)), fixed=True,
                                       material=ms, mask=scene.SCREEN_MASK) for c, h in zip(cen, half)])
        else:
            O.bodies.append([utils.facet([tuple(map(float, v)) for v in t], fixed=True, material=ms,
                                         mask=scene.SCREEN_MASK) for t in geo.perforated_plate(L, L, a, b)])
        s = O.bodies.append(utils.sphere((xy[0], xy[1], R + 1e-5), R, material=mp, mask=scene.SPHERE_MASK))
        O.bodies[s].state.vel = (0, 0, -1.0)
        O.dt = 0.5 * utils.PWaveTimeStep()
        started, nmax = False, 0
        for _ in range(100000):
            O.run(1, True)
            k = sum(1 for i in O.interactions.all(True) if i.phys.normalForce.norm() > 0)
            nmax = max(nmax, k)
            if k and not started:
                started = True
            elif started and k == 0:
                break
        return abs(O.bodies[s].state.vel[2]), nmax

    out = {"n": n, "points": pts}
    for surface in ("facets", "boxes"):
        es, ns = [], []
        for xy in pts:
            e, k = one(xy, surface)
            es.append(e)
            ns.append(k)
        out[surface] = {"e": es, "contacts": ns}
    emit(out)


# ---------------------------------------------------------------- child: flowing bed
def bed_main(surface, duration, sample_from, sample_every):
    sys.path.insert(0, ROOT)
    from screenlib import config as C
    from screenlib import scene
    from screenlib.yadeenv import import_yade
    yade = import_yade(threads=1)
    O = yade.wrapper.Omega()
    Sphere = yade.wrapper.Sphere
    cfg = C.load(SMALL, {"surface": surface, "duration_s": duration, "progress_every_s": 1e9,
                         "checkpoint_every_frames": 0})
    tmp = tempfile.mkdtemp(prefix="sf_artefact_")
    sess = scene.build(cfg, os.path.join(tmp, "bed.h5"), yade, quiet=True)
    sess.export()
    cos_lim = math.cos(math.radians(DUP_DEG))
    wall = cpu = 0.0
    steps = 0
    n_contacts = n_extra = n_spheres = n_spheres_dup = n_multi_normal = 0
    samples = 0
    t_next = sample_from
    while O.time < duration - 0.5 * O.dt:
        t_stop = min(duration, t_next)
        k = max(1, int(round((t_stop - O.time) / O.dt)))
        w0, c0 = time.perf_counter(), time.process_time()
        O.run(k, True)
        wall += time.perf_counter() - w0
        cpu += time.process_time() - c0
        steps += k
        if sess.error or sess.state.guard_message:
            raise RuntimeError(sess.error or sess.state.guard_message)
        if O.time >= t_next - 0.5 * O.dt:
            t_next += sample_every
            samples += 1
            per = {}
            for i in O.interactions.all(True):
                fn = i.phys.normalForce
                if fn.norm() <= 0:
                    continue
                s1 = O.bodies[i.id1].shape.__class__ is Sphere
                s2 = O.bodies[i.id2].shape.__class__ is Sphere
                if s1 == s2:
                    continue
                n = i.geom.normal
                per.setdefault(i.id2 if s2 else i.id1, []).append((n[0], n[1], n[2]))
            for sid, normals in per.items():
                nv = np.array(normals)
                nv /= np.linalg.norm(nv, axis=1)[:, None]
                # greedy clusters of normals within DUP_DEG: extra contacts = contacts - clusters
                clusters = []
                for v in nv:
                    if not any(float(v @ c) >= cos_lim for c in clusters):
                        clusters.append(v)
                n_contacts += len(nv)
                n_extra += len(nv) - len(clusters)
                n_spheres += 1
                n_spheres_dup += int(len(nv) > len(clusters))
                n_multi_normal += int(len(clusters) > 1)
    sess._export(final=True)
    mb = sess.mass_balance()
    sess.writer.set_status("finished")
    sess.writer.close()
    emit({
        "surface": surface, "steps": steps, "wall_s": wall, "cpu_s": cpu,
        "wall_per_step_us": 1e6 * wall / steps, "cpu_per_step_us": 1e6 * cpu / steps,
        "screen_bodies": len(sess.screen_ids), "samples": samples,
        "screen_contacts": n_contacts, "extra_contacts": n_extra,
        "spheres_on_screen": n_spheres, "spheres_with_duplicate": n_spheres_dup,
        "spheres_touching_two_planes": n_multi_normal,
        "particles": mb["present"], "fed": mb["fed"], "passed": mb["passed"],
        "mass_ok": mb["ok"]})


# ---------------------------------------------------------------- geometry (pure numpy)
def band_fraction(rects, seg, width, n=200000, seed=0):
    """Fraction of the area of rectangles `rects` (one pitch cell) within `width` of any of the
    segments `seg` (k, 2, 2): Monte Carlo on uniform points."""
    rng = np.random.default_rng(seed)
    ar = (rects[:, 2] - rects[:, 0]) * (rects[:, 3] - rects[:, 1])
    k = rng.choice(len(rects), size=n, p=ar / ar.sum())
    u = rng.random((n, 2))
    P = np.c_[rects[k, 0] + u[:, 0] * (rects[k, 2] - rects[k, 0]), rects[k, 1] + u[:, 1] * (rects[k, 3] - rects[k, 1])]
    dmin = np.full(n, np.inf)
    for (ax, ay), (bx, by) in seg:
        d = np.array([bx - ax, by - ay])
        t = np.clip(((P[:, 0] - ax) * d[0] + (P[:, 1] - ay) * d[1]) / (d @ d), 0, 1)
        dist = np.hypot(P[:, 0] - ax - t * d[0], P[:, 1] - ay - t * d[1])
        dmin = np.minimum(dmin, dist)
    return float(np.mean(dmin <= width))


def geometry_figures(bands):
    """Edge length per pitch cell and the solid area near an internal edge, both surfaces, on a
    plate of 5 x 5 pitches, counted in its interior pitch cell (2, 2)."""
    sys.path.insert(0, ROOT)
    from screenlib import geometry as geo
    a, b = 3.5e-3, 1e-3
    p = a + b
    L = 5 * p + b
    bars, _ = geo.hole_layout(L, a, b)
    x0 = bars[2][0]
    cell = (x0, x0, x0 + p, x0 + p)

    def clip(r):
        r = np.c_[np.maximum(r[:, 0], cell[0]), np.maximum(r[:, 1], cell[1]),
                  np.minimum(r[:, 2], cell[2]), np.minimum(r[:, 3], cell[3])]
        return r[(r[:, 2] > r[:, 0] + 1e-12) & (r[:, 3] > r[:, 1] + 1e-12)]

    def seams(r):
        """Shared edges of rectangles as segments."""
        out = []
        for i in range(len(r)):
            for j in range(len(r)):
                if i == j:
                    continue
                if abs(r[i, 2] - r[j, 0]) < 1e-12:
                    lo, hi = max(r[i, 1], r[j, 1]), min(r[i, 3], r[j, 3])
                    if hi > lo:
                        out.append(((r[i, 2], lo), (r[i, 2], hi)))
                if abs(r[i, 3] - r[j, 1]) < 1e-12:
                    lo, hi = max(r[i, 0], r[j, 0]), min(r[i, 2], r[j, 2])
                    if hi > lo:
                        out.append(((lo, r[i, 3]), (hi, r[i, 3])))
        return out

    fr = geo.plate_rectangles(L, L, a, b)
    f_seg = seams(fr) + [((x_0, y_0), (x_1, y_1)) for x_0, y_0, x_1, y_1 in fr]   # + diagonals
    br = geo.plate_box_rects(L, L, a, b)
    b_seg = seams(br)
    solid = clip(fr)

    def seg_len_in_cell(seg):
        tot = 0.0
        for (ax, ay), (bx_, by_) in seg:
            mx, my = 0.5 * (ax + bx_), 0.5 * (ay + by_)
            if cell[0] <= mx < cell[2] and cell[1] <= my < cell[3]:
                tot += math.hypot(bx_ - ax, by_ - ay)
        return tot
    out = {"solid_area_mm2": float(np.sum((solid[:, 2] - solid[:, 0]) * (solid[:, 3] - solid[:, 1]))) * 1e6,
           "facets_edge_mm_per_cell": 1e3 * seg_len_in_cell(f_seg),
           "boxes_seam_mm_per_cell": 1e3 * seg_len_in_cell(b_seg)}
    for w in bands:
        out["facets_band_%.1f" % (w * 1e3)] = band_fraction(solid, f_seg, w)
        out["boxes_band_%.1f" % (w * 1e3)] = band_fraction(solid, b_seg, w)
    # the full thesis screen, for the record
    out["thesis_facets_edge_m"] = geo.facet_edge_length(0.45, 0.308, a, b)
    out["thesis_boxes_seam_m"] = geo.seam_length(geo.plate_box_rects(0.45, 0.308, a, b))
    out["thesis_facets"] = len(geo.perforated_plate(0.45, 0.308, a, b))
    out["thesis_boxes"] = len(geo.plate_box_rects(0.45, 0.308, a, b))
    return out


# ---------------------------------------------------------------- report
def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="fewer impacts, one bed run per surface")
    ap.add_argument("--out", default=os.path.join(ROOT, "docs", "facet-artefact.md"))
    ap.add_argument("--child", default="")
    ap.add_argument("--surface", default="facets")
    ap.add_argument("--duration", type=float, default=0.4)
    ap.add_argument("--n", type=int, default=60)
    a = ap.parse_args()
    if a.child == "impacts":
        return impacts_main(a.n, 7)
    if a.child == "bed":
        return bed_main(a.surface, a.duration, 0.1, 0.01)
    me = os.path.abspath(__file__)
    t0 = time.time()
    res = run_child([os.path.join(ROOT, "tests", "yade_drivers", "restitution.py"), "0.5"], 600)
    print("restitution:", json.dumps(res["surfaces"]), flush=True)
    n_imp = 20 if a.quick else a.n
    imp = run_child([me, "--child", "impacts", "--n", str(n_imp)], 1200)
    for s in ("facets", "boxes"):
        e = np.array(imp[s]["e"])
        print("impacts %s: mean e %.4f (min %.4f), %d of %d with 2+ contacts" % (
            s, e.mean(), e.min(), sum(k > 1 for k in imp[s]["contacts"]), len(e)), flush=True)
    reps = 1 if a.quick else 2
    beds = {"facets": [], "boxes": []}
    for _ in range(reps):
        for s in ("facets", "boxes"):                  # alternate: same load on the machine
            r = run_child([me, "--child", "bed", "--surface", s, "--duration", str(a.duration)], 900)
            beds[s].append(r)
            print("bed %s: %s" % (s, json.dumps(r)), flush=True)
    # contact band: the offset from the edge where e is back to the bar value (restitution driver)
    geom = geometry_figures((0.1e-3, 0.2e-3))
    print("geometry:", json.dumps(geom), flush=True)

    S = res["surfaces"]
    m = machine()
    lines = ["# The facet-edge artefact: facets vs boxes", "",
             "Written by `benchmarks/facet_artefact.py` on %s (%s, %d CPUs, shared with other jobs), "
             "%s, YADE 2023.02a, one thread, dt = 0.5 x PWave; %.0f s." % (
                 m["host"], m["cpu"], m["cpus"], m["date"][:10], time.time() - t0), "",
             "`screen.surface = \"facets\"` builds the plate from triangles (two per rectangle of "
             "`geometry.plate_rectangles`); `\"boxes\"` from YADE `Box` bodies (full-length bar rows "
             "plus the pieces between holes, `geometry.plate_box_rects`; walls as slabs).  A sphere "
             "near an edge shared by two coplanar bodies touches both (each body's closest point), "
             "which doubles the contact stiffness and damping.", "",
             "## 1. Restitution of a 3 mm bead at 1 m/s (target 0.2)", "",
             "| impact point | facets: e | contacts | boxes: e | contacts |", "|---|---|---|---|---|"]
    names = {"bar": "bar, away from every edge", "diagonal": "the facets' rectangle diagonal (inside a row box)",
             "seam": "seam: piece between holes meets the bar row"}
    for k in ("bar", "diagonal", "seam"):
        lines.append("| %s | %.3f | %d | %.3f | %d |" % (
            names[k], S["facets"][k]["e"], S["facets"][k]["contacts"], S["boxes"][k]["e"], S["boxes"][k]["contacts"]))
    lines += ["", "Distance from the shared edge (facets: the diagonal; boxes: the seam) and e:", "",
              "| distance [mm] | 0 | 0.1 | 0.2 | 0.3 | 0.4 |", "|---|---|---|---|---|---|",
              "| facets, diagonal | %.3f | %s |" % (S["facets"]["diagonal"]["e"], " | ".join(
                  "%.3f" % res["wall_offset_mm"][k] for k in ("0.1", "0.2", "0.3", "0.4"))),
              "| boxes, seam | %.3f | %s |" % (S["boxes"]["seam"]["e"], " | ".join(
                  "%.3f" % res["boxes_seam_offset_mm"][k] for k in ("0.1", "0.2", "0.3", "0.4"))), ""]
    ef, eb = np.array(imp["facets"]["e"]), np.array(imp["boxes"]["e"])
    mf = sum(k > 1 for k in imp["facets"]["contacts"])
    mbx = sum(k > 1 for k in imp["boxes"]["contacts"])
    lines += ["## 2. Area-averaged normal restitution", "",
              "The same impact at %d random points, uniform on the solid part of one interior pitch "
              "cell (the same points for both surfaces; the normal velocity ratio)." % len(ef), "",
              "| | facets | boxes |", "|---|---|---|",
              "| mean e (target 0.2) | %.3f | %.3f |" % (ef.mean(), eb.mean()),
              "| lowest e | %.3f | %.3f |" % (ef.min(), eb.min()),
              "| impacts with 2+ contacts | %d of %d | %d of %d |" % (mf, len(ef), mbx, len(eb)), ""]
    lines += ["## 3. Geometry: internal edges", "",
              "| | facets | boxes |", "|---|---|---|",
              "| internal edge length per pitch cell [mm] | %.2f | %.2f |" % (
                  geom["facets_edge_mm_per_cell"], geom["boxes_seam_mm_per_cell"]),
              "| solid area within 0.1 mm of one | %.1f %% | %.1f %% |" % (
                  100 * geom["facets_band_0.1"], 100 * geom["boxes_band_0.1"]),
              "| solid area within 0.2 mm of one | %.1f %% | %.1f %% |" % (
                  100 * geom["facets_band_0.2"], 100 * geom["boxes_band_0.2"]),
              "| thesis screen 450 x 308 mm: plate bodies | %d | %d |" % (geom["thesis_facets"], geom["thesis_boxes"]),
              "| thesis screen: internal edge length [m] | %.1f | %.1f |" % (
                  geom["thesis_facets_edge_m"], geom["thesis_boxes_seam_m"]), ""]

    def med(s, k):
        return float(np.median([r[k] for r in beds[s]]))
    ratio_wall = [rb["wall_per_step_us"] / rf["wall_per_step_us"] for rf, rb in zip(beds["facets"], beds["boxes"])]
    ratio_cpu = [rb["cpu_per_step_us"] / rf["cpu_per_step_us"] for rf, rb in zip(beds["facets"], beds["boxes"])]
    lines += ["## 4. Flowing bed (examples/small_strip.toml, %.2f s)" % a.duration, "",
              "Strip 90 x 22.5 mm, periodic across, initial bed of 150 + the feed (511 /s), 4 Hz / "
              "1 mm vertical, moving screen, export every 0.02 s.  Contacts sampled every 0.01 s from "
              "t = 0.1 s.  A duplicate is a sphere-screen contact whose sphere has another screen "
              "contact with a normal within %g degrees; 'extra' counts one per duplicate pair.  "
              "%d run(s) per surface, alternated; time per step over the whole run." % (DUP_DEG, reps), "",
              "| | facets | boxes |", "|---|---|---|",
              "| screen bodies | %d | %d |" % (beds["facets"][0]["screen_bodies"], beds["boxes"][0]["screen_bodies"]),
              "| sphere-screen contacts sampled | %d | %d |" % (
                  beds["facets"][0]["screen_contacts"], beds["boxes"][0]["screen_contacts"])]
    for s in ("facets", "boxes"):
        r = beds[s][0]
        r["dup_frac"] = r["extra_contacts"] / max(1, r["screen_contacts"])
        r["sph_frac"] = r["spheres_with_duplicate"] / max(1, r["spheres_on_screen"])
    lines += ["| extra (duplicate) contacts / all screen contacts | %.1f %% | %.1f %% |" % (
                  100 * beds["facets"][0]["dup_frac"], 100 * beds["boxes"][0]["dup_frac"]),
              "| spheres on the screen with a duplicate contact | %.1f %% | %.1f %% |" % (
                  100 * beds["facets"][0]["sph_frac"], 100 * beds["boxes"][0]["sph_frac"]),
              "| wall time per step [us] (median) | %.0f | %.0f |" % (
                  med("facets", "wall_per_step_us"), med("boxes", "wall_per_step_us")),
              "| CPU time per step [us] (median) | %.0f | %.0f |" % (
                  med("facets", "cpu_per_step_us"), med("boxes", "cpu_per_step_us")),
              "| passed (small, large) | %s | %s |" % (beds["facets"][0]["passed"], beds["boxes"][0]["passed"]),
              "| mass balance | %s | %s |" % (beds["facets"][0]["mass_ok"], beds["boxes"][0]["mass_ok"]), "",
              "Time per step, boxes / facets: wall %s, CPU %s." % (
                  ", ".join("%.2f" % x for x in ratio_wall), ", ".join("%.2f" % x for x in ratio_cpu)), ""]
    lines += ["## 5. What else differs between the surfaces", "",
              "YADE derives two pair parameters from the contact geometry's reference radii: "
              "`Ig2_Facet_Sphere_ScGeom` sets refR1 = 2 r, refR2 = r, `Ig2_Box_Sphere_ScGeom` "
              "refR1 = refR2 = r.  `Ip2_FrictMat_FrictMat_MindlinPhys` then uses R = refR1 refR2 / "
              "(refR1 + refR2) for the Hertz coefficient kno ~ sqrt(R) (facets 2r/3, boxes r/2: "
              "boxes 0.866 x the facets' normal stiffness; both below the sphere-plane Hertz value "
              "R = r) and the rolling limit maxBendPl = eta (refR1 + refR2) / 2 (facets 1.5 eta r, "
              "boxes eta r, the same as between two equal beads).  The restitution does not depend "
              "on kno (the damping is a fraction of the critical one), the contact duration does "
              "(~ kno^-2/5: 6 %% longer on boxes).  The flowing beds differ (sampled spheres "
              "touching the screen %d vs %d, passed %s vs %s); the double contacts, these two "
              "parameters and the divergence of chaotic trajectories all contribute, not separated "
              "here; "
              "`tests/test_yade_scene.py::test_box_and_facet_contact_parameters_differ` checks the "
              "parameters." % (beds["facets"][0]["spheres_on_screen"], beds["boxes"][0]["spheres_on_screen"],
                               beds["facets"][0]["passed"], beds["boxes"][0]["passed"]), ""]
    fixed = (abs(S["boxes"]["diagonal"]["e"] / 0.2 - 1) < 0.1 and S["boxes"]["diagonal"]["contacts"] == 1
             and abs(S["boxes"]["bar"]["e"] / 0.2 - 1) < 0.1)
    cheap = float(np.median(ratio_wall)) <= 1.2
    verdict = "boxes" if fixed and cheap else "facets"
    lines += ["## Verdict", "",
              "Default `screen.surface = \"%s\"`.  Boxes %s the diagonal artefact (e = %.3f with one "
              "contact where facets give %.3f with two), cut the internal edge length per pitch cell "
              "from %.1f mm to %.1f mm and the duplicate screen contacts in a flowing bed from %.1f %% "
              "to %.1f %%, at %.2f x the wall time per step of facets (%s 1.2).  Residual artefact: "
              "the seams where a piece between two holes meets a bar row (and the cuts of the rows "
              "in periodic cells), %.0f-%.0f %% of the solid area within 0.1-0.2 mm of one, where e "
              "drops to %.3f as on the facets' diagonal." % (
                  verdict, "remove" if fixed else "do not remove", S["boxes"]["diagonal"]["e"],
                  S["facets"]["diagonal"]["e"], geom["facets_edge_mm_per_cell"],
                  geom["boxes_seam_mm_per_cell"], 100 * beds["facets"][0]["dup_frac"],
                  100 * beds["boxes"][0]["dup_frac"], float(np.median(ratio_wall)),
                  "<=" if cheap else ">", 100 * geom["boxes_band_0.1"], 100 * geom["boxes_band_0.2"],
                  S["boxes"]["seam"]["e"]), ""]
    text = "\n".join(lines)
    os.makedirs(os.path.dirname(a.out), exist_ok=True)
    tmp = a.out + ".tmp"
    with open(tmp, "w") as fh:
        fh.write(text)
    os.replace(tmp, a.out)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
