"""`screenflow post ...`: post-processing from the shell (runs in the venv).

    screenflow post profile RUN.h5 --out DIR   time-averaged CG depth profile (.vtr + .csv)
    screenflow post plane   RUN.h5 --out DIR   x-z plane averaged over the width, per frame (.pvd)
    screenflow post grid    RUN.h5 --out DIR   3D grid, per frame (.pvd) or time-averaged
    screenflow post particles RUN.h5 --out DIR particles + the screen per frame (.vtp + .pvd)
    screenflow post study   RUN.h5 ... --out DIR   the study report (markdown + PNG)
    screenflow snapshot RUN.h5 --frame -1 --out x.png   a picture: particles, plate, CG slice
    screenflow xdmf RUN.h5                     RUN.xdmf next to the run: open the raw run in ParaView

Every VTK output is in the screen frame (x down the slope, z depth) unless --frame global;
arrays, units and component names: docs/outputs.md.
"""
from __future__ import annotations

import os
import sys


def _err(msg):
    print("screenflow: error: %s" % msg, file=sys.stderr)
    return 2


def _common(p):
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--t0", type=float, default=None, help="start of the time window [s] (default: second half)")
    p.add_argument("--t1", type=float, default=None, help="end of the time window [s]")
    p.add_argument("--stride", type=int, default=1, help="every n-th frame")
    _positive(p, "--spacing", help="grid spacing [m] (default: width/5 for profile and plane, width/2 for grid)")
    _frame_arg(p)
    add_cg_options(p)


def _positive(p, flag, **kw):
    """A float flag checked positive by _guard (postproc.options.check_args), default None."""
    from .options import add_check
    act = p.add_argument(flag, type=float, **{"default": None, **kw})
    add_check(p, act.dest, flag, {"positive": True})


def _frame_arg(p):
    p.add_argument("--frame", choices=("screen", "global"), default="screen",
                   help="coordinates of the VTK output: the screen frame (default; x down the slope, "
                        "z depth, as the CG) or the run file's global frame (as the .xdmf)")


# default grid spacing in units of the kernel width w: a Gaussian of standard deviation w
# sampled every w/2 keeps its spectrum to exp(-(2 pi)^2 / 2) ~ 3e-9 at the Nyquist frequency
SPACING_W = {"profile": 0.2, "plane": 0.2, "grid": 0.5}
GRID_LIMIT_MB = 1000.0    # default --max-size of post grid: the whole output, all frames


def _spacing(a, kind):
    return a.spacing if a.spacing is not None else SPACING_W[kind] * a.cg_width


def _to_global(run, a):
    return (run.screen_axes, run.screen_origin) if a.frame == "global" else None


def add_cg_options(p, base=None):
    """--width, --cutoff, --engine, --line-rule, --kinetic-reference ...: every CGConfig setting
    marked for the CLI, with its default (from `base`, default CGConfig()) and its choices.  The
    float settings (width, cut-off) are scales: checked positive by _guard."""
    from .cg.config import CGConfig
    from .options import add_check
    base = base or CGConfig()
    for name, _, meta in CGConfig.cli_settings():
        default = getattr(base, name)
        kw = dict(default=default, help="%s (default %s)" % (meta["help"], default),
                  metavar=None if meta.get("choices") else name.upper())
        if meta.get("choices"):
            kw["choices"] = meta["choices"]
        elif isinstance(default, float):
            kw["type"] = float
        flag = meta.get("flag") or "--" + name.replace("_", "-")
        p.add_argument(flag, dest="cg_" + name, **kw)
        if kw.get("type") is float:
            add_check(p, "cg_" + name, flag, {"positive": True})


def cg_config(a, base=None, **extra):
    """The CGConfig of the parsed CG options (add_cg_options)."""
    from .cg.config import CGConfig
    base = base or CGConfig()
    return base.replace(**{n: getattr(a, "cg_" + n) for n, _, _ in CGConfig.cli_settings()}, **extra)


def _window(run, a):
    return run.window(a.t0, a.t1, a.stride)


def _extent(run, idx, a):
    """Screen-coordinate bounds of the particles over the window's first and last frames."""
    import numpy as np
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    for i in (idx[0], idx[-1]):
        fr = run.frame(int(i)).to_screen()
        p = np.asarray(fr.particles["pos"])
        if p.size:
            lo, hi = np.minimum(lo, p.min(0)), np.maximum(hi, p.max(0))
    if not np.all(np.isfinite(lo)):
        raise ValueError("no particles in the time window")
    lo[2] = 0.0
    for k in range(3):
        if run.cell[k] > 0:
            lo[k], hi[k] = 0.0, run.cell[k]
    return lo, hi


def cmd_profile(a):
    import numpy as np
    from .cg import DepthProfile
    from .io import open_run
    from .vtkio import cg_provenance, write_view
    with open_run(a.run) as run:
        idx = _window(run, a)
        lo, hi = _extent(run, idx, a)
        cfg = cg_config(a, progress=True)
        z = np.arange(0.0, hi[2] + 2 * cfg.width, _spacing(a, "profile"))
        view = DepthProfile(z, config=cfg)
        view.compute_series((run.frame(int(i)) for i in idx), keep_series=False)
        prov = cg_provenance(view, run, idx, stride=a.stride, frame=a.frame)
        species, tg = run.species["name"], _to_global(run, a)
    os.makedirs(a.out, exist_ok=True)
    paths = write_view(os.path.join(a.out, "profile.vtr"), view, species=species, provenance=prov,
                       to_global=tg, at=(0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1])))
    print("profile over %d frames (t = %.3g..%.3g s): %s" % (len(view.times), view.times[0], view.times[-1],
                                                             ", ".join(paths)))
    return 0


def grid_size_bytes(shape, n_arrays_components, n_frames, itemsize):
    """Bytes of a grid output: points x components x item size x frames (+ ~1 % XML)."""
    import numpy as np
    return int(np.prod(shape, dtype=float) * n_arrays_components * itemsize * n_frames * 1.01)


def cmd_fields(a, kind):
    import numpy as np
    from .cg import Grid3D, PlaneXZ
    from .cg.fields import components_per_point
    from .io import open_run
    from .vtkio import cg_provenance, view_fields, write_grid, write_pvd
    h = _spacing(a, kind)
    dtype = np.float64 if (kind == "plane" or getattr(a, "float64", False)) else np.float32
    with open_run(a.run) as run:
        idx = _window(run, a)
        lo, hi = _extent(run, idx, a)
        ax = [np.arange(lo[k], hi[k] + 0.5 * h, h) for k in range(3)]
        ax[2] = np.arange(0.0, hi[2] + 2 * a.cg_width, h)
        if kind == "plane":
            ax[1] = np.array([0.5 * (lo[1] + hi[1])])    # the plane sits mid-window, in the bed
        shape = tuple(v.size for v in ax)
        # components per point: mixture + each species, each what CGFields.as_dict writes (FIELDS)
        cfg = cg_config(a)
        comps = (1 + len(run.species["name"])) * components_per_point(cfg.gradients, cfg.stress_divergence)
        est = grid_size_bytes(shape, comps, len(idx), np.dtype(dtype).itemsize)
        limit = getattr(a, "max_size", None)
        limit = GRID_LIMIT_MB if limit is None else limit
        print("%s: %d frames of %s points (spacing %.3g mm, %s): up to %.4g MB" % (
            kind, len(idx), " x ".join(map(str, shape)), 1e3 * h, np.dtype(dtype).name, est / 2**20))
        if kind == "grid" and est > limit * 2**20 and not getattr(a, "force", False):
            raise ValueError("post grid would write ~%.0f MB (%d frames of %s points at %.3g mm), "
                             "over --max-size %.0f MB: use a coarser --spacing, fewer frames "
                             "(--t0/--t1/--stride), a larger --max-size, or --force" % (
                                 est / 2**20, len(idx), " x ".join(map(str, shape)), 1e3 * h, limit))
        os.makedirs(a.out, exist_ok=True)
        view = PlaneXZ(ax[0], ax[2], config=cfg) if kind == "plane" else Grid3D(ax[0], ax[1], ax[2], config=cfg)
        entries = []
        species, tg = run.species["name"], _to_global(run, a)
        from tqdm import tqdm     # the terminal bar (tqdm.auto adds asyncio: 35 ms)
        for i in tqdm(idx, desc=kind):
            fr = run.frame(int(i))
            view.compute(fr)
            data = view_fields(view, species=species)
            prov = cg_provenance(view, run, [i], frame=a.frame, spacing_m=h, dtype=np.dtype(dtype).name)
            name = "%s_%06d.vtr" % (kind, int(i))
            kw = dict(axes=view.axes, dtype=dtype, to_global=tg, time=fr.time, provenance=prov, species=species)
            if kind == "plane":
                data = {k: np.asarray(v).reshape((ax[0].size, 1, ax[2].size) + np.shape(v)[1:]) for k, v in data.items()}
            p = write_grid(os.path.join(a.out, name), ax[0], ax[1], ax[2], data, **kw)
            entries.append((fr.time, p))
    pvd = os.path.join(a.out, "%s.pvd" % kind)
    write_pvd(pvd, entries)
    print("%d frames -> %s (open it in ParaView)" % (len(entries), pvd))
    return 0


def cmd_particles(a):
    """Particles of every frame in the window as .vtp point clouds (velocity, angular_velocity,
    radius, mass, species, id as point data) and the screen (plate + walls, moved by the
    screen's displacement) as a second part of the same .pvd series: open in ParaView, glyph
    the particles with a sphere scaled by radius.  Screen frame unless --frame global."""
    import numpy as np
    from tqdm import tqdm
    from .io import open_run
    from .vtkio import (FRAME_GLOBAL, FRAME_SCREEN, _atomic, particles_polydata, screen_geometry,
                        screen_polydata, write_pvd)
    os.makedirs(a.out, exist_ok=True)
    entries = []
    fmode = FRAME_GLOBAL if a.frame == "global" else FRAME_SCREEN
    with open_run(a.run) as run:
        t = run.times
        idx = run.indices(a.t0, a.t1, a.stride)
        if len(idx) == 0:
            raise ValueError("no frame in the time window (frames span %g..%g s)" % (t[0], t[-1]))
        geom = None
        if not a.no_screen:
            try:
                geom = screen_geometry(run.config)
            except (ValueError, KeyError, TypeError) as e:
                print("screenflow: warning: no screen geometry: %s" % e, file=sys.stderr)
        to_frame = None if a.frame == "global" else (run.screen_axes, run.screen_origin)
        last = None
        for i in tqdm(idx, desc="particles"):
            fr = run.frame(int(i))
            frm = fr if a.frame == "global" else fr.to_screen()
            prov = {"run_file": os.path.abspath(run.path), "frame_index": int(i)}
            cloud = particles_polydata(frm.particles, fr.time, fmode, run.species["name"], prov)
            name = os.path.join(a.out, "particles_%06d.vtp" % int(i))
            _atomic(name, lambda tmp, c=cloud: c.save(tmp))
            entries.append((fr.time, name, 0))
            if geom is not None:
                disp = np.asarray(fr.screen["displacement"], float)
                if last is None or not np.array_equal(disp, last[0]):   # a still screen: one file
                    sname = os.path.join(a.out, "screen_%06d.vtp" % int(i))
                    poly = screen_polydata(geom, disp, to_frame, fr.time, fmode, prov)
                    _atomic(sname, lambda tmp, c=poly: c.save(tmp))
                    last = (disp, sname)
                entries.append((fr.time, last[1], 1))
    pvd = os.path.join(a.out, "particles.pvd")
    write_pvd(pvd, entries)
    print("%d frames -> %s" % (len(idx), pvd))
    return 0


def cmd_study(a):
    """`screenflow study RUNS... [--positions ...] [--cluster ...]`: one postproc.study.Study
    whose layout the flags choose (whole, --x-windows N, --positions), here or on Dask."""
    from . import options, probes, study_config
    from .cg.config import CGConfig
    P = study_config.ProbeConfig
    given = options.given(P, a)          # a flag left out keeps ProbeConfig's default
    probe = P(cg=cg_config(a, CGConfig.for_rheology()), **given)
    from screenflow import backends
    backend = backends.backend_from_args(a)     # the option checks hold for every layout
    if a.positions:   # profiles at positions along the screen (postproc.positions)
        for name in ("n_x_windows", "x_window_m"):
            if name in given:
                raise ValueError("%s and --positions are two probe layouts: give one (the positions' "
                                 "windows are --x-length long)" % options.flag_given(P, a, name))
        from .positions import run_cli
        run = lambda mapper: run_cli(a, probe, mapper)          # noqa: E731
    else:
        run = lambda mapper: _whole_study(a, probes.x_windows(probe.n_x_windows), probe, mapper)  # noqa: E731
    if backend is None:
        return run(None)
    from .parallel import DaskMap
    with backends.dask_client(**backend) as client:
        return run(DaskMap(client, a.frames_per_task))


def _whole_study(a, layout, probe, mapper):
    from .study import Study
    st = Study(layout, probe).compute(a.runs, mapper=mapper)
    path = st.write_report(a.out)
    for p, why in st.failed:
        print("skipped %s: %s" % (p, why), file=sys.stderr)
    print("report: %s (%d runs, %d failed)" % (path, len(st.profiles), len(st.failed)))
    return 0 if not st.failed else 1


def add_parser(sub):
    post = sub.add_parser("post", help="post-process run files (coarse-graining, VTK, study)")
    ps = post.add_subparsers(dest="post_cmd", required=True)
    p = ps.add_parser("profile", help="time-averaged CG depth profile -> VTK + CSV")
    p.add_argument("run")
    _common(p)
    p.set_defaults(func=lambda a: _guard(cmd_profile, a))
    for kind in ("plane", "grid"):
        q = ps.add_parser(kind, help="CG fields on an x-z plane / 3D grid per frame -> .pvd series")
        q.add_argument("run")
        _common(q)
        if kind == "grid":
            _positive(q, "--max-size", metavar="MB",
                      help="refuse to write more than this [MB] (default %.0f)" % GRID_LIMIT_MB)
            q.add_argument("--force", action="store_true", help="write whatever the size")
            q.add_argument("--float64", action="store_true",
                           help="double precision (default float32: half the size)")
        q.set_defaults(func=lambda a, k=kind: _guard(lambda b: cmd_fields(b, k), a))
    q = ps.add_parser("particles", help="particles per frame -> .vtp + .pvd (ParaView)")
    q.add_argument("run")
    q.add_argument("--out", required=True)
    q.add_argument("--t0", type=float, default=None)
    q.add_argument("--t1", type=float, default=None)
    q.add_argument("--stride", type=int, default=1)
    q.add_argument("--no-screen", action="store_true", help="particles only (no plate / walls)")
    _frame_arg(q)
    q.set_defaults(func=lambda a: _guard(cmd_particles, a))
    _study_args(ps.add_parser("study", help="post-process a sweep into one report"))


def add_study_parser(sub):
    """`screenflow study RUNS...` (the same as `screenflow post study`)."""
    _study_args(sub.add_parser("study", help="post-process a sweep of runs into one report (markdown + PNG)"))


def _study_args(s):
    """The study's flags: ProbeConfig's and PositionsConfig's generated from their field metadata
    (postproc/study_config.py, postproc.options), the CG settings (add_cg_options), the Dask
    backend (screenflow.backends)."""
    from . import options, study_config
    from .cg.config import CGConfig
    s.add_argument("runs", nargs="+")
    s.add_argument("--out", required=True)
    options.add_options(s, study_config.ProbeConfig)
    add_cg_options(s, CGConfig.for_rheology())   # the study's CG settings (= ProbeConfig().cg: 4w)
    g = s.add_argument_group("positions along the screen (postproc.positions, thesis Fig. 3.2a; "
                             "defaults: postproc.study_config.PositionsConfig)")
    options.add_options(s, study_config.PositionsConfig, group=g)
    g.add_argument("--compare-strip", nargs="+", default=None, metavar="STRIP.h5",
                   help="also compare these open-strip runs with the runs' centre at the same x "
                        "(comparison.md, issue 11 section 4)")
    from screenflow.backends import add_cluster_args
    add_cluster_args(s)
    s.add_argument("--frames-per-task", type=int, default=0,
                   help="with a Dask cluster: frames per worker task (default: about one task per worker over all runs)")
    s.set_defaults(func=lambda a: _guard(cmd_study, a))


MIN_WIDTH_PER_DIAMETER = 0.25   # w below d/4 resolves single beads: no continuum field


def _check_width(path, width):
    """Refuse a CG width far below the smallest bead (one line naming both)."""
    import warnings
    import numpy as np
    from .io import open_run
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)   # cut files: the command warns itself
        with open_run(path) as run:
            radius = np.asarray(run.species["radius"], float)
    if radius.size and width < MIN_WIDTH_PER_DIAMETER * 2 * radius.min():
        raise ValueError("--width %g m is far below the smallest bead (d = %g m): the fields would "
                         "resolve single beads, not a continuum; use --width >= %g m (d/4; "
                         "docs/coarse-graining.md)" % (width, 2 * radius.min(),
                                                       MIN_WIDTH_PER_DIAMETER * 2 * radius.min()))


def _guard(fn, a, out_is_file=False):
    """User errors (bad file, empty window, bad numbers) -> one line, exit 2.  out_is_file: --out
    names a file (snapshot's PNG), replaced if it exists; else a folder."""
    from screenlib.schema import SchemaError
    from .options import check_args
    try:
        check_args(a)        # every flag registered with its rules (options.add_check), by name
    except ValueError as e:
        return _err(str(e))
    for p in ([a.run] if hasattr(a, "run") else a.runs) + list(getattr(a, "compare_strip", None) or []):
        if not os.path.exists(p):
            return _err("%s does not exist" % p)
    from screenlib.rundir import check_output_dir
    if out_is_file and os.path.isdir(a.out):
        return _err("--out %s is a folder: give the file to write" % a.out)
    # before computing, not after; a file output (snapshot's PNG) in a folder that can take it
    problem = check_output_dir(os.path.dirname(os.path.abspath(a.out)) if out_is_file else a.out, min_free=0)
    if problem:
        return _err(problem.replace("output folder", "--out folder"))
    try:
        w = getattr(a, "cg_width", None)          # the --width option (postproc.cg.config)
        if w is not None and hasattr(a, "run"):
            _check_width(a.run, w)
        return fn(a)
    except (SchemaError, ValueError, OSError) as e:
        return _err(str(e))
