"""`screenflow snapshot RUN.h5 --frame -1 --out x.png`: one picture of a frame (pyvista off-screen).

Top: the particles as spheres coloured by species on the plate and walls (screen frame, side view
from -y, slightly from above).  Bottom: a CG field of the same frame on the x-z plane averaged
over the width (default volume_fraction), at the same scale and x range, so the two line up.

    screenflow snapshot runs/small/small_strip.h5 --out runs/small/frame.png
    screenflow snapshot RUN.h5 --frame 10 --field velocity --component 0 --out u.png
"""
from __future__ import annotations

import os
import sys

SPECIES_COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728")


def snapshot(run_path, out, frame=-1, field="volume_fraction", component=None, width=5e-3,
             cutoff=3.0, size=(1400, 1000)):
    """Render frame `frame` of a run to the PNG `out`; returns (out, summary dict)."""
    import numpy as np
    import pyvista as pv
    from .cg import CGConfig, PlaneXZ
    from .io import open_run
    from .vtkio import _atomic, screen_geometry, screen_polydata, view_fields
    pv.OFF_SCREEN = True
    _headless_opengl()
    with open_run(run_path) as run:
        if run.n_frames == 0:
            raise ValueError("%s has no complete frame" % run_path)
        if not -run.n_frames <= frame < run.n_frames:
            raise ValueError("--frame %d: the run has %d frames (0..%d, or -1 for the last)" % (
                frame, run.n_frames, run.n_frames - 1))
        fr = run.frame(frame)
        s = fr.to_screen()
        p = s.particles
        if len(p["id"]) == 0:
            raise ValueError("frame %d (t = %.4g s) has no particles" % (frame, fr.time))
        geom = screen_geometry(run.config)
        plate = screen_polydata(geom, fr.screen["displacement"], (run.screen_axes, run.screen_origin))
        pos = np.asarray(p["pos"], float)
        rad = np.asarray(p["radius"], float)
        lo = (pos - rad[:, None]).min(0)
        hi = (pos + rad[:, None]).max(0)
        x0, x1 = min(lo[0], plate.bounds[0]), max(hi[0], plate.bounds[1])
        h = 0.2 * width
        x = np.arange(x0, x1 + 0.5 * h, h)
        z = np.arange(0.0, hi[2] + 2 * width, h)
        view = PlaneXZ(x, z, config=CGConfig(width=width, cutoff=cutoff)).compute(fr)
        data = view_fields(view, species=run.species["name"])
        if field not in data:
            raise ValueError("--field %r: not a CG field (one of %s)" % (field, ", ".join(sorted(data))))
        a = np.asarray(data[field], float)
        if a.ndim > 1:
            a = a.reshape(a.shape[0], -1)
            k = 0 if component is None else component
            if not 0 <= k < a.shape[1]:
                raise ValueError("--component %d: %s has %d components" % (k, field, a.shape[1]))
            a = a[:, k]
            label = "%s[%d]" % (field, k)
        else:
            label = field
        ymid = 0.5 * (lo[1] + hi[1])
        grid = pv.ImageData(dimensions=(x.size, 1, z.size), spacing=(h, 1.0, h), origin=(x[0], ymid, 0.0))
        grid.point_data[label] = a.reshape(x.size, z.size).T.ravel()   # VTK order: x fastest
        names = run.species["name"]
        time = fr.time
        balls = pv.PolyData(pos)
        balls.point_data["radius"] = rad
        balls.point_data["species"] = np.asarray(p["species"])
    sphere = pv.Sphere(radius=1.0, theta_resolution=16, phi_resolution=12)
    pl = pv.Plotter(off_screen=True, shape=(2, 1), window_size=size, border=False)
    pl.subplot(0, 0)
    pl.add_mesh(plate, color="#9a9a9a", opacity=1.0)
    for g in np.unique(balls.point_data["species"]):
        sub = balls.extract_points(balls.point_data["species"] == g, adjacent_cells=False)
        glyphs = sub.glyph(scale="radius", geom=sphere, orient=False)
        pl.add_mesh(glyphs, color=SPECIES_COLOURS[int(g) % len(SPECIES_COLOURS)], smooth_shading=True,
                    label="%s (%d)" % (names[int(g)] if int(g) < len(names) else g, sub.n_points))
    pl.add_legend(bcolor="white", face="circle", size=(0.18, 0.12), loc="upper right")
    pl.add_text("t = %.3f s, %d particles (screen frame: x down the slope, z depth)" % (time, balls.n_points),
                font_size=10)
    _side_camera(pl, x0, x1, hi[2], up=True)
    pl.subplot(1, 0)
    pl.add_mesh(plate, color="#9a9a9a")
    pl.add_mesh(grid, scalars=label, cmap="viridis", nan_color="white",
                scalar_bar_args={"title": label, "vertical": False, "position_x": 0.3, "width": 0.4})
    pl.add_text("CG %s, x-z plane averaged over the width (w = %.3g mm)" % (label, 1e3 * width), font_size=10)
    _side_camera(pl, x0, x1, hi[2], up=False)
    out = os.fspath(out)
    os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
    _atomic(out, lambda tmp: pl.screenshot(tmp))
    pl.close()
    finite = a[np.isfinite(a)]
    return out, {"time": time, "particles": int(balls.n_points), "field": label,
                 "range": (float(finite.min()), float(finite.max())) if finite.size else (np.nan, np.nan)}


def _headless_opengl():
    """No X display (a cluster node, CI, ssh without -X): ask VTK for an EGL (else OSMesa) window
    straight away.  VTK's own probe tries X first, logs "bad X server connection" and then falls
    back to that same EGL window: the picture is identical, the warning gone.  A
    VTK_DEFAULT_OPENGL_WINDOW the user set is kept; no EGL nor OSMesa: VTK's own probe (and its
    warnings, which then tell of a real problem)."""
    if (not sys.platform.startswith("linux") or os.environ.get("DISPLAY")
            or os.environ.get("VTK_DEFAULT_OPENGL_WINDOW")):
        return
    from ctypes.util import find_library
    for lib, window in (("EGL", "vtkEGLRenderWindow"), ("OSMesa", "vtkOSOpenGLRenderWindow")):
        if find_library(lib):
            os.environ["VTK_DEFAULT_OPENGL_WINDOW"] = window
            return


def _side_camera(pl, x0, x1, ztop, up):
    """Parallel side view from -y (x to the right, z up), the same for both panels."""
    cx, cz = 0.5 * (x0 + x1), 0.5 * ztop
    pl.camera.parallel_projection = True
    pl.camera.focal_point = (cx, 0.0, cz)
    tilt = 0.25 if up else 0.0
    pl.camera.position = (cx, -1.0, cz + tilt)
    pl.camera.up = (0.0, 0.0, 1.0)
    pl.camera.parallel_scale = 0.55 * max(ztop + 0.01, 0.5 * (x1 - x0) * 0.5)


def cmd_snapshot(a):
    out, info = snapshot(a.run, a.out, frame=a.frame, field=a.field, component=a.component, width=a.cg_width)
    print("%s: frame t = %.4g s, %d particles, %s %.4g..%.4g" % (
        out, info["time"], info["particles"], info["field"], *info["range"]))
    return 0


def add_parser(sub):
    q = sub.add_parser("snapshot", help="a PNG of one frame: particles on the plate + a CG field plane")
    q.add_argument("run")
    q.add_argument("--out", required=True, help="PNG file")
    q.add_argument("--frame", type=int, default=-1, help="frame index (default -1, the last)")
    q.add_argument("--field", default="volume_fraction", help="CG field of the lower panel")
    q.add_argument("--component", type=int, default=None, help="component of a vector/tensor field")
    from .cli import _positive
    _positive(q, "--width", dest="cg_width", default=5e-3, help="CG kernel width [m] (default 0.005)")

    def run(a):
        from .cli import _guard
        return _guard(cmd_snapshot, a, out_is_file=True)
    q.set_defaults(func=run)


if __name__ == "__main__":
    import argparse
    ap = argparse.ArgumentParser()
    add_parser(ap.add_subparsers(dest="cmd"))
    args = ap.parse_args(["snapshot"] + sys.argv[1:])
    sys.exit(args.func(args))
