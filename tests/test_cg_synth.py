"""Moved: the synthetic frames are postproc.testing (lattice, random_frame, column, grid).
This re-export keeps `from test_cg_synth import ...` working for files not yet switched."""
from postproc.testing import column, grid, lattice, random_frame  # noqa: F401
