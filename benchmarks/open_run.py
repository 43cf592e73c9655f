"""Opening a long run file: the full check against the contract against the lazy one (issue 20).

    .venv/bin/python benchmarks/open_run.py RUN.h5 [--repeats 7]

`postproc.io.open_run` checks the header, the passage log and each frame's marks (complete, time
increasing, groups present, not in the lost part of a cut file) when it opens a run, and each
frame's tables when the frame is read; `screenflow validate` (schema.validate) checks every table
of every frame.  This measures, in one process and alternating (the machine is shared: compare
the ratio), the two checks, each on a fresh open of the file (`schema.validate_open(tables=True)`
against `tables=False`), `open_run` as a whole, and reading every frame (where the tables are now
checked), and writes the figures to docs/open-run.md (generated section) and docs/open-run.json.
"""
import argparse
import os
import statistics
import sys
import time
import warnings

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))   # _harness, full_screen_accuracy
from _harness import ROOT, machine, machine_header, publish, shown


def _time(fn):
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


def _check(path, tables):
    """Open the file and check it (as open_run does with tables=False, validate with True)."""
    from screenlib import schema
    f, cut = schema.open_readonly(path)
    try:
        return schema.validate_open(f, cut, True, tables=tables)["n_frames"]
    finally:
        f.close()


def measure(path, repeats):
    from postproc.io import open_run
    n = _check(path, False)                                          # warm the OS file cache
    full, lazy = [], []
    for _ in range(repeats):                                         # alternating A/B, each a fresh open
        full.append(_time(lambda: _check(path, True)))
        lazy.append(_time(lambda: _check(path, False)))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        opened = [_time(lambda: open_run(path).close()) for _ in range(repeats)]
        run = open_run(path)
        try:
            read = [_time(lambda: [run.frame(i) for i in range(run.n_frames)]) for _ in range(max(1, repeats // 3))]
        finally:
            run.close()
    med = statistics.median
    ratios = [a / b for a, b in zip(full, lazy)]
    return {"path": shown(path), "frames": n, "repeats": repeats,
            "full_check_s": med(full), "lazy_check_s": med(lazy),
            "ratio_full_over_lazy": med(ratios), "ratio_range": [min(ratios), max(ratios)],
            "open_run_s": med(opened), "read_every_frame_s": med(read),
            "per_frame_full_ms": 1e3 * med(full) / max(n, 1), "per_frame_lazy_ms": 1e3 * med(lazy) / max(n, 1)}


def page(r, header, command):
    return "\n".join([
        header, "", "Command: `%s`." % command, "",
        "| run file | frames | full check (validate) [s] | marks only (open_run) [s] | full / marks, pair by pair | open_run as a whole [s] | reading every frame, tables checked [s] |",
        "|---|---|---|---|---|---|---|",
        "| %s | %d | %.3f (%.2f ms a frame) | %.3f (%.3f ms a frame) | %.1fx (%.1f-%.1f) | %.3f | %.2f |" % (
            r["path"], r["frames"], r["full_check_s"], r["per_frame_full_ms"], r["lazy_check_s"],
            r["per_frame_lazy_ms"], r["ratio_full_over_lazy"], r["ratio_range"][0], r["ratio_range"][1],
            r["open_run_s"], r["read_every_frame_s"]),
        "", "Medians of %d alternating repeats, each a fresh open of the file (the OS file cache warm); "
        "`open_run` as a whole and the reads: medians of separate calls after them." % r["repeats"]])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", help="a run file (screenflow/1); a long one shows the difference")
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--page", default=os.path.join(ROOT, "docs", "open-run.md"))
    a = ap.parse_args(argv)
    if not os.path.isfile(a.run):
        raise SystemExit("open_run.py: %s: no such file" % a.run)
    if a.repeats < 1:
        raise SystemExit("open_run.py: --repeats must be >= 1, got %d" % a.repeats)
    start = machine()
    r = measure(a.run, a.repeats)
    r["machine"] = start
    text = page(r, machine_header(start, __file__), "benchmarks/open_run.py %s --repeats %d" % (shown(a.run), a.repeats))
    publish(a.page, "open-run", text, r)


if __name__ == "__main__":
    sys.exit(main())
