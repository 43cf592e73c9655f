"""The `screenflow` command.  Every subcommand is a row of COMMANDS (below):

    screenflow run CONFIG [--out DIR] [--threads N] [--resume] [--set key=value ...]
    screenflow validate RUN.h5 [...]           check run files against the HDF5 contract
    screenflow batch TABLE --base CONFIG       a parameter table of runs (screenflow.batch)
    screenflow post {profile,plane,grid,particles,study} RUN.h5 --out DIR   (postproc.cli)
    screenflow study RUNS... --out DIR         the study report (postproc.cli)
    screenflow bedprofile RUN.h5               depth, <V> and passage along x (postproc.bedprofile)
    screenflow steady RUN.h5 [REPLICA.h5 ...]  when the run became steady (postproc.steady)
    screenflow slip RUN.h5                     the slip at the deck, basal and seated beads (postproc.slip)
    screenflow xdmf RUN.h5                     RUN.xdmf: open the raw run in ParaView (screenlib.xdmf)
    screenflow snapshot RUN.h5 --out x.png     a picture of one frame (postproc.snapshot)

User errors (bad config, missing files) print one line and exit non-zero, no traceback.  A
command whose module does not import (a broken install) still shows in --help and says which
import failed when it is used.
"""
from __future__ import annotations

import argparse
import os
import sys


def _err(msg, code=2):
    print("screenflow: error: %s" % msg, file=sys.stderr)
    return code


def cmd_run(a):
    from screenlib import config as cfgmod
    from screenlib import timestep
    from .launcher import run_config
    if not os.path.isfile(a.config):
        return _err("configuration file %s does not exist" % a.config)
    try:  # resolve and validate once, before YADE starts: errors surface in a second
        cfg = cfgmod.resolve(a.config, a.set, a.threads, getattr(a, "ranks", None))
        timestep.choose_dt(cfg)
    except cfgmod.ConfigError as e:
        return _err(str(e))
    out = a.out or os.path.join("runs", os.path.splitext(os.path.basename(a.config))[0])
    problem = check_output_dir(out, file_name=cfg.export.file_name, resume=a.resume)
    if problem:
        return _err(problem)
    return run_config(cfg, out, resume=a.resume)


from screenlib.rundir import MIN_FREE_BYTES, check_output_dir, min_free_bytes  # noqa: E402,F401


def cmd_validate(a):
    from screenlib.schema import SchemaError, validate
    code = 0
    for p in a.files:
        try:
            s = validate(p, allow_incomplete_last=a.allow_incomplete, details=True)
            notes = ""
            if s["incomplete"]:
                notes += ", frame%s %s incomplete or lost: readable up to frame %s" % (
                    "s" if len(s["lost_frames"]) > 1 else "", ", ".join(s["lost_frames"]),
                    s["last_complete"] or "(none)")
                if s["last_complete"]:
                    notes += " (t = %.6g s)" % s["last_time"]
            if s["passage_lost"]:
                notes += ", the last %d passage rows lost" % s["passage_lost"]
            if s["cut"]:
                notes += ", file cut short (%d of %d bytes)" % tuple(s["cut"])
            if s["status"].startswith("failed"):   # a conforming file of a run that did not finish
                print("%s: RUN FAILED: %s (%d frames readable%s)" % (
                    p, s["status"][len("failed"):].lstrip(": "), s["n_frames"], notes))
                code = 1
                continue
            print("%s: ok (%d frames, %d passage rows, status %s%s)" % (
                p, s["n_frames"], s["n_passage"], s["status"], notes))
        except SchemaError as e:
            print("%s: INVALID: %s" % (p, e))
            code = 1
    return code


def build_parser(argv=None):
    """The `screenflow` parser.  argv: the command line it is about to parse.  Start-up: a
    command line that starts with a command of COMMANDS imports that command's module only
    (`screenflow post profile` loads no numpy-heavy module of the other commands); any other
    (`--help`, none, an unknown command) imports none and lists every command with its row's
    summary.  None: every command's module (tests; a broken one shows as UNAVAILABLE)."""
    p = argparse.ArgumentParser(prog="screenflow", description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    summary = {name: text for name, _, _, text in COMMANDS}
    r = sub.add_parser("run", help=summary["run"])
    r.add_argument("config")
    r.add_argument("--out", help="output folder (default runs/<config name>)")
    r.add_argument("--threads", type=int, default=None,
                   help="cores of the run: YADE's OpenMP threads, LIGGGHTS's MPI ranks unless time.ranks "
                        "is set (default: time.threads of the configuration)")
    r.add_argument("--ranks", type=int, default=None,
                   help="MPI ranks of a LIGGGHTS run, started with mpirun (default: time.ranks "
                        "of the configuration; 0 there: time.threads)")
    r.add_argument("--resume", action="store_true", help="continue a killed run")
    r.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a configuration value (leaf name or section.key)")
    r.set_defaults(func=cmd_run)
    v = sub.add_parser("validate", help=summary["validate"])
    v.add_argument("files", nargs="+")
    v.add_argument("--allow-incomplete", action="store_true",
                   help="accept a last frame cut off by a killed run")
    v.set_defaults(func=cmd_validate)
    wanted = argv[0] if argv and argv[0] in summary else None
    for name, module, adder, text in COMMANDS:
        if adder is None:
            continue                      # run and validate: built above
        if argv is not None and name != wanted:
            sub.add_parser(name, help=text, add_help=False)   # not this command line's: no import
            continue
        try:
            add = getattr(__import__(module, fromlist=[adder]), adder)
        except Exception as e:            # noqa: BLE001  (a broken module must not hide the others)
            _unavailable(sub, name, module, e)
            continue
        add(sub)
    return p


# Every subcommand: (name, module, the function of that module that adds the command's parser
# to the subparsers (None: built in build_parser), the one line `screenflow --help` shows).
# `screenflow --help` lists the rows without importing their modules; the line a module's parser
# gives itself must be the row's (tests/test_cli_commands.py ties the two).
COMMANDS = (
    ("run", "screenflow.cli", None, "run a scene from a TOML configuration (YADE, or LIGGGHTS with engine = liggghts)"),
    ("validate", "screenflow.cli", None, "check run files against the HDF5 contract"),
    ("batch", "screenflow.batch", "add_parser",
     "run a yade-batch parameter table (module-mode YADE, no servers)"),
    ("post", "postproc.cli", "add_parser", "post-process run files (coarse-graining, VTK, study)"),
    ("study", "postproc.cli", "add_study_parser",
     "post-process a sweep of runs into one report (markdown + PNG)"),
    ("bedprofile", "postproc.bedprofile", "add_parser",
     "bed depth, mean velocity and passage along x (one run)"),
    ("steady", "postproc.steady", "add_parser",
     "when did a run become steady (deck inventory, h(x), <V>(x))"),
    ("slip", "postproc.slip", "add_parser",
     "the slip at the deck: basal and seated beads against the deck's velocity"),
    ("xdmf", "screenlib.xdmf", "add_parser",
     "write RUN.xdmf next to run files: open the raw run in ParaView"),
    ("snapshot", "postproc.snapshot", "add_parser",
     "a PNG of one frame: particles on the plate + a CG field plane"),
)


def _unavailable(sub, name, module, error):
    """A command whose module failed to import: listed, and one line naming the import when run."""
    why = "importing %s failed: %s: %s" % (module, type(error).__name__, error)
    q = sub.add_parser(name, help="UNAVAILABLE: %s" % why, add_help=False)
    q.add_argument("args", nargs=argparse.REMAINDER)
    q.set_defaults(func=lambda a: _err("`screenflow %s` is unavailable: %s" % (name, why)))


def main(argv=None):
    argv = sys.argv[1:] if argv is None else list(argv)
    p = build_parser(argv)
    a = p.parse_args(argv)
    if getattr(a, "threads", 1) is not None and getattr(a, "threads", 1) < 1:
        return _err("--threads must be >= 1")
    if getattr(a, "ranks", 1) is not None and getattr(a, "ranks", 1) < 1:
        return _err("--ranks must be >= 1")
    try:
        return a.func(a)
    except KeyboardInterrupt:
        return _err("interrupted", 130)
    except OSError as e:      # a path the user gave that cannot be used: one line, exit 2
        if e.filename is not None:
            return _err("%s: %s" % (e.filename, e.strerror or e))
        return _err(str(e))


if __name__ == "__main__":
    sys.exit(main())
