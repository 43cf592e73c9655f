"""The thesis's published values of every fit the study makes: one table.

Each entry is one fit name of the study's pool (postproc.study.pool_fits): its parameters' values
as the thesis prints them, the +- it prints (None if it gives none) and where it prints them.
The report's "thesis" column, summary.json's "thesis" numbers and rheology's Law.reference all
read this table; a number is typed once.

The velocity exponent: the thesis prints n = 0.4017 +- 0.03 with the fit itself (ch. 3, the text
of Figs 3.6-3.7, the abstract, ch. 6) and rounds it to 0.40 in the literature comparison (Table
3.2) and to 0.4 once in the conclusions; the table keeps the fit's number, 0.4017.
"""
from __future__ import annotations

from dataclasses import dataclass

@dataclass(frozen=True)
class Reference:
    """Published values of one fit: {parameter: value}, the printed +- (or None), where."""
    values: dict
    where: str
    pm: float | None = None
    symbol_style: str = "="          # "=" -> "n = 0.239"; "~" -> "k ~ 1.7" (an approximate value)

    def value(self, name):
        return self.values.get(name)

    def text(self):
        """Report text, e.g. "n = 0.4017 +- 0.03 (Fig. 3.7)"."""
        parts = ", ".join("%s %s %s" % (k, self.symbol_style, _num(v)) for k, v in self.values.items())
        if self.pm is not None:
            parts += " +- %s" % _num(self.pm)
        return "%s (%s)" % (parts, self.where) if self.where else parts


def _num(v):
    """The number as the thesis prints it (0.60 keeps its trailing zero: two decimals given)."""
    return v if isinstance(v, str) else format(v, "g")


_V = Reference({"n": 0.4017}, "Fig. 3.7", pm=0.03)
_Q = Reference({"n": 0.239}, "Fig. 3.6", pm=0.03)

THESIS = {
    "phi_exponential": Reference({"phi_max": 0.58, "b": 1.84, "c": "0.60"}, "eq. 4.10, ch. 6"),
    "mu_jop": Reference({"mu_s": 0.382, "mu_2": 0.644, "I0": 0.279}, "eq. 4.13, Table 4.1"),
    "scaling_velocity": _V,
    "scaling_flow_rate": _Q,
    "scaling_velocity_h_part": _V,
    "scaling_flow_rate_h_part": _Q,
    "shear_rate_scale": Reference({"k": 1.7}, "Table 3.2", symbol_style="~"),
}


def text(fit_name) -> str:
    """The thesis column of a fit ("" if the thesis has no value for it)."""
    r = THESIS.get(fit_name)
    return r.text() if r else ""


def value(fit_name, param):
    """The thesis's number for one parameter of one fit (float), or None."""
    r = THESIS.get(fit_name)
    v = None if r is None else r.value(param)
    return None if v is None else float(v)


def law_reference(fit_name) -> str:
    """The published values in the law tables' words ("mu_s = 0.382, ..."; no source, which
    the law carries itself)."""
    r = THESIS.get(fit_name)
    if r is None:
        return ""
    return ", ".join("%s = %s" % (k, _num(v)) for k, v in r.values.items())

