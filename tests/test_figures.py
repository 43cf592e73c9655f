"""Tests for postproc.figures: each figure builds, is labelled, and saves atomically."""
import os

import numpy as np
import pytest
from matplotlib.figure import Figure

from postproc import figures as fg
from postproc import partition as pt
from postproc import rheology as rh
from postproc import scaling as sc

PNG = b"\x89PNG\r\n\x1a\n"
Z = np.linspace(0, 0.02, 30)
PHI = np.linspace(0.6, 0.2, 30)


def _leftovers(folder):
    """Temporaries of screenlib.xdmf.atomic_write (".<stem>.<random>.tmp<ext>") in folder."""
    return [f for f in os.listdir(folder) if f.startswith(".") and ".tmp" in f]


def _saved(path):
    with open(path, "rb") as fh:
        assert fh.read(8) == PNG
    assert not _leftovers(os.path.dirname(path)), "a temporary file was left behind"


def test_saved_sees_a_leftover_temporary(tmp_path):
    """The check above can fail: a temporary named as atomic_write names them is caught."""
    fig = Figure()
    fig.add_subplot().plot([0, 1])
    path = fg.save_figure(fig, tmp_path / "phi.png")
    _saved(path)
    (tmp_path / ".phi.k2x9_q.tmp.png").write_bytes(PNG)
    with pytest.raises(AssertionError, match="temporary"):
        _saved(path)


def test_a_failed_save_leaves_no_temporary_and_no_file(tmp_path):
    fig = Figure()
    fig.add_subplot().plot([0, 1])

    def broken(*a, **k):
        raise RuntimeError("disk full")
    fig.savefig = broken
    with pytest.raises(RuntimeError, match="disk full"):
        fg.save_figure(fig, tmp_path / "phi.png")
    assert os.listdir(tmp_path) == []


def test_volume_fraction_profile(tmp_path):
    fig = fg.volume_fraction_profile_figure(Z, PHI, 0.004, path=tmp_path / "phi.png")
    assert isinstance(fig, Figure)
    ax = fig.axes[0]
    assert "h/d" in ax.get_ylabel() and "phi" in ax.get_xlabel()
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert {"quasi-static", "dense", "inertial"} <= set(labels)
    _saved(str(tmp_path / "phi.png"))


def test_velocity_and_shear_rate_profiles(tmp_path):
    u = np.column_stack([10 * Z, 0 * Z, 0 * Z])
    fig = fg.velocity_profile_figure(Z, u, 0.004, fluctuation=0.01 + 0 * Z,
                                     species={"3 mm": 9 * Z}, path=tmp_path / "v.png")
    assert "sqrt" in fig.axes[0].get_xlabel()
    _saved(str(tmp_path / "v.png"))
    fig = fg.shear_rate_profile_figure(Z, 10 + 0 * Z, 0.004, k=1.7)
    assert len(fig.axes[0].lines) == 2


def test_scaling_figure_with_fit(tmp_path):
    hd = np.linspace(2, 10, 12)
    fit = sc.PowerLawFit(n_boot=0).compute(hd, 0.9 * hd ** 0.4)
    fig = fg.scaling_figure(hd, 0.9 * hd ** 0.4, fit=fit, groups=np.repeat([0.06, 0.14], 6),
                            path=tmp_path / "s.png")
    ax = fig.axes[0]
    assert ax.get_xscale() == "log"
    assert any("0.400" in t.get_text() for t in ax.get_legend().get_texts())
    _saved(str(tmp_path / "s.png"))


def test_mu_and_phi_of_I(tmp_path):
    I = np.logspace(-3, 0, 30)
    mu = rh.mu_jop(I)
    fit = rh.MuIFit(n_boot=0).compute(I, mu)
    II = np.logspace(-4, 0.5, 400)
    curves = {v: (II, pt.effective_friction_model(II, variant=v)) for v in ("printed", "consistent")}
    tr = {"printed": pt.model_transitions()}
    fig = fg.mu_of_I_figure({"DEM": (I, mu)}, {"Jop fit": fit}, curves, tr, path=tmp_path / "m.png")
    ax = fig.axes[0]
    assert ax.get_xscale() == "log" and "mu" in ax.get_ylabel()
    assert len(ax.lines) >= 4
    _saved(str(tmp_path / "m.png"))
    pf = rh.PhiIFit(n_boot=0).compute(I, rh.phi_exponential(I))
    fig = fg.phi_of_I_figure(I, rh.phi_exponential(I), {"exp": pf})
    assert len(fig.axes[0].lines) == 2


def test_stress_components(tmp_path):
    P = 2678 * 0.55 * 9.81 * (0.021 - Z)
    part = pt.partition_stress(Z, np.linspace(0.5, 30, Z.size), np.linspace(0.57, 0.25, Z.size), P)
    fig = fg.stress_components_figure(part, path=tmp_path / "st.png")
    assert len(fig.axes) == 3
    assert [a.get_title() for a in fig.axes] == ["static", "collisional", "turbulent"]
    _saved(str(tmp_path / "st.png"))
    assert len(fg.stress_components_figure(part, family="turbulent").axes) == 1
    with pytest.raises(ValueError, match="family"):
        fg.stress_components_figure(part, family="viscous")


def test_screening_figures(tmp_path):
    L = np.linspace(0, 0.45, 10)
    fig = fg.passage_figure(L, {"3 mm": 1 - np.exp(-6 * L)}, path=tmp_path / "p.png")
    assert "fraction" in fig.axes[0].get_ylabel()
    _saved(str(tmp_path / "p.png"))
    from postproc.screening import ScreeningFit, batterham_retention
    x = np.linspace(1e-3, 5e-3, 8)
    f = ScreeningFit("batterham").compute(x, batterham_retention(x, 3e-3, 4e-9))
    fig = fg.partition_curve_figure(x, 1 - batterham_retention(x, 3e-3, 4e-9), aperture=3.5e-3,
                                    fits={"Batterham": f})
    assert "diameter" in fig.axes[0].get_xlabel()


def test_save_overwrites_atomically(tmp_path):
    fig = fg.volume_fraction_profile_figure(Z, PHI, 0.004)
    p = tmp_path / "sub" / "a.png"
    fg.save_figure(fig, p)
    first = p.stat().st_size
    fg.save_figure(fig, p, dpi=50)
    assert p.stat().st_size != first
    _saved(str(p))
