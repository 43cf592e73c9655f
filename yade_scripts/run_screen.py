"""Run one vibrating-screen simulation (YADE in module mode under /usr/bin/python3).

    run_screen.py CONFIG.toml --out DIR [--threads N] [--set key=value ...] [--resume]
    run_screen.py RESOLVED.json --out DIR [--resume]     (as `screenflow run` starts it)

Writes DIR/<export.file_name> (the screenflow/1 HDF5 contract).  --resume continues a killed
run from its last checkpoint (DIR/<stem>.ckpt.json); a run killed before its first checkpoint
is started again from t = 0 (with a message).  See docs/resilience.md.  Exit codes: 0 finished;
2 bad configuration or input (one line, no traceback); 3 the run guard stopped the run (the
frames written so far are kept); 1 any other error (traceback); 130 interrupted.
"""
import argparse
import os
import sys
import time

def fail(msg, code=2):
    print("run_screen: " + msg, file=sys.stderr, flush=True)
    sys.exit(code)


def parse(argv):
    p = argparse.ArgumentParser(prog="run_screen.py", description=__doc__.splitlines()[0])
    p.add_argument("config")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--threads", type=int, default=None, help="OpenMP threads (default time.threads)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a configuration value (leaf or dotted name)")
    p.add_argument("--resume", action="store_true", help="continue an existing run file")
    p.add_argument("--quiet", action="store_true")
    return p.parse_args(argv)


def interrupted(writer, t, path):
    """Ctrl-C (either engine): the file says so, the frames written are kept; exit code 130."""
    writer.set_status("failed: interrupted at t = %.6g s" % t)
    print("run_screen: interrupted at t = %.6g s; frames so far are kept in %s" % (t, path), file=sys.stderr)
    return 130


def guard_stopped(writer, e, t_last, path):
    """The run guard stopped the run (either engine): one line why, the frames kept; exit code 3."""
    writer.set_status("failed: " + str(e))
    print("run_screen: " + str(e), file=sys.stderr, flush=True)
    print("run_screen: frames up to t = %.6g s are kept in %s" % (t_last, path), file=sys.stderr, flush=True)
    return 3


def restart_without_checkpoint(cfg, path):
    """--resume on a run that has no checkpoint yet: check that the file is this run's (when
    it can still be read), then remove it so that the run starts again from t = 0."""
    import json
    from screenlib import schema
    from screenlib.scene import checkpoint_json, config_difference
    old = None
    try:
        old = schema.read_config(path)
    except Exception:          # noqa: BLE001 - a file killed before its first flush
        old = None
    if old is not None:
        diff = config_difference(old, json.loads(cfg.to_json()))
        if diff is not None:
            fail("--resume: %s was written with another configuration (differs in %s); "
                 "refusing to replace it" % (path, diff))
    if schema.read_status(path) == "finished":
        fail("--resume: %s is a finished run and its checkpoints were removed when it finished; "
             "nothing to continue (to extend runs later, run them with "
             "export.keep_checkpoints = true)" % path)
    print("run_screen: --resume: %s has no checkpoint yet (%s missing; "
          "export.checkpoint_every_frames = %d): restarting the run from t = 0" % (
              path, os.path.basename(checkpoint_json(path)), cfg.export.checkpoint_every_frames),
          file=sys.stderr, flush=True)
    os.remove(path)


def main(argv=None):
    a = parse(sys.argv[1:] if argv is None else argv)
    from screenlib import config as C
    from screenlib import rundir
    from screenlib import timestep as ts
    try:
        if a.config.endswith(".json"):   # resolved by `screenflow run` (launcher.run_config)
            if a.set or a.threads is not None:
                fail("--set / --threads go with a TOML configuration, not a resolved .json")
            with open(a.config) as fh:
                cfg = C.from_json(fh.read())
        else:
            cfg = C.resolve(a.config, a.set, a.threads)
        ts.choose_dt(cfg)              # refuses an unstable dt before anything is written
    except C.ConfigError as e:
        fail(str(e))
    except (OSError, ValueError) as e:
        fail("cannot read the configuration %s: %s" % (a.config, getattr(e, "strerror", None) or e))
    path = os.path.join(a.out, cfg.export.file_name)
    problem = (rundir.check_output_dir(a.out, file_name=cfg.export.file_name, resume=a.resume)
               or rundir.make_output_dir(a.out))
    if problem:
        fail(problem)
    from screenlib.scene import checkpoint_json
    if a.resume and not os.path.exists(checkpoint_json(path)):
        # killed before its first checkpoint: nothing to continue from.  The run is
        # deterministic, so start it again from t = 0 (same configuration only).
        restart_without_checkpoint(cfg, path)
        a.resume = False

    if cfg.engine == "liggghts":
        return run_liggghts(cfg, a, path)
    from screenlib.yadeenv import import_yade
    yade = import_yade(threads=cfg.time.threads)
    from screenlib import scene
    t0 = time.time()
    if a.resume:
        try:
            sess = scene.resume(cfg, path, yade, quiet=a.quiet)
        except C.ConfigError as e:
            fail(str(e))
    else:
        sess = scene.build(cfg, path, yade, quiet=a.quiet)
    try:
        try:
            sess.run()
        except KeyboardInterrupt:
            sess.O.pause()
            sess._flush_passage()
            return interrupted(sess.writer, sess.O.time, path)
        except scene.GuardStop as e:
            return guard_stopped(sess.writer, e, sess.state.last_frame_time, path)
        except BaseException as e:
            sess.writer.set_status("failed: %s: %s" % (type(e).__name__, str(e).splitlines()[0] if str(e) else ""))
            raise
        mb = sess.mass_balance()
        sess.writer.set_status("finished")
        if not cfg.export.keep_checkpoints:
            scene.remove_checkpoints(path)
        with open(os.path.join(a.out, os.path.splitext(cfg.export.file_name)[0] + ".state.json"), "w") as fh:
            fh.write(sess.state.to_json())
        print("done: %d frames, fed %s, passed %s, discharged %s, present %d, mass balance %s, "
              "wall %.1f s, export hook %.1f%% and tick %.1f%% of the wall time -> %s" % (
                  sess.state.frames, mb["fed"], mb["passed"], mb["discharged"], mb["present"],
                  "ok" if mb["ok"] else "VIOLATED", time.time() - t0,
                  100 * sess.hook_time / max(time.time() - t0, 1e-9),
                  100 * sess.tick_time / max(time.time() - t0, 1e-9), path), flush=True)
        return 0 if mb["ok"] else 1
    finally:
        sess.writer.close()


def run_liggghts(cfg, a, path):
    """The same run on LIGGGHTS (screenlib.liggghts): same file, same exit codes."""
    from screenlib import config as C
    from screenlib import scene_spec
    from screenlib.liggghts import lib as L
    from screenlib.liggghts.session import Session
    t0 = time.time()
    sess = Session(cfg, path, quiet=a.quiet)
    try:
        try:
            if a.resume:
                sess.resume()
            else:
                sess.build()
        except C.ConfigError as e:
            fail(str(e))
        except L.LiggghtsError as e:
            fail(str(e))
        try:
            sess.run()
        except KeyboardInterrupt:
            sess._flush_passage()
            return interrupted(sess.writer, sess.time, path)
        except scene_spec.GuardStop as e:
            sess._flush_passage()
            return guard_stopped(sess.writer, e, sess.state.last_frame_time, path)
        except BaseException as e:
            if sess.writer is not None:
                sess.writer.set_status("failed: %s: %s" % (type(e).__name__, str(e).splitlines()[0] if str(e) else ""))
            if sess.mpi is not None:        # say it, then end every rank (no rank left waiting)
                import traceback
                traceback.print_exc()
                sys.stderr.flush()
                sess.mpi.abort(1)
            raise
        mb = sess.mass_balance()
        sess.writer.set_status("finished")
        if sess.rank:                  # rank 0 reports and cleans up
            return 0 if mb["ok"] else 1
        if not cfg.export.keep_checkpoints:
            scene_spec.remove_checkpoints(path)
        with open(os.path.join(a.out, os.path.splitext(cfg.export.file_name)[0] + ".state.json"), "w") as fh:
            fh.write(sess.state.to_json())
        wall = time.time() - t0
        print("done: %d frames, fed %s, passed %s, discharged %s, present %d, mass balance %s, "
              "wall %.1f s, export %.1f%% and tick %.1f%% of the wall time (LIGGGHTS, %d rank(s)) -> %s" % (
                  sess.state.frames, mb["fed"], mb["passed"], mb["discharged"], mb["present"],
                  "ok" if mb["ok"] else "VIOLATED", wall, 100 * sess.hook_time / max(wall, 1e-9),
                  100 * sess.tick_time / max(wall, 1e-9), cfg.time.ranks, path), flush=True)
        return 0 if mb["ok"] else 1
    finally:
        sess.close()


if __name__ == "__main__":
    sys.exit(main())
