"""The woven deck's geometry against its triangulation (pure numpy, seconds): for a few
(screen.weave_sides, screen.weave_segments), the seat of a 5 mm bead in an aperture
(geometry.weave_seat on the triangles against the round wires), and how many triangles a 5 mm bead
lowered vertically onto the weave overlaps once its overlap with the nearest reaches 1 um (at
rest) or 10 um (an impact at ~0.5 m/s) -- YADE gives every one of them its own contact
(geometry.first_touch); the triangle counts of the strip and of the full screen.

    PYTHONPATH=. python3 benchmarks/woven_geometry.py [--points 150] [--seed 1]

Prints one JSON line per case and a markdown table."""
import argparse
import json

import numpy as np

from screenlib import geometry as g

A, D, R = 3.5e-3, 1e-3, 2.5e-3
P = A + D


def case(sides, segments, points, rng):
    L = 4 * P
    t = g.woven_mesh(L, L, A, D, sides, segments, True, True)
    out = {"sides": sides, "segments": segments,
           "seat_mesh_mm": 1e3 * g.weave_seat(R, A, D, t, tol=1e-9),
           "tri_strip_450x27": g.woven_triangle_count(0.45, 0.027, A, D, sides, segments, False, True),
           "tri_small_90x27": g.woven_triangle_count(0.09, 0.027, A, D, sides, segments, False, True),
           "tri_full": g.woven_triangle_count(0.45, 0.308, A, D, sides, segments)}
    xy = P + rng.random((points, 2)) * 2 * P          # uniform over one weave period
    for ov in (1e-6, 1e-5):
        n = np.array([g.first_touch(t, q, R, ov, tol=1e-8)[1] for q in xy])
        out["touch_%gum" % (ov * 1e6)] = {"one": float(np.mean(n == 1)), "two": float(np.mean(n == 2)),
                                         "three_plus": float(np.mean(n >= 3)), "mean": float(n.mean()),
                                         "max": int(n.max())}
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=150)
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args()
    rng = np.random.default_rng(a.seed)
    exact = 1e3 * g.weave_seat(R, A, D, tol=1e-10)
    print(json.dumps({"seat_round_wires_mm": exact, "seat_plate_mm": 1e3 * g.plate_seat(R, A)}))
    rows = []
    for sides, seg in ((4, 6), (8, 4), (8, 6), (8, 8), (12, 6), (16, 6)):
        c = case(sides, seg, a.points, np.random.default_rng(a.seed))
        print(json.dumps(c), flush=True)
        rows.append(c)
    print("\n| sides | segments | seat [mm] (round wires %.4f) | triangles: 90 x 27 mm / 450 x 27 mm strip / full screen | "
          "triangles touched at 1 um: 1 / 2 / 3+ (mean) | at 10 um: 1 / 2 / 3+ (mean) |" % exact)
    print("|---|---|---|---|---|---|")
    for c in rows:
        t1, t10 = c["touch_1um"], c["touch_10um"]
        print("| %d | %d | %.4f | %d / %d / %d | %.2f / %.2f / %.2f (%.1f) | %.2f / %.2f / %.2f (%.1f) |" % (
            c["sides"], c["segments"], c["seat_mesh_mm"], c["tri_small_90x27"], c["tri_strip_450x27"], c["tri_full"],
            t1["one"], t1["two"], t1["three_plus"], t1["mean"], t10["one"], t10["two"], t10["three_plus"], t10["mean"]))


if __name__ == "__main__":
    main()
