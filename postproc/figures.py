"""Publication figures for rheology, scaling and screening (thesis Figs 3.6-3.7,
4.3-4.5 and 5.1-5.7).

Every function builds a :class:`matplotlib.figure.Figure` without pyplot
(no display or global state; rendering is done by the Agg canvas), returns
it, and if ``path`` is given saves a PNG atomically (written to a temporary
file in the same folder, then ``os.replace``).
"""
from __future__ import annotations

import os

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from .partition import Regime, StressPartition, regime_by_volume_fraction
from .scaling import G

__all__ = [
    "save_figure", "volume_fraction_profile_figure", "velocity_profile_figure",
    "shear_rate_profile_figure", "scaling_figure", "mu_of_I_figure", "phi_of_I_figure",
    "stress_components_figure", "passage_figure", "partition_curve_figure",
]

_REGIME_COLOURS = {Regime.QUASI_STATIC: "#c6dbef", Regime.DENSE: "#fdd0a2",
                   Regime.INERTIAL: "#e5f5e0"}
_REGIME_NAMES = {Regime.QUASI_STATIC: "quasi-static", Regime.DENSE: "dense",
                 Regime.INERTIAL: "inertial"}


def _new(figsize=(4.5, 3.5)) -> tuple[Figure, object]:
    fig = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(fig)
    return fig, fig.add_subplot(1, 1, 1)


def save_figure(fig: Figure, path, dpi=200) -> str:
    """Save ``fig`` as PNG at ``path`` atomically (temp file + os.replace)."""
    from .vtkio import _atomic
    path = os.fspath(path)
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    return _atomic(path, lambda tmp: fig.savefig(tmp, format="png", dpi=dpi))


def _finish(fig, path, dpi):
    if path is not None:
        save_figure(fig, path, dpi)
    return fig


UNDETERMINED_STYLE = {"color": "0.65", "ls": "--", "lw": 1.0}   # fits not (fully) determined


def _fit_line(fit, label):
    """(plot kwargs, label) of a fitted curve: greyed out and labelled with the status of its
    undetermined parameters unless every parameter is determined (postproc.fitting)."""
    est = getattr(fit, "estimates", None)
    if not est:
        return {"ls": "-"}, label
    bad = ["%s %s" % (k, e.status) for k, e in est.items() if not e.determined]
    if not bad:
        return {"ls": "-"}, label
    return dict(UNDETERMINED_STYLE), "%s (%s)" % (label, ", ".join(bad))


def _shade_regimes(ax, y, regimes, vertical=True):
    """Shade contiguous runs of regime codes along y (depth axis)."""
    start, seen = 0, set()
    for i in range(1, len(regimes) + 1):
        if i == len(regimes) or regimes[i] != regimes[start]:
            r = Regime(int(regimes[start]))
            lo = y[start] if start == 0 else 0.5 * (y[start - 1] + y[start])
            hi = y[i - 1] if i == len(regimes) else 0.5 * (y[i - 1] + y[i])
            lab = None if r in seen else _REGIME_NAMES[r]
            seen.add(r)
            (ax.axhspan if vertical else ax.axvspan)(lo, hi, color=_REGIME_COLOURS[r],
                                                      alpha=0.6, lw=0, label=lab)
            start = i


def volume_fraction_profile_figure(z, phi, d, regimes=True, phi_species=None,
                                   species_labels=("small", "large"), path=None, dpi=200):
    """phi against z/d with the phi-regimes shaded (Fig. 4.3)."""
    z, phi = np.asarray(z, float), np.asarray(phi, float)
    fig, ax = _new()
    if regimes:
        _shade_regimes(ax, z / d, regime_by_volume_fraction(phi))
    ax.plot(phi, z / d, "k-o", ms=3, label=r"$\phi$")
    if phi_species is not None:
        for col, lab in zip(np.asarray(phi_species, float).T, species_labels):
            ax.plot(col, z / d, "--", label=rf"$\phi$ {lab}")
    ax.set_xlabel(r"solids concentration $\phi$")
    ax.set_ylabel(r"scaled depth $h/d$")
    ax.legend(fontsize=7)
    return _finish(fig, path, dpi)


def velocity_profile_figure(z, u, d, fluctuation=None, species=None, g=G, path=None, dpi=200):
    """Scaled down-slope velocity u_x/sqrt(gd) against z/d (Fig. 5.4).

    ``fluctuation`` (same shape as u_x) is drawn as error bars; ``species``
    maps label -> u_x array of each constituent.
    """
    z = np.asarray(z, float)
    u = np.asarray(u, float)
    ux = u[:, 0] if u.ndim == 2 else u
    s = np.sqrt(g * d)
    fig, ax = _new()
    if fluctuation is not None:
        ax.errorbar(ux / s, z / d, xerr=np.asarray(fluctuation, float) / s, fmt="k-o", ms=3,
                    capsize=2, label="mean")
    else:
        ax.plot(ux / s, z / d, "k-o", ms=3, label="mean")
    for lab, us in (species or {}).items():
        ax.plot(np.asarray(us, float) / s, z / d, "--", label=lab)
    ax.set_xlabel(r"scaled velocity $u_x/\sqrt{gd}$")
    ax.set_ylabel(r"scaled depth $h/d$")
    ax.legend(fontsize=7)
    return _finish(fig, path, dpi)


def shear_rate_profile_figure(z, shear_rate, d, k=None, g=G, path=None, dpi=200):
    """Shear rate against z/d, with the scale k sqrt(g/d) if given (Fig. 5.5)."""
    z = np.asarray(z, float)
    fig, ax = _new()
    ax.plot(np.asarray(shear_rate, float), z / d, "k-o", ms=3, label=r"$\dot\gamma$")
    if k is not None:
        ax.axvline(k * np.sqrt(g / d), color="C3", ls="--",
                   label=rf"${k:.2g}\sqrt{{g/d}}$")
    ax.set_xlabel(r"shear rate $\dot\gamma$ (s$^{-1}$)")
    ax.set_ylabel(r"scaled depth $h/d$")
    ax.legend(fontsize=7)
    return _finish(fig, path, dpi)


def scaling_figure(h_over_d, y, fit=None, kind="velocity", groups=None, path=None, dpi=200):
    """Scaling plot on log-log axes (Fig. 3.6: kind="flow_rate", y = sqrt(Q*);
    Fig. 3.7: kind="velocity", y = <V>/sqrt(gd)), with a PowerLawFit line.

    ``groups`` (optional labels, e.g. Gamma per point) colours the points.
    """
    x, y = np.asarray(h_over_d, float), np.asarray(y, float)
    fig, ax = _new()
    if groups is None:
        ax.loglog(x, y, "ko", ms=4, label="DEM")
    else:
        groups = np.asarray(groups)
        for gval in np.unique(groups):
            m = groups == gval
            ax.loglog(x[m], y[m], "o", ms=4, label=f"{gval}")
    if fit is not None:
        xx = np.geomspace(x.min(), x.max(), 100)
        p, ci = fit.params, fit.ci["n"]
        half = 0.5 * (ci[1] - ci[0])
        kw, lab = _fit_line(fit, rf"${p['a']:.3g}\,(h/d)^{{{p['n']:.3f}\pm{half:.3f}}}$")
        kw.setdefault("color", "C3")
        ax.loglog(xx, fit.predict(xx), label=lab, **kw)
    ax.set_xlabel(r"scaled depth $h/d$")
    ax.set_ylabel(r"$\sqrt{Q^*}$" if kind == "flow_rate" else r"$\langle V\rangle/\sqrt{gd}$")
    ax.legend(fontsize=7)
    return _finish(fig, path, dpi)


def mu_of_I_figure(data=None, fits=None, model_curves=None, transitions=None,
                   path=None, dpi=200):
    """Effective friction against inertial number (Figs 4.5, 5.6, 5.7).

    data: {label: (I, mu)} measured points; fits: {label: fit object with
    ``predict``} (e.g. MuIFit); model_curves: {label: (I, mu)} lines (e.g.
    eq. 4.31 printed/consistent, or one per Gamma); transitions: {label:
    Transitions} marked as vertical lines.
    """
    fig, ax = _new((5.0, 3.8))
    allI = []
    for lab, (I, mu) in (data or {}).items():
        ax.semilogx(I, mu, "o", ms=3, alpha=0.7, label=lab)
        allI.append(np.asarray(I, float))
    if allI:
        lo, hi = np.nanmin(np.concatenate(allI)), np.nanmax(np.concatenate(allI))
    else:
        lo, hi = 1e-3, 1.0
    for lab, f in (fits or {}).items():
        II = np.geomspace(lo, hi, 200)
        kw, lab = _fit_line(f, lab)
        ax.semilogx(II, f.predict(II), label=lab, **kw)
    for lab, (I, mu) in (model_curves or {}).items():
        ax.semilogx(I, mu, "-", lw=1.5, label=lab)
    for i, (lab, tr) in enumerate((transitions or {}).items()):
        for val, ls in ((tr.quasi_static_to_dense, ":"), (tr.dense_to_inertial, "--")):
            if np.isfinite(val):
                ax.axvline(val, color=f"C{i}", ls=ls, lw=1)
        ax.plot([], [], "k:", label=f"{lab}: I = {tr.quasi_static_to_dense:.3g}, "
                                     f"{tr.dense_to_inertial:.3g}")
    ax.set_xlabel(r"inertial number $I$")
    ax.set_ylabel(r"effective friction $\mu$")
    ax.legend(fontsize=6)
    return _finish(fig, path, dpi)


def phi_of_I_figure(I, phi, fits=None, path=None, dpi=200):
    """Volume fraction against inertial number with fitted dilatancy laws (Fig. 4.4)."""
    I, phi = np.asarray(I, float), np.asarray(phi, float)
    fig, ax = _new()
    ax.semilogx(I, phi, "ko", ms=3, label="DEM")
    II = np.geomspace(np.nanmin(I), np.nanmax(I), 200)
    for lab, f in (fits or {}).items():
        kw, lab = _fit_line(f, lab)
        ax.semilogx(II, f.predict(II), label=lab, **kw)
    ax.set_xlabel(r"inertial number $I$")
    ax.set_ylabel(r"solids concentration $\phi$")
    ax.legend(fontsize=7)
    return _finish(fig, path, dpi)


_FAMILIES = {
    "static": (("tau_s", r"$\tau_s$"), ("p_s", r"$p_s$")),          # Fig. 5.1
    "collisional": (("tau_c", r"$\tau_c$"), ("p_c", r"$p_c$")),     # Fig. 5.2
    "turbulent": (("tau_t", r"$\tau_t$"), ("p_t", r"$p_t$")),       # Fig. 5.3
}


# the fitted constants (partition.PartitionFit) each family of components depends on
_FAMILY_CONSTANTS = {"static": ("k", "k_t", "mu_1", "mu_2", "I0", "mu_w"), "collisional": ("k",),
                     "turbulent": ("k_t",)}


def stress_components_figure(partition: StressPartition, d=None, family="all",
                             normalise=True, path=None, dpi=200, fit=None):
    """Stress components against scaled depth (Figs 5.1-5.3).

    family: "static" (Fig. 5.1), "collisional" (5.2), "turbulent" (5.3) or
    "all" (three panels).  ``normalise=True`` divides by max(P).  ``fit`` (the
    PartitionFit that gave the constants): a family that depends on a constant
    not determined is drawn grey, its panel title naming the status.
    """
    fams = list(_FAMILIES) if family == "all" else [family]
    for f in fams:
        if f not in _FAMILIES:
            raise ValueError(f"family must be one of {list(_FAMILIES) + ['all']}, got {family!r}")
    d = partition.params.d if d is None else d
    fig = Figure(figsize=(3.2 * len(fams), 3.5), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, len(fams), sharey=True, squeeze=False)[0]
    scale = float(np.nanmax(partition.pressure)) if normalise else 1.0
    y = partition.z / d
    est = getattr(fit, "estimates", None) or {}
    for ax, f in zip(axes, fams):
        bad = ["%s %s" % (k, est[k].status) for k in _FAMILY_CONSTANTS[f] if k in est and not est[k].determined]
        for (attr, lab), st in zip(_FAMILIES[f], ("-o", "--s")):
            kw = {"color": UNDETERMINED_STYLE["color"]} if bad else {}
            ax.plot(getattr(partition, attr) / scale, y, st, ms=3, label=lab, **kw)
        ax.set_xlabel("stress / max P" if normalise else "stress (Pa)")
        ax.set_title(f + ("\n(%s)" % ", ".join(bad) if bad else ""), fontsize=9)
        ax.legend(fontsize=7)
    axes[0].set_ylabel(r"scaled depth $h/d$")
    return _finish(fig, path, dpi)


def passage_figure(x, fractions, xlabel="screen length L (m)", fits=None, path=None, dpi=200):
    """Fraction of undersize passed against length or time; ``fractions`` is
    {label: array}; ``fits`` {label: (x, y)} model lines."""
    fig, ax = _new()
    for lab, fr in fractions.items():
        ax.step(x, fr, where="post", label=lab)
    for lab, (xx, yy) in (fits or {}).items():
        ax.plot(xx, yy, "--", label=lab)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("fraction of fed undersize passed")
    ax.set_ylim(0, 1.02)
    ax.legend(fontsize=7)
    return _finish(fig, path, dpi)


def partition_curve_figure(size, fraction_passed, aperture=None, fits=None, path=None, dpi=200):
    """Partition curve: fraction to undersize against particle size (mm);
    ``fits`` {label: fit with predict(x) -> retained fraction}."""
    size = np.asarray(size, float)
    fig, ax = _new()
    ax.plot(size * 1e3, fraction_passed, "ko", label="DEM")
    xx = np.linspace(0.5 * size.min(), 1.2 * max(size.max(), aperture or 0), 200)
    for lab, f in (fits or {}).items():
        kw, lab = _fit_line(f, lab)
        ax.plot(xx * 1e3, 1.0 - f.predict(xx), label=lab, **kw)
    if aperture is not None:
        ax.axvline(aperture * 1e3, color="0.5", ls=":", label="aperture")
    ax.set_xlabel("particle diameter (mm)")
    ax.set_ylabel("fraction to undersize")
    ax.set_ylim(-0.02, 1.02)
    ax.legend(fontsize=7)
    return _finish(fig, path, dpi)
