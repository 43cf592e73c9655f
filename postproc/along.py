"""Along-x bookkeeping of particles and passage, pure numpy: the one code of the position
probes (postproc.study's h_part and local passage rates, the positions report's passage along
x), `screenflow bedprofile` (postproc.bedprofile) and benchmarks/full_screen_accuracy.py.

Screen coordinates (x down-slope from the feed end, y across), SI units.  Windows are
half-open, [x0, x1) x [y0, y1).  The passage log must be `Run.screen_passage` (marked
frame = "screen"): the stored log is in the lab frame, 20 mm off along x on the open strip.
"""
from __future__ import annotations

import numpy as np

from screenlib.schema import PASSAGE_THROUGH

PHI_REF = 0.55        # issue 11's depth measure: solid volume / (area x 0.55)


def solid_depth(volume, n_frames, area, phi_ref=PHI_REF):
    """Depth of the solid at phi_ref [m]: particle volume summed over n_frames frames /
    n_frames / area / phi_ref (issue 11's depth; h_part of the position probes)."""
    return np.asarray(volume, float) / n_frames / area / phi_ref


def in_window(pos, x_window=None, y_window=None):
    """Mask of the points (N, >=2) inside [x0, x1) x [y0, y1) (None: no limit along that axis)."""
    pos = np.asarray(pos, float)
    m = np.ones(len(pos), bool)
    for a, w in ((0, x_window), (1, y_window)):
        if w is not None and len(pos):
            m &= (pos[:, a] >= w[0]) & (pos[:, a] < w[1])
    return m


def passage_counts(passage, t0, t1, x_window=None, y_window=None, n_species=2):
    """Particles through the apertures (/passage rows of kind PASSAGE_THROUGH) in t0 <= t <= t1
    removed under the window, per species.  passage: Run.screen_passage (a lab-frame log is
    refused, one line)."""
    if passage.get("frame") != "screen":
        raise ValueError("passage_rate: the passage positions must be in screen coordinates "
                         "(Run.screen_passage), not the stored lab-frame log (Run.passage)")
    t, sp, kind, pos = (np.asarray(passage[k]) for k in ("time", "species", "kind", "pos"))
    sel = (t >= t0) & (t <= t1) & (kind == PASSAGE_THROUGH) & in_window(pos, x_window, y_window)
    return np.array([np.sum(sel & (sp == s)) for s in range(n_species)], float)


def passage_rate(passage, t0, t1, x_window=None, y_window=None, n_species=2):
    """The local screening rate: passage_counts per deck area under the window and per time
    [1/(s m^2)] per species (area 1 m along an axis without a window); NaN without a log or
    a time span."""
    if passage is None or t1 <= t0:
        return np.full(n_species, np.nan)
    counts = passage_counts(passage, t0, t1, x_window, y_window, n_species)
    area = 1.0
    for w in (x_window, y_window):
        if w is not None:
            area *= w[1] - w[0]
    return counts / ((t1 - t0) * area)


def passage_along_x(passage, t0, t1, edges, y_window=None, n_species=2):
    """passage_rate in each window [edges[k], edges[k+1]) along x: (len(edges) - 1, n_species)."""
    return np.array([passage_rate(passage, t0, t1, (a, b), y_window, n_species)
                     for a, b in zip(edges[:-1], edges[1:])]).reshape(len(edges) - 1, n_species)
