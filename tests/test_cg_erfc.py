"""The numpy erfc the CG uses instead of scipy's (issue 20: `post profile` start-up without
scipy): against the standard library's math.erfc, and the window fraction it feeds against a
direct quadrature of the cut Gaussian.  The plain progress line that replaced tqdm.auto."""
import io
import math

import numpy as np
import pytest

from postproc.cg.kernel import GaussianKernel, erfc
from postproc.progress import Progress, progress


def test_erfc_matches_the_standard_library_over_every_branch():
    # |x| < 1 (erf's rational), 1..8 and beyond 8 (erfc's two), both signs, the underflow
    x = np.concatenate([np.linspace(-9.0, 30.0, 39001), [0.0, 1.0, -1.0, 8.0, -8.0, 27.0, 40.0, 1e3]])
    ref = np.array([math.erfc(v) for v in x])
    got = erfc(x)
    tiny = ref < 1e-300
    rel = np.abs(got[~tiny] - ref[~tiny]) / ref[~tiny]
    # the kernel's arguments (|x| <= cutoff / sqrt 2, a few) to ~1e-15; far tails to Cephes'
    # stated peak 5.7e-14 (the rounding of x^2 in exp(-x^2))
    near = np.abs(x[~tiny]) <= 6.0
    assert rel[near].max() < 1e-14, (x[~tiny][near][np.argmax(rel[near])], rel[near].max())
    assert rel.max() < 1e-13, (x[~tiny][np.argmax(rel)], rel.max())
    assert np.all(got[tiny] < 1e-300)
    assert list(erfc(np.array([np.inf, -np.inf]))) == [0.0, 2.0]
    assert np.isnan(erfc(np.array([np.nan]))[0])
    assert erfc(0.5) == pytest.approx(math.erfc(0.5), rel=1e-15)      # 0-d input


def test_window_fraction_against_quadrature_of_the_cut_gaussian():
    k = GaussianKernel(2e-3, 3.0)
    x = np.array([-0.01, -0.005, 0.0, 0.001, 0.003, 0.0095, 0.0125, 0.02, 0.03])
    lo, hi = 0.0, 0.0125
    frac = k.window(lo, hi, x)
    s = np.linspace(lo, hi, 200001)
    ref = np.array([np.trapezoid(k.g(s - xi), s) for xi in x])
    assert np.allclose(frac, ref, atol=1e-7)
    assert frac[0] == 0.0 and frac[-1] == 0.0                    # beyond the reach: nothing
    assert k.window(-1.0, 1.0, np.array([0.0]))[0] == 1.0       # the whole reach inside: exactly 1


class _Tty(io.StringIO):
    def isatty(self):
        return True


def test_progress_line_on_a_terminal_and_silence_in_a_log():
    tty, log = _Tty(), io.StringIO()
    for stream in (tty, log):
        with Progress("DepthProfile", total=3, unit="frames", stream=stream, every=0.0) as bar:
            for _ in range(3):
                bar.update()
    assert "\rDepthProfile: 3/3 frames" in tty.getvalue() and tty.getvalue().endswith("\r")
    assert log.getvalue() == ""
    assert list(progress(iter([1, 2, 3]), "x", enabled=False)) == [1, 2, 3]
