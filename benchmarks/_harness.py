"""What the benchmarks share (stdlib only at import: the engine child imports it too).

    yade_child(args, threads, timeout)   run `args` in the engine child's Python with
                                         launcher.clean_env(threads); returns its RESULT object
                                         (screenlib.result: the last "RESULT <json>" line)
    emit(obj)                            the child side of that protocol
    machine() / machine_header()         host, CPU, cores, load average, date: a dict / one sentence
    write_page(doc, section, text)       replace one generated section of a markdown page,
                                         keeping the hand-written rest
    publish(doc, section, text, data)    print text, write_page, and data as DOC.json
    rel_l2(a, ref, mask)                 ||a - ref|| / ||ref|| over mask (NaNs left out)
    shown(path)                          a path as a page may print it: no machine's folders

Run a benchmark from the project folder: `/usr/bin/python3 benchmarks/NAME.py` (engine
benchmarks) or `.venv/bin/python benchmarks/NAME.py` (post-processing ones).
"""
import os
import platform
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

from screenlib.result import emit, parse  # noqa: E402,F401


def yade_child(args, threads=1, timeout=3600, stderr=subprocess.PIPE, cwd=ROOT):
    """Run [SYSTEM_PYTHON, "-s", *args] with the engine child's clean environment (nothing of
    the venv; OMP_NUM_THREADS = threads, fixed when YADE is imported: one child per thread
    count) and return the object of its RESULT line.  stderr=None lets the child's progress
    through to the terminal.  A failed child: its stderr tail and SystemExit."""
    from screenflow.launcher import SYSTEM_PYTHON, clean_env
    p = subprocess.run([SYSTEM_PYTHON, "-s", *map(str, args)], env=clean_env(threads), stdout=subprocess.PIPE,
                       stderr=stderr, text=True, timeout=timeout, cwd=cwd)
    if p.returncode != 0:
        if p.stderr:
            sys.stderr.write(p.stderr[-4000:])
        raise SystemExit("child %s failed with exit %d" % (" ".join(map(str, args)), p.returncode))
    return parse(p.stdout)


def machine():
    """Where and when a measurement ran (load averages: 1 min)."""
    return {"host": platform.node() or "this machine", "cpu": platform.processor() or platform.machine(),
            "cpus": os.cpu_count() or 0, "load": round(os.getloadavg()[0], 2),
            "date": time.strftime("%Y-%m-%d %H:%M"), "python": platform.python_version()}


def machine_header(start=None, script=None):
    """One sentence for a generated page: "Written by `benchmarks/x.py` on host (cpu, N CPUs),
    date, load average a -> b." (start: machine() taken when the measurement began)."""
    m = machine()
    s = start or m
    who = "Written by `%s` on " % os.path.relpath(script, ROOT) if script else "Measured on "
    load = ("load average %.2f -> %.2f" % (s["load"], m["load"])) if start else "load average %.2f" % m["load"]
    return "%s%s (%s, %d CPUs), %s, %s." % (who, s["host"], s["cpu"], s["cpus"], s["date"], load)


def _markers(section):
    return "<!-- generated:%s -->" % section, "<!-- /generated:%s -->" % section


def replace_section(text, section, body):
    """text with the part between the section's markers replaced by body (markers added at the
    end if the page has none yet)."""
    open_, close = _markers(section)
    block = "%s\n%s\n%s" % (open_, body.strip("\n"), close)
    if open_ in text and close in text:
        i, j = text.index(open_), text.index(close) + len(close)
        return text[:i] + block + text[j:]
    return (text.rstrip("\n") + "\n\n" if text.strip() else "") + block + "\n"


def write_page(doc, section, text):
    """Write `text` as the generated section `section` of the markdown page `doc` (atomically),
    between <!-- generated:SECTION --> and <!-- /generated:SECTION -->; the rest of the page
    (the hand-written notes) is kept.  Returns the path."""
    from screenlib.xdmf import write_text_atomic
    old = open(doc).read() if os.path.exists(doc) else ""
    os.makedirs(os.path.dirname(os.path.abspath(doc)), exist_ok=True)
    return write_text_atomic(doc, replace_section(old, section, text))


def publish(doc, section, text, data):
    """Print `text`, write it as the generated section `section` of the page `doc`, and `data`
    as the JSON beside it (doc with .json for .md)."""
    import json
    print(text)
    write_page(doc, section, text)
    with open(os.path.splitext(doc)[0] + ".json", "w") as fh:
        json.dump(data, fh, indent=1)


def shown(path):
    """A path as a generated page prints it: relative to the project if inside it, else
    runs/<folder>/<file> (the run's own folder and name, not this machine's layout)."""
    p = os.path.abspath(os.fspath(path))
    if p.startswith(ROOT + os.sep):
        return os.path.relpath(p, ROOT)
    parent, name = os.path.split(p)
    return os.path.join("runs", os.path.basename(parent), name) if os.path.basename(parent) != "runs" \
        else os.path.join("runs", name)


def shown_args(argv):
    """Command-line arguments with every existing path (or label=path) passed through shown()."""
    out = []
    for a in map(str, argv):
        label, sep, rest = a.rpartition("=") if "=" in a else ("", "", a)
        head, colon, tail = rest.rpartition(":") if ":" in rest else ("", "", rest)
        if tail.startswith("/"):
            out.append(label + sep + head + colon + shown(tail))
        else:
            out.append(a)
    return out


def rel_l2(a, ref, mask=None):
    """Relative L2 difference ||a - ref|| / ||ref|| over mask, entries where either is NaN left
    out; NaN if nothing is left or ||ref|| = 0."""
    import numpy as np
    a, ref = np.asarray(a, float), np.asarray(ref, float)
    m = np.isfinite(a) & np.isfinite(ref)
    if mask is not None:
        m &= np.asarray(mask, bool)
    n = np.sqrt(np.sum(ref[m] ** 2)) if m.any() else 0.0
    return float(np.sqrt(np.sum((a[m] - ref[m]) ** 2)) / n) if n > 0 else float("nan")
