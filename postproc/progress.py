"""A plain progress line on stderr: "DepthProfile: 3/8 frames", rewritten in place on a terminal
and cleared at the end; nothing when stderr is not a terminal (logs stay clean).  Stdlib only:
tqdm.auto cost `screenflow post profile` ~0.1-0.2 s of start-up (issue 20)."""
from __future__ import annotations

import sys
import time


class Progress:
    """progress.update(n) after each n items; close() clears the line.  total may be None
    (a generator): the count alone is shown.  Redrawn at most every `every` seconds."""

    def __init__(self, desc, total=None, unit="", enabled=True, stream=None, every=0.2):
        self.desc, self.total, self.unit = desc, total, unit
        self.stream = sys.stderr if stream is None else stream
        isatty = getattr(self.stream, "isatty", None)
        self.enabled = bool(enabled) and bool(isatty and isatty())
        self.n, self.every, self._last, self._width = 0, float(every), 0.0, 0

    def update(self, n=1):
        self.n += n
        if not self.enabled:
            return
        now = time.monotonic()
        if now - self._last >= self.every or (self.total is not None and self.n >= self.total):
            self._last = now
            text = "%s: %d%s%s" % (self.desc, self.n, "" if self.total is None else "/%d" % self.total,
                                   " " + self.unit if self.unit else "")
            self._width = max(self._width, len(text))
            self.stream.write("\r" + text.ljust(self._width))
            self.stream.flush()

    def close(self):
        if self.enabled and self._width:
            self.stream.write("\r" + " " * self._width + "\r")
            self.stream.flush()
        self._width = 0

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def progress(iterable, desc, enabled=True, total=None, unit=""):
    """Yield the items of iterable, showing a Progress line (len(iterable) as total if it has one)."""
    if total is None and hasattr(iterable, "__len__"):
        total = len(iterable)
    with Progress(desc, total, unit, enabled) as bar:
        for item in iterable:
            yield item
            bar.update()
