"""Speed against accuracy (issue 6): time step, strip size and export cadence against wall time
and the error of the time-averaged phi / velocity depth profiles.  Real YADE runs of the sweep
scene (examples/study_strip.toml, periodic in x and y, closed inventory), at most two at a time.

    .venv/bin/python benchmarks/speed_accuracy.py [--quick] [--work DIR] [--reuse]

Writes docs/speed-accuracy.md and docs/sa_dt.png, docs/sa_strip.png, docs/sa_cadence.png
(atomically).  The doc's hand-written verdicts (between the markers <!-- verdicts --> and
<!-- /verdicts -->) are kept when the doc is regenerated; revise them if the numbers change.

Benchmark scene: the study strip at half its length (45 x 22.5 mm, 350 beads: the study's bed
depth at half the cost), 0.7 s simulated (--quick: 0.45 s), profiles averaged over whole
vibration periods at the end ([0.2, 0.7] s = 2 periods at 4 Hz; quick [0.2, 0.45] s = 1).
Cost = CPU time of the YADE child (os.wait4) without the export hook's share, per simulated
second: less sensitive to a loaded machine than wall time (which is printed too).
Profile error = relative L2 difference over the bed (phi_ref > 0.05) of the CG depth profiles
phi(z) and u_x(z) (Gaussian w = 5 mm cut at 3w, particle fields only) on a common z grid.
Noise floor = the same error between two runs that differ only in the seed of the initial bed.
"""
from __future__ import annotations

import argparse
import concurrent.futures as cf
import dataclasses
import datetime
import json
import math
import os
import platform
import re
import shutil
import signal
import subprocess
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
from screenlib import timestep as ts  # noqa: E402
from screenlib import config as C  # noqa: E402
from screenflow.launcher import RUN_SCRIPT, clean_env, run_yade_script, yade_command  # noqa: E402
from screenlib import result  # noqa: E402
from screenlib.xdmf import write_text_atomic  # noqa: E402
from _harness import rel_l2  # noqa: E402,F401  (||a - ref|| / ||ref||, used below)

BASE_TOML = os.path.join(ROOT, "examples", "study_strip.toml")
RESTITUTION = os.path.join(ROOT, "tests", "yade_drivers", "restitution.py")
DOCS = os.path.join(ROOT, "docs")
DOC = os.path.join(DOCS, "speed-accuracy.md")
PITCH = 4.5e-3
BASE_W, BASE_L, BASE_N = 0.0225, 0.045, 350      # benchmark base strip (study: 0.09 m, 700)
CG_WIDTH, CG_CUTOFF = 5e-3, 3.0                  # docs/cg-performance.md defaults for phi / u
Z = np.arange(0.0, 0.045, 0.5e-3)                # common depth grid [m]
BED_PHI = 0.05
OPEN, CLOSE = "<!-- verdicts -->", "<!-- /verdicts -->"


def pwave_rayleigh():
    cfg = C.RunConfig()
    e = ts.scene_estimates(cfg)
    return e["pwave_dt"], e["rayleigh_dt"]


PW, RAY = pwave_rayleigh()


# ------------------------------------------------------------------ plans
@dataclasses.dataclass
class Case:
    name: str
    chart: str                  # dt | strip | seed | base
    dt_safety: float = 0.7
    width: float = BASE_W
    length: float = BASE_L
    seed: int = 1
    every_s: float = 0.005
    label: str = ""

    @property
    def area(self):
        return self.width * self.length

    @property
    def particles(self):
        return int(round(BASE_N * self.area / (BASE_W * BASE_L)))

    def overrides(self, duration):
        o = {"initial_particles": self.particles, "strip_width_m": self.width,
             "strip_length_m": self.length, "dt_safety": self.dt_safety, "seed": self.seed,
             "duration_s": duration, "every_s": self.every_s, "checkpoint_every_frames": 0,
             "progress_every_s": 1e6}
        return ["%s=%s" % (k, v) for k, v in o.items()]


def plan(quick):
    if quick:
        P = dict(duration=0.45, t0=0.2, base_every=0.0025, every=0.005, ref_dt=0.35,
                 dts=[0.7, 1.0], widths=[0.0135], lengths=[0.0225], wide=None, long=None, seeds=[2],
                 restitution_dts=[0.35, 0.5, 0.7, 1.0, 1.2], strides=[1, 2, 4, 10, 20])
    else:
        P = dict(duration=0.65, t0=0.15, base_every=0.001, every=0.005, ref_dt=0.35,
                 dts=[0.5, 0.7, 1.0, 1.2], widths=[0.0135, 0.045], lengths=[0.0225, 0.09],
                 wide=0.045, long=0.09, seeds=[2, 3], restitution_dts=[0.1, 0.25, 0.35, 0.5, 0.7, 1.0, 1.2],
                 strides=[1, 2, 5, 10, 20, 50])
    cases = [Case("dt%.2f" % P["ref_dt"], "dt", dt_safety=P["ref_dt"], every_s=P["every"])]
    for d in P["dts"]:
        if d == 0.7:
            cases.append(Case("base", "base", every_s=P["base_every"]))
        else:
            cases.append(Case("dt%.2f" % d, "dt", dt_safety=d, every_s=P["every"]))
    if not any(c.name == "base" for c in cases):
        cases.append(Case("base", "base", every_s=P["base_every"]))
    for sd in P["seeds"]:
        cases.append(Case("seed%d" % sd, "seed", seed=sd, every_s=P["every"]))
    for w in P["widths"]:
        cases.append(Case("w%.1fmm" % (w * 1e3), "strip", width=w, every_s=P["every"]))
    for L in P["lengths"]:
        cases.append(Case("L%.1fmm" % (L * 1e3), "strip", length=L, every_s=P["every"]))
    # the longest runs first so that they do not become the tail
    cases.sort(key=lambda c: -c.area / c.dt_safety)
    return P, cases


# ------------------------------------------------------------------ running YADE
def run_child(cmd, log_path, timeout):
    """Run cmd in YADE's clean environment; returns (exit code, wall s, CPU s of the child)."""
    t0 = time.time()
    with open(log_path, "w") as log:
        p = subprocess.Popen(cmd, env=clean_env(1), stdout=log, stderr=subprocess.STDOUT)
        while True:
            pid, status, ru = os.wait4(p.pid, os.WNOHANG)
            if pid:
                p.returncode = os.waitstatus_to_exitcode(status)
                break
            if time.time() - t0 > timeout:
                p.send_signal(signal.SIGKILL)
                pid, status, ru = os.wait4(p.pid, 0)
                p.returncode = 124
                break
            time.sleep(0.2)
    return p.returncode, time.time() - t0, ru.ru_utime + ru.ru_stime


DONE_RE = re.compile(r"done: (\d+) frames.*passed \[(\d+), (\d+)\].*wall ([\d.]+) s, export hook "
                     r"([\d.]+)% and tick ([\d.]+)%")


def run_case(case, P, work, reuse):
    out = os.path.join(work, case.name)
    meta_path = os.path.join(out, "measured.json")
    if reuse and os.path.exists(meta_path):
        with open(meta_path) as fh:
            return json.load(fh)
    if os.path.isdir(out):
        shutil.rmtree(out)
    os.makedirs(out)
    args = [BASE_TOML, "--out", out, "--threads", "1", "--quiet"]
    for o in case.overrides(P["duration"]):
        args += ["--set", o]
    budget = 1800
    code, wall, cpu = run_child(yade_command(RUN_SCRIPT, args), os.path.join(out, "log.txt"), budget)
    with open(os.path.join(out, "log.txt")) as fh:
        text = fh.read()
    m = DONE_RE.search(text)
    res = {"name": case.name, "exit": code, "wall_s": wall, "cpu_s": cpu, "case": dataclasses.asdict(case)}
    if m:
        res.update(frames=int(m.group(1)), passed=int(m.group(2)) + int(m.group(3)),
                   run_wall_s=float(m.group(4)), hook_share=float(m.group(5)) / 100,
                   tick_share=float(m.group(6)) / 100)
    else:
        res["error"] = text[-600:]
        g = re.search(r"run_screen: (run guard: .*)", text)
        if g:
            res["blown"] = g.group(1).strip()
    dt = case.dt_safety * PW
    res["steps"] = int(round(P["duration"] / dt))
    with open(meta_path + ".tmp", "w") as fh:
        json.dump(res, fh)
    os.replace(meta_path + ".tmp", meta_path)
    return res


def restitution(dt_safety):
    r = run_yade_script(RESTITUTION, [dt_safety], stream=False, timeout=600)
    try:
        return result.parse(r.stdout)
    except ValueError:
        return {"dt_safety": dt_safety, "error": (r.stderr or r.stdout)[-300:]}


# ------------------------------------------------------------------ post-processing
def profiles(path, t0, t1, stride=1):
    """Per-frame CG depth profiles (particle fields) in [t0, t1]: dict of arrays
    times (n,), rho (n, nz), mom_x (n, nz), phi (n, nz), plus per-frame particle id/vel/z."""
    from postproc.io import open_run
    from postproc.cg import CGConfig, DepthProfile
    out = {"times": [], "rho": [], "mom": [], "phi": [], "pid": [], "vel": [], "pz": []}
    with open_run(path) as run:
        idx = list(run.indices(t0, t1, stride))
        for i in idx:
            fr0 = run.frame(i).to_screen()
            fr = dataclasses.replace(fr0, contacts={})
            fr = tile_narrow_cell(fr, CG_WIDTH * CG_CUTOFF)
            view = DepthProfile(Z, config=CGConfig(width=CG_WIDTH, cutoff=CG_CUTOFF, gradients=False))
            view.compute(fr)
            f = view.fields
            out["times"].append(fr.time)
            out["rho"].append(f.density)
            out["mom"].append(f.momentum[:, 0])
            out["phi"].append(f.volume_fraction)
            p = fr0.particles
            out["pid"].append(np.asarray(p["id"]))
            out["vel"].append(np.asarray(p["vel"], float))
            out["pz"].append(np.asarray(p["pos"], float)[:, 2])
    for k in ("times", "rho", "mom", "phi"):
        out[k] = np.asarray(out[k], float)
    return out


def tile_narrow_cell(fr, reach):
    """postproc.cg refuses a periodic length shorter than the kernel's reach (3w = 15 mm > the
    13.5 mm strip).  For an x-y averaged depth profile the periodic average is the same over k
    copies of the cell side by side: tile the particles along such an axis (k W > reach)."""
    cell = np.asarray(fr.cell, float).copy()
    p = dict(fr.particles)
    for ax in (0, 1):
        W = cell[ax]
        if 0 < W <= reach * 1.01:
            k = int(math.ceil(reach * 1.01 / W)) + 1
            n = len(p["pos"])
            rep = {key: np.concatenate([np.asarray(v)] * k) for key, v in p.items()}
            shift = np.zeros((n * k, 3))
            shift[:, ax] = np.repeat(np.arange(k), n) * W
            rep["pos"] = np.asarray(rep["pos"], float) + shift
            if "id" in rep:
                rep["id"] = np.asarray(rep["id"]) + np.repeat(np.arange(k), n) * (int(np.max(p["id"])) + 1)
            p = rep
            cell[ax] = k * W
    if p is fr.particles:
        return fr
    return dataclasses.replace(fr, particles=p, cell=cell)


def mean_profile(pr, sel=slice(None)):
    rho = pr["rho"][sel].mean(0)
    mom = pr["mom"][sel].mean(0)
    with np.errstate(invalid="ignore", divide="ignore"):
        u = np.where(rho > 0, mom / rho, 0.0)
    return {"phi": pr["phi"][sel].mean(0), "u": u, "rho": rho}


def profile_error(m, ref):
    mask = ref["phi"] > BED_PHI
    return rel_l2(m["phi"], ref["phi"], mask), rel_l2(m["u"], ref["u"], mask)


def bulk(m):
    """Bed-averaged (mass-weighted) velocity and bed height (phi > 0.05 top)."""
    mask = m["phi"] > BED_PHI
    u = float(np.sum(m["rho"] * m["u"]) / np.sum(m["rho"])) if np.sum(m["rho"]) > 0 else float("nan")
    h = float(Z[mask].max()) if mask.any() else 0.0
    return u, h


def acf(x, maxlag):
    """Normalised autocorrelation of the columns of x (n, m), averaged over columns."""
    x = x - x.mean(0)
    var = np.sum(x * x, 0)
    ok = var > 0
    x, var = x[:, ok], var[ok]
    n = x.shape[0]
    r = [1.0]
    for k in range(1, min(maxlag, n - 1) + 1):
        r.append(float(np.mean(np.sum(x[:-k] * x[k:], 0) / var)))
    return np.array(r)


def tau_int(r, dt):
    """Integrated autocorrelation time up to the first zero crossing, and the 1/e time."""
    k0 = int(np.argmax(r <= 0)) if np.any(r <= 0) else len(r)
    tint = dt * (0.5 + float(np.sum(r[1:k0])))
    ke = int(np.argmax(r < math.exp(-1))) if np.any(r < math.exp(-1)) else len(r) - 1
    if ke > 0:    # linear interpolation of the 1/e crossing
        ke = ke - 1 + (r[ke - 1] - math.exp(-1)) / (r[ke - 1] - r[ke])
    return tint, ke * dt


def lagrangian_acf(pr, ref_mean, maxlag):
    """Autocorrelation of the particle velocity fluctuations (v minus the mean profile at the
    particle's depth), over particles present in every frame."""
    common = set(pr["pid"][0].tolist())
    for ids in pr["pid"][1:]:
        common &= set(ids.tolist())
    common = np.array(sorted(common))
    fl = []
    for ids, v, z in zip(pr["pid"], pr["vel"], pr["pz"]):
        o = np.argsort(ids)
        sel = o[np.searchsorted(ids[o], common)]
        ux = np.interp(z[sel], Z, ref_mean["u"])
        d = v[sel].copy()
        d[:, 0] -= ux
        fl.append(d)
    fl = np.asarray(fl)                      # (n, p, 3)
    n = fl.shape[0]
    var = np.mean(np.sum(fl * fl, 2))
    r = [1.0]
    for k in range(1, min(maxlag, n - 1) + 1):
        r.append(float(np.mean(np.sum(fl[:-k] * fl[k:], 2)) / var))
    return np.array(r)


def cadence_stats(pr, strides, tau):
    """For each stride: the naive and autocorrelation-corrected standard error of the
    time-averaged phi(z), u_x(z) (RMS over the bed, relative to the bed's RMS value), and
    the deviation of that average from the finest-cadence one."""
    fine = mean_profile(pr)
    mask = fine["phi"] > BED_PHI
    dt0 = float(np.median(np.diff(pr["times"])))
    rows = []
    with np.errstate(invalid="ignore", divide="ignore"):
        uk = np.where(pr["rho"] > 0, pr["mom"] / pr["rho"], np.nan)
    for s in strides:
        sel = slice(None, None, s)
        n = len(pr["times"][sel])
        if n < 3:
            continue
        m = mean_profile(pr, sel)
        dev_phi, dev_u = profile_error(m, fine)
        cad = s * dt0
        # effective number of independent samples: n / (1 + 2 sum rho(k cad)) with the
        # measured profile-fluctuation autocorrelation time (exponential model)
        g = 1 + 2 * sum(math.exp(-k * cad / tau) for k in range(1, n))
        neff = n / g
        out = {"stride": s, "cadence_s": cad, "frames": n, "n_eff": neff,
               "dev_phi": dev_phi, "dev_u": dev_u}
        for key, series, mean in (("phi", pr["phi"][sel], m["phi"]), ("u", uk[sel], m["u"])):
            sd = np.nanstd(series[:, mask], 0, ddof=1)
            scale = np.sqrt(np.mean(mean[mask] ** 2))
            out["sem_%s_naive" % key] = float(np.sqrt(np.mean((sd / math.sqrt(n)) ** 2)) / scale)
            out["sem_%s" % key] = float(np.sqrt(np.mean((sd / math.sqrt(neff)) ** 2)) / scale)
        rows.append(out)
    return rows


# ------------------------------------------------------------------ output helpers
def atomic_write(path, data):
    write_text_atomic(path, data)


def savefig(fig, name):
    from postproc.figures import save_figure
    save_figure(fig, os.path.join(DOCS, name), dpi=110)


def f3(v, spec=".3g"):
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return format(v, spec)


def say(*a):
    print(*a, flush=True)


# ------------------------------------------------------------------ main
def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="~3 minutes: fewer, shorter runs")
    ap.add_argument("--work", default=None, help="folder for the runs (default /tmp/screenflow_sa[_quick])")
    ap.add_argument("--reuse", action="store_true", help="reuse finished runs in --work (re-render only)")
    a = ap.parse_args()
    P, cases = plan(a.quick)
    work = a.work or ("/tmp/screenflow_sa_quick" if a.quick else "/tmp/screenflow_sa")
    os.makedirs(work, exist_ok=True)
    t_start = time.time()
    load0 = os.getloadavg()
    T0, T1 = P["t0"], P["duration"]
    say("speed_accuracy: %d DEM runs of %.2f s simulated (profiles over [%.2f, %.2f] s), 2 at a time, in %s"
        % (len(cases), P["duration"], T0, T1, work))
    say("PWave = %.4g s, Rayleigh = %.4g s (1 x PWave = %.3f Rayleigh); load average %.2f" % (
        PW, RAY, PW / RAY, load0[0]))

    results, prof, failures = {}, {}, []
    with cf.ThreadPoolExecutor(2) as ex:
        futs = {ex.submit(run_case, c, P, work, a.reuse): c for c in cases}
        rest_futs = {}
        for fut in cf.as_completed(futs):
            c = futs[fut]
            r = fut.result()
            results[c.name] = r
            if r.get("exit") != 0 or "frames" not in r:
                msg = r.get("blown") or r.get("error", "")[-300:]
                failures.append("%s (dt %.2fx PWave, exit %s): %s" % (c.name, c.dt_safety, r.get("exit"), msg))
                say("  %-10s FAILED (exit %s): %s" % (c.name, r.get("exit"), msg))
                continue
            r["dem_cpu_s"] = r["cpu_s"] * (1 - r["hook_share"])
            r["cost"] = r["dem_cpu_s"] / P["duration"]
            say("  %-10s dt %.2fx PWave, %4d particles, strip %.1f x %.1f mm: wall %.0f s, CPU %.0f s, "
                "hook %.1f %% (%d frames) -> %.0f CPU s per simulated s" % (
                    c.name, c.dt_safety, c.particles, c.length * 1e3, c.width * 1e3, r["wall_s"],
                    r["cpu_s"], 100 * r["hook_share"], r["frames"], r["cost"]))
            stride = int(round(P["every"] / c.every_s)) if c.name == "base" else 1
            path = os.path.join(work, c.name, "run.h5")
            prof[c.name] = profiles(path, T0, T1)
            pr = prof[c.name]
            r["mean"] = mean_profile(pr, slice(None, None, stride))
            r["u_bed"], r["h_bed"] = bulk(r["mean"])
            if not rest_futs:   # restitution drivers once the first two runs are through
                rest_futs = {ex.submit(restitution, d): d for d in P["restitution_dts"]}
        rest = [f.result() for f in rest_futs] if rest_futs else [
            restitution(d) for d in P["restitution_dts"]]
    rest.sort(key=lambda r: r["dt_safety"])
    for r in rest:
        if "error" in r:
            say("  restitution at %.2fx: FAILED %s" % (r["dt_safety"], r["error"]))
        else:
            say("  restitution at %.2fx PWave (%.3f Rayleigh): sphere-sphere %.4f (target 0.1), "
                "sphere-plate %.4f (target 0.2), on a facet diagonal %.4f" % (
                    r["dt_safety"], r["dt_safety"] * PW / RAY, r["pp"], r["wall_bar"], r["wall_diagonal"]))

    ok = {k: v for k, v in results.items() if "mean" in v}
    base = ok["base"]
    ref_name = "dt%.2f" % P["ref_dt"]
    reps = [base] + [ok[n] for n in sorted(ok) if ok[n]["case"]["chart"] == "seed"]
    pairs = [profile_error(reps[i]["mean"], reps[j]["mean"]) for i in range(len(reps))
             for j in range(i + 1, len(reps))]
    floor_phi = float(np.sqrt(np.mean([p[0] ** 2 for p in pairs]))) if pairs else float("nan")
    floor_u = float(np.sqrt(np.mean([p[1] ** 2 for p in pairs]))) if pairs else float("nan")
    say("noise floor (RMS over %d pairs of runs differing only in the seed): phi %.4f, u_x %.4f; pairs %s; "
        "bed <u_x> of the replicas %s m/s" % (
            len(pairs), floor_phi, floor_u, ", ".join("%.4f/%.4f" % p for p in pairs),
            ", ".join("%.4f" % r["u_bed"] for r in reps)))

    # ---- chart 1: dt
    dt_rows = []
    ref = ok.get(ref_name)
    for name, r in sorted(ok.items(), key=lambda kv: kv[1]["case"]["dt_safety"]):
        c = r["case"]
        if r["case"]["chart"] not in ("dt", "base"):
            continue
        ep, eu = profile_error(r["mean"], ref["mean"]) if ref is not None else (np.nan, np.nan)
        row = dict(name=name, dt_safety=c["dt_safety"], cost=r["cost"], wall=r["wall_s"],
                   cost_rel=r["cost"] / base["cost"], err_phi=ep, err_u=eu, u_bed=r["u_bed"],
                   h_bed=r["h_bed"], passed=r["passed"], steps=r["steps"])
        dt_rows.append(row)
        say("dt %.2fx PWave (%.3f Rayleigh): %.0f CPU s/sim s (x%.2f of 0.7x), profile error vs %.2fx: "
            "phi %.4f, u_x %.4f; bed <u_x> %.4f m/s, h %.1f mm, passed %d" % (
                c["dt_safety"], c["dt_safety"] * PW / RAY, r["cost"], row["cost_rel"], P["ref_dt"],
                ep, eu, r["u_bed"], 1e3 * r["h_bed"], r["passed"]))

    # ---- chart 2: strip
    strip_rows = []
    wide = ok.get("w%.1fmm" % (P["wide"] * 1e3)) if P["wide"] else base
    long_ = ok.get("L%.1fmm" % (P["long"] * 1e3)) if P["long"] else base
    sig_base_phi, sig_base_u = floor_phi / math.sqrt(2), floor_u / math.sqrt(2)
    for name, r in sorted(ok.items(), key=lambda kv: (kv[1]["case"]["width"], kv[1]["case"]["length"])):
        c = r["case"]
        if c["chart"] not in ("strip", "base"):
            continue
        for axis, refr, key in (("width", wide, "width"), ("length", long_, "length")):
            other = "length" if key == "width" else "width"
            if c[other] != (BASE_L if other == "length" else BASE_W):
                continue
            if refr is None:
                continue
            ep, eu = profile_error(r["mean"], refr["mean"])
            same = refr is r
            # expected noise floor: sigma ~ 1/sqrt(area) for both runs
            fa = BASE_W * BASE_L / (c["width"] * c["length"])
            fr_ = BASE_W * BASE_L / (refr["case"]["width"] * refr["case"]["length"])
            fl_phi = 0.0 if same else sig_base_phi * math.sqrt(fa + fr_)
            fl_u = 0.0 if same else sig_base_u * math.sqrt(fa + fr_)
            strip_rows.append(dict(name=name, axis=axis, width=c["width"], length=c["length"],
                                   particles=int(round(BASE_N / fa)), cost=r["cost"], wall=r["wall_s"],
                                   cost_rel=r["cost"] / base["cost"], err_phi=np.nan if same else ep,
                                   err_u=np.nan if same else eu, floor_phi=fl_phi, floor_u=fl_u,
                                   u_bed=r["u_bed"], h_bed=r["h_bed"], passed=r["passed"],
                                   ref=refr["name"]))
            say("strip %s %.1f mm (%.1f x %.1f mm, %d particles): %.0f CPU s/sim s (x%.2f of base), error vs %s: "
                "phi %s, u_x %s (noise floor ~ %.4f / %.4f); <u_x> %.4f m/s, h %.1f mm" % (
                    axis, c[key] * 1e3, c["length"] * 1e3, c["width"] * 1e3, int(round(BASE_N / fa)),
                    r["cost"], r["cost"] / base["cost"], refr["name"], "-" if same else "%.4f" % ep,
                    "-" if same else "%.4f" % eu, fl_phi, fl_u, r["u_bed"], 1e3 * r["h_bed"]))

    # ---- chart 3: cadence
    bp = prof["base"]
    dt_fine = float(np.median(np.diff(bp["times"])))
    maxlag = int(round(0.1 / dt_fine))
    fine_mean = mean_profile(bp)
    mask = fine_mean["phi"] > BED_PHI
    with np.errstate(invalid="ignore", divide="ignore"):
        uk = np.where(bp["rho"] > 0, bp["mom"] / bp["rho"], 0.0)
    r_u = acf(uk[:, mask], maxlag)
    r_phi = acf(bp["phi"][:, mask], maxlag)
    r_lag = lagrangian_acf(bp, fine_mean, maxlag)
    tau_u, tau_u_e = tau_int(r_u, dt_fine)
    tau_phi, tau_phi_e = tau_int(r_phi, dt_fine)
    tau_lag, tau_lag_e = tau_int(r_lag, dt_fine)
    tau = tau_u
    say("autocorrelation times (integrated to the first zero / 1/e): u_x profile %.4f / %.4f s, phi profile "
        "%.4f / %.4f s, particle velocity fluctuations %.4f / %.4f s" % (
            tau_u, tau_u_e, tau_phi, tau_phi_e, tau_lag, tau_lag_e))
    cad_rows = cadence_stats(bp, P["strides"], tau)
    # hook cost: per frame from the base run, steps per simulated second from the same run
    hook_s = base["hook_share"] * base["run_wall_s"] / base["frames"]
    step_wall = base["run_wall_s"] * (1 - base["hook_share"]) / base["steps"]
    dt_base = 0.7 * PW
    for row in cad_rows:
        steps = row["cadence_s"] / dt_base
        row["hook_share_model"] = hook_s / (hook_s + steps * step_wall)
    measured_hooks = [(r["case"]["every_s"], r["hook_share"], r["name"]) for r in ok.values()
                      if r["case"]["dt_safety"] == 0.7 and r["case"]["width"] == BASE_W
                      and r["case"]["length"] == BASE_L]
    for row in cad_rows:
        say("cadence %.3g s (%d frames, n_eff %.1f): SE of <phi> %.4f (naive %.4f), of <u_x> %.4f (naive %.4f); "
            "deviation from the %.3g s average: phi %.4f, u_x %.4f; hook share (model) %.2f %%" % (
                row["cadence_s"], row["frames"], row["n_eff"], row["sem_phi"], row["sem_phi_naive"],
                row["sem_u"], row["sem_u_naive"], dt_fine, row["dev_phi"], row["dev_u"],
                100 * row["hook_share_model"]))
    say("hook: %.1f ms per frame (base run, %d particles), %.3f ms per DEM step; measured shares %s" % (
        1e3 * hook_s, BASE_N, 1e3 * step_wall, ", ".join("%.1f %% at %.4g s (%s)" % (100 * h, e, n)
                                                         for e, h, n in sorted(measured_hooks))))

    # ---------------------------------------------------------- figures
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    default_dt = C.TimeConfig().dt_safety
    study_cfg = C.load(BASE_TOML)
    study_dt = study_cfg.time.dt_safety

    fig, ax = plt.subplots(1, 3, figsize=(13, 4.2))
    x = [r["dt_safety"] for r in dt_rows]
    ax[0].plot(x, [r["cost"] for r in dt_rows], "o-", label="measured")
    xx = np.linspace(min(x), max(x), 50)
    ax[0].plot(xx, base["cost"] * 0.7 / xx, "--", color="C0", alpha=0.5, lw=0.8, label="~ 1/dt through 0.7x")
    ax[0].legend(fontsize=7)
    ax[0].set_ylabel("CPU s per simulated s (hook excluded)")
    ax[0].set_title("cost")
    rx = [r["dt_safety"] for r in rest if "pp" in r]
    ax[1].plot(rx, [r["pp"] for r in rest if "pp" in r], "o-", label="sphere-sphere (target 0.1)")
    ax[1].plot(rx, [r["wall_bar"] for r in rest if "pp" in r], "s-", label="sphere-plate (target 0.2)")
    ax[1].axhline(0.1, color="C0", ls=":", lw=0.8)
    ax[1].axhline(0.2, color="C1", ls=":", lw=0.8)
    ax[1].set_ylabel("measured restitution")
    ax[1].set_title("restitution (1 m/s impact)")
    ax[1].legend(fontsize=7)
    rows_e = [r for r in dt_rows if r["name"] != ref_name]
    ax[2].plot([r["dt_safety"] for r in rows_e], [r["err_phi"] for r in rows_e], "o-", label="phi(z)")
    ax[2].plot([r["dt_safety"] for r in rows_e], [r["err_u"] for r in rows_e], "s-", label="u_x(z)")
    ax[2].axhspan(0, floor_phi, color="C0", alpha=0.12, label="noise floor phi (seeds)")
    ax[2].axhspan(0, floor_u, color="C1", alpha=0.12, label="noise floor u_x (seeds)")
    se_u = min(cad_rows, key=lambda r: abs(r["cadence_s"] - P["every"]))["sem_u"]
    ax[2].axhline(math.sqrt(2) * se_u, color="C1", ls="--", lw=0.8,
                  label="sqrt(2) x SE u_x of one run (autocorr.)")
    ax[2].set_ylabel("rel. L2 error vs %.2fx PWave" % P["ref_dt"])
    ax[2].set_title("profile error")
    ax[2].legend(fontsize=7)
    for k, axk in enumerate(ax):
        axk.axvline(study_dt, color="k", ls="--", lw=0.8)
        axk.axvline(default_dt, color="grey", ls=":", lw=0.8)
        axk.set_xlabel("dt / PWave   (x %.3f = dt / Rayleigh)" % (PW / RAY))
        sec = axk.secondary_xaxis("top", functions=(lambda v: v * PW / RAY, lambda v: v * RAY / PW))
        sec.set_xlabel("dt / Rayleigh", fontsize=8)
    ax[0].text(study_dt, ax[0].get_ylim()[1], " study %.1fx" % study_dt, va="top", fontsize=7)
    ax[0].text(default_dt, ax[0].get_ylim()[1] * 0.9, " config %.1fx" % default_dt, va="top", fontsize=7, color="grey")
    fig.suptitle("Time step: default %.1f x PWave in the study scenes (dashed; %.1f x = config default, dotted): "
                 "profiles unchanged within the noise,\nrestitution biased by <= 10 %% (1 - e^2 by < 0.5 %%), "
                 "margin to the e = 0.1 stability limit (1.0 x, docs/stability.md)" % (study_dt, default_dt), fontsize=8)
    fig.tight_layout()
    savefig(fig, "sa_dt.png")
    plt.close(fig)

    fig, ax = plt.subplots(1, 2, figsize=(10, 4.2))
    for axis, mk, col in (("width", "o", "C0"), ("length", "s", "C1")):
        rows = sorted([r for r in strip_rows if r["axis"] == axis], key=lambda r: r[axis])
        xs = [1e3 * r[axis] for r in rows]
        ax[0].plot(xs, [r["cost"] for r in rows], mk + "-", color=col,
                   label="%s varied (%s)" % (axis, "length 45 mm" if axis == "width" else "width 22.5 mm"))
        rr = [r for r in rows if np.isfinite(r["err_u"])]
        ax[1].plot([1e3 * r[axis] for r in rr], [r["err_u"] for r in rr], mk + "-", color=col,
                   label="u_x, %s varied" % axis)
        ax[1].plot([1e3 * r[axis] for r in rr], [r["err_phi"] for r in rr], mk + "--", color=col, mfc="none",
                   label="phi, %s varied" % axis)
        ax[1].plot([1e3 * r[axis] for r in rr], [r["floor_u"] for r in rr], mk, color="grey", mfc="none", ms=10,
                   label="expected u_x noise floor" if axis == "width" else None)
    ax[0].set_ylabel("CPU s per simulated s")
    ax[0].set_title("cost (bed depth kept: particles ~ area)")
    ax[1].set_ylabel("rel. L2 error vs the widest / longest strip")
    ax[1].set_title("profile error vs the widest / longest strip")
    for axk in ax:
        axk.set_xlabel("strip width or periodic length [mm]")
        axk.axvline(22.5, color="k", ls="--", lw=0.8)
        axk.axvline(90, color="k", ls=":", lw=0.8)
        axk.legend(fontsize=7)
    fig.suptitle("Strip size: default 22.5 mm wide (dashed) x 90 mm long (dotted, the study); benchmark base "
                 "22.5 x 45 mm, %d particles.\nSmaller strips change the profiles by no more than the noise: the "
                 "default's size buys statistics, and keeps the cell > the CG reach" % BASE_N, fontsize=8)
    fig.tight_layout()
    savefig(fig, "sa_strip.png")
    plt.close(fig)

    fig, ax = plt.subplots(1, 3, figsize=(13, 4.2))
    cx = [r["cadence_s"] for r in cad_rows]
    ax[0].loglog(cx, [r["sem_u"] for r in cad_rows], "o-", label="SE <u_x> (autocorr.)")
    ax[0].loglog(cx, [r["sem_u_naive"] for r in cad_rows], "o:", label="SE <u_x> (naive)")
    ax[0].loglog(cx, [r["sem_phi"] for r in cad_rows], "s-", label="SE <phi> (autocorr.)")
    ax[0].loglog(cx, [r["sem_phi_naive"] for r in cad_rows], "s:", label="SE <phi> (naive)")
    ax[0].loglog(cx[1:], [r["dev_u"] for r in cad_rows[1:]], "^-", label="dev. <u_x> from finest")
    ax[0].loglog(cx[1:], [r["dev_phi"] for r in cad_rows[1:]], "v-", label="dev. <phi> from finest")
    ax[0].axvline(tau, color="k", ls=":", lw=0.8)
    ax[0].axhline(floor_u / math.sqrt(2), color="C0", ls="-.", lw=0.8, label="run-to-run SE u_x (seeds)")
    ax[0].axhline(floor_phi / math.sqrt(2), color="C2", ls="-.", lw=0.8, label="run-to-run SE phi (seeds)")
    ax[0].set_ylabel("relative error (RMS over the bed)")
    ax[0].set_title("statistical error of the %.2f s average" % (T1 - T0))
    ax[0].legend(fontsize=6)
    lags = np.arange(len(r_u)) * dt_fine
    ax[1].plot(lags, r_u, label="u_x(z) profile")
    ax[1].plot(lags, r_phi, label="phi(z) profile")
    ax[1].plot(lags, r_lag, label="particle velocity fluct.")
    ax[1].axhline(0, color="k", lw=0.5)
    ax[1].set_xlabel("lag [s]")
    ax[1].set_title("autocorrelation (base run)")
    ax[1].legend(fontsize=7)
    ax[2].semilogx(cx, [100 * r["hook_share_model"] for r in cad_rows], "-", label="model: %.0f ms/frame" % (1e3 * hook_s))
    ax[2].semilogx([e for e, h, n in measured_hooks], [100 * h for e, h, n in measured_hooks], "o",
                   label="measured by run_screen (%d particles)" % BASE_N)
    ax[2].set_ylabel("export hook share of wall time [%]")
    ax[2].set_title("hook cost")
    ax[2].legend(fontsize=7)
    from matplotlib.ticker import FixedLocator, NullLocator, FuncFormatter
    for k in (0, 2):
        ax[k].xaxis.set_major_locator(FixedLocator(cx))
        ax[k].xaxis.set_minor_locator(NullLocator())
        ax[k].xaxis.set_major_formatter(FuncFormatter(lambda v, _: "%.2g" % v))
        ax[k].set_xlabel("export cadence every_s [s]")
        ax[k].axvline(0.01, color="k", ls="--", lw=0.8)
    fig.suptitle("Export cadence: default every_s = 0.01 s (dashed): hook < 2 %,\naverage within 0.3 % of the "
                 "finest cadence, >= 8 frames per vibration period up to 12 Hz; dotted: u_x autocorrelation time",
                 fontsize=8)
    fig.tight_layout()
    savefig(fig, "sa_cadence.png")
    plt.close(fig)

    # ---------------------------------------------------------- the doc
    load1 = os.getloadavg()
    timing = {"minutes": (time.time() - t_start) / 60, "load0": load0[0], "load1": load1[0],
              "date": datetime.date.today().isoformat()}
    tpath = os.path.join(work, "timing.json")
    if a.reuse and os.path.exists(tpath):      # re-rendering: report the measuring run's timing
        with open(tpath) as fh:
            timing = json.load(fh)
    else:
        atomic_write(tpath, json.dumps(timing))
    L = ["# Speed against accuracy", "",
         "Generated by `benchmarks/speed_accuracy.py%s` on %s (%s, %d CPUs), %s, in %.0f min; load average "
         "%.1f at the start and %.1f at the end (the 2 cores were shared with a background sweep and other "
         "jobs, and two benchmark runs ran at a time): absolute times are pessimistic and noisy, compare the "
         "ratios within this run.  The verdicts at the end are written by hand from these numbers." % (
             " --quick" if a.quick else "", platform.node(), platform.machine(), os.cpu_count(),
             timing["date"], timing["minutes"], timing["load0"], timing["load1"]), "",
         "**Scene.** `examples/study_strip.toml` (periodic in x and y, closed inventory, re-feed of passed "
         "particles, 4 Hz / 1 mm vertical) at half its length: 45 x 22.5 mm, %d beads (the study's bed "
         "depth at half the cost), %.2f s simulated, export every %.4g s (the base run every %.4g s).  "
         "Profiles: CG depth profiles (Gaussian w = 5 mm cut at 3w, particle fields only) averaged over "
         "[%.2f, %.2f] s (whole vibration periods; the bed has settled by ~0.1 s, its mean velocity still "
         "drifts down by ~10 %%).  **Error** = relative L2 difference over the bed (phi_ref > 0.05) on a "
         "common 0.5 mm z grid.  **Cost** = CPU time of the YADE process (os.wait4) minus the export hook's "
         "share, per simulated second.  **Noise floor** = the same error between runs that differ only in "
         "the seed of the initial bed (RMS over the %d pairs of the base run and its %d seed replicas): phi "
         "%.4f, u_x %.4f (pairs: %s; bed-mean u_x of the replicas %s m/s).  A difference of that size is "
         "not a measured effect." % (
             BASE_N, P["duration"], P["every"], P["base_every"], T0, T1, len(pairs), len(reps) - 1,
             floor_phi, floor_u, ", ".join("%.4f / %.4f" % q for q in pairs),
             ", ".join("%.4f" % r["u_bed"] for r in reps)), "",
         "PWave = %.4g s, Rayleigh time = %.4g s of the 3 mm bead: 1 x PWave = %.3f Rayleigh." % (PW, RAY, PW / RAY), ""]
    L += ["## 1. Time step", "", "![dt](sa_dt.png)", "",
          "| dt / PWave | dt / Rayleigh | CPU s per sim. s | x cost of 0.7x | wall [s] | err phi vs %.2fx | err u_x | bed <u_x> [m/s] | bed top [mm] | passed |" % P["ref_dt"],
          "|---|---|---|---|---|---|---|---|---|---|"]
    for r in dt_rows:
        L.append("| %.2f | %.3f | %.0f | %.2f | %.0f | %s | %s | %.4f | %.1f | %d |" % (
            r["dt_safety"], r["dt_safety"] * PW / RAY, r["cost"], r["cost_rel"], r["wall"],
            "ref" if r["name"] == ref_name else f3(r["err_phi"], ".4f"),
            "ref" if r["name"] == ref_name else f3(r["err_u"], ".4f"), r["u_bed"], 1e3 * r["h_bed"], r["passed"]))
    for f in failures:
        L.append("")
        L.append("Failed run: " + f)
    L += ["", "Measured restitution (`tests/yade_drivers/restitution.py`: 3 mm beads, 1 m/s, no gravity):", "",
          "| dt / PWave | dt / Rayleigh | sphere-sphere (target 0.1) | sphere-plate on a bar (target 0.2) | on a facet diagonal (2 contacts) |",
          "|---|---|---|---|---|"]
    for r in rest:
        if "pp" in r:
            L.append("| %.2f | %.3f | %.4f | %.4f | %.4f |" % (r["dt_safety"], r["dt_safety"] * PW / RAY,
                                                            r["pp"], r["wall_bar"], r["wall_diagonal"]))
    L += ["", "The largest stable dt against restitution (run until blow-up) is in "
          "[docs/stability.md](stability.md) (`benchmarks/stability_map.py`), not redone here.", ""]
    L += ["## 2. Strip width and periodic length", "", "![strip](sa_strip.png)", "",
          "Inventory scaled with the area (same bed depth).  Reference: the widest (for the width) or the "
          "longest (for the length) strip of the run.  The expected noise floor assumes the statistical "
          "error of a profile ~ 1/sqrt(area) (calibrated on the seed replicas at the base size).", "",
          "| varied | strip L x W [mm] | particles | CPU s per sim. s | x cost of base | wall [s] | err phi | err u_x | noise floor phi / u_x | bed <u_x> [m/s] | bed top [mm] | passed |",
          "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in strip_rows:
        L.append("| %s | %.1f x %.1f | %d | %.0f | %.2f | %.0f | %s | %s | %s | %.4f | %.1f | %d |" % (
            r["axis"], 1e3 * r["length"], 1e3 * r["width"], r["particles"], r["cost"], r["cost_rel"], r["wall"],
            "ref" if not np.isfinite(r["err_phi"]) else "%.4f" % r["err_phi"],
            "ref" if not np.isfinite(r["err_u"]) else "%.4f" % r["err_u"],
            "-" if not np.isfinite(r["err_u"]) else "%.4f / %.4f" % (r["floor_phi"], r["floor_u"]),
            r["u_bed"], 1e3 * r["h_bed"], r["passed"]))
    L += ["", "## 3. Export cadence", "", "![cadence](sa_cadence.png)", "",
          "From the base run's frames every %.3g s, subsampled.  SE = standard error of the time-averaged "
          "profile, RMS over the bed relative to the profile's RMS; *naive* treats the frames as independent, "
          "*autocorr.* uses n_eff = n / (1 + 2 sum_k exp(-k cadence / tau)) with tau = %.4f s, the "
          "integrated autocorrelation time (to the first zero crossing) of the u_x(z) profile fluctuations.  "
          "phi(z) fluctuates mostly in phase with the vibration (its autocorrelation turns negative towards half "
          "a period, 0.125 s): that part is deterministic and cancels over whole periods, so the SE of phi is "
          "an upper bound; the run-to-run SE from the seed replicas (noise floor / sqrt 2: phi %.4f, u_x %.4f) "
          "is the measured one.  Autocorrelation times (integrated / 1/e; an integral whose autocorrelation "
          "has not crossed zero by the largest lag, 0.1 s, is a lower bound): u_x profile %.4f / %.4f s, phi profile "
          "%.4f / %.4f s, particle velocity fluctuations (Lagrangian) %.4f / %.4f s.  Deviation = relative L2 "
          "difference from the finest-cadence average of the same run." % (
              dt_fine, tau, floor_phi / math.sqrt(2), floor_u / math.sqrt(2), tau_u, tau_u_e, tau_phi, tau_phi_e, tau_lag, tau_lag_e), "",
          "| every_s [s] | frames | n_eff | SE <phi> | (naive) | SE <u_x> | (naive) | dev. phi | dev. u_x | hook share (model) |",
          "|---|---|---|---|---|---|---|---|---|---|"]
    for r in cad_rows:
        L.append("| %.3g | %d | %.1f | %.4f | %.4f | %.4f | %.4f | %s | %s | %.2f %% |" % (
            r["cadence_s"], r["frames"], r["n_eff"], r["sem_phi"], r["sem_phi_naive"], r["sem_u"],
            r["sem_u_naive"], "-" if r["stride"] == 1 else "%.4f" % r["dev_phi"],
            "-" if r["stride"] == 1 else "%.4f" % r["dev_u"], 100 * r["hook_share_model"]))
    L += ["", "Hook cost: %.1f ms per frame in the base run (%d particles and their contacts), %.3f ms of "
          "wall time per DEM step; model share = hook / (hook + steps between frames x step).  Measured by "
          "run_screen (\"export hook X %% of the wall time\"): %s.  docs/dem-performance.md measured "
          "14-43 ms per frame for 180-1470 particles." % (
              1e3 * hook_s, BASE_N, 1e3 * step_wall, ", ".join(
                  "%.1f %% at every_s = %.4g s (%s)" % (100 * h, e, n) for e, h, n in sorted(measured_hooks))), ""]
    L += ["## 4. CG kernel width and cut-off", "",
          "Measured by the coarse-graining work in [docs/cg-performance.md](cg-performance.md) "
          "(`benchmarks/cg_speed.py`, 20 000 spheres), not redone here.  Cut-off (error against 8w): "
          "2w 3.6e-2, 3w 2.5e-3, 4w 6.8e-5, 5w 7.1e-7, at 0.4x / 1x / 2x / 3x the cost of 3w; the shear "
          "rate's bias from the cut kernel's gradient is 27 % / 4 % / 0.2 % / 4e-5.  Width 1-3 large "
          "diameters: the noise between x-windows falls only from 0.040 to 0.033 while the cost grows 20x "
          "and the boundary layer (~2.5w) at the screen and the free surface from 7 to 21 mm.  Defaults "
          "there: w = 5 mm (the thesis's large diameter), cut-off 3w for densities, velocities and stresses, "
          "4w for shear rates / inertial numbers (`postproc.study.ProbeConfig` uses cutoff = 4).", ""]
    gen = "\n".join(L)
    verdicts = OPEN + "\n## Verdicts\n\n(to be written by hand from the numbers above)\n" + CLOSE
    if os.path.exists(DOC):
        with open(DOC) as fh:
            old = fh.read()
        if OPEN in old and CLOSE in old:
            verdicts = old[old.index(OPEN):old.index(CLOSE) + len(CLOSE)]
    atomic_write(DOC, gen + "\n" + verdicts + "\n")
    data = {"plan": P, "results": {k: {kk: vv for kk, vv in v.items() if kk != "mean"} for k, v in results.items()},
            "restitution": rest, "dt_rows": dt_rows, "strip_rows": strip_rows, "cadence_rows": cad_rows,
            "tau": [tau_u, tau_phi, tau_lag], "floor": [floor_phi, floor_u]}
    atomic_write(os.path.join(work, "summary.json"), json.dumps(data, indent=1, default=float))
    say("wrote %s, docs/sa_dt.png, docs/sa_strip.png, docs/sa_cadence.png (%.1f min)" % (
        os.path.relpath(DOC, ROOT), (time.time() - t_start) / 60))


if __name__ == "__main__":
    main()
