"""Gaussian coarse-graining of DEM frames to continuum fields (thesis sec. 3.2.1).

Names are imported lazily (PEP 562), so that `postproc.cg.config` (the CLI's settings) loads
without numpy-heavy modules: `screenflow post ... --help` start-up."""
import importlib

_WHERE = {"GaussianKernel": "kernel", "CGFields": "fields", "CoarseGrainer": "fields",
          "coarse_grain": "fields", "FIELDS": "fields", "DepthProfile": "views", "PlaneXZ": "views",
          "Grid3D": "views", "time_average": "views", "CGConfig": "config"}
__all__ = list(_WHERE)


def __getattr__(name):
    if name in _WHERE:
        return getattr(importlib.import_module("." + _WHERE[name], __name__), name)
    raise AttributeError("module %r has no attribute %r" % (__name__, name))


def __dir__():
    return __all__
