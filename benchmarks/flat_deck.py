"""Issue 18's remaining parity gap, separated: the tangential law (a flat deck, no plate edges)
against the plate (the perforated deck), on both engines.

    .venv/bin/python benchmarks/flat_deck.py incline [--out runs/flat/incline]   # one bead, both engines
    .venv/bin/python benchmarks/flat_deck.py run --engine yade --surfaces flat,plate --seeds 1,2,3
    .venv/bin/python benchmarks/flat_deck.py run --engine liggghts --surfaces flat,plate --seeds 1,2,3
    .venv/bin/python benchmarks/flat_deck.py compare [--t0 0.5]    # -> docs/flat-deck.json

`incline`: one bead on the flat deck (screen.surface = "flat", examples/study_strip.toml's strip,
no vibration) at 65 deg, steeper than atan(3.5 mu_ps) = 60.3 deg, where a sphere slides: its
acceleration along the slope is g (sin a - mu cos a) (Coulomb on the sliding contact); and at
20 deg, where it rolls without slip against the rolling torque mu_r R F_n: (5/7) g (sin a -
mu_r cos a) (a solid sphere, I = 2/5 m R^2).  The acceleration is the least-squares slope of the
bead's u_x(t) over the frames after it has settled (the last 60 % of the run).

`run`: the study strip (examples/study_strip.toml: periodic in x and y, 700 beads, 4 Hz / 1 mm)
with the frame method (a static deck, g(t)) on the flat deck (`flat`) or the perforated
plate of Box pieces / its mesh (`plate`), one run at a time.  `compare`: per run the bed's
mean velocity, h (solid volume / (area x 0.55)), the base slip velocity (the mean u_x of the
beads touching the deck, centre within 1.05 radii of it), phi(z), u_x(z) (Gaussian CG, w = 3 mm,
over the whole strip) over t >= t0; per engine and surface the seed mean and standard deviation;
the engine difference against 2 sqrt(s_Y^2/n_Y + s_L^2/n_L).  Runs go to runs/flat/ENGINE/.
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


def bead_acceleration(path, tail=0.6):
    """(acceleration along the slope [m/s^2], its standard error, the expected value) of the one
    bead of a run file, from the least-squares slope of u_x(t) over the last `tail` of frames."""
    from postproc.io import open_run
    with open_run(path) as run:
        t, u = [], []
        for fr in run.frames(screen=True):
            if fr.n_particles == 1:
                t.append(fr.time)
                u.append(float(fr.particles["vel"][0, 0]))
        cfg = run.config
    t, u = np.array(t), np.array(u)
    k = t >= t[0] + (1 - tail) * (t[-1] - t[0])
    A = np.c_[t[k], np.ones(k.sum())]
    coef, res, _, _ = np.linalg.lstsq(A, u[k], rcond=None)
    dof = max(k.sum() - 2, 1)
    s2 = float(np.sum((u[k] - A @ coef) ** 2)) / dof
    se = math.sqrt(s2 / max(np.sum((t[k] - t[k].mean()) ** 2), 1e-300))
    return float(coef[0]), se, cfg


def run_cmd(engine, out, sets):
    return [sys.executable, "-m", "screenlib.cli", "run", os.path.join(ROOT, TOML), "--out", out,
            "--set", "engine=%s" % engine] + sum((["--set", s] for s in sets), [])


def cmd_incline(a):
    res = []
    for engine in a.engines.split(","):
        for angle, regime in INCLINES:
            d = os.path.join(a.out, engine, "a%g" % angle)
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


def measure(path, t0, width=3e-3):
    """The bed's measures over t >= t0 (screen frame, the whole periodic strip)."""
    from postproc.cg.views import CGConfig, DepthProfile
    from postproc.io import open_run
    with open_run(path) as run:
        L, W, _, _ = run.plate
        rho = run.config["material"]["particle_density_kg_m3"]
        V, h, slip, n_base, ts = [], [], [], [], []
        for fr in run.frames(t0=t0, screen=True):
            P = fr.particles
            r, z, u = P["radius"], P["pos"][:, 2], P["vel"][:, 0]
            m = rho * (4.0 / 3.0) * np.pi * r ** 3
            on = (z > -r) & (z < 0.2)          # on the deck (not passed, not flying off)
            V.append(float(np.sum(m[on] * u[on]) / np.sum(m[on])))
            h.append(float(np.sum(m[on]) / rho / (L * W * PHI_BULK)))
            base = on & (z < 1.05 * r)         # touching the deck (its mean surface z = 0)
            slip.append(float(np.mean(u[base])) if base.any() else float("nan"))
            n_base.append(int(base.sum()))
            ts.append(fr.time)
        z = np.arange(0.0, 0.03 + 1e-9, 5e-4)
        prof = DepthProfile(z, x_window=(0.0, L), y_window=(0.0, W),
                            config=CGConfig(width=width, cutoff=3.0, gradients=False))
        prof.compute_series(run.frames(t0=t0), keep_series=False)
        f = prof.fields
        out = {"path": os.path.relpath(path, ROOT), "seed": run.config["feed"]["seed"],
               "surface": run.config["screen"]["surface"], "engine": run.engine,
               "t0": t0, "t_last": float(run.times[-1]), "frames": len(ts),
               "V_m_s": float(np.mean(V)), "h_over_d": float(np.mean(h)) / D_MEAN,
               "slip_m_s": float(np.nanmean(slip)), "base_beads": float(np.mean(n_base)),
               # the drift of <V> over the window (least squares, m/s per s): ~0 when steady
               "V_drift_m_s2": float(np.polyfit(ts, V, 1)[0]) if len(ts) > 2 else float("nan"),
               "z": z.tolist(), "phi": np.asarray(f.volume_fraction).tolist(),
               "u_x": np.asarray(f.velocity)[:, 0].tolist()}
    return out


def _stats(vals):
    a = np.array(vals, float)
    return float(np.mean(a)), (float(np.std(a, ddof=1)) if len(a) > 1 else float("nan")), len(a)


def cmd_compare(a):
    rows = []
    for path in sorted(glob.glob(os.path.join(a.out, "*", "*_s*", "run.h5"))):
        rows.append(measure(path, a.t0))
        r = rows[-1]
        print("flat_deck: %-9s %-6s seed %d  <V> %.4f m/s  h/d %.3f  slip %.4f m/s  dV/dt %.3f m/s^2" % (
            r["engine"], r["surface"], r["seed"], r["V_m_s"], r["h_over_d"], r["slip_m_s"], r["V_drift_m_s2"]),
            flush=True)
    summary = {}
    for surface in sorted({r["surface"] for r in rows}):
        s = {}
        for engine in ("yade", "liggghts"):
            g = [r for r in rows if r["surface"] == surface and r["engine"] == engine]
            if not g:
                continue
            s[engine] = {k: _stats([r[k] for r in g]) for k in ("V_m_s", "h_over_d", "slip_m_s", "V_drift_m_s2")}
            phi = np.array([r["phi"] for r in g])
            ux = np.array([r["u_x"] for r in g])
            s[engine]["phi_mean"] = phi.mean(0).tolist()
            s[engine]["u_x_mean"] = ux.mean(0).tolist()
            s[engine]["phi_seed_rms"] = float(np.sqrt(np.mean(phi.std(0, ddof=1) ** 2))) if len(g) > 1 else None
            s[engine]["u_x_seed_rms"] = float(np.sqrt(np.mean(ux.std(0, ddof=1) ** 2))) if len(g) > 1 else None
        if "yade" in s and "liggghts" in s:
            diff = {}
            for k in ("V_m_s", "h_over_d", "slip_m_s"):
                (my, sy, ny), (ml, sl, nl) = s["yade"][k], s["liggghts"][k]
                bound = 2 * math.sqrt(sy ** 2 / ny + sl ** 2 / nl) if ny > 1 and nl > 1 else float("nan")
                diff[k] = {"liggghts_minus_yade": ml - my, "relative": (ml - my) / my if my else None,
                           "bound_2se": bound, "beyond": bool(abs(ml - my) > bound) if bound == bound else None}
            dphi = np.array(s["liggghts"]["phi_mean"]) - np.array(s["yade"]["phi_mean"])
            dux = np.array(s["liggghts"]["u_x_mean"]) - np.array(s["yade"]["u_x_mean"])
            diff["phi_rms"] = float(np.sqrt(np.mean(dphi ** 2)))
            diff["u_x_rms"] = float(np.sqrt(np.mean(dux ** 2)))
            s["difference"] = diff
        summary[surface] = s
    doc = {"what": "benchmarks/flat_deck.py compare: the study strip on the flat deck and the perforated plate, "
                   "both engines, frame method, t >= t0", "t0": a.t0,
           "runs": [{k: v for k, v in r.items() if k not in ("z", "phi", "u_x")} for r in rows],
           "summary": summary, "z": rows[0]["z"] if rows else []}
    if a.incline:
        with open(a.incline) as fh:
            doc["incline"] = json.load(fh)
    with open(a.json, "w") as fh:
        json.dump(doc, fh, indent=1, default=lambda o: None if isinstance(o, float) and o != o else o)
    print("flat_deck: wrote %s" % os.path.relpath(a.json, ROOT))
    return doc


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("incline")
    p.add_argument("--out", default=os.path.join(ROOT, "runs", "flat", "incline"))
    p.add_argument("--engines", default="yade,liggghts")
    p.add_argument("--json", default=os.path.join(ROOT, "runs", "flat", "incline.json"))
    p = sub.add_parser("run")
    p.add_argument("--engine", required=True, choices=("yade", "liggghts"))
    p.add_argument("--surfaces", default="flat,plate")
    p.add_argument("--seeds", default="1,2,3")
    p.add_argument("--set", action="append", default=[])
    p.add_argument("--out", default=os.path.join(ROOT, "runs", "flat"))
    p = sub.add_parser("compare")
    p.add_argument("--out", default=os.path.join(ROOT, "runs", "flat"))
    p.add_argument("--t0", type=float, default=0.5)
    p.add_argument("--incline", default=os.path.join(ROOT, "runs", "flat", "incline.json"))
    p.add_argument("--json", default=os.path.join(ROOT, "docs", "flat-deck.json"))
    a = ap.parse_args()
    if a.cmd == "incline":
        res = cmd_incline(a)
        with open(a.json, "w") as fh:
            json.dump(res, fh, indent=1)
    elif a.cmd == "run":
        cmd_run(a)
    else:
        if not os.path.exists(a.incline):
            a.incline = None
        cmd_compare(a)
    return 0


if __name__ == "__main__":
    sys.exit(main())
