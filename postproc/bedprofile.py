"""Bed depth, mean velocity and passage along the screen (issue 11, sections 5-6).

    screenflow bedprofile RUN.h5 [--t0 1.5] [--t1 T] [--x-windows 5] [--json OUT.json]
    (or python -m postproc.bedprofile ...)

Per window along the slope (time-averaged over the frames with t0 <= t <= t1):

* h = solid volume / (window area x phi_ref), phi_ref = 0.55 (issue 11's depth measure);
  h/d with d = 4 mm, the thesis's mean diameter (Table 4.1);
* <V> = total down-slope momentum / total mass of the beads above the deck (lab frame);
* the passage rate through the apertures (particles / s / m of width) from the passage log.

And per run: the fraction of frames with beads on the deck but none touching the screen
(a bed thrown off the deck, Gamma > 1), the discharge throughput [kg/s per m of width] and the
fraction of the fed fines that passed.  Pure numpy on postproc.io frames (screen coordinates);
the depth and the passage per window are postproc.along's, the code of the position probes.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass, field

import numpy as np

from . import io as pio
from .along import PHI_REF, passage_counts, solid_depth
from screenlib.schema import PASSAGE_DISCHARGE, PASSAGE_THROUGH
D_MEAN = 4e-3         # thesis Table 4.1: average particle diameter d


def window_edges(length, n):
    """n equal windows over [0, length] (m)."""
    if not (n >= 1 and length > 0):
        raise ValueError("need n >= 1 windows over a length > 0, got n=%r length=%r" % (n, length))
    return np.linspace(0.0, float(length), int(n) + 1)


def depth_velocity(x, volume, mass, vx, edges, area, n_frames, phi_ref=PHI_REF):
    """Depth h [m] = sum(volume)/(n_frames area phi_ref) and <V> = sum(m vx)/sum(m) per window;
    <V> is nan in a window that held no bead.  Inputs pooled over n_frames frames."""
    k = np.digitize(x, edges) - 1
    ok = (k >= 0) & (k < len(edges) - 1)
    nw = len(edges) - 1
    vol = np.bincount(k[ok], weights=volume[ok], minlength=nw)
    m = np.bincount(k[ok], weights=mass[ok], minlength=nw)
    p = np.bincount(k[ok], weights=(mass * vx)[ok], minlength=nw)
    h = solid_depth(vol, max(n_frames, 1), area, phi_ref)
    with np.errstate(invalid="ignore", divide="ignore"):
        v = np.where(m > 0, p / np.where(m > 0, m, 1.0), np.nan)
    return h, v


@dataclass
class BedProfile:
    t0: float = 1.5
    t1: float = math.inf
    n_windows: int = 5
    phi_ref: float = PHI_REF
    d_ref: float = D_MEAN
    results: dict = field(default_factory=dict)

    def compute(self, path):
        with pio.open_run(path) as run:
            cfg = run.config
            L = cfg["scene"]["strip_length_m"] or cfg["screen"]["length_m"]
            if cfg["scene"]["kind"] == "full":
                L = cfg["screen"]["length_m"]
            W = run.cell[1] if run.cell[1] > 0 else cfg["screen"]["width_m"]
            edges = window_edges(L, self.n_windows)
            area = (edges[1] - edges[0]) * W
            xs, vols, ms, vxs = [], [], [], []
            nf = n_air = 0
            t_last = 0.0
            for fr in run.frames(t0=self.t0, t1=self.t1, screen=True):
                p = fr.particles
                z = p["pos"][:, 2]
                on = z > 0.0                      # centres above the deck's mean surface
                nf += 1
                t_last = fr.time
                r = p["radius"][on]
                xs.append(p["pos"][on, 0])
                vols.append(4.0 / 3.0 * math.pi * r ** 3)
                ms.append(p["mass"][on])
                vxs.append(p["vel"][on, 0])
                if on.any():
                    ids = set(p["id"][on].tolist())
                    c = fr.contacts
                    touching = np.isin(c["id1"][c["id2"] < 0], list(ids)).any()
                    n_air += 0 if touching else 1
            if nf == 0:
                raise ValueError("%s: no frame at t >= %g s" % (path, self.t0))
            cat = (lambda a: np.concatenate(a) if a else np.zeros(0))
            h, v = depth_velocity(cat(xs), cat(vols), cat(ms), cat(vxs), edges, area, nf,
                                  self.phi_ref)
            pas = run.screen_passage          # positions in screen coordinates
            t1 = max(t_last, self.t0 + 1e-9)   # the frames' window (passage counted over it)
            sel = (pas["time"] >= self.t0) & (pas["time"] <= t1)
            nsp = len(run.species["radius"])
            npass = np.array([passage_counts(pas, self.t0, t1, (a, b), None, nsp).sum()
                              for a, b in zip(edges[:-1], edges[1:])])
            dur = t1 - self.t0
            rho = cfg["material"]["particle_density_kg_m3"]
            dis = sel & (pas["kind"] == PASSAGE_DISCHARGE)
            m_dis = float(np.sum(rho * 4.0 / 3.0 * math.pi * pas["radius"][dis] ** 3))
            fed = run.fed(-1)
            allpass = pas["kind"] == PASSAGE_THROUGH
            small_passed = int(np.sum(allpass & (pas["species"] == 0)))
            self.results = {
                "path": str(path), "t0": self.t0, "t1": t_last, "frames": nf,
                "x_mid_m": (0.5 * (edges[1:] + edges[:-1])).tolist(),
                "h_m": h.tolist(), "h_over_d": (h / self.d_ref).tolist(),
                "v_mean_m_s": [None if not np.isfinite(q) else float(q) for q in v],
                "passage_per_s_per_m": (npass / max(dur, 1e-12) / W).tolist(),
                "discharge_kg_s_per_m": m_dis / max(dur, 1e-12) / W,
                "fines_passed_fraction": (small_passed / fed[0]) if fed is not None and fed[0] > 0 else None,
                "large_passed": int(np.sum(allpass & (pas["species"] == 1))),
                "frames_without_screen_contact": n_air,
                "fraction_frames_airborne": n_air / nf,
            }
        return self



def _add_args(ap):
    ap.add_argument("run")
    ap.add_argument("--t0", type=float, default=1.5, help="average from this time [s] (default 1.5)")
    ap.add_argument("--t1", type=float, default=math.inf, help="to this time [s] (default: the end)")
    ap.add_argument("--x-windows", type=int, default=5, help="equal windows along x (default 5)")
    ap.add_argument("--json", default=None, help="also write the results to this JSON file")


def add_parser(sub):
    """`screenflow bedprofile RUN.h5 ...` (screenflow.cli's command table)."""
    q = sub.add_parser("bedprofile", help="bed depth, mean velocity and passage along x (one run)",
                       description=__doc__.splitlines()[0])
    _add_args(q)
    q.set_defaults(func=cmd_bedprofile)


def main(argv=None):
    """`python -m postproc.bedprofile` (the same as `screenflow bedprofile`)."""
    ap = argparse.ArgumentParser(prog="python -m postproc.bedprofile", description=__doc__.splitlines()[0])
    _add_args(ap)
    return cmd_bedprofile(ap.parse_args(argv))


def cmd_bedprofile(a):
    try:
        b = BedProfile(t0=a.t0, t1=a.t1, n_windows=a.x_windows).compute(a.run)
    except (ValueError, OSError, pio.schema.SchemaError) as e:
        print("screenflow bedprofile: error: %s" % e, file=sys.stderr)
        return 2
    r = b.results
    print("x (mm)   " + " ".join("%6.0f" % (1e3 * x) for x in r["x_mid_m"]))
    print("h/d      " + " ".join("%6.2f" % x for x in r["h_over_d"]))
    print("<V> m/s  " + " ".join("%6.3f" % x if x is not None else "     -" for x in r["v_mean_m_s"]))
    print("pass/s/m " + " ".join("%6.0f" % x for x in r["passage_per_s_per_m"]))
    print("discharge %.4g kg/s/m, fines passed %s, large passed %d, airborne frames %d/%d" % (
        r["discharge_kg_s_per_m"], r["fines_passed_fraction"], r["large_passed"],
        r["frames_without_screen_contact"], r["frames"]))
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(r, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
