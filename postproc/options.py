"""Settings dataclasses whose fields carry their whole CLI story: the `postproc.cg.config` pattern
(default, help, choices in one table) plus bounds and one validator, xarray-style.  Used by the
study's `ProbeConfig` and `PositionsConfig` (postproc/study_config.py).  Standard library only:
the CLI builds its parser from these tables without numpy (start-up).

    x_length_m: float = field(default=0.04, metadata=opt("window length along x [m]", positive=True))

- `check_fields(obj)` is the dataclass's `__post_init__`: every field against its metadata; a
  bad value is a one-line ValueError naming the field and the value.
- `replace(obj, **kw)`: `dataclasses.replace` that names an unknown setting (and lists the known).
- `add_options(parser, cls)`: one flag per field marked for the CLI (`cli=True`, the default):
  `--` + the field name without its unit suffix (`x_length_m` -> `--x-length`) unless `flag`
  says otherwise; `aliases` are older spellings that still work, with a note.  A flag defaults
  to None: "the dataclass's value" (tests/test_run_checks.py's convention), shown in the help.
- `check_args(a)` (postproc.cli._guard): each flag given converted (`convert`) and checked by the
  same rules, the message naming the flag as the user typed it.
- `given(cls, a)`: {field: value} of the flags the user gave, for `cls(**given(cls, a))`.

Adding a setting to the CLI is one field with `metadata=opt(...)`: nothing else to edit
(tests/test_study_options.py)."""
from __future__ import annotations

import math
import numbers
from dataclasses import fields
from dataclasses import replace as _replace

UNIT_SUFFIXES = ("_m", "_s")


def opt(help, *, cli=True, flag=None, aliases=(), choices=None, positive=False, finite=False,
        at_least=None, between=None, boolean=False, check=None, convert=None, show_default=True,
        **argparse_kw):
    """Field metadata of a setting.  help: the flag's help (units in brackets); cli: offered as
    a flag; flag/aliases: its spelling(s), the first the one shown; choices; bounds: positive
    (finite > 0), finite, at_least (ints: integer >= it), between (lo, hi) inclusive, boolean;
    check(value) -> None or what is wrong ("two numbers X0 < X1"); convert(raw flag value) ->
    the field's value; argparse_kw: type, nargs, metavar (type defaults to the default's)."""
    return {"cli": cli, "help": help, "flag": flag, "aliases": tuple(aliases), "choices": choices,
            "positive": positive, "finite": finite, "at_least": at_least, "between": between,
            "boolean": boolean, "check": check, "convert": convert, "show_default": show_default,
            "argparse": argparse_kw}


def _real(v):
    return isinstance(v, numbers.Real) and not isinstance(v, bool)


def check_value(meta, value, label):
    """The value if it keeps the rules of `meta`, else ValueError("<label> must be ..., got v")."""
    def bad(what):
        raise ValueError("%s must be %s, got %r" % (label, what, value))
    if meta.get("choices") and value not in meta["choices"]:
        bad("one of %s" % ", ".join(map(str, meta["choices"])))
    if meta.get("boolean") and not isinstance(value, bool) and type(value).__name__ != "bool_":
        bad("True or False")
    if meta.get("positive") and not (_real(value) and math.isfinite(value) and value > 0):
        bad("a positive number")
    if meta.get("finite") and not (_real(value) and math.isfinite(value)):
        bad("a finite number")
    lo = meta.get("at_least")
    if lo is not None:
        if isinstance(lo, int) and not (isinstance(value, numbers.Integral) and not isinstance(value, bool)
                                        and value >= lo):
            bad("an integer >= %d" % lo)
        if not (_real(value) and math.isfinite(value) and value >= lo):
            bad("a number >= %g" % lo)
    if meta.get("between") is not None:
        a, b = meta["between"]
        if not (_real(value) and a <= value <= b):
            bad("in [%g, %g]" % (a, b))
    if meta.get("check") is not None:
        what = meta["check"](value)
        if what:
            bad(what)
    return value


def check_fields(obj):
    """Every field of a settings dataclass against its metadata (its __post_init__); None passes
    where None is the field's default ("not set")."""
    for f in fields(obj):
        v = getattr(obj, f.name)
        if v is None and f.default is None:
            continue
        check_value(f.metadata, v, f.name)
    return obj


def replace(obj, **kw):
    """dataclasses.replace, an unknown setting named in one line with the known ones."""
    known = [f.name for f in fields(obj)]
    bad = [k for k in kw if k not in known]
    if bad:
        raise ValueError("%s: not a %s setting (%s)" % (bad[0], type(obj).__name__, ", ".join(known)))
    return _replace(obj, **kw)


def dest(f):
    """The argparse destination of a field: its name without the unit suffix."""
    for s in UNIT_SUFFIXES:
        if f.name.endswith(s):
            return f.name[:-len(s)]
    return f.name


def flag(f):
    return f.metadata.get("flag") or "--" + dest(f).replace("_", "-")


def cli_fields(cls):
    return [f for f in fields(cls) if f.metadata.get("cli")]


def _store_action(deprecated):
    """A store action that records the spelling the user typed (errors name it) and notes a
    deprecated one on stderr."""
    import argparse
    import sys

    class Store(argparse._StoreAction):
        def __call__(self, parser, namespace, values, option_string=None):
            if option_string in deprecated:
                print("screenflow: note: %s is deprecated, use %s" % (option_string, self.option_strings[0]),
                      file=sys.stderr)
            typed = dict(getattr(namespace, "option_spelling", None) or {})
            typed[self.dest] = option_string
            namespace.option_spelling = typed
            super().__call__(parser, namespace, values, option_string)
    return Store


def add_check(parser, dest_name, label, meta):
    """Register a flag for check_args: (destination, the flag's name, metadata with its rules)."""
    checks = list(parser.get_default("option_checks") or ())
    parser.set_defaults(option_checks=checks + [(dest_name, label, meta)])


def add_options(parser, cls, group=None, base=None):
    """One flag per CLI field of `cls` (on `group`, an argument group of `parser`, if given);
    `base`: the instance whose values the help shows as defaults (default cls())."""
    base = cls() if base is None else base
    target = parser if group is None else group
    for f in cli_fields(cls):
        m = f.metadata
        default = getattr(base, f.name)
        kw = dict(m.get("argparse") or {})
        if m.get("choices"):
            kw["choices"] = m["choices"]
        elif "type" not in kw and type(default) in (int, float, str):
            kw["type"] = type(default)
        text = m["help"]
        if m.get("show_default", True) and default is not None:
            text += " (default %s)" % (" ".join(map(str, default)) if isinstance(default, tuple) else default)
        if m.get("aliases"):
            text += "; %s: deprecated spelling" % ", ".join(m["aliases"])
        name = flag(f)
        if not m.get("choices"):
            kw.setdefault("metavar", name.lstrip("-").replace("-", "_").upper())
        target.add_argument(name, *m.get("aliases", ()), dest=dest(f), default=None, help=text,
                            action=_store_action(set(m.get("aliases", ()))), **kw)
        add_check(parser, dest(f), name, m)


def check_args(a):
    """Convert and check every registered flag the user gave, in place (ValueError naming the
    flag as typed)."""
    typed = getattr(a, "option_spelling", None) or {}
    for name, label, meta in getattr(a, "option_checks", None) or ():
        v = getattr(a, name, None)
        if v is None:
            continue
        label = typed.get(name, label)
        if meta.get("convert") is not None:
            v = meta["convert"](v)
        setattr(a, name, check_value(meta, v, label))


def given(cls, a):
    """{field: value} of the CLI fields of `cls` whose flags were given (checked: check_args)."""
    return {f.name: getattr(a, dest(f)) for f in cli_fields(cls) if getattr(a, dest(f), None) is not None}


def flag_given(cls, a, name):
    """The spelling the user typed for field `name` of `cls` (or its flag)."""
    f = next(f for f in fields(cls) if f.name == name)
    return (getattr(a, "option_spelling", None) or {}).get(dest(f), flag(f))

