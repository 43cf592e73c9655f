"""One vocabulary for a depth profile: the CG fields' names (postproc.cg FIELDS).

A profile handed to the rheology (rheology.rheology_from_profile), the stress partition
(partition.PartitionFit.compute_profile) or the scaling laws (scaling.scaling_from_profile) is
read by these names: z, volume_fraction, density, velocity, stress, diameter (the local mean
diameter).  A computed DepthProfile view goes in as it is (as_profile makes the dict: the
velocity 0 where there is no mass, the local volume-weighted mean diameter from the partial
fields of the species); a dict may also use the short names phi, rho, u, d.  A field that is
missing is a one-line ValueError naming it, never a NaN array.
"""
from __future__ import annotations

import numpy as np

# short names accepted in dicts (the thesis's symbols) -> the CG field names
ALIASES = {"phi": "volume_fraction", "rho": "density", "u": "velocity", "d": "diameter"}
_SHORT = {v: k for k, v in ALIASES.items()}


def is_view(obj):
    """A CG view (postproc.cg DepthProfile and friends): has fields, partial and z."""
    return all(hasattr(type(obj), a) for a in ("fields", "partial")) and hasattr(obj, "z")


def field(profile, name, required=True):
    """The field `name` (a CG field name, or its short alias) of a dict, a CG view or any
    object with attributes.  Missing: ValueError naming it (None if not required)."""
    name = ALIASES.get(name, name)
    if is_view(profile):
        profile = as_profile(profile)
    for key in (name, _SHORT.get(name)):
        if key is None:
            continue
        v = profile.get(key) if isinstance(profile, dict) else getattr(profile, key, None)
        if v is not None:
            return v
    if not required:
        return None
    have = sorted(profile) if isinstance(profile, dict) else type(profile).__name__
    raise ValueError("profile has no %r field%s (it has: %s)" % (
        name, " (nor %r)" % _SHORT[name] if name in _SHORT else "", have))


def species_diameters(view, diameters=None):
    """Diameter per species [m] of a view's partial fields: `diameters` if given (e.g. 2 *
    run.species["radius"]), else what the view saw in the frames it coarse-grained."""
    if diameters is not None:
        return np.asarray(diameters, float).ravel()
    d = getattr(view, "species_diameters", None)
    if d is None:
        raise ValueError("the view does not know its species' diameters (its frames were coarse-"
                         "grained elsewhere): pass diameters=2 * run.species['radius']")
    return np.asarray(d, float)


def as_profile(view, diameters=None):
    """The profile dict of a computed DepthProfile view (or its time average): z,
    volume_fraction, density, velocity (0 where there is no mass: above the bed), stress,
    shear_rate, temperature, volume_fraction_species (M, G) and diameter, the local volume-
    weighted mean diameter sum_s phi_s d_s / sum_s phi_s (NaN where there is no solid)."""
    from .rheology import volume_weighted_mean_diameter
    f = view.fields
    phi = np.asarray(f.volume_fraction, float)
    parts = view.partial or []
    if parts:
        phis = np.column_stack([np.asarray(p.volume_fraction, float) for p in parts])
        ds = species_diameters(view, diameters)
        if ds.size < phis.shape[1]:
            raise ValueError("diameters: %d given for %d species" % (ds.size, phis.shape[1]))
        ds = ds[:phis.shape[1]]
        present = phis.sum(axis=0) > 0          # a species absent from the window has no diameter
        d = volume_weighted_mean_diameter(np.clip(phis[:, present], 0.0, None), ds[present]) \
            if present.any() else np.full(phi.shape, np.nan)
    else:
        ds = species_diameters(view, diameters)
        phis = phi[:, None]
        d = np.where(phi > 0, float(ds[0]), np.nan)
    u = np.asarray(f.velocity, float)
    return {"z": np.asarray(view.z, float), "volume_fraction": phi, "density": np.asarray(f.density, float),
            "velocity": np.where(np.isfinite(u), u, 0.0), "stress": np.asarray(f.stress, float),
            "shear_rate": np.asarray(f.shear_rate, float), "temperature": np.asarray(f.temperature, float),
            "volume_fraction_species": phis, "diameter": d}


def bed_mean_diameter(profile):
    """The volume-weighted mean diameter of the whole profile, int phi d dz / int phi dz [m]."""
    phi = np.asarray(field(profile, "volume_fraction"), float)
    d = np.asarray(field(profile, "diameter"), float)
    ok = np.isfinite(d) & (phi > 0)
    if not ok.any():
        raise ValueError("profile: no solid (volume_fraction = 0 everywhere): no mean diameter")
    return float(np.sum(phi[ok] * d[ok]) / np.sum(phi[ok]))
