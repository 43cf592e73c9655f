"""The command table (screenflow.cli.COMMANDS): `screenflow --help` lists every command, each
module adds the command its row names (with the row's help line, which `--help` shows without
importing the module), a command whose module fails to import still shows and says which
import failed, and the renamed flags keep their old spellings."""
import sys

import pytest

from screenflow import cli


def _subcommands(parser):
    import argparse
    [act] = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return act.choices


def _listing(parser):
    """{command: the line `screenflow --help` shows for it}."""
    [act] = [a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction"]
    return {c.dest: c.help for c in act._choices_actions}


def test_help_lists_every_command_of_the_table(screenflow):
    r = screenflow("--help", timeout=120)
    assert r.returncode == 0, r.stderr
    names = [row[0] for row in cli.COMMANDS]
    assert len(set(names)) == len(names)
    listed = r.stdout.split("{", 1)[1].split("}", 1)[0].split(",")
    assert listed == names
    assert {"run", "validate", "post", "study", "bedprofile", "snapshot", "xdmf", "batch"} <= set(names)


def test_help_without_imports_shows_what_the_modules_say():
    # `screenflow --help` imports no command module: its lines are the table's; with every
    # module imported (argv None) the lines are the modules' own: the same, and none is broken
    light, full = _listing(cli.build_parser(["--help"])), _listing(cli.build_parser())
    assert light == full == {name: text for name, _, _, text in cli.COMMANDS}
    assert "UNAVAILABLE" not in cli.build_parser().format_help()   # in the venv every module imports


def test_each_row_adds_exactly_its_command():
    import argparse
    for name, module, adder, text in cli.COMMANDS:
        if adder is None:
            assert module == "screenflow.cli"
            continue
        p = argparse.ArgumentParser()
        sub = p.add_subparsers()
        getattr(__import__(module, fromlist=[adder]), adder)(sub)
        assert list(sub.choices) == [name], (module, adder, list(sub.choices))
        assert _listing(p) == {name: text}, (module, "its parser's help is not the table's line")


def test_a_broken_import_surfaces_as_a_one_line_error(monkeypatch, capsys):
    rows = list(cli.COMMANDS) + [("ghost", "postproc.no_such_module", "add_parser", "a ghost")]
    monkeypatch.setattr(cli, "COMMANDS", tuple(rows))
    p = cli.build_parser()
    assert "ghost" in _subcommands(p) and "post" in _subcommands(p)   # the others are still there
    assert "UNAVAILABLE" in p.format_help() and "postproc.no_such_module" in p.format_help()
    code = cli.main(["ghost", "anything", "--flag"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1
    assert "screenflow ghost" in err and "importing postproc.no_such_module failed" in err
    assert "ModuleNotFoundError" in err


def test_a_module_that_raises_on_import_surfaces_too(monkeypatch, capsys, tmp_path):
    (tmp_path / "broken_cmd_mod.py").write_text("import numpy\nraise RuntimeError('half-installed')\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(cli, "COMMANDS", cli.COMMANDS + (("broken", "broken_cmd_mod", "add_parser", "broken"),))
    assert cli.main(["broken"]) == 2
    err = capsys.readouterr().err
    assert "importing broken_cmd_mod failed: RuntimeError: half-installed" in err
    sys.modules.pop("broken_cmd_mod", None)


@pytest.mark.parametrize("old, new, dest, value", [
    (["--dz", "1e-3"], ["--spacing", "1e-3"], "dz", 1e-3),
    (["--x-window", "0.005", "0.095"], ["--x-range", "0.005", "0.095"], "x_window", [0.005, 0.095]),
])
def test_renamed_study_flags_keep_the_old_spelling(capsys, old, new, dest, value):
    p = cli.build_parser()
    a = p.parse_args(["study", "r.h5", "--out", "o"] + new)
    assert getattr(a, dest) == value and "deprecated" not in capsys.readouterr().err
    a = p.parse_args(["study", "r.h5", "--out", "o"] + old)
    assert getattr(a, dest) == value
    assert "%s is deprecated, use %s" % (old[0], new[0]) in capsys.readouterr().err
    # one spelling per quantity: post profile's spacing is --spacing as well
    assert p.parse_args(["post", "profile", "r.h5", "--out", "o", "--spacing", "2e-4"]).spacing == 2e-4


def test_bedprofile_through_screenflow(tmp_path, screenflow):
    from postproc import testing
    path = testing.make_run(tmp_path / "full.h5", "full")
    r = screenflow("bedprofile", path, "--t0", "1.5", "--x-windows", "2", "--json", tmp_path / "b.json")
    assert r.returncode == 0, r.stderr
    import json
    b = json.load(open(tmp_path / "b.json"))
    # 10 layers over the first half, 6 over the second: h = n a phi / 0.55
    import math
    assert b["h_m"] == pytest.approx([10 * testing.A * math.pi / 6 / 0.55, 6 * testing.A * math.pi / 6 / 0.55],
                                     rel=1e-6)
    r = screenflow("bedprofile", tmp_path / "none.h5")
    assert r.returncode == 2 and r.stderr.count("\n") == 1
