"""CG settings and their defaults, in one place (`CGConfig`).  CoarseGrainer's keyword defaults,
the views and the CLI's `--width/--cutoff/--line-rule/--kinetic-reference/--engine` options
(postproc/cli.py) are all built from this table; the study's probe holds a CGConfig
(postproc/study.py, `CGConfig.for_rheology()`).

Adding a setting: one field here, with `metadata=_opt(help, choices)` if the CLI should offer
it; CoarseGrainer receives it as a keyword (views pass every field through)."""
from __future__ import annotations

from dataclasses import dataclass, field, fields, replace

LINE_RULES = ("auto", "exact", "split", "gauss2", "gauss3", "gauss4", "gauss6", "gauss8")
ENGINES = ("auto", "pairs")
KINETIC_REFERENCES = ("view", "local3d", "point")
# The cut-off for rheology (shear rate, inertial number): the analytic gradient of the cut
# kernel misses its jump at c: shear-rate bias 4 % at 3w, 0.2 % at 4w (docs/coarse-graining.md,
# "Truncation and gradients").  Fields without gradients keep the cheaper 3w default.
RHEOLOGY_CUTOFF = 4.0


def _opt(help, choices=None, flag=None):
    """metadata of a setting the CLI offers (postproc.cli.add_cg_options)."""
    return {"cli": True, "help": help, "choices": choices, "flag": flag}


@dataclass(frozen=True)
class CGConfig:
    """Kernel and execution settings of a coarse-graining (see CoarseGrainer for what each does).
    width: kernel standard deviation w [m] (5 mm = the large diameter, as the thesis); cutoff:
    in units of w; engine / line_rule / kinetic_reference: docs/coarse-graining.md."""
    width: float = field(default=5e-3, metadata=_opt("CG kernel width w (standard deviation) [m]"))
    cutoff: float = field(default=3.0, metadata=_opt("kernel cut-off in units of w"))
    gradients: bool = True
    stress_divergence: bool = False
    workers: int | None = None
    chunk_pairs: int = 262_144
    progress: bool = False
    engine: str = field(default="auto", metadata=_opt(
        "auto = separable fast paths, pairs = the reference pair engine", ENGINES))
    line_rule: str = field(default="auto", metadata=_opt(
        "contact line integral: auto = split (exact) for profiles, gauss2 for planes/grids", LINE_RULES))
    kinetic_reference: str = field(default="view", metadata=_opt(
        "velocity the kinetic fluctuations are taken about: view = the view's own field at each "
        "particle, local3d = the 3D kernel's at each particle, point = the CG velocity at the "
        "evaluation point (thesis eq. 5.7, MercuryCG)", KINETIC_REFERENCES))

    def __post_init__(self):
        for f in fields(self):
            ch = f.metadata.get("choices")
            if ch and getattr(self, f.name) not in ch:
                raise ValueError("%s: one of %s, got %r" % (f.name, ", ".join(ch), getattr(self, f.name)))

    @classmethod
    def for_rheology(cls, **kw):
        """The study's settings: cut-off RHEOLOGY_CUTOFF (shear rates), otherwise the defaults."""
        return cls(**{"cutoff": RHEOLOGY_CUTOFF, **kw})

    def replace(self, **kw):
        bad = [k for k in kw if k not in self.__dataclass_fields__]
        if bad:
            raise ValueError("%s: not a CGConfig setting (%s)" % (bad[0], ", ".join(self.__dataclass_fields__)))
        return replace(self, **kw)

    def kwargs(self):
        """Every setting as CoarseGrainer keywords."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @classmethod
    def cli_settings(cls):
        """(name, default, metadata) of the settings the CLI offers."""
        return [(f.name, f.default, f.metadata) for f in fields(cls) if f.metadata.get("cli")]


DEFAULTS = CGConfig()
