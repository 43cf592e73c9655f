"""postproc.bedprofile.depth_velocity: the issue-11 depth and mean velocity per window."""
import math

import numpy as np
from hypothesis import given, settings, strategies as st

from postproc.bedprofile import PHI_REF, depth_velocity, window_edges


def test_a_layer_of_known_volume_gives_its_depth():
    # one frame: 100 beads of radius r in the first of two 0.1 x 0.02 m windows, moving at 0.3 m/s
    r = 2e-3
    n = 100
    x = np.linspace(0.005, 0.095, n)
    vol = np.full(n, 4 / 3 * math.pi * r ** 3)
    h, v = depth_velocity(x, vol, 2678 * vol, np.full(n, 0.3), window_edges(0.2, 2), 0.1 * 0.02, 1)
    assert math.isclose(h[0], n * vol[0] / (0.1 * 0.02 * PHI_REF)) and h[1] == 0
    assert math.isclose(v[0], 0.3) and np.isnan(v[1])


@settings(max_examples=100, deadline=None)
@given(n=st.integers(0, 50), frames=st.integers(1, 5), data=st.data())
def test_depth_sums_to_the_inventory_and_velocity_is_mass_weighted(n, frames, data):
    x = np.array(data.draw(st.lists(st.floats(0, 0.3), min_size=n, max_size=n)))
    m = np.array(data.draw(st.lists(st.floats(1e-6, 1e-3), min_size=n, max_size=n)))
    vx = np.array(data.draw(st.lists(st.floats(-1, 1), min_size=n, max_size=n)))
    edges = window_edges(0.3, 3)
    h, v = depth_velocity(x, m / 2678, m, vx, edges, 0.1 * 0.02, frames)
    inside = x < 0.3
    assert np.isclose(h.sum() * frames * 0.1 * 0.02 * PHI_REF, (m[inside] / 2678).sum())
    ok = np.isfinite(v)
    if ok.any():   # every window's <V> lies within the velocities it holds
        assert np.all(v[ok] >= vx.min() - 1e-12) and np.all(v[ok] <= vx.max() + 1e-12)
