"""The YADE engine child with twice the flat deck's seams (a probe of benchmarks/flat_deck.py
`seams`, not a configuration): geometry.flat_deck_boxes cut into twice the pieces along x and y
(6 x 6 boxes instead of 3 x 3 on the study strip), then yade_scripts/run_screen.py with the same
arguments.  What YADE's coplanar seams cost the bed on the flat deck."""
import math
import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, ROOT)
from screenlib import geometry as geo  # noqa: E402

_flat = geo.flat_deck_boxes


def _pieces(extent, cap):
    return 1 if not math.isfinite(cap) else max(1, int(math.ceil(extent / cap - 1e-12)))


def finer(length, width, thickness, max_x=math.inf, max_y=math.inf):
    """flat_deck_boxes with twice the pieces per axis of the cell's cap."""
    return _flat(length, width, thickness, length / (2 * _pieces(length, max_x)) * (1 + 1e-9),
                 width / (2 * _pieces(width, max_y)) * (1 + 1e-9))


geo.flat_deck_boxes = finer
# YADE sets its labels on __main__'s __builtins__ (a module here; in runpy's namespace a dict),
# so run_screen is imported and its main() called, not run as __main__
import importlib.util  # noqa: E402
spec = importlib.util.spec_from_file_location("run_screen", os.path.join(ROOT, "yade_scripts", "run_screen.py"))
run_screen = importlib.util.module_from_spec(spec)
spec.loader.exec_module(run_screen)
sys.exit(run_screen.main(sys.argv[1:]))
