"""Coarse-grained continuum fields of one frame (thesis sec. 3.2.1 eq. 3.1-3.10; Weinhart et al.
2012; partial fields of each constituent after Tunuguntla et al. 2016).

Conventions
-----------
* Stress is **compression-positive**:  sigma = sum_i m_i v'_i v'_i psi_i
  - sum_(halves) F (x) b  L(segment), where each particle carries its half of a contact: the force
  F on it and the branch b from its centre to the contact point, and L is the kernel's line
  integral along that half (Weinhart et al. 2012 eq. 26 with the sign flipped; Tunuguntla et al.
  2016 eq. 12 for the split).  Under gravity sigma_zz > 0; tau = |sigma_xz|.
* Contacts with the screen / walls (id2 = -1) contribute their particle's half to the stress and
  enter the momentum balance as the boundary force density t = sum_w F_w psi(r - c_w)
  (Weinhart et al. 2012 eq. 30), so that for a static packing  div sigma = rho g + t.
* Velocity is momentum / density (eq. 3.10): NaN where no particle's kernel reaches.
* Fluctuations v' are taken about the CG velocity at each particle's own position: the velocity
  field of the same coarse-graining (the view's kernel, default) or of the full 3D kernel
  (kinetic_reference="local3d"); of the mixture for the mixture's kinetic stress, of the
  constituent for its partial one.
* "Views" keep some coordinates and average the others over a window [lo, hi]: averaging a field
  over a window is done exactly by replacing the kernel factor of that coordinate with the
  fraction of the 1D kernel inside the window divided by the window's length.
"""
from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field as _dc_field, fields as _dc_fields, make_dataclass, replace
from types import SimpleNamespace

import numpy as np

from ..compute import Compute, computed_property
from .config import DEFAULTS as _D, ENGINES, KINETIC_REFERENCES, LINE_RULES
from .engine import CellList, _expand, default_workers, kernel_sum
from .kernel import GaussianKernel
from .separable import block_sum, gauss_sum_1d, grid_sum, rectilinear, single_threaded_blas

_SYM = [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)]
# Gauss-Legendre nodes on [0, 1] for segments that straddle an averaging window's edge
_GL_X, _GL_W = np.polynomial.legendre.leggauss(8)
_GL_X, _GL_W = 0.5 * (_GL_X + 1), 0.5 * _GL_W
# n-point Gauss-Legendre nodes on [0, 1]: contact segments as weighted point sources
_G4_X, _G4_W = np.polynomial.legendre.leggauss(4)
_G4_X, _G4_W = 0.5 * (_G4_X + 1), 0.5 * _G4_W
_G2 = tuple(0.5 * v for v in np.polynomial.legendre.leggauss(2))
_G2 = (_G2[0] + 0.5, _G2[1])
_SPLIT_LIMITS = (0.11, 0.49)   # L/w below which 2, 3 Gauss-Legendre nodes integrate a segment to 1e-7
# 3-point Gauss-Legendre nodes on [0, 1]: the main term of the 'split' profile rule
_G3_X, _G3_W = np.polynomial.legendre.leggauss(3)
_G3_X, _G3_W = 0.5 * (_G3_X + 1), 0.5 * _G3_W


# the 2-, 3- and 4-point rules as tables [n, q] (nodes on [0, 1], weights)
_GL_NODES, _GL_WEIGHTS = np.zeros((5, 4)), np.zeros((5, 4))
for _n, (_x, _w) in ((2, _G2), (3, (_G3_X, _G3_W)), (4, (_G4_X, _G4_W))):
    _GL_NODES[_n, :_n], _GL_WEIGHTS[_n, :_n] = _x, _w


def _node_counts(L):
    """Gauss-Legendre nodes per contact segment from its length L / w on the scale of the
    integrand: GL2 error ~7e-4 (L/w)^4, GL3 ~7.5e-6 (L/w)^6 of the kernel's peak, both <= 1e-7
    below the limits; GL4 beyond."""
    return np.where(L <= _SPLIT_LIMITS[0], 2, np.where(L <= _SPLIT_LIMITS[1], 3, 4))


def _cut_pairs(u, emin, emax, c):
    """(grid index j, segment p) of every pair where a reach boundary u_j - c or u_j + c lies
    strictly inside the segment's extent [emin_p, emax_p] along that axis (u sorted)."""
    js, ps = [], []
    for sgn in (1.0, -1.0):
        j0 = np.searchsorted(u, emin + sgn * c, "right")
        j1 = np.searchsorted(u, emax + sgn * c, "left")
        own, off = _expand(np.maximum(j1 - j0, 0))
        js.append(j0[own] + off)
        ps.append(own)
    return np.concatenate(js), np.concatenate(ps)


def _segment_nodes(nodes):
    """(segment index, t in [0, 1], weight) of the Gauss-Legendre nodes of every segment."""
    segs, tqs, wqs = [], [], []
    for n, (gx, gw) in ((2, _G2), (3, (_G3_X, _G3_W)), (4, (_G4_X, _G4_W))):
        ids = np.flatnonzero(nodes == n)
        segs.append(np.repeat(ids, n))
        tqs.append(np.tile(gx, ids.size))
        wqs.append(np.tile(gw, ids.size))
    return np.concatenate(segs), np.concatenate(tqs), np.concatenate(wqs)


def _sym_to_full(a):
    """(..., 6) symmetric components -> (..., 3, 3)."""
    out = np.empty(a.shape[:-1] + (3, 3))
    for c, (i, j) in enumerate(_SYM):
        out[..., i, j] = a[..., c]
        out[..., j, i] = a[..., c]
    return out


def _outer_over(p, rho):
    """p p / rho (..., 3, 3), 0 where rho = 0 (the rho u u of eq. 5.7)."""
    with np.errstate(invalid="ignore", divide="ignore"):
        out = p[..., :, None] * p[..., None, :] / rho[..., None, None]
    return np.where(rho[..., None, None] > 0, out, 0.0)


def _div_outer_over(p, rho, dp, drho):
    """sum_j d/dx_j (p_i p_j / rho) = (dp_i/dx_j u_j + u_i dp_j/dx_j - u_i u_j drho/dx_j), 3D;
    p (..., 3), rho (...), dp (..., 3, 3) [i, j], drho (..., 3); 0 where rho = 0."""
    with np.errstate(invalid="ignore", divide="ignore"):
        u = p / rho[..., None]
        out = (np.einsum("...ij,...j->...i", dp, u) + u * np.einsum("...jj->...", dp)[..., None]
               - u * np.einsum("...j,...j->...", u, drho)[..., None])
    return np.where(rho[..., None] > 0, out, 0.0)


def _as(name, a, shape, dtype=float):
    try:
        a = np.asarray(a, dtype)
    except (TypeError, ValueError):
        raise ValueError("%s: cannot be read as an array of numbers" % name) from None
    if a.ndim != len(shape) or any(s is not None and a.shape[k] != s for k, s in enumerate(shape)):
        raise ValueError("%s: shape %s, expected %s" % (name, a.shape, tuple("n" if s is None else s for s in shape)))
    if a.dtype.kind == "f" and a.size and not np.all(np.isfinite(a)):
        raise ValueError("%s: contains non-finite values" % name)
    return a


# -- the fields: one declarative table ---------------------------------------------------------
def _sym6(v):
    """(N, 3) -> the 6 components (_SYM order) of v (x) v."""
    return np.column_stack([v[:, i] * v[:, j] for i, j in _SYM])


def _velocity(f):
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(f.density[:, None] > 0, f.momentum / f.density[:, None], np.nan)


def _temperature(f):
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(f.density > 0, np.trace(f.kinetic_stress, axis1=1, axis2=2) / (3 * f.density), np.nan)


def _velocity_gradient(f):
    if f.momentum_gradient is None:
        return None
    u = f.velocity
    with np.errstate(invalid="ignore", divide="ignore"):
        return (f.momentum_gradient - u[:, :, None] * f.density_gradient[:, None, :]) / f.density[:, None, None]


def _spin_temperature(f):
    # T_rot = <I omega^2> / 3 per particle (McNamara & Luding 1998, PRE 58, 2247), per unit mass like T
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(f.density > 0, 2 * f.rotational_energy / (3 * f.density), np.nan)


def _coordination_number(f):
    # the fabric's trace is phi Z (Luding 2004, Int. J. Solids Struct. 41, 5821)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(f.volume_fraction > 0, np.trace(f.fabric, axis1=1, axis2=2) / f.volume_fraction, np.nan)


def _shear_rate(f):
    if f.momentum_gradient is None or 2 not in f.axes:
        return None
    return f.velocity_gradient[:, 0, f.axes.index(2)]


@dataclass(frozen=True)
class ParticleArrays:
    """What a particle field's weight sees, one row per particle (N,): mass [kg], volume [m^3]
    (spheres), radius [m], velocity [m/s] (for a fluctuation field: v' about the kinetic
    reference, see Field), angvel [rad/s]; and the contact halves the particles carry (K,):
    owner (particle index) and normal (unit vector from the owner's centre to the contact
    point; walls included), with per_particle(values) their sum per particle (N, ...)."""
    mass: np.ndarray
    volume: np.ndarray
    radius: np.ndarray
    velocity: np.ndarray
    angvel: np.ndarray
    owner: np.ndarray
    normal: np.ndarray

    def per_particle(self, values):
        """sum over each particle's contact halves of values (K, ...) -> (N, ...)."""
        out = np.zeros((self.mass.size,) + values.shape[1:])
        np.add.at(out, self.owner, values)
        return out


@dataclass(frozen=True)
class Segments:
    """What a contact field's weight sees, one row per contact segment (K,): the force on the
    segment's particle [N] and the segment's vector [m] (a branch, or centre to centre for
    two particles of one constituent; `CoarseGrainer._contact_sums`)."""
    force: np.ndarray
    vector: np.ndarray


@dataclass(frozen=True)
class WallContacts:
    """What a wall field's weight sees, one row per contact with the screen or a wall (K,): the
    force on the particle [N], summed as point sources at the contact point."""
    force: np.ndarray


SOURCES = ("particle", "contact", "wall", "divergence", "derived")
VECTOR_COMPONENTS = ("X", "Y", "Z")
TENSOR_COMPONENTS = ("XX", "XY", "XZ", "YX", "YY", "YZ", "ZX", "ZY", "ZZ")


@dataclass(frozen=True)
class OutputArray:
    """One array CGFields.as_dict() writes (VTK / CSV): a field or a field's gradient.  rank: of
    the value without a derivative axis; derivative: None, or the symbol of the differentiated
    quantity (the last axis is d/dx_k over the kept coordinates, written padded to x y z)."""
    name: str
    unit: str
    doc: str
    rank: int
    derivative: str | None = None
    field: "Field | None" = _dc_field(default=None, repr=False, compare=False)

    @property
    def component_names(self):
        """ParaView component names (None for a scalar): X Y Z; XX XY XZ YX ... ZZ (row-major,
        ParaView's tensor order); a derivative's d<symbol><i>_d<k> (velocity: dux_dx dux_dy ...
        duz_dz, a scalar's gradient: d_dx d_dy d_dz)."""
        base = ((), VECTOR_COMPONENTS, TENSOR_COMPONENTS)[self.rank]
        if self.derivative is None:
            return base or None
        return tuple("d%s%s_d%s" % (self.derivative, c.lower(), x) for c in (base or ("",)) for x in "xyz")

    @property
    def ncomp(self):
        """Components per point in a 3D output."""
        return len(self.component_names or ("",))


@dataclass(frozen=True)
class Field:
    """One CG field: its sum, its unit and its outputs (MercuryCG's StandardFields as a table).

    source, and what `weight` receives (it returns (rows, components)):
      "particle"   point sources psi(r - r_i), weight(ParticleArrays);
      "contact"    contact line integrals (Weinhart et al. 2012 eq. 26), weight(Segments);
      "wall"       point sources at the wall contact points, weight(WallContacts);
      "divergence" div sigma (optional, 3D): the divergence of kinetic_stress and contact_stress;
      "derived"    derive(CGFields), a function of the additive fields.
    rank 0/1/2; `components` the summed count (symmetric rank-2 fields: 6).
    gradient: the analytic gradient wrt the kept coordinates is summed too (`<name>_gradient`,
    shape + (D,)), written when gradient_output (with gradient_unit, gradient_doc).
    fluctuation: the weight sees the velocity fluctuation v' about the kinetic reference (the
    mixture's for the mixture, the constituent's for its partial field) instead of v; with
    kinetic_reference="point" it sees v and mean_flow(rho, p) is subtracted at the point.
    derivative: the field's last axis is d/dx_k over the kept coordinates; the string is the
    differentiated quantity's symbol in the component names (u -> dux_dz).
    needs_gradients: a derived field that is None without gradients (for size estimates).
    unit: SI, as written in the outputs ("1" = dimensionless); doc: the one-line meaning the
    outputs write (and the property's docstring); output: written by CGFields.as_dict."""
    name: str
    rank: int
    source: str
    gradient: bool = False
    gradient_output: bool = False
    symmetric: bool = False
    fluctuation: bool = False
    weight: object = None
    derive: object = None
    output: bool = True
    doc: str = ""
    unit: str = ""
    gradient_unit: str = ""
    gradient_doc: str = ""
    mean_flow: object = None
    derivative: str | None = None
    needs_gradients: bool = False

    def __post_init__(self):
        if self.source not in SOURCES or self.rank not in (0, 1, 2):
            raise ValueError("Field %s: source one of %s, rank 0-2" % (self.name, SOURCES))
        if self.source in ("particle", "contact", "wall") and self.weight is None:
            raise ValueError("Field %s: a %s field needs weight" % (self.name, self.source))
        if self.fluctuation and self.mean_flow is None:
            raise ValueError("Field %s: a fluctuation field needs mean_flow" % self.name)

    @property
    def components(self):
        """Components summed per point: 1, 3, 6 (symmetric) or 9."""
        return (1, 3, 6 if self.symmetric else 9)[self.rank]

    ncomp = components

    @property
    def additive(self):
        return self.source != "derived"

    def outputs(self):
        """The OutputArrays this field writes: itself, then its gradient."""
        out = []
        if self.output:
            r = self.rank - (self.derivative is not None)
            out.append(OutputArray(self.name, self.unit, self.doc, r, self.derivative, self))
        if self.gradient_output:
            out.append(OutputArray(self.name + "_gradient", self.gradient_unit, self.gradient_doc,
                                   self.rank, "", self))
        return out


# Adding a field = one entry here (MercuryDPM CG's Fields axis), its row in docs/outputs.md
# (tests/test_outputs.py checks) and its test (docs/coarse-graining.md, "Extending").  Order =
# CGFields' positional order and the outputs' order.  thesis = sec. 3.2.1; Weinhart et al. 2012.
FIELDS = (
    Field("density", 0, "particle", gradient=True, gradient_output=True,
          weight=lambda p: p.mass[:, None], unit="kg/m^3",
          doc="CG (partial) mass density rho = sum m psi (thesis eq. 3.4)",
          gradient_unit="kg/m^4", gradient_doc="d rho / dx_j"),
    Field("volume_fraction", 0, "particle", weight=lambda p: p.volume[:, None], unit="1",
          doc="solid volume fraction phi = sum V psi (eq. 3.8)"),
    Field("momentum", 1, "particle", gradient=True, weight=lambda p: p.mass[:, None] * p.velocity,
          unit="kg/(m^2 s)", doc="CG momentum density p = rho u (eq. 3.9)"),
    # v' about the kinetic reference; "point": eq. 5.7, K = sum m v v psi - rho u u
    Field("kinetic_stress", 2, "particle", symmetric=True, fluctuation=True,
          weight=lambda p: p.mass[:, None] * _sym6(p.velocity), mean_flow=lambda rho, p: _outer_over(p, rho),
          unit="Pa", doc="kinetic stress sum m v'v' psi, compression positive (Weinhart et al. 2012)"),
    # compression-positive: minus the tension-positive tensor of Weinhart et al. 2012 eq. 26
    Field("contact_stress", 2, "contact", weight=lambda s: -(s.force[:, :, None] * s.vector[:, None, :]).reshape(-1, 9),
          unit="Pa", doc="contact stress -sum F b L, compression positive (Weinhart et al. 2012 eq. 26)"),
    Field("boundary_force", 1, "wall", weight=lambda w: w.force, unit="N/m^3",
          doc="force density of the screen and walls on the particles (Weinhart et al. 2012 eq. 30)"),
    # (1/2) I |omega|^2 with I = (2/5) m r^2, the solid sphere's moment of inertia
    Field("rotational_energy", 0, "particle", unit="J/m^3",
          weight=lambda p: (0.2 * p.mass * p.radius ** 2 * np.einsum("ij,ij->i", p.angvel, p.angvel))[:, None],
          doc="rotational (spin) kinetic energy density sum (1/2) I omega^2 psi, I = (2/5) m r^2 (solid spheres)"),
    # fabric of the contact normals (Satake 1982; Oda 1982), per particle and volume-weighted (Luding 2004)
    Field("fabric", 2, "particle", symmetric=True, unit="1",
          weight=lambda p: p.volume[:, None] * p.per_particle(_sym6(p.normal)),
          doc="contact fabric sum V psi sum_(its contacts) n n, n the unit contact normal (walls "
              "included); trace = phi x coordination number"),
    Field("stress_divergence", 1, "divergence", unit="N/m^3", doc="div of the stress"),
    Field("velocity", 1, "derived", derive=_velocity, unit="m/s",
          doc="CG velocity u = p / rho (eq. 3.10); NaN where rho = 0"),
    Field("stress", 2, "derived", derive=lambda f: f.kinetic_stress + f.contact_stress, unit="Pa",
          doc="total stress = kinetic + contact, compression positive"),
    Field("temperature", 0, "derived", derive=_temperature, unit="m^2/s^2",
          doc="granular temperature tr(kinetic_stress) / (3 rho)"),
    Field("velocity_gradient", 2, "derived", derive=_velocity_gradient, derivative="u",
          needs_gradients=True, unit="1/s", doc="du_i/dx_j, component dui_dxj; dux_dz is the shear rate"),
    Field("shear_rate", 0, "derived", derive=_shear_rate, needs_gradients=True, unit="1/s",
          doc="du_x/dz, the shear rate"),
    Field("spin_temperature", 0, "derived", derive=_spin_temperature, unit="m^2/s^2",
          doc="spin temperature 2 rotational_energy / (3 rho), = temperature at equipartition; NaN where rho = 0"),
    Field("coordination_number", 0, "derived", derive=_coordination_number, unit="1",
          doc="contacts per particle (volume-weighted mean) tr(fabric) / phi; NaN where phi = 0"),
)
FIELD = {f.name: f for f in FIELDS}
PARTICLE_FIELDS = tuple(f for f in FIELDS if f.source == "particle")
OUTPUTS = tuple(o for f in FIELDS for o in f.outputs())
OUTPUT = {o.name: o for o in OUTPUTS}


def components_per_point(gradients=True, stress_divergence=False):
    """Components one constituent's CGFields.as_dict() writes per point of a 3D output (the
    grid-size estimate of `screenflow post grid`)."""
    n = 0
    for o in OUTPUTS:
        f = o.field
        if (f.source == "divergence" and not stress_divergence) or \
                ((o.derivative is not None or f.needs_gradients) and not gradients):
            continue
        n += o.ncomp
    return n


def _additive_names():
    out = [f.name for f in FIELDS if f.additive and f.source != "divergence"]
    out += [f.name + "_gradient" for f in FIELDS if f.gradient]
    out += [f.name for f in FIELDS if f.source == "divergence"]
    return tuple(out)


ADDITIVE = _additive_names()


class _FieldsBase:
    """Fields at M evaluation points.  Shapes: scalars (M,), vectors (M, 3), tensors (M, 3, 3);
    gradients are with respect to the kept coordinates `axes` (last axis of length D).  The
    attributes are the additive fields of FIELDS (and `<name>_gradient`); derived fields are
    properties computed from them."""

    def as_dict(self):
        """name -> array, every output field of FIELDS that is available (derived ones included;
        a field's gradient right after it), for output (OUTPUTS: units, component names)."""
        d = {}
        for o in OUTPUTS:
            v = getattr(self, o.name, None)
            if v is not None:
                d[o.name] = v
        return d

    @staticmethod
    def additive():
        """Names of the additive fields (time averages average these), in positional order."""
        return ADDITIVE

    def combine(self, others, weights):
        """Weighted sum of the additive fields of several CGFields (time averages)."""
        kw = {"axes": self.axes}
        for name in self.additive():
            vals = [getattr(o, name) for o in others]
            kw[name] = None if vals[0] is None else sum(w * v for w, v in zip(weights, vals))
        return CGFields(**kw)

    def zeros_like(self):
        """The same fields, all zero (a constituent absent from a frame)."""
        return CGFields(self.axes, *(None if getattr(self, n) is None else np.zeros_like(getattr(self, n))
                                     for n in self.additive()))


def _make_fields_class():
    req = [f.name for f in FIELDS if f.additive and f.source != "divergence"]
    spec = [("axes", tuple)] + [(n, np.ndarray) for n in req]
    spec += [(n, np.ndarray, None) for n in ADDITIVE if n not in req]
    cls = make_dataclass("CGFields", spec, bases=(_FieldsBase,))
    for f in FIELDS:
        if f.source == "derived":
            setattr(cls, f.name, property(f.derive, doc="%s [%s]" % (f.doc, f.unit)))
    cls.__module__ = __name__
    cls.__doc__ = _FieldsBase.__doc__
    return cls


CGFields = _make_fields_class()


class _Columns:
    """Column layout of one source's weight matrix, derived from FIELDS: one block per field of
    that source (two for fluctuation fields: about the mixture's and the constituent's
    reference); for particles also the gradient columns and, for stress_divergence, the full
    9-component kinetic weights m v' v' of both references (their gradients give div K)."""

    def __init__(self, source="particle", want_div=False):
        self.fields = tuple(f for f in FIELDS if f.source == source)
        self.blocks = {}            # (name, ref) -> slice; ref "mix" / "par" / None
        off = 0
        for f in self.fields:
            for ref in (("mix", "par") if f.fluctuation else (None,)):
                self.blocks[(f.name, ref)] = slice(off, off + f.components)
                off += f.components
        self.grad = {}              # name -> positions in grad_cols
        cols = []
        for f in self.fields:
            if f.gradient:
                s = self.blocks[(f.name, None)]
                self.grad[f.name] = slice(len(cols), len(cols) + f.components)
                cols += list(range(s.start, s.stop))
        self.div = {}               # ref -> columns of m v' v' in the weights / in grad_cols
        self.grad_div = {}
        if want_div:
            for ref in ("mix", "par"):
                self.div[ref] = slice(off, off + 9)
                self.grad_div[ref] = slice(len(cols), len(cols) + 9)
                cols += list(range(off, off + 9))
                off += 9
        self.n = off
        self.grad_cols = cols

    def weights(self, arrays, fluct=None):
        """(rows, n) weights; fluct {"mix": v', "par": v'}: the fluctuation velocities."""
        cols = []
        for (name, ref) in self.blocks:
            a = arrays if ref is None else replace(arrays, velocity=fluct[ref])
            cols.append(FIELD[name].weight(a))
        for ref in self.div:
            v = fluct[ref]
            cols.append(arrays.mass[:, None] * (v[:, :, None] * v[:, None, :]).reshape(-1, 9))
        if not cols:
            return np.zeros((len(getattr(arrays, _dc_fields(arrays)[0].name)), 0))
        return np.column_stack(cols)

    def value(self, res, name, ref=None):
        """(M, G, shape) of a field from the summed columns."""
        f = FIELD[name]
        a = res[:, :, self.blocks[(name, ref)]]
        if f.rank == 0:
            return a[:, :, 0]
        if f.rank == 2:
            return _sym_to_full(a) if f.symmetric else a.reshape(a.shape[:2] + (3, 3))
        return a


# -- inputs ------------------------------------------------------------------------------
def _particles(particles):
    if not isinstance(particles, dict):
        raise ValueError("particles: expected a dict of arrays (pos, vel, mass, radius, species)")
    for k in ("pos", "mass", "radius"):
        if k not in particles:
            raise ValueError("particles: missing %r" % k)
    pos = _as("particles['pos']", particles["pos"], (None, 3))
    N = pos.shape[0]
    vel = _as("particles['vel']", particles.get("vel", np.zeros((N, 3))), (N, 3))
    angvel = _as("particles['angvel']", particles.get("angvel", np.zeros((N, 3))), (N, 3))
    mass = _as("particles['mass']", particles["mass"], (N,))
    radius = _as("particles['radius']", particles["radius"], (N,))
    if np.any(mass < 0) or np.any(radius < 0):
        raise ValueError("particles: mass and radius must be non-negative")
    species = _as("particles['species']", particles.get("species", np.zeros(N, np.int64)), (N,), np.int64)
    if N and species.min() < 0:
        raise ValueError("particles['species']: negative species index")
    ids = _as("particles['id']", particles.get("id", np.arange(N)), (N,), np.int64)
    return pos, vel, angvel, mass, radius, species, ids


def _contacts(contacts, ids, N):
    if contacts is None:
        contacts = {}
    if not isinstance(contacts, dict):
        raise ValueError("contacts: expected a dict of arrays (id1, id2, force, branch1, branch2)")
    if len(contacts) == 0 or np.size(contacts.get("id1", [])) == 0:
        z = np.zeros((0, 3))
        return np.zeros(0, np.int64), np.zeros(0, np.int64), z, z, z
    for k in ("id1", "id2", "force", "branch1", "branch2"):
        if k not in contacts:
            raise ValueError("contacts: missing %r" % k)
    id1 = _as("contacts['id1']", contacts["id1"], (None,), np.int64)
    C = id1.size
    id2 = _as("contacts['id2']", contacts["id2"], (C,), np.int64)
    f = _as("contacts['force']", contacts["force"], (C, 3))
    b1 = _as("contacts['branch1']", contacts["branch1"], (C, 3))
    b2 = _as("contacts['branch2']", contacts["branch2"], (C, 3))
    order = np.argsort(ids, kind="stable")
    sid = ids[order]

    def index(name, q):
        k = np.searchsorted(sid, q)
        k = np.minimum(k, max(N - 1, 0))
        if N == 0 or np.any(sid[k] != q):
            bad = q[(N == 0) | (sid[k] != q)][0]
            raise ValueError("contacts['%s']: particle id %d is not among the particles" % (name, bad))
        return order[k]

    i1 = index("id1", id1)
    wall = id2 < 0
    i2 = np.full(C, -1, np.int64)
    if np.any(~wall):
        i2[~wall] = index("id2", id2[~wall])
    return i1, i2, f, b1, b2


def _wrap(pos, cell, origin):
    pos = pos.copy()
    for k in range(3):
        if cell[k] > 0:
            pos[:, k] = origin[k] + np.mod(pos[:, k] - origin[k], cell[k])
    return pos


def _images(starts, ends, cell, reach, origin=np.zeros(3)):
    """Indices and shifts of periodic images of sources spanning [starts, ends] (K, 3):
    returns (index (K',), shift (K', 3)) including the originals.  A cell shorter than the
    kernel reach gets as many image layers as needed (image n along k matters if it can reach
    a point of [0, L): lo + nL < L + reach, or hi - nL > -reach)."""
    idx = np.arange(starts.shape[0])
    shift = np.zeros((starts.shape[0], 3))
    for k in range(3):
        L = cell[k]
        if L <= 0:
            continue
        lo = np.minimum(starts[idx, k], ends[idx, k]) + shift[:, k] - origin[k]
        hi = np.maximum(starts[idx, k], ends[idx, k]) + shift[:, k] - origin[k]
        nmax = int(np.ceil(reach / L)) + 1
        new_idx, new_shift = [idx], [shift]
        for n in range(1, nmax + 1):
            up = lo + n * L < L + reach
            dn = hi - n * L > -reach
            s_up = shift[up].copy(); s_up[:, k] += n * L
            s_dn = shift[dn].copy(); s_dn[:, k] -= n * L
            new_idx += [idx[up], idx[dn]]
            new_shift += [s_up, s_dn]
        idx = np.concatenate(new_idx)
        shift = np.concatenate(new_shift)
    return idx, shift


# -- the core -----------------------------------------------------------------------------
class CoarseGrainer(Compute):
    """Gaussian coarse-graining of one frame at arbitrary points (freud style: configure, then
    compute(...) returns self; results as properties).

    width: kernel standard deviation w [m] (default 5 mm, the large diameter, as the thesis);
    cutoff: cut-off in units of w; axes: the coordinates kept at the points (default all three);
    windows: {axis: (lo, hi)} for every coordinate not kept, averaged over exactly;
    gradients: compute density / momentum gradients (-> velocity gradient, shear rate);
    stress_divergence: also div sigma (3D only), the extra cost of the contact-stress gradient;
    workers: threads (default 1 or SCREENFLOW_CG_WORKERS, engine.default_workers); chunk_pairs:
    memory bound per chunk.
    engine: "auto" (separable BLAS contraction when the points form a rectilinear grid, dense
    kernel blocks for the velocity at the particles; docs/cg-performance.md) or "pairs" (the
    per-pair neighbour-search engine everywhere: the reference);
    line_rule: the contact line integral on the grid path: "exact" (closed form per pair, the
    reference), "split" (exact in the cut-off: Gauss-Legendre on the parts of each segment that
    each grid point's cube reach cuts out, 2-4 nodes by length: ~1e-7 of the max stress;
    ~1.8x the cost of gauss2 on 3D grids), "gaussN" (N = 2, 3, 4, 6, 8 Gauss-Legendre point
    sources per segment, each cut on its own: ~1e-4 of the max stress, from the kernel's jump
    at the cut-off, nearly independent of N; Love-Weber exact);
    "auto" = "split" for depth profiles (one kept axis), "gauss2" for planes and grids
    (measured error vs time, docs/cg-performance.md);
    kinetic_reference: the velocity the fluctuations v' = v_i - u(r_i) are taken about, at each
    particle's own position: "view" (default) the CG velocity field of this same coarse-graining
    (the kept coordinates' kernel with the window averages: u(z_i) for a depth profile, u(x_i,
    z_i) for a plane, the 3D field for a grid), so that the kinetic stress, the velocity and the
    density belong to one continuum description; "local3d" the full 3D kernel's velocity at the
    particle whatever the view (the definition before 2026-12; it also removes mean-flow
    variations inside the window).  Identical on 3D grids.  "point": about the CG velocity
    u(r) at the evaluation point r (thesis eq. 5.7; Weinhart et al. 2012; MercuryCG):
    kinetic stress = momentum flux sum m v v psi - rho u u at r, which keeps the CG momentum
    balance d_t p + div(rho u u + sigma) = rho g + t exact; it includes the mean-flow variation
    inside the kernel (rho (du/dz)^2 w^2 in a shear flow).  It needs no velocity at the
    particles, so it is also the fastest.
    """

    _results = "_total"

    def __init__(self, width=_D.width, cutoff=_D.cutoff, axes=(0, 1, 2), windows=None,
                 gradients=_D.gradients, stress_divergence=_D.stress_divergence, workers=_D.workers,
                 chunk_pairs=_D.chunk_pairs, progress=_D.progress, engine=_D.engine,
                 line_rule=_D.line_rule, kinetic_reference=_D.kinetic_reference):
        self.kernel = GaussianKernel(float(width), float(cutoff))
        axes = tuple(int(a) for a in axes)
        if not axes or len(set(axes)) != len(axes) or any(a not in (0, 1, 2) for a in axes):
            raise ValueError("axes: a non-empty subset of (0, 1, 2), got %r" % (axes,))
        self.axes = tuple(sorted(axes))
        windows = dict(windows or {})
        self.avg = tuple(a for a in (0, 1, 2) if a not in self.axes)
        for a in self.avg:
            if a not in windows:
                raise ValueError("windows: coordinate %d is averaged out and needs a window (lo, hi)" % a)
            lo, hi = (float(v) for v in windows[a])
            if not hi > lo:
                raise ValueError("windows[%d]: need lo < hi, got (%g, %g)" % (a, lo, hi))
            windows[a] = (lo, hi)
        self.windows = {a: windows[a] for a in self.avg}
        if stress_divergence and len(self.axes) != 3:
            raise ValueError("stress_divergence: only for 3D points (axes=(0, 1, 2))")
        self.gradients = bool(gradients)
        self.want_div = bool(stress_divergence)
        self.workers = workers or default_workers()
        if self.workers < 1:
            raise ValueError("workers must be >= 1")
        self.chunk_pairs = int(chunk_pairs)
        self.progress = progress
        if engine not in ENGINES:
            raise ValueError("engine: one of %s, got %r" % (ENGINES, engine))
        if line_rule not in LINE_RULES:
            raise ValueError("line_rule: one of %s, got %r" % (LINE_RULES, line_rule))
        if kinetic_reference not in KINETIC_REFERENCES:
            raise ValueError("kinetic_reference: one of %s, got %r" % (KINETIC_REFERENCES, kinetic_reference))
        self.kinetic_reference = kinetic_reference
        self.engine = engine
        self.line_rule = ("split" if len(self.axes) == 1 else "gauss2") if line_rule == "auto" else line_rule
        self._total = None
        self._partial = None
        self._full = {}             # averaged axes whose window is one whole period (_frame)

    def _wins(self):
        """(axis, lo, hi) of the averaged coordinates whose window factor varies: all but the
        periodic ones averaged over one whole period (self._full)."""
        return [(a, *self.windows[a]) for a in self.avg if a not in self._full]

    def _wconst(self):
        """The constant window factor of the whole-period axes: prod 1 / L."""
        f = 1.0
        for L in self._full.values():
            f /= L
        return f

    # ---------------------------------------------------------------------------------
    def _avg_factor(self, x):
        """Per-source factor prod_avg window fraction / window length (x: (K, 3)); 1 / L along a
        whole-period axis (the fractions of a source's images there sum to 1)."""
        f = np.full(x.shape[0], self._wconst())
        for a, lo, hi in self._wins():
            f *= self.kernel.window(lo, hi, x[:, a]) / (hi - lo)
        return f

    def _sum(self, cells, blo, bhi, terms, nout, group, G, label):
        bar = None
        if self.progress and blo.shape[0] > 0:
            from ..progress import Progress
            bar = Progress(label, total=blo.shape[0], unit="sources")
        try:
            return kernel_sum(cells, blo, bhi, terms, nout, group=group, ngroups=G,
                              chunk_pairs=self.chunk_pairs, workers=self.workers, progress=bar)
        finally:
            if bar is not None:
                bar.close()

    def _point_sources(self, cells, x, W, group, G, grad_cols=None, label="particles"):
        """sum_s W_s psi(p - x_s) (+ gradient terms); x (K, 3) full coordinates."""
        k = self.kernel
        ax = list(self.axes)
        D = len(ax)
        A = self._avg_factor(x)
        keep = A > 0
        x, W, group, A = x[keep], W[keep] * A[keep, None], group[keep], A[keep]
        F = W.shape[1]
        nout = F + (D * len(grad_cols) if grad_cols is not None else 0)
        xk = np.ascontiguousarray(x[:, ax])
        c = k.reach
        w2 = k.width ** 2
        N = k.norm1d ** D

        def terms(idx, s, p):
            d = p - xk[idx][s]
            psi = N * np.exp(-0.5 * np.einsum("ij,ij->i", d, d) / w2)
            Wi = W[idx]
            out = [(psi, Wi, slice(0, F))]
            if grad_cols is not None:
                g = len(grad_cols)
                Wg = Wi[:, grad_cols]
                for j in range(D):
                    out.append((-d[:, j] / w2 * psi, Wg,
                                slice(F + j * g, F + (j + 1) * g)))
            return out

        return self._sum(cells, xk - c, xk + c, terms, nout, group, G, label)

    def _segments(self, cells, start, B, W, group, G, div=False, t0=0):
        """sum_s W_s L_s(p) over segments start + [0,1] B, W (K, F); with div (3D): also
        div = sum_s T_s . grad L_s, with T = W[:, t0:t0 + 9] reshaped (3, 3), appended as 3 columns."""
        k = self.kernel
        ax = list(self.axes)
        D = len(ax)
        c = k.reach
        end = start + B
        # exact in the averaged coordinates when the whole support lies inside the window
        inside = np.ones(start.shape[0], bool)
        reach_ok = np.ones(start.shape[0], bool)
        for a, lo, hi in self._wins():
            smin = np.minimum(start[:, a], end[:, a])
            smax = np.maximum(start[:, a], end[:, a])
            inside &= (smin - c >= lo) & (smax + c <= hi)
            reach_ok &= (smax + c > lo) & (smin - c < hi)
        sel = reach_ok
        start, B, W, group, inside = start[sel], B[sel], W[sel], group[sel], inside[sel]
        F = W.shape[1]
        nout = F + (3 if div else 0)
        sk = np.ascontiguousarray(start[:, ax])
        Bk = np.ascontiguousarray(B[:, ax])
        blo = np.minimum(sk, sk + Bk) - c
        bhi = np.maximum(sk, sk + Bk) + c
        cst = np.full(start.shape[0], self._wconst())
        for a, lo, hi in self._wins():
            cst /= (hi - lo)
        Wc = W * cst[:, None]

        def terms(idx, s, p):
            d = p - sk[idx][s]
            Bs = Bk[idx][s]
            if div:
                L, gL = k.line(d, Bs, grad=True)
                Wi = W[idx]
                out = [(L, Wi, slice(0, F))]
                # d sigma_ij / d x_j = sum_j T_ij dL/dx_j  -> columns F + i
                for j in range(3):
                    out.append((gL[:, j], Wi[:, [t0 + 0 * 3 + j, t0 + 1 * 3 + j, t0 + 2 * 3 + j]],
                                slice(F, F + 3)))
                return out
            ins = inside[idx][s]
            if np.all(ins):
                return [(k.line(d, Bs), Wc[idx], slice(0, F))]
            L = np.zeros(s.size)
            L[ins] = k.line(d[ins], Bs[ins])
            o = ~ins
            if np.any(o):
                so = idx[s[o]]
                L[o] = self._line_windowed(d[o], Bs[o], start[so], B[so])
            return [(L, Wc[idx], slice(0, F))]

        return self._sum(cells, blo, bhi, terms, nout, group, G, "contacts")

    def _line_windowed(self, d, Bk, start, B):
        """Line integral of (kept kernel) x (window fraction of averaged coordinates), by
        8-point Gauss-Legendre on the part of the segment inside the kept cut-off (the
        integrand is smooth there; exact to ~1e-9 for segments shorter than w)."""
        k = self.kernel
        D = d.shape[1]
        s0, s1 = k.clip(d, Bk)
        ln = np.maximum(s1 - s0, 0.0)
        acc = np.zeros(d.shape[0])
        N = k.norm1d ** D
        for xq, wq in zip(_GL_X, _GL_W):
            s = s0 + ln * xq
            e = d - s[:, None] * Bk
            val = N * np.exp(-0.5 * np.einsum("ij,ij->i", e, e) / k.width ** 2)
            for a, lo, hi in self._wins():
                val = val * k.window(lo, hi, start[:, a] + s * B[:, a])
            acc += wq * ln * val
        return acc

    def _view_at_particles(self, pos, xp, mv, gp, G):
        """sum_s mv_s A_s psi_D(kept coords) at every particle (N, G, F): the view's own kernel
        (kept coordinates, window factors A of the averaged ones; eq. 3.4 and 3.10) at the
        particles' positions.  pairs engine: the reference; one kept axis: separable.gauss_sum_1d
        (exact, O(N)); two: separable.block_sum in the kept coordinates (pair by pair where the
        particles are sparse on the kernel's scale, else dense blocks)."""
        k = self.kernel
        ax = list(self.axes)
        N, F = pos.shape[0], mv.shape[1]
        if self.engine == "pairs":
            cells = CellList(np.ascontiguousarray(pos[:, ax]), k.reach / 2)
            return self._point_sources(cells, xp, mv, gp, G, label="velocity at particles")
        A = self._avg_factor(xp)
        if len(ax) == 1:                 # every constituent in one pass: its own columns
            keep = A > 0
            x, g, Wv = xp[keep], gp[keep], mv[keep] * A[keep, None]
            Wg = np.zeros((Wv.shape[0], G * F))
            Wg[np.arange(Wv.shape[0])[:, None], g[:, None] * F + np.arange(F)] = Wv
            return gauss_sum_1d(k, pos[:, ax[0]], x[:, ax[0]], Wg).reshape(N, G, F)
        # the particles themselves first (their weight 0 outside the window), then the images
        # that reach the window: block_sum's self_sources
        keep = A > 0
        keep[:N] = True
        x = np.ascontiguousarray(xp[keep][:, ax])
        return block_sum(k, np.ascontiguousarray(pos[:, ax]), x, mv[keep] * A[keep, None], gp[keep], G,
                         workers=self.workers, self_sources=N)

    # -- separable grid path (separable.py) ----------------------------------------------
    def _grid_point_sources(self, rect, x, W, group, G, grad_cols=None):
        """sum_s W_s psi(p - x_s) (+ gradient columns) on rectilinear points: the same sum as
        _point_sources (eq. 3.4 with the window factors of the averaged coordinates), contracted
        per axis (separable.grid_sum)."""
        k = self.kernel
        ax = list(self.axes)
        A = self._avg_factor(x)
        keep = A > 0
        xk = np.ascontiguousarray(x[keep][:, ax])
        coords, lin = rect
        out = grid_sum(k, coords, xk, xk - k.reach, xk + k.reach, W[keep] * A[keep, None],
                       group[keep], G, grad_cols, workers=self.workers)
        return out[lin]

    def _grid_segments(self, rect, cells, start, B, W, group, G):
        """Contact line integrals sum_s W_s int_0^1 psi(p - start_s - t B_s) dt (Weinhart et al.
        2012 eq. 26) on rectilinear points, as Gauss-Legendre point sources.  'gaussN': N nodes
        per segment, each cut on its own (~1e-4 of the max stress, from the kernel's jump at the
        cut-off).  'split': exact in the cut-off (_split_segments).  Segments at least as long
        as c along a kept axis take the exact pair path."""
        k = self.kernel
        ax = list(self.axes)
        c = k.reach
        coords, lin = rect
        long_ = np.any(np.abs(B[:, ax]) >= c, axis=1)
        out = 0.0
        if np.any(long_):
            out = self._segments(cells(), start[long_], B[long_], W[long_], group[long_], G)
        short = ~long_
        start, B, W, group = start[short], B[short], W[short], group[short]
        K = start.shape[0]
        if self.line_rule == "split":
            if len(ax) == 1:
                return self._split_profile(coords, start, B, W, group, G)[lin] + out
            return self._split_segments(coords, start, B, W, group, G)[lin] + out
        gx, gw = np.polynomial.legendre.leggauss(int(self.line_rule[5:]))
        gx, gw = 0.5 * (gx + 1), 0.5 * gw
        nq = gx.size
        seg = np.repeat(np.arange(K), nq)
        wt = np.tile(gw, K)
        pos = start[seg] + np.tile(gx, K)[:, None] * B[seg]
        xk = pos[:, ax]
        lo, hi = xk - c, xk + c
        A = self._avg_factor(pos) * wt
        keep = A > 0
        res = grid_sum(k, coords, np.ascontiguousarray(xk[keep]), lo[keep], hi[keep], W,
                       group[seg[keep]], G, workers=self.workers, widx=seg[keep], wscale=A[keep])
        return res[lin] + out

    def _split_profile(self, coords, start, B, W, group, G):
        """The 'split' rule on a depth profile (one kept axis; ~25 % faster there than the general
        _split_segments, same result to rounding of the quadrature): contact line
        integrals sum_s W_s int_0^1 psi(u_j - z_s(t)) A_s(t) dt (Weinhart et al. 2012 eq. 26; A:
        the window factors of the averaged coordinates), exact in the cut-off.

        Main term: 2-4 Gauss-Legendre nodes per segment (_node_counts) as point sources, each
        cut on its own (separable.grid_sum).  That is exact in the cut wherever a segment lies
        wholly inside or outside a point's reach; for the (segment, point) pairs whose reach
        boundary u_j -+ c cuts the segment, the main term's share is replaced by nodes on the
        exact sub-interval inside the reach (pairs found by sorted search, added by bincount;
        segments are shorter than c here)."""
        k = self.kernel
        a = self.axes[0]
        c, w2 = k.reach, k.width ** 2
        u = coords[0]
        K = start.shape[0]
        nu = u.size
        if K == 0:
            return np.zeros((nu, G, W.shape[1]))
        factor, inside, ins_axis = self._window_factor_fn(start, B)

        # nodes per segment from its length on the scale of the integrand (the kept axis; all
        # axes where the window factors vary): GL2 error ~7e-4 (L/w)^4, GL3 ~7.5e-6 (L/w)^6 of
        # the kernel's peak, both <= 1e-7 below these lengths; GL4 beyond
        Ls = np.where(inside, np.abs(B[:, a]), np.abs(B).max(1)) / k.width
        nodes = _node_counts(Ls)
        seg, tq, wq = _segment_nodes(nodes)
        wq = wq * factor(seg, tq)
        zq = start[seg, a] + tq * B[seg, a]
        keep = wq != 0
        res = grid_sum(k, coords, np.ascontiguousarray(zq[keep, None]), (zq[keep] - c)[:, None],
                       (zq[keep] + c)[:, None], W, group[seg[keep]], G, workers=self.workers,
                       widx=seg[keep], wscale=wq[keep])
        # pairs whose reach boundary cuts the segment
        e0 = start[:, a]
        Bz = B[:, a]
        emin, emax = np.minimum(e0, e0 + Bz), np.maximum(e0, e0 + Bz)
        j, p = _cut_pairs(u, emin, emax, c)
        if j.size == 0:
            return res
        d = u[j] - e0[p]
        t1, t2 = (d - c) / Bz[p], (d + c) / Bz[p]
        s0 = np.clip(np.minimum(t1, t2), 0.0, 1.0)
        ln = np.clip(np.maximum(t1, t2), 0.0, 1.0) - s0
        N1 = k.norm1d
        # exact part: the sub-interval in reach, with the segment's own node count (every node
        # of every pair at once, (pairs, 4) padded with zero weights; summed per pair in node
        # order)
        nn = nodes[p]
        t = s0[:, None] + ln[:, None] * _GL_NODES[nn]
        e = d[:, None] - t * Bz[p, None]
        val = np.exp(e * e * (-0.5 / w2))
        val *= _GL_WEIGHTS[nn]
        val *= (ln * N1)[:, None]
        if factor.const is None:
            val *= factor(np.repeat(p, 4), t.ravel()).reshape(t.shape)
        else:
            val *= factor.const
        corr = val.sum(1)
        # minus the main term's share: the nodes of segment p seen by u_j, from (K, 4) tables of
        # the main nodes' positions and weights (zero weight beyond a segment's node count)
        first = np.zeros(K + 1, np.int64)
        order = np.argsort(seg, kind="stable")
        first[1:] = np.cumsum(np.bincount(seg, minlength=K))
        ZQ, WQ = np.zeros((K, 4)), np.zeros((K, 4))
        qn = np.arange(seg.size) - first[seg[order]]
        ZQ[seg[order], qn], WQ[seg[order], qn] = zq[order], wq[order]
        e = u[j][:, None] - ZQ[p]
        sub = np.exp(e * e * (-0.5 / w2))
        sub *= WQ[p]
        sub *= np.abs(e) <= c
        corr -= N1 * sub.sum(1)
        idx = j * G + group[p]
        WT = W.T[:, p]                               # (F, pairs): one gather, rows contiguous
        WT *= corr
        for f in range(W.shape[1]):
            res[:, :, f] += np.bincount(idx, weights=WT[f], minlength=nu * G).reshape(nu, G)
        return res

    def _split_segments(self, coords, start, B, W, group, G):
        """The 'split' rule on rectilinear points (any number of kept axes): contact line
        integrals exact in the cube cut-off (Weinhart et al. 2012 eq. 26), Gauss-Legendre only on
        the smooth Gaussian.  Around a segment every grid point is, along each kept axis k,
        either 'full' (u_k in [emax_k - c, emin_k + c]: it sees the whole segment along k) or
        'partial' (a reach boundary u_k -+ c cuts the segment).  Points full along every axis
        get the segment's 2-4 nodes (by its length); points partial along a set S of axes get
        nodes on the exact sub-interval inside all their cuts, as sources acting on those single
        grid lines / planes / points (supports of zero width along S, full along the rest)."""
        k = self.kernel
        ax = list(self.axes)
        D = len(ax)
        c = k.reach
        K = start.shape[0]
        n_out = [u.size for u in coords]
        if K == 0:
            return np.zeros((int(np.prod(n_out)), G, W.shape[1]))
        factor, inside, ins_axis = self._window_factor_fn(start, B)
        Lb = np.abs(B[:, ax]).max(1)
        for b in self.avg:
            Lb = np.where(ins_axis[b], Lb, np.maximum(Lb, np.abs(B[:, b])))
        nodes = _node_counts(Lb / k.width)
        e0 = start[:, ax]
        e1 = e0 + B[:, ax]
        emin, emax = np.minimum(e0, e1), np.maximum(e0, e1)
        full_lo, full_hi = emax - c, emin + c                # (K, D) the 'full' supports

        def sources(p, s0, ln, fixed):
            """nodes of segments p on t in [s0, s0 + ln] (their count from the sub-interval's
            length); fixed {kk: u values}: the single lines / planes they act on."""
            ps, ts, ws = [], [], []
            idx = []
            nn = _node_counts(ln * Lb[p] / k.width)
            for n, (gx, gw) in ((2, _G2), (3, (_G3_X, _G3_W)), (4, (_G4_X, _G4_W))):
                sel = np.flatnonzero(nn == n)
                for xq, wq_ in zip(gx, gw):
                    ps.append(p[sel]); ts.append(s0[sel] + ln[sel] * xq)
                    ws.append(wq_ * ln[sel]); idx.append(sel)
            pp, tt, idx = np.concatenate(ps), np.concatenate(ts), np.concatenate(idx)
            ww = np.concatenate(ws) * factor(pp, tt)
            keep = ww != 0
            pp, tt, ww, idx = pp[keep], tt[keep], ww[keep], idx[keep]
            xk = np.ascontiguousarray((start[pp] + tt[:, None] * B[pp])[:, ax])
            lo, hi = full_lo[pp].copy(), full_hi[pp].copy()
            for kk, uval in fixed.items():
                lo[:, kk] = hi[:, kk] = uval[idx]
            loop = min(fixed) if fixed else None
            return grid_sum(k, coords, xk, lo, hi, W, group[pp], G, workers=self.workers,
                            widx=pp, wscale=ww, loop_axis=loop, lines_per_product=None)

        ones = np.ones(K)
        res = sources(np.arange(K), np.zeros(K), ones, {})
        # per axis: (segment, grid index) pairs cut by a reach boundary, with the t-interval inside
        single = {}
        for kk in range(D):
            u = coords[kk]
            j, p = _cut_pairs(u, emin[:, kk], emax[:, kk], c)
            Bk = B[p, ax[kk]]
            d = u[j] - e0[p, kk]
            t1, t2 = (d - c) / Bk, (d + c) / Bk
            s0 = np.clip(np.minimum(t1, t2), 0.0, 1.0)
            s1 = np.clip(np.maximum(t1, t2), 0.0, 1.0)
            good = s1 > s0
            single[kk] = (p[good], {kk: j[good]}, s0[good], s1[good])
        # every non-empty set S of axes: join the pair lists on the segment, intersect intervals
        level = {(kk,): single[kk] for kk in range(D)}
        while level:
            nxt = {}
            for S, (p, js, s0, s1) in level.items():
                if p.size:
                    res += sources(p, s0, s1 - s0, {kk: coords[kk][j] for kk, j in js.items()})
                for mm in range(max(S) + 1, D):
                    pm, jm, sm0, sm1 = single[mm]
                    order_ = np.argsort(p, kind="stable")
                    cnt = np.bincount(p, minlength=K)
                    fst = np.concatenate([[0], np.cumsum(cnt)])
                    own, off = _expand(cnt[pm])             # (tuple of S, pair of mm) on one segment
                    it = order_[fst[pm[own]] + off]
                    a0 = np.maximum(s0[it], sm0[own])
                    a1 = np.minimum(s1[it], sm1[own])
                    g_ = a1 > a0
                    it, own = it[g_], own[g_]
                    js2 = {kk: j[it] for kk, j in js.items()}
                    js2[mm] = jm[mm][own]
                    nxt[S + (mm,)] = (pm[own], js2, a0[g_], a1[g_])
            level = nxt
        return res

    def _window_factor_fn(self, start, B):
        """(factor(seg, t), inside, ins_axis): the window factor A of the averaged coordinates at
        start[seg] + t B[seg] (constant along an axis whose window holds the segment's whole
        reach; factor.const: that constant if it holds for every segment, else None), and which
        segments are so inside (all averaged axes / per axis)."""
        k = self.kernel
        c = k.reach
        K = start.shape[0]
        inside = np.ones(K, bool)
        ins_axis = {}
        for b in self.avg:
            lo, hi = self.windows[b]
            smin = np.minimum(start[:, b], start[:, b] + B[:, b])
            smax = np.maximum(start[:, b], start[:, b] + B[:, b])
            ins_axis[b] = (smin - c >= lo) & (smax + c <= hi)
            inside &= ins_axis[b]
        cst = self._wconst()
        for b, lo, hi in self._wins():
            cst /= (hi - lo)
        # (inside / ins_axis keep the whole-period axes: they set the node counts, as with images)

        vary = [b for b in self.avg if b not in self._full and not np.all(ins_axis[b])]

        def factor(seg, t):
            A = np.full(seg.size, cst)
            for b in vary:                   # the axes along which some segment leaves its window
                o = np.flatnonzero(~ins_axis[b][seg])
                if o.size:
                    lo, hi = self.windows[b]
                    A[o] *= k.window(lo, hi, start[seg[o], b] + t[o] * B[seg[o], b])
            return A
        factor.const = None if vary else cst     # every segment inside its windows: a constant
        return factor, inside, ins_axis

    # ---------------------------------------------------------------------------------
    def compute(self, particles, contacts, points, cell=None, cell_origin=None):
        """Coarse-grain one frame at points (M, len(axes)) [m].  particles: dict with pos, vel,
        mass, radius, species (and id if contacts refer to ids; angvel if a field needs it, else
        0); contacts: dict with id1, id2, force, branch1, branch2 (schema layout) or None; cell:
        periodic lengths (3,) along the coordinate axes of the arrays (0 = not periodic):
        periodic images within the kernel's reach are added (the periodic box starts at
        cell_origin, default 0).  Returns self."""
        with single_threaded_blas():
            return self._compute(particles, contacts, points, cell, cell_origin)

    def _compute(self, particles, contacts, points, cell=None, cell_origin=None):
        """compute's steps: the frame's inputs, then the sums of each source of FIELDS (the
        contacts on a thread of their own for profiles), assembled into the constituents' and
        the mixture's fields."""
        fr = self._frame(particles, contacts, points, cell, cell_origin)
        fut = None
        if len(self.axes) == 1 and self.workers > 1 and fr.C:
            pool = ThreadPoolExecutor(1)
            fut = pool.submit(self._contact_sums, fr)
            pool.shutdown(wait=False)        # the thread ends with its task, whatever happens here
        part = self._particle_sums(fr)
        cont = fut.result() if fut is not None else self._contact_sums(fr)
        self._assemble(fr.G, part, cont, self._wall_sums(fr))
        return self

    def _frame(self, particles, contacts, points, cell, cell_origin):
        """One frame's inputs, checked, folded into the periodic cell (with the particles'
        periodic images), the contacts' constituents and points, the arrays particle weights
        see, and the pair engine's cell list over the points on demand (fr.cells())."""
        k = self.kernel
        pos, vel, angvel, mass, radius, species, ids = _particles(particles)
        N = pos.shape[0]
        i1, i2, force, b1, b2 = _contacts(contacts, ids, N)
        pts = _as("points", points, (None, len(self.axes)))
        self.points = pts
        cell = np.zeros(3) if cell is None else _as("cell", cell, (3,))
        if np.any(cell < 0):
            raise ValueError("cell: periodic lengths must be >= 0 (0 = not periodic), got %s" % (cell,))
        G = int(species.max()) + 1 if N else 1
        self.n_species = G
        corg = np.zeros(3) if cell_origin is None else _as("cell_origin", cell_origin, (3,))
        pos = _wrap(pos, cell, corg)
        reach = k.reach * 1.000001
        # an averaged periodic coordinate over one whole period (a strip's width): the window
        # fractions of a source's images there sum to 1 at every position, so the images along
        # it are left out and its factor is 1 / L (exact; the pair engine, the reference, keeps
        # the images)
        self._full = {}
        if self.engine == "auto":
            for a in self.avg:
                lo, hi = self.windows[a]
                if cell[a] > 0 and abs((hi - lo) - cell[a]) <= 1e-12 * cell[a]:
                    self._full[a] = hi - lo
        cell_img = cell.copy()
        for a in self._full:
            cell_img[a] = 0.0
        C = i1.size
        cont = i2 >= 0
        _cells = []

        def cells():                                      # the pair engine's cell list, on demand
            if not _cells:
                _cells.append(CellList(pts, self._cell_size(pts)))
            return _cells[0]

        # contact halves (walls included): owner and unit normal, centre -> contact point
        owner = np.concatenate([i1, i2[cont]])
        branch = np.concatenate([b1, b2[cont]])
        blen = np.linalg.norm(branch, axis=1)[:, None]
        normal = np.divide(branch, blen, out=np.zeros_like(branch), where=blen > 0)
        vol = 4.0 / 3.0 * math.pi * radius ** 3
        pidx, pshift = _images(pos, pos, cell_img, reach, corg)
        return SimpleNamespace(
            N=N, G=G, C=C, pos=pos, vel=vel, mass=mass, species=species, pts=pts, cell=cell,
            cell_img=cell_img, corg=corg, reach=reach, cells=cells, rect=rectilinear(pts) if self.engine == "auto" else None,
            i1=i1, force=force, b1=b1, b2=b2, cont=cont,
            sp1=species[i1] if C else np.zeros(0, np.int64),
            sp2=np.where(cont, species[np.maximum(i2, 0)], -1) if C else np.zeros(0, np.int64),
            cp=pos[i1] + b1 if C else np.zeros((0, 3)),
            pidx=pidx, xp=pos[pidx] + pshift, gp=species[pidx],
            particles=ParticleArrays(mass, vol, radius, vel, angvel, owner, normal))

    def _fluctuations(self, fr):
        """The velocities fluctuation fields see: v' = v - u(r_i) about the CG velocity at each
        particle's own position (the view's kernel or the 3D one; "mix" the mixture's, "par" the
        particle's constituent's), or v itself for "point" (the mean flow is taken off at the
        point, _about_the_point)."""
        k, N, G, vel = self.kernel, fr.N, fr.G, fr.vel
        if not N or self.kinetic_reference == "point":
            return {"mix": vel, "par": vel}
        mv = np.column_stack([fr.mass, fr.mass[:, None] * vel])[fr.pidx]
        if self.kinetic_reference == "view" and len(self.axes) < 3:
            at = self._view_at_particles(fr.pos, fr.xp, mv, fr.gp, G)
        elif self.engine == "pairs":
            self_cells = CellList(fr.pos, k.reach / 2)
            full = CoarseGrainer(k.width, k.cutoff, gradients=False, workers=self.workers,
                                 chunk_pairs=self.chunk_pairs)
            at = full._point_sources(self_cells, fr.xp, mv, fr.gp, G, label="velocity at particles")
        else:
            xp, gp = fr.xp, fr.gp
            if self._full:                 # the 3D kernel needs every image (_frame left some out)
                pidx, pshift = _images(fr.pos, fr.pos, fr.cell, fr.reach, fr.corg)
                xp, gp = fr.pos[pidx] + pshift, fr.species[pidx]
                mv = np.column_stack([fr.mass, fr.mass[:, None] * vel])[pidx]
            at = block_sum(k, fr.pos, xp, mv, gp, G, workers=self.workers, self_sources=N)
        with np.errstate(invalid="ignore", divide="ignore"):
            u_part = at[:, :, 1:] / at[:, :, :1]            # (N, G, 3) constituent
            mix = at.sum(1)
            u_mix = mix[:, 1:] / mix[:, :1]
        u_own = u_part[np.arange(N), fr.species]
        return {"mix": vel - np.nan_to_num(u_mix), "par": vel - np.nan_to_num(u_own)}

    def _particle_sums(self, fr):
        """Particle fields: the weights of FIELDS' particle entries (_Columns) summed as point
        sources at the points, per constituent (M, G, shape), keyed (name, ref) (ref "mix" /
        "par" for fluctuation fields, else None); their gradients; div of m v' v' per reference
        for stress_divergence."""
        M, G, D = fr.pts.shape[0], fr.G, len(self.axes)
        lay = _Columns("particle", self.want_div)
        W = lay.weights(fr.particles, self._fluctuations(fr))[fr.pidx]
        grad_cols = lay.grad_cols if (self.gradients or self.want_div) else None
        if fr.rect is not None:
            res = self._grid_point_sources(fr.rect, fr.xp, W, fr.gp, G, grad_cols=grad_cols)
        else:
            res = self._point_sources(fr.cells(), fr.xp, W, fr.gp, G, grad_cols=grad_cols)
        val = {key: lay.value(res, *key) for key in lay.blocks}
        grads, div_kin = {}, {}
        if grad_cols is not None:
            g = res[:, :, lay.n:].reshape(M, G, D, len(grad_cols))
            for name, sl in lay.grad.items():        # (M, G, shape..., D)
                gg = np.moveaxis(g[:, :, :, sl], 2, -1)
                grads[name] = gg[:, :, 0] if FIELD[name].rank == 0 else gg
            for ref, sl in lay.grad_div.items():     # (M, G, deriv j, i, jj) -> sum_j d/dx_j (m v'_i v'_j)
                div_kin[ref] = np.einsum("mgjij->mgi", g[:, :, :, sl].reshape(M, G, 3, 3, 3))
        if self.kinetic_reference == "point":
            self._about_the_point(val, grads, div_kin)
        return val, grads, div_kin

    @staticmethod
    def _about_the_point(val, grads, div_kin):
        """kinetic_reference="point" (thesis eq. 5.7): a fluctuation field was summed with v; take
        its mean flow's part at the point off (mean_flow(rho, p): rho u u for the kinetic
        stress), per constituent and for the mixture (whose flux is the constituents' sum); the
        divergence likewise, with div(p p / rho)."""
        rho, mom = val[("density", None)], val[("momentum", None)]

        def tot(a):
            return a.sum(1, keepdims=True)
        for f in FIELDS:
            if f.fluctuation:
                val[(f.name, "mix")] = tot(val[(f.name, "mix")]) - f.mean_flow(tot(rho), tot(mom))
                val[(f.name, "par")] = val[(f.name, "par")] - f.mean_flow(rho, mom)
        if div_kin:
            dp, dr = grads["momentum"], grads["density"]
            div_kin["mix"] = tot(div_kin["mix"]) - _div_outer_over(tot(mom), tot(rho), tot(dp), tot(dr))
            div_kin["par"] = div_kin["par"] - _div_outer_over(mom, rho, dp, dr)

    def _contact_sums(self, fr):
        """Contact fields: the weights of FIELDS' contact entries on the contact segments, as line
        integrals (Weinhart et al. 2012 eq. 26; Tunuguntla et al. 2016 eq. 12 for the split): a
        contact between two particles of one constituent with collinear branches is one segment
        centre to centre, otherwise each particle's half (its branch, the force on it) is a
        segment of its constituent.  Returns ({name: (M, G, shape)}, div of contact_stress
        (M, G, 3) or None)."""
        lay = _Columns("contact")
        pos, i1, b1, b2, force, cont, sp1, sp2 = fr.pos, fr.i1, fr.b1, fr.b2, fr.force, fr.cont, fr.sp1, fr.sp2
        cross = np.linalg.norm(np.cross(b1, b2), axis=1) if fr.C else np.zeros(0)
        collinear = cross <= 1e-9 * np.linalg.norm(b1, axis=1) * np.linalg.norm(b2, axis=1) + 1e-300
        merge = cont & (sp1 == sp2) & collinear
        half2 = cont & ~merge
        start = np.concatenate([pos[i1][merge], pos[i1][~merge], (fr.cp - b2)[half2]])
        B = np.concatenate([(b1 - b2)[merge], b1[~merge], b2[half2]])
        F = np.concatenate([force[merge], force[~merge], -force[half2]])
        g = np.concatenate([sp1[merge], sp1[~merge], sp2[half2]]).astype(np.int64)
        W = lay.weights(Segments(F, B))
        sidx, sshift = _images(start, start + B, fr.cell_img, fr.reach, fr.corg)
        args = (start[sidx] + sshift, B[sidx], W[sidx], g[sidx], fr.G)
        if fr.rect is not None and not self.want_div and self.line_rule != "exact":
            cs = self._grid_segments(fr.rect, fr.cells, *args)
        else:
            cs = self._segments(fr.cells(), *args, div=self.want_div,
                                t0=lay.blocks[("contact_stress", None)].start)
        val = {name: lay.value(cs, name) for name, _ in lay.blocks}
        return val, (cs[:, :, lay.n:lay.n + 3] if self.want_div else None)

    def _wall_sums(self, fr):
        """Wall fields: the weights of FIELDS' wall entries as point sources at the contact points
        with the screen / walls (id2 = -1), e.g. t = sum F_w psi(r - c_w) (Weinhart et al. 2012
        eq. 30).  Returns {name: (M, G, shape)}."""
        lay = _Columns("wall")
        wall = ~fr.cont
        W = lay.weights(WallContacts(fr.force[wall]))
        widx, wshift = _images(fr.cp[wall], fr.cp[wall], fr.cell_img, fr.reach, fr.corg)
        args = (fr.cp[wall][widx] + wshift, W[widx], fr.sp1[wall][widx], fr.G)
        res = self._grid_point_sources(fr.rect, *args) if fr.rect is not None else \
            self._point_sources(fr.cells(), *args, label="walls")
        return {name: lay.value(res, name) for name, _ in lay.blocks}

    def _assemble(self, G, part, cont, wall):
        """The partial fields of each constituent g and the mixture's: the sum over g (for a
        fluctuation field, of its sums about the mixture's reference)."""
        val, grads, div_kin = part
        cval, cdiv = cont
        per = {name: v for (name, ref), v in val.items() if ref != "mix"}
        mix = {name: v for (name, ref), v in val.items() if ref == "mix"}
        per.update(cval)
        per.update(wall)
        if self.gradients:
            per.update({n + "_gradient": v for n, v in grads.items()})
        if self.want_div:
            per["stress_divergence"] = div_kin["par"] + cdiv
        self._partial = [CGFields(self.axes, **{n: v[:, gi] for n, v in per.items()}) for gi in range(G)]
        tot = {n: (mix[n] if n in mix else v).sum(1) for n, v in per.items() if n != "stress_divergence"}
        if self.want_div:
            tot["stress_divergence"] = div_kin["mix"].sum(1) + cdiv.sum(1)
        self._total = CGFields(self.axes, **tot)

    def _cell_size(self, pts):
        """Cells of about a quarter of the reach; on a lattice axis, a whole number of spacings
        (so that box queries select grid points without waste)."""
        c = self.kernel.reach
        size = np.full(pts.shape[1], c / 4)
        for j in range(pts.shape[1]):
            u = np.unique(pts[:, j])
            if 1 < u.size <= 100_000:
                h = np.diff(u)
                if np.ptp(h) <= 1e-6 * h.mean():
                    size[j] = max(1, round(c / 4 / h.mean())) * h.mean() * (1 - 1e-9)
        return size

    # -- results ----------------------------------------------------------------------
    @computed_property
    def fields(self) -> CGFields:
        """Fields of the whole mixture."""
        return self._total

    @computed_property
    def partial(self) -> list:
        """Partial fields of each constituent (species index -> CGFields); they sum to the
        mixture's except the kinetic stress (fluctuations about each constituent's velocity)."""
        return self._partial

    def select(self, species=None) -> CGFields:
        if species is None:
            return self.fields
        species = int(species)
        if not 0 <= species < len(self.partial):
            # a constituent absent from the frame: empty fields
            if species < 0:
                raise ValueError("species: must be a non-negative index, got %d" % species)
            return self.fields.zeros_like()
        return self.partial[species]


# the mixture's fields as properties of the CoarseGrainer (density, velocity, stress, ...)
for _f in FIELDS:
    setattr(CoarseGrainer, _f.name, property(lambda self, n=_f.name: getattr(self.fields, n), doc=_f.doc))


def coarse_grain(particles, contacts, points, width=_D.width, cutoff=_D.cutoff, species=None, cell=None,
                 cell_origin=None, **options) -> CGFields:
    """Fields of one frame at points (M, 3): all particles (species=None) or one constituent's
    partial fields (species=index).  See CoarseGrainer for options and conventions."""
    cg = CoarseGrainer(width, cutoff, **options).compute(particles, contacts, points, cell=cell, cell_origin=cell_origin)
    return cg.select(species)
