"""Issue 18's remaining parity gap, separated: the tangential law (a flat deck, no plate edges)
against the plate (the perforated deck), on both engines.

    .venv/bin/python benchmarks/flat_deck.py incline [--out runs/flat/incline]   # one bead, both engines
    .venv/bin/python benchmarks/flat_deck.py run --engine yade --surfaces flat,plate --seeds 1,2,3
    .venv/bin/python benchmarks/flat_deck.py run --engine liggghts --surfaces flat,plate --seeds 1,2,3
    .venv/bin/python benchmarks/flat_deck.py run --engine liggghts --surfaces flat --out runs/flat_damp \
        --set restitution_pp=0.0693 --set restitution_ps=0.1635       # YADE's damping coefficients
    .venv/bin/python benchmarks/flat_deck.py compare --variant runs/flat_damp:yade-damping   # -> docs/flat-deck.json

    .venv/bin/python benchmarks/flat_deck.py seams --set duration_s=0.45   # YADE, 6 x 6 deck boxes

(the runs of docs/engines.md: every `run` with `--set duration_s=0.45`, compared over 0.2-0.45 s)

`incline`: one bead on the flat deck (screen.surface = "flat", examples/study_strip.toml's strip,
no vibration) at 65 deg, steeper than atan(3.5 mu_ps) = 60.3 deg, where a sphere slides: its
acceleration along the slope is g (sin a - mu cos a) (Coulomb on the sliding contact); and at
20 deg, where it rolls without slip against the rolling torque mu_r R F_n: (5/7) g (sin a -
mu_r cos a) (a solid sphere, I = 2/5 m R^2).  The acceleration is the least-squares slope of the
bead's u_x(t) over the frames after its last flight (the fall, the hops after landing).

`run`: the study strip (examples/study_strip.toml: periodic in x and y, 700 beads, 4 Hz / 1 mm)
with the frame method (a static deck, g(t)) on the flat deck (`flat`) or the perforated
plate of Box pieces / its mesh (`plate`), one run at a time.  `compare`: per run the bed's
mean velocity relative to the deck, h (solid volume / (area x 0.55): fixed by the closed
inventory) and the bed's centre-of-mass height z_c (its dilation: the thickness measure here), the base slip velocity (the mean u_x relative to
the deck of the beads touching it, centre within 1.05 radii of the moving deck), phi(z), u_x(z) (Gaussian CG, w = 3 mm,
over the whole strip) over t0 <= t <= t1; per engine and surface the seed mean and standard deviation;
the engine difference against 2 sqrt(s_Y^2/n_Y + s_L^2/n_L).  The drift of <V> (least squares over the
window, one vibration period) gives the deck's effective friction on the bed from the momentum
balance of the periodic cell, M d<V>/dt = M g sin a - F_base: mu_base = tan a - (d<V>/dt) / (g cos a)
(on the flat deck, where nothing passes; on the plate the re-fed beads add a small term).  Runs go to runs/flat/ENGINE/.
"""
import argparse
import glob
import json
import math
import os
import subprocess
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

TOML = "examples/study_strip.toml"
SURFACES = {"flat": ["surface=flat", "method=frame"], "plate": ["method=frame"]}
G = 9.81
# one bead: (inclination [deg], regime); the sliding one is steeper than atan(3.5 mu_ps)
INCLINES = ((65.0, "slide"), (20.0, "roll"))
PHI_BULK = 0.55     # h = solid volume / (area x 0.55), as postproc.steady
D_MEAN = 4e-3       # thesis Table 4.1


def incline_sets(angle, duration=0.12):
    """The --set list of the one-bead run on the flat deck at `angle` degrees."""
    return ["surface=flat", "method=frame", "amplitude_m=0", "initial_particles=1",
            "inclination_deg=%g" % angle, "duration_s=%g" % duration, "every_s=0.002",
            "checkpoint_every_frames=0", "progress_every_s=1e9", "contacts=false"]


def expected_acceleration(cfg, angle, regime):
    """g (sin a - mu_ps cos a) sliding (Coulomb); (5/7) g (sin a - mu_r cos a) rolling without
    slip against the torque mu_r R F_n (I = 2/5 m R^2; Ai et al. 2011, model A)."""
    a = math.radians(angle)
    m = cfg["material"]
    if regime == "slide":
        return G * (math.sin(a) - m["friction_ps"] * math.cos(a))
    return 5.0 / 7.0 * G * (math.sin(a) - m["rolling_friction"] * math.cos(a))


def bead_acceleration(path, gap=1e-5):
    """(acceleration along the slope [m/s^2], its standard error, the run's configuration) of
    the one bead of a run file: the least-squares slope of u_x(t) over the frames after its last
    flight (its surface more than `gap` above the deck: the fall and the hops after landing)."""
    from postproc.io import open_run
    with open_run(path) as run:
        t, u, off = [], [], []
        for fr in run.frames(screen=True):
            if fr.n_particles == 1:
                P = fr.particles
                t.append(fr.time)
                u.append(float(P["vel"][0, 0]))
                off.append(float(P["pos"][0, 2] - P["radius"][0]) > gap)
        cfg = run.config
    t, u, off = np.array(t), np.array(u), np.array(off)
    first = (np.flatnonzero(off)[-1] + 2) if off.any() else 0
    if len(t) - first < 5:
        raise ValueError("%s: the bead was on the deck for fewer than 5 frames" % path)
    k = np.arange(len(t)) >= first
    A = np.c_[t[k], np.ones(k.sum())]
    coef = np.linalg.lstsq(A, u[k], rcond=None)[0]
    s2 = float(np.sum((u[k] - A @ coef) ** 2)) / max(k.sum() - 2, 1)
    se = math.sqrt(s2 / max(np.sum((t[k] - t[k].mean()) ** 2), 1e-300))
    return float(coef[0]), se, cfg


def run_cmd(engine, out, sets):
    return [sys.executable, "-m", "screenflow.cli", "run", os.path.join(ROOT, TOML), "--out", out,
            "--set", "engine=%s" % engine] + sum((["--set", s] for s in sets), [])


def cmd_incline(a):
    res = []
    for engine in a.engines.split(","):
        for angle, regime in INCLINES:
            d = os.path.join(a.out, engine, "a%g" % angle)
            if a.reuse and os.path.exists(os.path.join(d, "run.h5")):
                p = subprocess.CompletedProcess([], 0)
            else:
                p = subprocess.run(run_cmd(engine, d, incline_sets(angle)), cwd=ROOT, capture_output=True,
                                   text=True, env=dict(os.environ, PYTHONPATH=ROOT))
            if p.returncode != 0:
                raise SystemExit("flat_deck incline: %s at %g deg failed: %s" % (engine, angle, p.stderr[-500:]))
            acc, se, cfg = bead_acceleration(os.path.join(d, "run.h5"))
            exp = expected_acceleration(cfg, angle, regime)
            res.append({"engine": engine, "angle_deg": angle, "regime": regime, "a_m_s2": acc,
                        "a_se": se, "expected_m_s2": exp, "rel_error": acc / exp - 1})
            print("flat_deck incline: %-8s %4.0f deg %-5s a = %.4f +- %.4f m/s^2, expected %.4f (%+.2f %%)" % (
                engine, angle, regime, acc, se, exp, 100 * (acc / exp - 1)), flush=True)
    return res


def cmd_seams(a):
    """A probe, not a configuration: YADE's flat deck with twice the seams along x and y (6 x 6
    boxes instead of 3 x 3 on the study strip), to see what the coplanar seams cost the bed."""
    from screenflow.launcher import SYSTEM_PYTHON, clean_env
    for seed in (int(s) for s in a.seeds.split(",")):
        d = run_dir(a.out, "yade", "flat", seed)
        args = [SYSTEM_PYTHON, "-s", os.path.join(ROOT, "benchmarks", "drivers", "flat_seams.py"),
                os.path.join(ROOT, TOML), "--out", d, "--quiet"]
        for v in SURFACES["flat"] + ["seed=%d" % seed, "engine=yade"] + list(a.set):
            args += ["--set", v]
        print("flat_deck seams: seed %d -> %s" % (seed, os.path.relpath(d, ROOT)), flush=True)
        rc = subprocess.call(args, cwd=ROOT, env=clean_env(1))
        print("flat_deck seams: rc %d" % rc, flush=True)


def run_dir(out, engine, surface, seed):
    return os.path.join(out, engine, "%s_s%d" % (surface, seed))


def cmd_run(a):
    from screenlib.schema import read_status
    for surface in a.surfaces.split(","):
        for seed in (int(s) for s in a.seeds.split(",")):
            d = run_dir(a.out, a.engine, surface, seed)
            h5 = os.path.join(d, "run.h5")
            if os.path.exists(h5) and read_status(h5) == "finished":
                print("flat_deck: %s finished, skipped" % h5, flush=True)
                continue
            cmd = run_cmd(a.engine, d, SURFACES[surface] + ["seed=%d" % seed] + list(a.set))
            if os.path.exists(h5):
                cmd.append("--resume")
            print("flat_deck: " + " ".join(cmd[2:]), flush=True)
            t = time.time()
            rc = subprocess.call(cmd, cwd=ROOT, env=dict(os.environ, PYTHONPATH=ROOT))
            print("flat_deck: rc %d, %.1f min" % (rc, (time.time() - t) / 60), flush=True)


def measure(path, t0, t1=None, width=3e-3):
    """The bed's measures over t0 <= t <= t1 (screen frame, the whole periodic strip)."""
    from postproc.cg.views import CGConfig, DepthProfile
    from postproc.io import open_run
    with open_run(path) as run:
        L, W, _, _ = run.plate
        rho = run.config["material"]["particle_density_kg_m3"]
        V, h, zc, slip, n_base, ts = [], [], [], [], [], []
        for fr in run.frames(t0=t0, t1=t1, screen=True):
            P = fr.particles
            r, u = P["radius"], P["vel"][:, 0]
            # lab frame (method = "frame" stores it too): the deck is at its displacement
            z = P["pos"][:, 2] - float(np.asarray(fr.screen["displacement"])[2])
            u_deck = float(np.asarray(fr.screen["velocity"])[0])
            m = rho * (4.0 / 3.0) * np.pi * r ** 3
            on = (z > -r) & (z < 0.2)          # on the deck (not passed, not flying off)
            V.append(float(np.sum(m[on] * u[on]) / np.sum(m[on])) - u_deck)   # relative to the deck
            h.append(float(np.sum(m[on]) / rho / (L * W * PHI_BULK)))
            zc.append(float(np.sum(m[on] * z[on]) / np.sum(m[on])))   # the bed's centre of mass
            base = on & (z < 1.05 * r)         # touching the deck (its mean surface z = 0)
            slip.append(float(np.mean(u[base]) - u_deck) if base.any() else float("nan"))
            n_base.append(int(base.sum()))
            ts.append(fr.time)
        z = np.arange(0.0, 0.03 + 1e-9, 5e-4)
        prof = DepthProfile(z, x_window=(0.0, L), y_window=(0.0, W),
                            config=CGConfig(width=width, cutoff=3.0, gradients=False))
        prof.compute_series(run.frames(t0=t0, t1=t1), keep_series=False)
        f = prof.fields
        out = {"path": os.path.relpath(path, ROOT), "seed": run.config["feed"]["seed"],
               "surface": run.config["screen"]["surface"], "engine": run.config.get("engine", "yade"),
               "t0": t0, "t1": t1, "t_last": float(run.times[-1]), "frames": len(ts),
               "V_m_s": float(np.mean(V)), "h_over_d": float(np.mean(h)) / D_MEAN,
               "zc_over_d": float(np.mean(zc)) / D_MEAN,
               "slip_m_s": float(np.nanmean(slip)), "base_beads": float(np.mean(n_base)),
               # the drift of <V> over the window (least squares, m/s per s): ~0 when steady
               "V_drift_m_s2": float(np.polyfit(ts, V, 1)[0]) if len(ts) > 2 else float("nan"),
               "inclination_deg": run.config["screen"]["inclination_deg"],
               "z": z.tolist(), "phi": np.asarray(f.volume_fraction).tolist(),
               "u_x": np.asarray(f.velocity)[:, 0].tolist()}
    return out


def _stats(vals):
    a = np.array(vals, float)
    return float(np.mean(a)), (float(np.std(a, ddof=1)) if len(a) > 1 else float("nan")), len(a)


def cmd_compare(a):
    groups = [(a.out, "")] + [tuple(v.split(":", 1)) for v in a.variant]
    rows = []
    for d, tag in groups:
        for path in sorted(glob.glob(os.path.join(d, "*", "*_s*", "run.h5"))):
            r = measure(path, a.t0, a.t1)
            r["group"] = r["engine"] + ("-" + tag if tag else "")
            rows.append(r)
            print("flat_deck: %-24s %-6s seed %d  <V> %.4f m/s  z_c/d %.3f  slip %.4f m/s  dV/dt %.3f m/s^2" % (
                r["group"], r["surface"], r["seed"], r["V_m_s"], r["zc_over_d"], r["slip_m_s"],
                r["V_drift_m_s2"]), flush=True)
    for r in rows:   # the bed's momentum balance in the periodic cell: M dV/dt = M g sin a - F_base
        ia = math.radians(r["inclination_deg"])
        r["mu_base"] = math.tan(ia) - r["V_drift_m_s2"] / (G * math.cos(ia))
    keys = ("V_m_s", "zc_over_d", "slip_m_s", "V_drift_m_s2", "mu_base")
    summary = {}
    for surface in sorted({r["surface"] for r in rows}):
        s = {}
        for group in sorted({r["group"] for r in rows if r["surface"] == surface}):
            g = [r for r in rows if r["surface"] == surface and r["group"] == group]
            s[group] = {k: _stats([r[k] for r in g]) for k in keys}
            phi, ux = np.array([r["phi"] for r in g]), np.array([r["u_x"] for r in g])
            s[group]["phi_mean"], s[group]["u_x_mean"] = phi.mean(0).tolist(), ux.mean(0).tolist()
            s[group]["phi_seed_rms"] = float(np.sqrt(np.mean(phi.std(0, ddof=1) ** 2))) if len(g) > 1 else None
            s[group]["u_x_seed_rms"] = float(np.sqrt(np.nanmean(ux.std(0, ddof=1) ** 2))) if len(g) > 1 else None
        diffs = {}
        # every group against YADE's defaults, and liggghts-TAG against yade-TAG (like for like)
        pairs = [(k, "yade") for k in s if k != "yade" and "yade" in s] + [
            (k, "yade" + k[len("liggghts"):]) for k in s if k.startswith("liggghts-") and "yade" + k[len("liggghts"):] in s]
        for group, ref in pairs:
            diff = {"reference": ref}
            for k in keys:
                (my, sy, ny), (ml, sl, nl) = s[ref][k], s[group][k]
                bound = 2 * math.sqrt((sy if ny > 1 else 0) ** 2 / ny + (sl if nl > 1 else 0) ** 2 / nl)
                diff[k] = {"minus_yade": ml - my, "relative": (ml - my) / my if my else None,
                           "bound_2se": bound if (ny > 1 or nl > 1) else None,
                           "beyond": bool(abs(ml - my) > bound) if (ny > 1 or nl > 1) else None}
            diff["phi_rms"] = float(np.sqrt(np.mean((np.array(s[group]["phi_mean"]) - s[ref]["phi_mean"]) ** 2)))
            diff["u_x_rms"] = float(np.sqrt(np.nanmean((np.array(s[group]["u_x_mean"]) - s[ref]["u_x_mean"]) ** 2)))
            diffs[group if ref == "yade" else "%s vs %s" % (group, ref)] = diff
        summary[surface] = {"groups": s, "against_yade": diffs}
    doc = {"what": "benchmarks/flat_deck.py compare: the study strip on the flat deck and the perforated plate, "
                   "both engines, frame method, t0 <= t <= t1", "t0": a.t0, "t1": a.t1,
           "runs": [{k: v for k, v in r.items() if k not in ("z", "phi", "u_x")} for r in rows],
           "summary": summary, "z": rows[0]["z"] if rows else []}
    if a.incline:
        with open(a.incline) as fh:
            doc["incline"] = json.load(fh)
    with open(a.json, "w") as fh:
        json.dump(doc, fh, indent=1)
    print("flat_deck: wrote %s" % os.path.relpath(a.json, ROOT))
    print(table(doc))
    return doc


def table(doc):
    """The markdown table of docs/engines.md: per surface and group, mean +- seed scatter (n)."""
    out = ["| deck | run | <V> [m/s] | base slip [m/s] | d<V>/dt [m/s^2] | mu_base | z_c / d |",
           "|---|---|---|---|---|---|---|"]
    for surface, S in doc["summary"].items():
        for group, g in S["groups"].items():
            cell = lambda k, f: ("%s +- %s (%d)" % (f % g[k][0], f % g[k][1], g[k][2]) if g[k][2] > 1
                                 else "%s (1)" % (f % g[k][0]))
            out.append("| %s | %s | %s | %s | %s | %s | %s |" % (
                surface, group, cell("V_m_s", "%.3f"), cell("slip_m_s", "%.3f"), cell("V_drift_m_s2", "%.2f"),
                cell("mu_base", "%.3f"), cell("zc_over_d", "%.3f")))
        for group, d in S["against_yade"].items():
            f = lambda k: "%+.1f %%%s" % (100 * d[k]["relative"], " (beyond)" if d[k]["beyond"] else " (within)")
            out.append("| %s | %s minus %s | %s | %s | | %+.3f%s | %s |" % (
                surface, group.split(" vs ")[0], d["reference"], f("V_m_s"), f("slip_m_s"), d["mu_base"]["minus_yade"],
                " (beyond)" if d["mu_base"]["beyond"] else " (within)", f("zc_over_d")))
    return "\n".join(out)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("incline")
    p.add_argument("--out", default=os.path.join(ROOT, "runs", "flat", "incline"))
    p.add_argument("--engines", default="yade,liggghts")
    p.add_argument("--json", default=os.path.join(ROOT, "runs", "flat", "incline.json"))
    p.add_argument("--reuse", action="store_true", help="measure the runs already in --out")
    p = sub.add_parser("run")
    p.add_argument("--engine", required=True, choices=("yade", "liggghts"))
    p.add_argument("--surfaces", default="flat,plate")
    p.add_argument("--seeds", default="1,2,3")
    p.add_argument("--set", action="append", default=[])
    p.add_argument("--out", default=os.path.join(ROOT, "runs", "flat"))
    p = sub.add_parser("seams")
    p.add_argument("--seeds", default="1")
    p.add_argument("--set", action="append", default=[])
    p.add_argument("--out", default=os.path.join(ROOT, "runs", "flat_seams"))
    p = sub.add_parser("compare")
    p.add_argument("--out", default=os.path.join(ROOT, "runs", "flat"))
    p.add_argument("--t0", type=float, default=0.2)
    p.add_argument("--t1", type=float, default=0.45)
    p.add_argument("--variant", action="append", default=[],
                   help="DIR:TAG, more runs (DIR/ENGINE/SURFACE_sN/run.h5) compared with YADE as ENGINE-TAG")
    p.add_argument("--incline", default=os.path.join(ROOT, "runs", "flat", "incline.json"))
    p.add_argument("--json", default=os.path.join(ROOT, "docs", "flat-deck.json"))
    a = ap.parse_args()
    if a.cmd == "incline":
        res = cmd_incline(a)
        with open(a.json, "w") as fh:
            json.dump(res, fh, indent=1)
    elif a.cmd == "run":
        cmd_run(a)
    elif a.cmd == "seams":
        cmd_seams(a)
    else:
        if not os.path.exists(a.incline):
            a.incline = None
        cmd_compare(a)
    return 0


if __name__ == "__main__":
    sys.exit(main())
