"""The screen-frame gravity of vibration.method = "frame" (pure functions, no YADE)."""
import math

import numpy as np
from hypothesis import given, settings, strategies as st

from screenlib import geometry as geo
from screenlib.scene import frame_gravity, gravity_period


def test_gravity_period_bounds_the_phase_step():
    dt = 5e-6
    for f in (4.0, 12.0, 25.0, 60.0):
        w = 2 * math.pi * f
        k = gravity_period(w, dt, 0.01)
        assert k >= 1 and k * w * dt <= 0.01 + 1e-15
        assert (k + 1) * w * dt > 0.01 or k == 1
    assert gravity_period(0.0, dt, 0.01) == 1
    assert gravity_period(1e9, dt, 0.01) == 1                    # never below one step


@settings(max_examples=40, deadline=None)
@given(f=st.floats(1.0, 30.0), a=st.floats(1e-4, 3e-3), k=st.integers(1, 200),
       direction=st.sampled_from(["vertical", "normal", "throw"]))
def test_block_mean_gravity_gives_the_exact_free_flight_velocity(f, a, k, direction):
    # A free particle in the screen frame feels g(t) = g0 + a w^2 sin(w t) d (eq. 5.3 twice
    # differentiated, sign of the inertial force: the frame accelerates by -a w^2 sin(w t) d
    # ... here written as the gravity the particle feels).  Leapfrog with the block mean held
    # over k steps must reproduce the analytic velocity v(t) = g0 t + a w (1 - cos w t) d at
    # every block end, to round-off, however large the block.
    dt = 5e-6
    w = 2 * math.pi * f
    g0 = geo.gravity_vector(25.0)
    d = geo.vibration_direction(direction, 25.0)
    # the runner fires in iteration i (after NewtonIntegrator, O.time = t_i) and sets the
    # gravity of steps i+1 .. i+k, whose kicks span [t_i + dt/2, t_i + (k + 1/2) dt]
    t_i, v = 0.0, np.zeros(3)          # v: the half-step velocity at t_i + dt/2, minus its start
    for _ in range(5):
        g = frame_gravity(g0, a, w, d, t_i + 0.5 * dt, k * dt)
        for _ in range(k):             # k leapfrog kicks of the same g
            v = v + g * dt
        t_i += k * dt
    ta, tb = 0.5 * dt, t_i + 0.5 * dt
    exact = g0 * (tb - ta) + a * w * (math.cos(w * ta) - math.cos(w * tb)) * d
    assert np.abs(v - exact).max() < 1e-13 * max(1.0, k), np.abs(v - exact).max()


def test_instantaneous_value_without_span():
    g0 = np.array([1.0, 0.0, -9.0])
    d = np.array([0.0, 0.0, 1.0])
    w = 2 * math.pi * 4
    g = frame_gravity(g0, 1e-3, w, d, 0.0625, 0.0)      # a quarter period: sin = 1
    assert np.allclose(g, g0 + 1e-3 * w ** 2 * d)
