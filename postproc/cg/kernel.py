"""The coarse-graining kernel: a Gaussian of standard deviation w, cut off at c = cutoff * w
per axis (a cube of side 2c) and renormalised so that it integrates to 1.

    psi(d) = prod_k g(d_k),   g(x) = exp(-x^2 / 2w^2) / (sqrt(2 pi) w erf(a / sqrt 2)),  |x| <= c
                                                                  (a = c / w; Weinhart et al. 2012)

The cube cut-off (rather than a sphere) keeps the kernel separable, so averaging a field over a
coordinate window is exact and cheap (the 1D kernel's fraction inside the window), and the line
integral along a branch vector stays in closed form (inside the cube the kernel *is* the 3D
Gaussian, so the cut only clips the integration interval).  At c = 3w the cube and the sphere
differ by kernel values below exp(-4.5)/peak = 1.1 %.

All functions are pure, take arrays of displacements d = r - r_source (..., D) in metres and
broadcast over leading axes; D is the number of kept coordinates (1, 2 or 3).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

SQRT2 = math.sqrt(2.0)

# Cephes ndtr.c (S. L. Moshier, Cephes Math Library 2.9; the rational approximations SciPy's
# erf/erfc use), highest power first; Q, S, U have an implicit leading 1:
# erf(x) = x T(x^2)/U(x^2) for |x| < 1, erfc(x) = exp(-x^2) P(x)/Q(x) for 1 <= x < 8, R/S beyond
_ERFC_P = (2.46196981473530512524E-10, 5.64189564831068821977E-1, 7.46321056442269912687E0,
           4.86371970985681366614E1, 1.96520832956077098242E2, 5.26445194995477358631E2,
           9.34528527171957607540E2, 1.02755188689515710272E3, 5.57535335369399327526E2)
_ERFC_Q = (1.32281951154744992508E1, 8.67072140885989742329E1, 3.54937778887819891062E2,
           9.75708501743205489753E2, 1.82390916687909736289E3, 2.24633760818710981792E3,
           1.65666309194161350182E3, 5.57535340817727675546E2)
_ERFC_R = (5.64189583547755073984E-1, 1.27536670759978104416E0, 5.01905042251180477414E0,
           6.16021097993053585195E0, 7.40974269950448939160E0, 2.97886665372100240670E0)
_ERFC_S = (2.26052863220117276590E0, 9.39603524938001434673E0, 1.20489539808096656605E1,
           1.70814450747565897222E1, 9.60896809063285878198E0, 3.36907645100081516050E0)
_ERF_T = (9.60497373987051638749E0, 9.00260197203842689217E1, 2.23200534594684319226E3,
          7.00332514112805075473E3, 5.55923013010394962768E4)
_ERF_U = (3.35617141647503099647E1, 5.21357949780152679795E2, 4.59432382970980127987E3,
          2.26290000613890934246E4, 4.92673942608635921086E4)


def _horner(x, coef, monic=False):
    """sum coef_k x^(n-k) (highest power first; monic: a leading 1 before coef)."""
    if monic:
        p = x + coef[0]
        rest = coef[1:]
    else:
        p = np.full_like(x, coef[0])
        rest = coef[1:]
    for c in rest:
        p *= x
        p += c
    return p


def erfc(x):
    """Complementary error function of an array, in numpy (Cephes ndtr.c's rational
    approximations, as SciPy's; 4e-16 relative against scipy.special.erfc on [-10, 30]), so that
    the CG needs no scipy at import (`screenflow post profile` start-up, issue 20).  Both
    branches are evaluated on the whole array and chosen by np.where: boolean gathers cost more
    than the second rational here."""
    x = np.asarray(x, float)
    ax = np.abs(x)
    with np.errstate(over="ignore", invalid="ignore"):
        z = x * x
        near = 1.0 - x * _horner(z, _ERF_T) / _horner(z, _ERF_U, monic=True)      # |x| < 1
        a = np.minimum(ax, 40.0)                  # erfc(40) underflows: inf stays finite
        tail = np.exp(-a * a) * (_horner(a, _ERFC_P) / _horner(a, _ERFC_Q, monic=True))
        far = np.flatnonzero(a >= 8.0)
        if far.size:
            af = a.flat[far]
            tail.flat[far] = np.exp(-af * af) * (_horner(af, _ERFC_R) / _horner(af, _ERFC_S, monic=True))
        return np.where(ax < 1.0, near, np.where(x < 0, 2.0 - tail, tail))


def _erf_diff(a0, a1):
    """erf(a1) - erf(a0) without cancellation in the tails (a0 <= a1)."""
    flip = a1 <= 0
    x0 = np.where(flip, -a1, a0)
    x1 = np.where(flip, -a0, a1)
    return erfc(x0) - erfc(x1)


@dataclass(frozen=True)
class GaussianKernel:
    """Cut-off, renormalised Gaussian kernel (Weinhart et al. 2012, sec. 3; thesis eq. 3.4).

    width: standard deviation w [m];  cutoff: the cut-off radius per axis in units of w.
    """
    width: float = 5e-3
    cutoff: float = 3.0

    def __post_init__(self):
        if not (np.isfinite(self.width) and self.width > 0):
            raise ValueError("width must be a positive length in metres, got %r" % (self.width,))
        if not (np.isfinite(self.cutoff) and self.cutoff > 0):
            raise ValueError("cutoff must be a positive multiple of the width, got %r" % (self.cutoff,))

    @property
    def reach(self) -> float:
        """Cut-off distance c = cutoff * width [m] (per axis)."""
        return self.cutoff * self.width

    @property
    def norm1d(self) -> float:
        """1 / integral of exp(-x^2/2w^2) over [-c, c]."""
        return 1.0 / (math.sqrt(2 * math.pi) * self.width * math.erf(self.cutoff / SQRT2))

    # -- point sources -------------------------------------------------------------------
    def g(self, x):
        """1D factor g(x) [1/m] (zero beyond the cut-off)."""
        x = np.asarray(x, float)
        w = self.width
        return np.where(np.abs(x) <= self.reach, self.norm1d * np.exp(-0.5 * (x / w) ** 2), 0.0)

    def psi(self, d):
        """Kernel value psi(d) [1/m^D] for displacements d (..., D) (eq. 3.4)."""
        d = np.asarray(d, float)
        D = d.shape[-1]
        inside = np.all(np.abs(d) <= self.reach, axis=-1)
        r2 = np.einsum("...k,...k->...", d, d)
        return np.where(inside, self.norm1d ** D * np.exp(-0.5 * r2 / self.width ** 2), 0.0)

    def grad_psi(self, d):
        """Analytic gradient of psi with respect to the field point, (..., D) [1/m^(D+1)]
        (the derivative of the Gaussian inside the cut-off; the jump at the cut is ignored)."""
        d = np.asarray(d, float)
        return -d / self.width ** 2 * self.psi(d)[..., None]

    def window(self, lo, hi, x):
        """Fraction of the 1D kernel centred at x that lies in [lo, hi] (dimensionless); the
        exact integral of g(x' - x) over x' in [lo, hi] ("averaging out" a coordinate)."""
        x = np.asarray(x, float)
        c, w = self.reach, self.width
        a = np.maximum(lo, x - c)
        b = np.minimum(hi, x + c)
        # the whole reach inside: the fraction is 1 (the kernel's normalisation); else the erf
        # difference, only where the window clips the reach
        x, a, b = np.broadcast_arrays(x, a, b)
        frac = np.where(b > a, 1.0, 0.0)
        cut = np.flatnonzero(((a > x - c) | (b < x + c)) & (b > a))
        if cut.size:
            xc, ac, bc = x.flat[cut], a.flat[cut], b.flat[cut]
            frac.flat[cut] = self.norm1d * math.sqrt(math.pi / 2) * w * _erf_diff(
                (ac - xc) / (SQRT2 * w), (bc - xc) / (SQRT2 * w))
        return frac

    # -- segments (contact line integral) ------------------------------------------------
    def clip(self, d, B, which=False):
        """Interval [s0, s1] of s in [0, 1] where d - s B lies inside the cut-off cube (empty if
        s1 <= s0); with which=True also the index of the axis (or -1) that sets each end.
        d, B: (..., D)."""
        c = self.reach
        D = d.shape[-1]
        los, his = [], []
        with np.errstate(divide="ignore", invalid="ignore"):
            for k in range(D):
                inv = 1.0 / B[..., k]                       # +-inf for B_k = 0: no clip / empty
                t1 = (d[..., k] - c) * inv
                t2 = (d[..., k] + c) * inv
                los.append(np.fmin(t1, t2))
                his.append(np.fmax(t1, t2))
        s0 = np.zeros(d.shape[:-1])
        s1 = np.ones(d.shape[:-1])
        if not which:
            for lo, hi in zip(los, his):
                np.fmax(s0, lo, out=s0)
                np.fmin(s1, hi, out=s1)
            return s0, s1
        ilo = np.full(d.shape[:-1], -1)
        ihi = np.full(d.shape[:-1], -1)
        for k, (lo, hi) in enumerate(zip(los, his)):
            m = lo > s0
            s0 = np.where(m, lo, s0); ilo = np.where(m, k, ilo)
            m = hi < s1
            s1 = np.where(m, hi, s1); ihi = np.where(m, k, ihi)
        return s0, s1, ilo, ihi

    def line(self, d, B, grad=False):
        """Line integral L = int_0^1 psi(d - s B) ds [1/m^D] of the kernel along the segment from a
        source point (d = r - start) over the vector B, in closed form: a Gaussian across the
        segment times a difference of erf along it (Weinhart et al. 2012 eq. 26 for a Gaussian).

        With grad=True also returns dL/dr (..., D): the exact derivative of this L, including
        the motion of the clipped ends (so that B . grad L = psi(d) - psi(d - B) holds exactly).
        """
        d = np.asarray(d, float)
        B = np.asarray(B, float)
        D = d.shape[-1]
        w = self.width
        N = self.norm1d ** D
        if grad:
            s0, s1, ilo, ihi = self.clip(d, B, which=True)
        else:
            s0, s1 = self.clip(d, B)
        empty = s1 <= s0
        s1 = np.maximum(s1, s0)
        b2 = np.einsum("...k,...k->...", B, B)
        db = np.einsum("...k,...k->...", d, B)
        d2 = np.einsum("...k,...k->...", d, d)
        short = b2 < (1e-12 * w) ** 2
        b2s = np.where(short, 1.0, b2)
        sstar = np.where(short, 0.0, db / b2s)
        perp2 = np.maximum(d2 - np.where(short, 0.0, db * sstar), 0.0)
        bl = np.sqrt(b2s)
        k = bl / (SQRT2 * w)
        along = _erf_diff(k * (s0 - sstar), k * (s1 - sstar)) * (math.sqrt(math.pi / 2) * w / bl)
        along = np.where(short, s1 - s0, along)
        across = np.exp(-0.5 * perp2 / w ** 2)
        L = np.where(empty, 0.0, N * across * along)
        if not grad:
            return L

        def gt(s):  # unnormalised kernel value at the end s
            e = d - s[..., None] * B
            return np.exp(-0.5 * np.einsum("...k,...k->...", e, e) / w ** 2)

        g0, g1 = gt(s0), gt(s1)
        e = d - sstar[..., None] * B                         # component across the segment
        interior = -(e * L[..., None] - N * (w ** 2 / b2s)[..., None] * B *
                     np.where(short, 0.0, g0 - g1)[..., None]) / w ** 2
        with np.errstate(divide="ignore", invalid="ignore"):
            eye = np.arange(D)
            bnd = np.zeros(d.shape)
            sel1 = (ihi[..., None] == eye)
            sel0 = (ilo[..., None] == eye)
            invB = np.where(np.abs(B) > 0, 1.0 / np.where(B == 0, 1.0, B), 0.0)
            bnd = N * (sel1 * g1[..., None] - sel0 * g0[..., None]) * invB
        gradL = np.where(empty[..., None], 0.0, interior + bnd)
        return L, gradL
