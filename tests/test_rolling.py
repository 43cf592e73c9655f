"""EDEM's constant directional torque (screenlib.scene.cdt_torques): properties for any input."""
import numpy as np
from hypothesis import given, settings, strategies as st

from screenlib.scene import cdt_torques

finite = st.floats(-1e3, 1e3, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(n=st.integers(0, 6), mu=st.floats(0, 1), t=st.floats(1e-7, 1e-2), data=st.data())
def test_cdt_opposes_spin_is_bounded_and_never_reverses_it(n, mu, t, data):
    w = np.array(data.draw(st.lists(st.tuples(finite, finite, finite), min_size=n, max_size=n)),
                 float).reshape(-1, 3)
    r = np.array(data.draw(st.lists(st.floats(1e-4, 1e-2), min_size=n, max_size=n)))
    fn = np.array(data.draw(st.lists(st.floats(0, 10), min_size=n, max_size=n)))
    inertia = 0.4 * 2678 * 4 / 3 * np.pi * r ** 5
    T = cdt_torques(mu, r, fn, w, inertia, t)
    assert T.shape == (n, 3) and np.all(np.isfinite(T))
    # |T| without squaring tiny components into subnormals (4e-160 squared loses its digits)
    scale = np.max(np.abs(T), axis=1, initial=0.0)
    tn = scale * np.linalg.norm(T / np.where(scale > 0, scale, 1.0)[:, None], axis=1)
    assert np.all(tn <= mu * r * fn * (1 + 1e-12) + 1e-300)            # |T| <= mu_r R sum|F_n|
    assert np.all(tn * t / inertia <= np.linalg.norm(w, axis=1) * (1 + 1e-9) + 1e-300)  # no reversal
    assert np.all(np.einsum("ij,ij->i", T, w) <= 1e-300)               # against the spin


def test_cdt_zero_spin_and_full_torque():
    T = cdt_torques(0.01, [2.5e-3, 2.5e-3], [1e-3, 1e-3], [[0, 0, 0], [0, 40.0, 0]], [1e-9, 1e-9], 5e-5)
    assert np.all(T[0] == 0)
    np.testing.assert_allclose(T[1], [0, -0.01 * 2.5e-3 * 1e-3, 0])     # -mu_r R F_n w/|w|
