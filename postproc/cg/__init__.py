"""Gaussian coarse-graining of DEM frames to continuum fields (thesis sec. 3.2.1)."""
from .kernel import GaussianKernel
from .config import CGConfig
from .fields import FIELDS, CGFields, CoarseGrainer, coarse_grain
from .views import DepthProfile, PlaneXZ, Grid3D, time_average

__all__ = ["GaussianKernel", "CGFields", "CoarseGrainer", "coarse_grain", "DepthProfile",
           "PlaneXZ", "Grid3D", "time_average", "CGConfig", "FIELDS"]
