"""Particle stiffness, speed against accuracy, on both engines (issue 18, point 4): the thesis-depth
strip (`strip7k` of benchmarks/engine_parity.py) with Table 3.1's shear modulus G = 23 MPa and
softened to G / 10 and G / 100, three feed seeds a group, each softened group set beside the G
group of the same engine and that group's seed scatter.

    .venv/bin/python benchmarks/stiffness.py [--root runs/stiff] [--windows 1.5:3,5:10]
        [--add LABEL=RUN.h5 ...] [--cache DIR] [--page docs/stiffness.md]
        (windows T0:T1[:STRIDE]: every STRIDE-th frame of the window)

Runs: ROOT/LABEL/ENGINE/strip7k_sN/*.h5 as `engine_parity.py run --scenes strip7k --out
ROOT/LABEL` writes them (LABEL: G, G10, G100; the group is (engine, LABEL)), plus the files of
--add (default: the existing 10 s LIGGGHTS seed-1 run at G, runs/steady/strip/liggghts/).  Only
finished runs are read (`schema.read_status`); the others are listed.  A group's runs must share
G; a window (t0:t1) that a group's runs do not reach is skipped for it, with a note.

Per run and window: engine_parity's `measure` (h/d, <V>, passage of fines in 45 mm windows
along x; phi(z), u_x(z) at x = 67.5, 157.5, 247.5 mm, Gaussian CG w = 3 mm) and the rheology
through the study pipeline (postproc.study.Study with the positions layout, one 45 mm window
at each of those x across the whole width, the study's CG for rheology): median I and median
mu per position, and the mu(I), phi(I) fits of the law tables pooled over the run's three
positions; per group also the same fits pooled over all its runs.  Per group: seed mean and seed
scatter (postproc.seeds); softened against G: the difference of the means and the two-sample
test of engine_parity compare (postproc.seeds.two_sample), the largest |diff| / bound over the
windows / depths / positions, and for fitted parameters whether the intervals overlap (both
determined), else their statuses.  Speed: the time steps of each run (perf log, exact) and its
wall time (indicative: the runs shared the machine), speed-up against G per simulated second.

Writes the page (its generated sections; the hand-written "Current answer" is kept) and its
JSON beside it (docs/stiffness.json).
"""
import argparse
import glob
import hashlib
import json
import math
import os
import pickle
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import engine_parity as ep  # noqa: E402
from postproc.seeds import group_stats, intervals_overlap, largest, two_sample  # noqa: E402

SCENE = "strip7k"
REFERENCE = "G"             # the group every other is compared with (Table 3.1's G)
DEFAULT_WINDOWS = "1.5:3,5:10:2"    # T0:T1[:STRIDE]; 5-10 s: every other frame (20 ms)
DEFAULT_ADD = ("G=" + os.path.join(ROOT, "runs", "steady", "strip", "liggghts", "strip7k_s1", "base_case_strip.h5"),)
ALONG = (("h_over_d", "h/d", "%.2f"), ("V", "<V> [m/s]", "%.3f"), ("passage_small", "fines through [1/(s m^2)]", "%.3g"))
PROFILE_FIELDS = (("phi", "phi(z)"), ("u_x", "u_x(z) [m/s]"))
RHEOLOGY = (("I_median", "median I"), ("mu_median", "median mu"))
WALL_CORES = 1              # wall times are compared between runs on this many threads / ranks only
MIN_PHI = 0.05              # a depth / window "has a bed" where G's mean phi (h/d) is above this
CACHE_VERSION = 1           # bump when what a run's measure holds changes


def fail(msg):
    raise SystemExit("stiffness: error: %s" % msg)


def parse_windows(text):
    """'1.5:3,5:10:2' -> [(1.5, 3.0, 1), (5.0, 10.0, 2)]: T0:T1[:STRIDE] (every STRIDE-th frame
    of the window; 1 by default); one-line error naming the bad window."""
    out = []
    for item in str(text).split(","):
        item = item.strip()
        if not item:
            continue
        parts = item.split(":")
        try:
            if len(parts) not in (2, 3):
                raise ValueError
            a, b = float(parts[0]), float(parts[1])
            k = int(parts[2]) if len(parts) == 3 else 1
        except ValueError:
            fail("--windows: %r is not T0:T1 or T0:T1:STRIDE (seconds, e.g. 1.5:3 or 5:10:2)" % item)
        if not (math.isfinite(a) and math.isfinite(b) and 0 <= a < b and k >= 1):
            fail("--windows: %r needs 0 <= T0 < T1 and STRIDE >= 1" % item)
        out.append((a, b, k))
    if not out:
        fail("--windows: no window given")
    return out


def wkey(w):
    return "%g:%g" % tuple(w[:2])


def shown(path):
    """A run path as the page prints it: from its last runs/ folder on (no machine's folders)."""
    p = os.path.abspath(os.fspath(path))
    i = p.rfind(os.sep + "runs" + os.sep)
    if i >= 0:
        return p[i + 1:]
    import _harness
    return _harness.shown(p)


# ------------------------------------------------------------------ the runs
def find_runs(root, adds):
    """([run], notes): each run a dict (path, label, engine, seed, G, dt, t_last, steps,
    wall_s, settings) of a finished file under root or given by --add."""
    from screenlib.schema import read_status
    cand = []
    for p in sorted(glob.glob(os.path.join(root, "*", "*", SCENE + "_s*", "*.h5"))):
        cand.append((os.path.relpath(p, root).split(os.sep)[0], p))
    for a in adds:
        label, sep, p = a.partition("=")
        if not sep or not label or not p:
            fail("--add: %r is not LABEL=RUN.h5" % a)
        if os.path.exists(p):
            cand.append((label, p))
    runs, notes, seen = [], [], set()
    for label, p in cand:
        real = os.path.realpath(p)
        if real in seen:
            continue
        seen.add(real)
        st = read_status(p)
        if st != "finished":
            notes.append("%s: status %s, left out" % (shown(p), st or "unreadable (being written?)"))
            continue
        runs.append(dict(run_facts(p), label=label, order=len(runs)))
    return runs, notes


def run_facts(path):
    """What one run is (engine, seed, G, dt, last frame) and what it cost (steps, wall time)."""
    from postproc.io import open_run
    with open_run(path) as run:
        cfg = run.config
        t = np.asarray(run.times, float)
        facts = dict(path=os.path.abspath(path), engine=str(cfg.get("engine", "yade")), seed=int(cfg["feed"]["seed"]),
                     G=float(cfg["material"]["particle_shear_modulus_pa"]), dt=float(run.dt),
                     t_last=float(t[-1]) if t.size else float("nan"),
                     frame_dt=float(np.median(np.diff(t))) if t.size > 1 else float("nan"),
                     settings={k: v for sec in ("time", "guard") for k, v in cfg.get(sec, {}).items()
                               if k in ("dt_safety", "duration_s", "check_every_steps", "speed_check_steps")},
                     cores=int(cfg.get("time", {}).get("ranks" if cfg.get("engine") == "liggghts" else "threads", 1) or 1))
    facts["steps"], facts["wall_s"] = perf_cost(path, facts["t_last"], facts["dt"])
    return facts


def perf_cost(path, t_last, dt):
    """(time steps, wall time [s]) of a run from its perf log's last row (steps from t_last / dt
    and NaN wall time without one)."""
    perf = os.path.splitext(path)[0] + ".perf.jsonl"
    last = None
    if os.path.exists(perf):
        with open(perf) as fh:
            for line in fh:
                if line.strip():
                    last = line
    if last is None:
        return int(round(t_last / dt)), float("nan")
    row = json.loads(last)
    return int(row["iter"]), float(row["wall_s"])


def wall_at(path, t):
    """The wall time [s] a run took to reach simulated time t (its perf log, interpolated); NaN
    without a log or if the run ends before t."""
    perf = os.path.splitext(path)[0] + ".perf.jsonl"
    if not os.path.exists(perf):
        return float("nan")
    with open(perf) as fh:
        rows = [json.loads(ln) for ln in fh if ln.strip()]
    ts = np.array([r["t"] for r in rows], float)
    ws = np.array([r["wall_s"] for r in rows], float)
    if not ts.size or t > ts[-1] + 1e-9:
        return float("nan")
    return float(np.interp(t, ts, ws))


def reaches(run, window):
    """Whether the run's frames cover the window (last frame within half an export period of t1)."""
    return run["t_last"] >= window[1] - 0.5 * (run["frame_dt"] if math.isfinite(run["frame_dt"]) else 0.0)


# ------------------------------------------------------------------ one run, one window
def study_layout():
    """The positions layout of the rheology: one 45 mm window centred on each of engine_parity's
    XS, across the central band (the whole width of the periodic strip), no wall profile, no
    instant, one time block."""
    from postproc.probes import positions
    from postproc.study_config import PositionsConfig
    return positions(PositionsConfig(positions_m=tuple(ep.XS), x_length_m=ep.DX, central_width_m=ep.BAND,
                                     wall_x_m=float("nan"), t_instant_s=-1.0, n_blocks=1))


def study_probe(window):
    from postproc.study_config import ProbeConfig
    return ProbeConfig(t_start_s=window[0], t_end_s=window[1], stride=window[2], fit_partition=False)


def estimates(fits):
    """{fit name: {parameter: Estimate.as_dict()} or {"error": why}} of the mu(I), phi(I) fits."""
    out = {}
    for name, f in sorted(fits.items()):
        if not (name.startswith("mu_") or name.startswith("phi_")):
            continue
        if isinstance(f, Exception):
            out[name] = {"error": "%s: %s" % (type(f).__name__, f)}
        else:
            out[name] = {p: e.as_dict() for p, e in f.estimates.items()}
    return out


def rheology(path, window):
    """(per-position median I and mu, the run's pooled fits, its ProfileAnalysis list) through
    postproc.study.Study with the positions layout."""
    from postproc.study import Study
    st = Study(study_layout(), study_probe(window)).compute([path], progress=False)
    per = {}
    for pa in st.pooled:
        row = pa.row()
        per["%.4f" % pa.x_m] = {k: float(row.get(k, float("nan"))) for k, _ in RHEOLOGY}
    notes = [n for n in st.notes if "no instant profiles" not in n]
    return {"positions": per, "fits": estimates(st.fits), "notes": notes}, list(st.pooled)


def measure_run(run, window, cache):
    """(measures, ProfileAnalysis list) of one run over one window, from the cache if it holds
    this file (size and mtime) and window."""
    st = os.stat(run["path"])
    win = list(window[:2]) if window[2] == 1 else list(window)
    key = hashlib.sha1(json.dumps([CACHE_VERSION, run["path"], st.st_size, st.st_mtime_ns, win]).encode()).hexdigest()
    fn = os.path.join(cache, key + ".pkl") if cache else None
    if fn and os.path.exists(fn):
        try:
            with open(fn, "rb") as fh:
                return pickle.load(fh)
        except Exception as e:          # noqa: BLE001 - a damaged cache entry: measure again
            print("stiffness: cache %s unreadable (%s), measuring again" % (fn, e), file=sys.stderr)
    t = time.time()
    m = ep.measure(run["path"], window[0], window[1], window[2])
    try:
        m["rheology"], profs = rheology(run["path"], window)
    except (ValueError, RuntimeError) as e:     # no profile could be analysed: say so, go on
        m["rheology"], profs = {"positions": {}, "fits": {}, "notes": ["no rheology: %s" % e]}, []
    m["measure_s"] = time.time() - t
    print("stiffness: %s %s %s s%d %s: %.0f s" % (run["engine"], run["label"], wkey(window), run["seed"],
                                                 shown(run["path"]), m["measure_s"]), flush=True)
    if fn:
        os.makedirs(cache, exist_ok=True)
        tmp = fn + ".tmp"
        with open(tmp, "wb") as fh:
            pickle.dump((m, profs), fh)
        os.replace(tmp, fn)
    return m, profs


# ------------------------------------------------------------------ a group, and two groups
def along_stats(ms, key):
    return group_stats([m[key] for m in ms])


def profile_stats(ms, pos, q):
    return group_stats([m["profiles"][pos][q] for m in ms])


def rheology_stats(ms, q):
    poss = sorted(ms[0]["rheology"]["positions"])
    return poss, group_stats([[m["rheology"]["positions"].get(p, {}).get(q, np.nan) for p in poss] for m in ms])


def pooled_fits(profs, window):
    """The group's mu(I), phi(I) fits pooled over all its runs' position profiles (the study's pool)."""
    from postproc.study import Study
    return estimates(Study(study_layout(), study_probe(window)).fit(profs).fits)


def run_fit_stats(ms):
    """Per fit parameter: the runs where it is determined, and the seed mean and scatter of
    their values (ddof 1; only with two or more determined)."""
    out = {}
    for name in sorted({n for m in ms for n in m["rheology"]["fits"]}):
        for p in sorted({p for m in ms for p in m["rheology"]["fits"].get(name, {}) if p != "error"}):
            vals = [m["rheology"]["fits"].get(name, {}).get(p, {}).get("value") for m in ms]
            det = [v for v in vals if v is not None]
            g = group_stats(det) if det else None
            out["%s.%s" % (name, p)] = {"determined": len(det), "runs": len(ms),
                                         "mean": float(g.mean) if det else None,
                                         "sd": float(g.sd) if len(det) > 1 else None}
    return out


def summarize(d, mask, where):
    """The comparison row of one measure: flagged / tested, the largest |diff| / bound, where,
    the difference and bound there ('assumed': a one-run group's scatter taken from the other)."""
    i, diff, bound = largest(d, mask)
    m = np.ones(np.shape(d.tested), bool) if mask is None else np.asarray(mask, bool)
    t = d.tested & m
    rms = (lambda v: float(np.sqrt(np.mean(np.asarray(v, float)[t] ** 2))) if t.any() else None)
    return {"flagged": int(np.sum(d.flagged & m)), "tested": int(np.sum(t)),
            "rms_diff": rms(d.diff), "rms_bound": rms(d.bound),
            "largest_ratio": (abs(diff) / bound) if i is not None and bound > 0 else None,
            "where": where(i) if i is not None else None, "diff": diff if i is not None else None,
            "bound": bound if i is not None else None, "assumed": bool(np.any(d.assumed & m))}


def compare(soft, ref):
    """Every measure of the softened group against the reference group (same engine, window)."""
    ms, mr = soft["measures"], ref["measures"]
    x = np.asarray(mr[0]["x"])
    bed = np.asarray(along_stats(mr, "h_over_d").mean) > MIN_PHI
    out = {}
    for key, _, _ in ALONG:
        d = two_sample(along_stats(ms, key), along_stats(mr, key))
        out[key] = summarize(d, bed, lambda i: "x = %.1f mm" % (1e3 * x[i]))
    for pos in mr[0]["profiles"]:
        z = np.asarray(mr[0]["profiles"][pos]["z"])
        inbed = np.asarray(profile_stats(mr, pos, "phi").mean) > MIN_PHI
        for q, _ in PROFILE_FIELDS:
            d = two_sample(profile_stats(ms, pos, q), profile_stats(mr, pos, q))
            out["%s@%s" % (q, pos)] = summarize(d, inbed, lambda i, z=z: "z = %.1f mm" % (1e3 * z[i]))
    for q, _ in RHEOLOGY:
        poss, gs = rheology_stats(ms, q)
        _, gr = rheology_stats(mr, q)
        d = two_sample(gs, gr)
        out[q] = summarize(d, None, lambda i, poss=poss: "x = %.1f mm" % (1e3 * float(poss[i])))
    fits = {}
    for name, pars in ref["pooled_fits"].items():
        for p, er in pars.items():
            if p == "error":
                continue
            es = soft["pooled_fits"].get(name, {}).get(p)
            both = es is not None and er["value"] is not None and es["value"] is not None
            fits["%s.%s" % (name, p)] = {
                "overlap": intervals_overlap(es["ci"], er["ci"]) if both else None,
                "status": es["status"] if es else "no fit", "status_ref": er["status"]}
    out["fits"] = fits
    return out


# ------------------------------------------------------------------ the page
def est_text(e):
    """A fitted parameter as the page prints it: value [interval] or its status, never a bare
    undetermined number."""
    if e is None:
        return "no fit"
    if "error" in e:
        return "no fit"
    if e["value"] is not None:
        return "%.3g [%.3g, %.3g]" % (e["value"], e["ci"][0], e["ci"][1])
    return str(e["status"])          # fitting's words: "at a bound", "not identifiable"


def ms_text(mean, sd, spec):
    if not np.isfinite(mean):
        return "-"
    return (spec % mean) + ((" +- " + spec % sd) if np.isfinite(sd) else "")


def speed_table(groups, labels):
    """The speed lines of one engine: steps (exact) and the wall time to the simulated time T
    all its runs reach (a bed that fills the deck costs more per second later on, so runs of
    different lengths are compared over the same first T seconds)."""
    ref = groups.get(REFERENCE)
    T = min(r["t_last"] for lab in labels for r in groups[lab])
    for lab in labels:
        for r in groups[lab]:
            r["wall_to_T"] = wall_at(r["path"], T)
    L = ["| group | G [Pa] | dt [s] | seeds | simulated [s] | threads / ranks | steps per run (exact) | "
         "steps per simulated s | speed-up (steps) | wall [min] per run | wall to t = T [min] | "
         "wall per simulated s to T [min/s] | speed-up (wall, indicative) |",
         "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    rate = {}
    for lab in labels:
        rr = groups[lab]
        sps = np.mean([r["steps"] / r["t_last"] for r in rr])
        one = [r["wall_to_T"] / 60 / T for r in rr if r.get("cores", 1) == WALL_CORES and np.isfinite(r["wall_to_T"])]
        rate[lab] = (sps, float(np.mean(one)) if one else float("nan"))
    for lab in labels:
        rr = groups[lab]
        sps, wps = rate[lab]
        r0 = rate.get(REFERENCE)
        L.append("| %s | %.3g | %.3g | %s | %s | %s | %s | %.0f | %s | %s | %s | %.2f | %s |" % (
            lab, rr[0]["G"], rr[0]["dt"], ",".join(str(r["seed"]) for r in rr),
            ", ".join("%.2f" % r["t_last"] for r in rr), ", ".join(str(r.get("cores", 1)) for r in rr),
            ", ".join(str(r["steps"]) for r in rr), sps,
            "%.2fx" % (r0[0] / sps) if r0 else "-",
            ", ".join("%.1f" % (r["wall_s"] / 60) for r in rr), ", ".join("%.1f" % (r["wall_to_T"] / 60) for r in rr), wps,
            "%.2fx" % (r0[1] / wps) if r0 and np.isfinite(r0[1]) and np.isfinite(wps) and wps > 0 else "-"))
    L += ["", "T = %g s (the shortest run of the engine).  Wall per simulated second: the wall time to "
          "t = T / T, the mean over the runs on %d thread / rank (the others are listed, not averaged)." % (T, WALL_CORES)]
    if ref is None:
        L.append("")
        L.append("No finished %s run: no speed-up." % REFERENCE)
    return L, {lab: {"steps_per_sim_s": rate[lab][0], "wall_min_per_sim_s": rate[lab][1],
                     "speedup_steps": (rate[REFERENCE][0] / rate[lab][0]) if REFERENCE in rate else None,
                     "speedup_wall": (rate[REFERENCE][1] / rate[lab][1]) if REFERENCE in rate and rate[lab][1] > 0 else None}
                for lab in labels}


def along_table(gw, labels):
    ref = gw[labels[0]]["measures"]
    x = np.asarray(ref[0]["x"])
    st = {(lab, k): along_stats(gw[lab]["measures"], k) for lab in labels for k, _, _ in ALONG}
    fl = {}
    for lab in labels:
        for k, _, _ in ALONG:
            fl[(lab, k)] = (two_sample(st[(lab, k)], st[(REFERENCE, k)]).flagged
                            if lab != REFERENCE and REFERENCE in gw else np.zeros(len(x), bool))
    head = ["x [mm]"] + ["%s %s" % (h, lab) for k, h, _ in ALONG for lab in labels]
    L = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for i in range(len(x)):
        cells = ["%.1f" % (1e3 * x[i])]
        for k, _, spec in ALONG:
            for lab in labels:
                s = st[(lab, k)]
                t = ms_text(s.mean[i], s.sd[i], spec)
                cells.append("**%s**" % t if fl[(lab, k)][i] else t)
        L.append("| " + " | ".join(cells) + " |")
    return L


def rheology_table(gw, labels):
    L = []
    poss = sorted(gw[labels[0]]["measures"][0]["rheology"]["positions"])
    head = ["x [mm]"] + ["%s %s" % (h, lab) for q, h in RHEOLOGY for lab in labels]
    L += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    st = {(lab, q): rheology_stats(gw[lab]["measures"], q)[1] for lab in labels for q, _ in RHEOLOGY}
    for j, p in enumerate(poss):
        cells = ["%.1f" % (1e3 * float(p))]
        for q, _ in RHEOLOGY:
            for lab in labels:
                s = st[(lab, q)]
                t = ms_text(s.mean[j], s.sd[j], "%.3g")
                flag = lab != REFERENCE and REFERENCE in gw and two_sample(s, st[(REFERENCE, q)]).flagged[j]
                cells.append("**%s**" % t if flag else t)
        L.append("| " + " | ".join(cells) + " |")
    names = sorted({"%s.%s" % (n, p) for lab in labels for n, ps in gw[lab]["pooled_fits"].items() for p in ps if p != "error"})
    head = ["parameter"] + ["%s pooled" % lab for lab in labels] + ["%s per run: determined, mean +- s" % lab for lab in labels]
    L += ["", "Fits (pooled over the group's runs and positions; value [95 % interval] or the status):", "",
          "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for nm in names:
        n, p = nm.split(".", 1)
        cells = [nm]
        for lab in labels:
            cells.append(est_text(gw[lab]["pooled_fits"].get(n, {}).get(p)))
        for lab in labels:
            s = gw[lab]["run_fits"].get(nm)
            if s is None:
                cells.append("-")
            else:
                cells.append("%d of %d%s" % (s["determined"], s["runs"], (", %.3g" % s["mean"]) + (
                    " +- %.2g" % s["sd"] if s["sd"] is not None else "") if s["mean"] is not None else ""))
        L.append("| " + " | ".join(cells) + " |")
    return L


def measure_name(key):
    """'phi@0.0675' -> 'phi(z) at x = 67.5 mm'; the along-x and rheology keys by their headers."""
    q, _, pos = key.partition("@")
    names = dict([(k, h) for k, h, _ in ALONG] + list(PROFILE_FIELDS) + list(RHEOLOGY))
    return names.get(q, q) + (" at x = %.1f mm" % (1e3 * float(pos)) if pos else "")


def comparison_table(cmp_, labels):
    soft = [lab for lab in labels if lab != REFERENCE]
    head = ["measure"] + ["%s vs %s: flagged / tested" % (lab, REFERENCE) for lab in soft] + \
        ["%s: rms diff / rms bound" % lab for lab in soft] + \
        ["%s: largest abs(diff) / bound, where (diff, bound)" % lab for lab in soft]
    L = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    keys = [k for k in cmp_[soft[0]] if k != "fits"]
    for k in keys:
        cells = [measure_name(k)]
        for lab in soft:
            c = cmp_[lab][k]
            cells.append("%d / %d%s" % (c["flagged"], c["tested"], " (s assumed)" if c["assumed"] else ""))
        for lab in soft:
            c = cmp_[lab][k]
            cells.append("%.3g / %.3g" % (c["rms_diff"], c["rms_bound"]) if c["rms_diff"] is not None else "-")
        for lab in soft:
            c = cmp_[lab][k]
            cells.append("-" if c["largest_ratio"] is None else "%.2f, %s (%.3g, %.3g)" % (
                c["largest_ratio"], c["where"], c["diff"], c["bound"]))
        L.append("| " + " | ".join(cells) + " |")
    fk = sorted({k for lab in soft for k in cmp_[lab]["fits"]})
    if fk:
        L += ["", "| fitted parameter | " + " | ".join("%s vs %s: intervals overlap" % (lab, REFERENCE) for lab in soft) + " |",
              "|---|" + "---|" * len(soft)]
        for k in fk:
            cells = [k]
            for lab in soft:
                c = cmp_[lab]["fits"].get(k)
                if c is None:
                    cells.append("-")
                elif c["overlap"] is None:
                    cells.append("not compared (%s: %s, %s: %s)" % (lab, c["status"], REFERENCE, c["status_ref"]))
                else:
                    cells.append("yes" if c["overlap"] else "**no**")
            L.append("| " + " | ".join(cells) + " |")
    return L


def summary_table(res, windows):
    """One line per engine, window and softened group: the speed-ups and, per measure, the
    windows / depths / positions beyond the bound of the tested ones (profiles: the three
    positions together), and how many fitted parameters' intervals overlap G's."""
    head = ["engine", "t [s]", "group", "seeds (G)", "speed-up steps", "speed-up wall", "h/d", "<V>", "fines",
            "phi(z)", "u_x(z)", "median I", "median mu", "fit intervals overlap G's"]
    L = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for eng, e in res.items():
        for w in windows:
            ww = e["windows"][wkey(w)]
            for lab, c in ww.get("vs_reference", {}).items():
                sp = e["speed"][lab]

                def cnt(keys):
                    f = sum(c[k]["flagged"] for k in keys)
                    t = sum(c[k]["tested"] for k in keys)
                    return "%d / %d%s" % (f, t, "*" if any(c[k]["assumed"] for k in keys) else "")
                prof = {q: [k for k in c if k.startswith(q + "@")] for q, _ in PROFILE_FIELDS}
                fits = [v["overlap"] for v in c["fits"].values()]
                L.append("| " + " | ".join([
                    ENGINE_NAMES.get(eng, eng), "%g-%g" % tuple(w[:2]), lab,
                    "%d (%d)" % (len(ww["groups"][lab]["runs"]), len(ww["groups"][REFERENCE]["runs"])),
                    "%.2fx" % sp["speedup_steps"] if sp["speedup_steps"] else "-",
                    "%.2fx" % sp["speedup_wall"] if sp["speedup_wall"] and np.isfinite(sp["speedup_wall"]) else "-",
                    cnt(["h_over_d"]), cnt(["V"]), cnt(["passage_small"]), cnt(prof["phi"]), cnt(prof["u_x"]),
                    cnt(["I_median"]), cnt(["mu_median"]),
                    "%d of %d compared (%d not: undetermined)" % (sum(1 for v in fits if v), sum(1 for v in fits if v is not None),
                                                           sum(1 for v in fits if v is None))]) + " |")
    if len(L) == 2:
        return ["No softened group shares a window with a G group of its engine yet."]
    return L + ["", "Cells: beyond the bound / tested (* : a group of one run, its scatter taken from the other group)."]


def label_order(labels):
    return sorted(labels, key=lambda s: (s != REFERENCE, len(s), s))


def build(runs, windows, cache, notes):
    """Everything the page and the JSON show: {engine: {...}}."""
    res = {}
    for eng in sorted({r["engine"] for r in runs}):
        er = [r for r in runs if r["engine"] == eng]
        groups = {}
        for r in er:
            groups.setdefault(r["label"], []).append(r)
        labels = label_order(groups)
        for lab in labels:
            groups[lab].sort(key=lambda r: r["seed"])
            Gs = {r["G"] for r in groups[lab]}
            if len(Gs) > 1:
                notes.append("%s %s: runs with different G (%s) in one group" % (eng, lab, ", ".join("%.3g" % g for g in sorted(Gs))))
            seeds = [r["seed"] for r in groups[lab]]
            if len(set(seeds)) < len(seeds):
                notes.append("%s %s: a seed twice (%s): in each window the first run that reaches it "
                             "counts (those under --root before --add)" % (eng, lab, seeds))
        e = {"labels": labels, "runs": {lab: [{k: v for k, v in r.items()} for r in groups[lab]] for lab in labels},
             "windows": {}}
        e["speed_lines"], e["speed"] = speed_table(groups, labels)
        for w in windows:
            gw, skipped = {}, []
            for lab in labels:
                rr, got = [], set()
                for r in sorted(groups[lab], key=lambda r: r["order"]):    # one run per seed
                    if reaches(r, w) and r["seed"] not in got:
                        rr.append(r)
                        got.add(r["seed"])
                rr.sort(key=lambda r: r["seed"])
                if not rr:
                    skipped.append("%s (its runs end at %s s)" % (lab, ", ".join("%g" % r["t_last"] for r in groups[lab])))
                    continue
                if len(rr) < len(groups[lab]):
                    notes.append("%s %s %s: %d of %d runs reach the window" % (eng, lab, wkey(w), len(rr), len(groups[lab])))
                mp = [measure_run(r, w, cache) for r in rr]
                profs = [p for _, pp in mp for p in pp]
                gw[lab] = {"runs": rr, "measures": [m for m, _ in mp], "pooled_fits": pooled_fits(profs, w) if profs else {},
                           "run_fits": run_fit_stats([m for m, _ in mp])}
                for m, _ in mp:
                    notes.extend("%s %s %s: %s" % (eng, lab, wkey(w), n) for n in m["rheology"]["notes"])
            ww = {"skipped": skipped, "groups": gw, "labels": [lab for lab in labels if lab in gw]}
            if REFERENCE in gw:
                ww["vs_reference"] = {lab: compare(gw[lab], gw[REFERENCE]) for lab in ww["labels"] if lab != REFERENCE}
            e["windows"][wkey(w)] = ww
        res[eng] = e
    return res


ENGINE_NAMES = {"yade": "YADE", "liggghts": "LIGGGHTS"}


def page_sections(res, windows, notes):
    L = ["What was compared: the thesis-depth strip (`strip7k` of `benchmarks/engine_parity.py`: "
         "examples/base_case_strip.toml, 450 mm x 22.5 mm, periodic across, with the feed of "
         "yade_scripts/sweeps/thesis_strip_7k.table, the frame method and the grid plate) at "
         "Table 3.1's particle shear modulus G = 23 MPa (group `G`) "
         "and softened to G / 10 (`G10`) and G / 100 (`G100`); the time step grows as G^-1/2 "
         "(dt = 0.7 x the P-wave step), the guard's tick was kept in simulated time "
         "(`check_every_steps`, `speed_check_steps` scaled by sqrt(10) and 10).  Each group: the "
         "feed seeds listed, one run each, all else the same.  Per window t0..t1: h/d (h = solid "
         "volume / (area x 0.55), d = 4 mm), <V> (mass-weighted) and the passage of fines in "
         "45 mm windows along x; phi(z), u_x(z) at three positions (Gaussian CG, w = 3 mm, "
         "45 mm windows); median I and median mu per position and the mu(I), phi(I) fits "
         "through the study pipeline (`postproc.study.Study`, positions layout, the study's "
         "rheology CG; the fits pool the dense points, phi > 0.2, of the three positions: per "
         "run, and per group over all its runs).  Seed mean +- seed standard deviation s; a "
         "softened group's value is in **bold** where it differs from G's beyond "
         "2 sqrt(s_a^2/n_a + s_G^2/n_G) (`postproc.seeds.two_sample`; with 3 seeds a side about "
         "12 % of the windows are flagged by chance alone); a group of one run takes the other's "
         "s (\"s assumed\"; with 1 or 2 seeds a scatter is itself uncertain by a factor ~2 or more, so "
         "a single very small s can flag a tiny difference: read the rms columns too).  Only depths / "
         "windows where G's mean phi (h/d) > 0.05 are tested.  "
         "Wall times: the runs shared the 2 cores with other runs and helpers: indicative; "
         "steps are exact.", ""]
    L += ["## Summary", ""] + summary_table(res, windows) + [""]
    if notes:
        L += ["Notes:", ""] + ["- %s" % n for n in notes] + [""]
    for eng, e in res.items():
        name = ENGINE_NAMES.get(eng, eng)
        L += ["## %s" % name, "", "Speed (whole runs):", ""] + e["speed_lines"] + [""]
        for w in windows:
            ww = e["windows"][wkey(w)]
            L += ["### %s, t = %g-%g s" % (name, w[0], w[1]), ""]
            if w[2] > 1:
                L += ["Frame stride %d (one frame in %d of the window)." % (w[2], w[2]), ""]
            if ww["skipped"]:
                L += ["Not reached by: %s." % "; ".join(ww["skipped"]), ""]
            labs = ww["labels"]
            if not labs:
                continue
            L += ["Runs: %s." % "; ".join("%s seeds %s (frames in the window: %s; %s)" % (
                lab, ",".join(str(r["seed"]) for r in ww["groups"][lab]["runs"]),
                ", ".join(str(m["frames"]) for m in ww["groups"][lab]["measures"]),
                ", ".join(shown(r["path"]) for r in ww["groups"][lab]["runs"])) for lab in labs), ""]
            if REFERENCE not in ww["groups"]:
                L += ["No %s run reaches this window: no comparison." % REFERENCE, ""]
            elif len(labs) > 1:
                L += ["Against %s:" % REFERENCE, ""] + comparison_table(ww["vs_reference"], labs) + [""]
            L += ["Along x:", ""] + along_table(ww["groups"], labs) + [""]
            L += ["Rheology per position (median over the bed's points with phi > 0.05):", ""] + \
                rheology_table(ww["groups"], labs) + [""]
    return L


def jsonable(o):
    """o with numpy values plain and NaN / inf as None (strict JSON)."""
    if isinstance(o, dict):
        return {str(k): jsonable(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [jsonable(v) for v in o]
    if isinstance(o, np.ndarray):
        return jsonable(o.tolist())
    if isinstance(o, (np.floating, float)):
        return float(o) if math.isfinite(o) else None
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.bool_,)):
        return bool(o)
    return o


SKELETON = """# Particle stiffness on both engines: speed against accuracy (issue 18, point 4)

<!-- generated:command -->
<!-- /generated:command -->

## Current answer

(By hand, from the tables below.)

<!-- generated:results -->
<!-- /generated:results -->
"""


def shown_argv(argv):
    """The command line as the page prints it: paths from runs/ on, --cache (not an input) left out."""
    out, skip = [], False
    for a in argv:
        if skip or a.startswith("--cache"):
            skip = a == "--cache"
            continue
        lab, sep, rest = a.rpartition("=") if "=" in a else ("", "", a)
        out.append(lab + sep + (shown(rest) if rest.startswith(os.sep) else rest))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", default=os.path.join(ROOT, "runs", "stiff"), help="ROOT/LABEL/ENGINE/strip7k_sN/*.h5")
    ap.add_argument("--windows", default=DEFAULT_WINDOWS,
                    help="time windows T0:T1[:STRIDE] [s], comma-separated (STRIDE: every n-th frame)")
    ap.add_argument("--add", action="append", default=None,
                    help="LABEL=RUN.h5, a finished run outside ROOT (repeatable; default: the 10 s LIGGGHTS G seed 1)")
    ap.add_argument("--cache", default="", help="folder of per-run measures (pickles) kept between calls ('' : none)")
    ap.add_argument("--page", default=os.path.join(ROOT, "docs", "stiffness.md"))
    a = ap.parse_args(argv)
    windows = parse_windows(a.windows)
    if not os.path.isdir(a.root):
        fail("--root: %s is not a folder" % a.root)
    adds = list(DEFAULT_ADD) if a.add is None else a.add
    runs, notes = find_runs(a.root, adds)
    if not runs:
        fail("no finished run under %s (or --add)" % a.root)
    res = build(runs, windows, a.cache, notes)
    argv_shown = shown_argv(sys.argv[1:] if argv is None else list(argv))
    cmd = "Written by `.venv/bin/python benchmarks/stiffness.py %s` on %s from %d finished runs." % (
        " ".join(argv_shown), time.strftime("%Y-%m-%d %H:%M"), len(runs))
    import _harness
    if not os.path.exists(a.page):
        from screenlib.xdmf import write_text_atomic
        os.makedirs(os.path.dirname(os.path.abspath(a.page)), exist_ok=True)
        write_text_atomic(a.page, SKELETON)
    _harness.write_page(a.page, "command", cmd)
    _harness.write_page(a.page, "results", "\n".join(page_sections(res, windows, notes)))
    out = {"command": cmd, "windows": [wkey(w) for w in windows], "notes": notes, "engines": {}}
    for eng, e in res.items():
        ej = {"labels": e["labels"], "speed": e["speed"],
              "runs": {lab: [dict(r, path=shown(r["path"])) for r in rr] for lab, rr in e["runs"].items()}, "windows": {}}
        for wk, ww in e["windows"].items():
            ej["windows"][wk] = {"skipped": ww["skipped"], "vs_reference": ww.get("vs_reference", {}),
                                 "groups": {lab: {"seeds": [r["seed"] for r in g["runs"]],
                                                  "pooled_fits": g["pooled_fits"], "run_fits": g["run_fits"],
                                                  "runs": [dict(m, path=shown(r["path"])) for r, m in zip(g["runs"], g["measures"])]}
                                            for lab, g in ww["groups"].items()}}
        out["engines"][eng] = ej
    from screenlib.xdmf import write_text_atomic
    write_text_atomic(os.path.splitext(a.page)[0] + ".json", json.dumps(jsonable(out), indent=1) + "\n")
    print(open(a.page).read())
    return 0


if __name__ == "__main__":
    sys.exit(main())
