"""The child protocol of engine drivers and benchmarks: the child prints its result as one
stdout line "RESULT <json>" (the last such line counts), the parent parses it.  Stdlib only:
the engine child (system Python) imports it too.

    child:   emit({"steps_per_s": 812.0})
    parent:  parse(proc.stdout) -> {"steps_per_s": 812.0}
"""
import json

PREFIX = "RESULT "


def emit(obj, file=None):
    """Print obj as the child's result line (flushed at once)."""
    print(PREFIX + json.dumps(obj), file=file, flush=True)


def parse(stdout):
    """The object of the last "RESULT <json>" line of a child's stdout; ValueError if none."""
    lines = [ln for ln in (stdout or "").splitlines() if ln.startswith(PREFIX)]
    if not lines:
        tail = (stdout or "")[-2000:]
        raise ValueError("the child printed no %r line; its stdout ended with:\n%s" % (PREFIX.strip(), tail))
    return json.loads(lines[-1][len(PREFIX):])
