"""One "call compute() first" mechanism for every compute-then-read class of postproc (freud's
`_Compute` / `_computed_property`): a class names the attribute its compute() sets
(`_results`, None until then); results are read through `computed_property`, which raises
one clear error before compute() ran."""
from __future__ import annotations

import functools


class Compute:
    """freud-like base: configure at construction, compute(...) returns self."""

    _results = "_result"          # the attribute compute() sets (None before)

    def _require(self):
        r = getattr(self, self._results, None)
        if r is None:
            raise RuntimeError("%s: call compute(...) first" % type(self).__name__)
        return r

    @property
    def computed(self) -> bool:
        return getattr(self, self._results, None) is not None


def computed_property(fn):
    """A property that raises RuntimeError until compute() has run."""
    @functools.wraps(fn)
    def get(self):
        self._require()
        return fn(self)
    return property(get)
