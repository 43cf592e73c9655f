"""The study's settings (postproc/study_config.py) follow the CGConfig pattern: each field's
metadata holds its help, bounds and flag, the dataclass checks itself in one line naming the bad
field, and `screenflow study`'s flags are generated from the metadata (postproc.options): a new
field is a new flag with no other edit."""
from dataclasses import field, fields, make_dataclass

import pytest

from postproc import options, study_config
from postproc.options import opt
from postproc.study_config import PositionsConfig, ProbeConfig
from screenflow import cli


@pytest.fixture
def run_file(tmp_path):
    from postproc import testing
    return testing.make_run(tmp_path / "r.h5", n_frames=2)


def _study_parser():
    return cli.build_parser(["study"])._subparsers._group_actions[0].choices["study"]


def _fake(monkeypatch, module, name, seen, **attrs):
    """Replace module.name (the one Study) by a class that records its layout and probe
    settings and computes nothing."""
    class Fake:
        def __init__(self, layout=None, probe=None, cg=None):
            seen["config"], seen["layout"] = probe, layout
            self.failed, self.runs, self.profiles, self.notes = [], [], [], []

        def compute(self, runs, progress=True, mapper=None):
            return self

        def write_report(self, out):
            return out

        def select(self):
            return []
    monkeypatch.setattr(module, name, Fake)


def test_every_cli_field_is_a_flag_and_every_probe_flag_a_field():
    p = _study_parser()
    flags = {s: a for a in p._actions for s in a.option_strings}
    for cls in (ProbeConfig, PositionsConfig):
        for f in options.cli_fields(cls):
            a = flags[options.flag(f)]
            assert a.dest == options.dest(f) and a.default is None, f.name   # None: the dataclass's value
            assert f.metadata["help"] in a.help, f.name
            for alias in f.metadata["aliases"]:
                assert flags[alias] is a
    generated = {s for cls in (ProbeConfig, PositionsConfig) for f in options.cli_fields(cls)
                 for s in (options.flag(f),) + f.metadata["aliases"]}
    cg = {s for a in p._actions if a.dest.startswith("cg_") for s in a.option_strings}
    hand = {"-h", "--help", "--out", "--compare-strip", "--frames-per-task", "--scheduler", "--cluster",
            "--dashboard", "--slurm-config", "--queue", "--account", "--cores", "--memory", "--walltime",
            "--slurm-jobs"}
    assert set(flags) - generated - cg == hand     # no hand-written probe or positions flag


def test_a_new_probe_field_is_a_flag_with_no_other_edit(monkeypatch, run_file, tmp_path, capsys):
    from postproc import study
    New = make_dataclass("ProbeConfig", [("top_gap_m", float, field(default=1e-3, metadata=opt(
        "a new setting [m]", positive=True)))], bases=(ProbeConfig,))
    monkeypatch.setattr(study_config, "ProbeConfig", New)
    seen = {}
    _fake(monkeypatch, study, "Study", seen)
    out = str(tmp_path / "rep")
    assert "--top-gap" in _study_parser().format_help()
    assert cli.main(["study", run_file, "--out", out]) == 0
    assert seen["config"].top_gap_m == 1e-3                        # left out: the default
    assert cli.main(["study", run_file, "--out", out, "--top-gap", "2e-3", "--stride", "3"]) == 0
    assert seen["config"].top_gap_m == 2e-3 and seen["config"].stride == 3
    capsys.readouterr()
    assert cli.main(["study", run_file, "--out", out, "--top-gap", "-1"]) == 2
    assert capsys.readouterr().err == "screenflow: error: --top-gap must be a positive number, got -1.0\n"


def test_a_new_positions_field_is_a_flag_with_no_other_edit(monkeypatch, run_file, tmp_path):
    from postproc import positions
    New = make_dataclass("PositionsConfig", [("n_rows", int, field(default=2, metadata=opt(
        "a new count", at_least=1)))], bases=(PositionsConfig,))
    monkeypatch.setattr(study_config, "PositionsConfig", New)
    monkeypatch.setattr(positions, "PositionsConfig", New)
    seen = {}
    from postproc import study
    _fake(monkeypatch, study, "Study", seen)
    assert cli.main(["study", run_file, "--out", str(tmp_path / "o"), "--positions", "0.01,0.02",
                     "--n-rows", "5", "--wall-x", "-1", "--spacing", "1e-3"]) == 0
    layout, probe = seen["layout"], seen["config"]
    c = layout.config
    assert layout.name == "positions"
    assert c.n_rows == 5 and c.positions_m == (0.01, 0.02) and c.wall_x_m != c.wall_x_m   # < 0: NaN, none
    assert layout.t_start(probe) == 1.5 and probe.dz_m == 1e-3      # the layout's steady window


def test_flags_left_out_keep_the_defaults_and_spacing_reaches_the_study(monkeypatch, run_file, tmp_path):
    from postproc import study
    seen = {}
    _fake(monkeypatch, study, "Study", seen)
    out = str(tmp_path / "rep")
    assert cli.main(["study", run_file, "--out", out]) == 0 and seen["config"] == ProbeConfig()
    assert cli.main(["study", run_file, "--out", out, "--x-range", "0.01", "0.03", "--spacing", "1e-3",
                     "--t0", "0.1", "--width", "3e-3"]) == 0
    c = seen["config"]
    assert c.x_window_m == (0.01, 0.03) and c.dz_m == 1e-3 and c.t_start_s == 0.1 and c.cg.width == 3e-3


@pytest.mark.parametrize("kw, words", [
    (dict(stride=0), "stride must be an integer >= 1, got 0"),
    (dict(stride=1.5), "stride must be an integer >= 1, got 1.5"),
    (dict(dz_m=-1e-3), "dz_m must be a positive number, got -0.001"),
    (dict(x_window_m=(0.1, 0.0)), "x_window_m must be two finite numbers X0 < X1 [m], got (0.1, 0.0)"),
    (dict(t_start_s=float("inf")), "t_start_s must be a finite number"),
    (dict(min_phi=2.0), "min_phi must be in [0, 1], got 2.0"),
    (dict(bed_method="deepest"), "bed_method must be one of threshold, integral, got 'deepest'"),
    (dict(cg=5e-3), "cg must be a CGConfig, got 0.005"),
])
def test_a_bad_probe_setting_is_one_line_naming_it(kw, words):
    with pytest.raises(ValueError) as e:
        ProbeConfig(**kw)
    assert str(e.value) == words or (words in str(e.value) and "\n" not in str(e.value))


@pytest.mark.parametrize("kw, words", [
    (dict(across="left"), "across must be one of central, full, got 'left'"),
    (dict(positions_m=()), "positions_m must be one or more finite x [m], got ()"),
    (dict(x_length_m=0.0), "x_length_m must be a positive number, got 0.0"),
    (dict(n_blocks=0), "n_blocks must be an integer >= 1, got 0"),
    (dict(t_steady_s=float("inf")), "t_steady_s must be a finite number, got inf"),
])
def test_a_bad_positions_setting_is_one_line_naming_it(kw, words):
    with pytest.raises(ValueError, match="^%s$" % __import__("re").escape(words)):
        PositionsConfig(**kw)


def test_an_unknown_setting_is_named_with_the_known_ones():
    with pytest.raises(ValueError, match=r"^strid: not a ProbeConfig setting \(t_start_s, t_end_s, stride,"):
        ProbeConfig().replace(strid=2)
    with pytest.raises(ValueError, match="^wall_xm: not a PositionsConfig setting"):
        PositionsConfig().replace(wall_xm=0.1)
    assert PositionsConfig().replace(n_blocks=4).n_blocks == 4
    with pytest.raises(ValueError, match="n_blocks must be"):
        PositionsConfig().replace(n_blocks=-4)


@pytest.mark.parametrize("argv, line", [
    (["--stride", "0"], "--stride must be an integer >= 1, got 0"),
    (["--spacing", "-1"], "--spacing must be a positive number, got -1.0"),
    (["--dz", "0"], "--dz must be a positive number, got 0.0"),                 # as typed
    (["--x-range", "0.05", "0.01"], "--x-range must be two finite numbers X0 < X1 [m], got (0.05, 0.01)"),
    (["--x-windows", "0"], "--x-windows must be an integer >= 1, got 0"),
    (["--positions", "0.02", "--blocks", "0"], "--blocks must be an integer >= 1, got 0"),
    (["--positions", "0.02", "--dt", "nan"], "--dt must be a positive number, got nan"),
    (["--positions", "0.02,x"], "--positions: 'x' is not a number (give x in m, comma-separated)"),
    (["--width=-2e-3"], "--width must be a positive number, got -0.002"),
])
def test_bad_study_flags_are_one_line_naming_the_flag(run_file, tmp_path, capsys, argv, line):
    assert cli.main(["study", run_file, "--out", str(tmp_path / "o")] + argv) == 2
    err = capsys.readouterr().err
    assert err.replace("screenflow: note: --dz is deprecated, use --spacing\n", "") == "screenflow: error: %s\n" % line
    assert not (tmp_path / "o").exists()


def test_post_flags_are_checked_by_their_registered_rules(run_file, tmp_path, capsys):
    for argv, line in ((["post", "profile", run_file, "--spacing", "0"], "--spacing must be a positive number"),
                       (["post", "grid", run_file, "--max-size", "-5"], "--max-size must be a positive number"),
                       (["post", "plane", run_file, "--cutoff", "0"], "--cutoff must be a positive number"),
                       (["snapshot", run_file, "--width", "-1"], "--width must be a positive number")):
        assert cli.main(argv + ["--out", str(tmp_path / "o.png")]) == 2
        err = capsys.readouterr().err
        assert err.startswith("screenflow: error: %s" % line) and err.count("\n") == 1, err


def test_the_settings_modules_import_no_numpy():
    import subprocess
    import sys
    code = ("import sys, postproc.study_config, postproc.options\n"
            "print(sorted(m for m in ('numpy', 'h5py', 'scipy') if m in sys.modules))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and r.stdout.strip() == "[]", r.stdout + r.stderr


def test_the_defaults_did_not_move():
    # the values before the move (postproc/study.py, postproc/positions.py)
    assert [(f.name, getattr(ProbeConfig(), f.name)) for f in fields(ProbeConfig) if f.name != "cg"] == [
        ("t_start_s", None), ("t_end_s", None), ("stride", 1), ("x_window_m", None), ("n_x_windows", 1),
        ("dz_m", 0.5e-3), ("z_max_m", 0.0), ("min_phi", 0.05), ("fit_min_phi", 0.2),
        ("bed_method", "threshold"), ("fit_partition", True)]
    c = PositionsConfig()
    assert (c.positions_m, c.x_length_m, c.across, c.central_width_m, c.wall_band_m, c.wall_x_m, c.t_instant_s,
            c.instant_half_window_s, c.n_blocks, c.t_steady_s) == (
        (0.05, 0.15, 0.25, 0.35), 0.04, "central", 0.2, 0.025, None, 1.5, 0.03, 3, 1.5)
