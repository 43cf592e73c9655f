"""screenlib.config: defaults = Table 3.1, TOML round trip, table rows, one test per invalid-value
rule (the message names key, value and range), and fuzzing: any input gives a valid RunConfig or
a ConfigError, never another exception."""
import math

import pytest
from hypothesis import given, settings, strategies as st

from screenlib import config as C


def test_defaults_are_thesis_base_case():
    c = C.RunConfig().validate()
    assert (c.screen.length_m, c.screen.width_m, c.screen.aperture_m) == (0.450, 0.308, 3.5e-3)
    assert c.screen.inclination_deg == 25.0
    m = c.material
    assert (m.particle_shear_modulus_pa, m.particle_poisson, m.particle_density_kg_m3) == (23e6, 0.3, 2678.0)
    assert (m.screen_shear_modulus_pa, m.screen_poisson, m.screen_density_kg_m3) == (79.92e9, 0.29, 7861.0)
    assert (m.restitution_pp, m.restitution_ps, m.friction_pp, m.friction_ps) == (0.1, 0.2, 0.545, 0.5)
    assert m.rolling_friction == 0.01
    assert (c.feed.d_small_m, c.feed.d_large_m, c.feed.small_volume_fraction) == (3e-3, 5e-3, 0.5)
    assert (c.feed.rate_per_s, c.feed.feed_velocity_m_s) == (7000.0, 0.05)
    assert (c.vibration.frequency_hz, c.vibration.amplitude_m) == (4.0, 1e-3)


def test_toml_round_trip(tmp_path):
    c = C.from_flat({"frequency_hz": 8.0, "amplitude_m": 2e-3, "kind": "full", "name": "x y",
                     "side_walls": False, "seed": 7, "surface": "boxes"})
    p = tmp_path / "c.toml"
    p.write_text(C.dump_toml(c))
    d = C.load(p)
    assert d.to_dict() == c.to_dict()
    assert C.from_json(c.to_json()).to_dict() == c.to_dict()


def test_examples_load(project_root):
    import glob
    files = glob.glob(project_root + "/examples/*.toml")
    assert files
    for f in files:
        C.load(f)


def test_table_row_strings():
    row = {"description": "f8a2", "frequency_hz": "8", "vibration.amplitude_m": "2e-3",
           "force_dt": "true", "threads": "2", "kind": "strip"}
    c = C.from_flat(row)
    assert c.name == "f8a2" and c.vibration.frequency_hz == 8.0 and c.vibration.amplitude_m == 2e-3
    assert c.time.force_dt is True and c.time.threads == 2


def test_overrides_on_load(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text("[vibration]\nfrequency_hz = 6.0\n")
    c = C.load(p, {"amplitude_m": "1.5e-3"})
    assert c.vibration.frequency_hz == 6.0 and c.vibration.amplitude_m == 1.5e-3


@pytest.mark.parametrize("row,key", [
    ({"aperture_m": 0.0}, "screen.aperture_m"),
    ({"aperture_m": -1e-3}, "screen.aperture_m"),
    ({"bar_m": 0.0}, "screen.bar_m"),
    ({"length_m": 1e-3}, "screen.length_m"),
    ({"width_m": 1e-3}, "screen.width_m"),
    ({"inclination_deg": 90.0}, "screen.inclination_deg"),
    ({"wall_height_m": 0.0}, "screen.wall_height_m"),
    ({"surface": "triangles"}, "screen.surface"),
    ({"surface": ""}, "screen.surface"),
    ({"box_layout": "mesh"}, "screen.box_layout"),
    ({"grid_step_m": 0.0}, "screen.grid_step_m"),
    ({"grid_step_m": 1e-3}, "screen.grid_step_m"),
    ({"particle_shear_modulus_pa": 0.0}, "material.particle_shear_modulus_pa"),
    ({"screen_density_kg_m3": -1.0}, "material.screen_density_kg_m3"),
    ({"particle_poisson": 0.5}, "material.particle_poisson"),
    ({"restitution_pp": 0.0}, "material.restitution_pp"),
    ({"restitution_ps": 1.2}, "material.restitution_ps"),
    ({"friction_pp": -0.1}, "material.friction_pp"),
    ({"rolling_friction": -0.01}, "material.rolling_friction"),
    ({"rolling_model": "edem"}, "material.rolling_model"),
    ({"rolling_every_steps": 0}, "material.rolling_every_steps"),
    ({"d_small_m": 0.0}, "feed.d_small_m"),
    ({"d_small_m": 3.6e-3, "d_large_m": 6e-3}, "feed.d_small_m"),     # small >= aperture
    ({"d_large_m": 3.4e-3, "d_small_m": 3e-3}, "feed.d_large_m"),     # large <= aperture
    ({"d_large_m": 2e-3}, "feed.d_large_m"),                           # large <= small
    ({"small_volume_fraction": 1.5}, "feed.small_volume_fraction"),
    ({"rate_per_s": -1.0}, "feed.rate_per_s"),
    ({"feed_velocity_m_s": -0.05}, "feed.feed_velocity_m_s"),
    ({"feed_zone_length_m": 1e-3}, "feed.feed_zone_length_m"),
    ({"feed_height_m": 0.0}, "feed.feed_height_m"),
    ({"initial_particles": -1}, "feed.initial_particles"),
    ({"frequency_hz": 0.0}, "vibration.frequency_hz"),
    ({"amplitude_m": -1e-3}, "vibration.amplitude_m"),
    ({"direction": "sideways"}, "vibration.direction"),
    ({"throw_angle_deg": 0.0}, "vibration.throw_angle_deg"),
    ({"method": "magic"}, "vibration.method"),
    ({"kind": "half"}, "scene.kind"),
    ({"strip_width_m": 1e-3}, "scene.strip_width_m"),
    ({"strip_length_m": -1.0}, "scene.strip_length_m"),
    ({"duration_s": 0.0}, "time.duration_s"),
    ({"dt_s": -1e-6}, "time.dt_s"),
    ({"dt_s": float("nan")}, "time.dt_s"),
    ({"dt_s": float("inf")}, "time.dt_s"),
    ({"dt_safety": 0.0}, "time.dt_safety"),
    ({"threads": 0}, "time.threads"),
    ({"every_s": 0.0, "every_steps": 0}, "export.every_s"),
    ({"checkpoint_every_frames": -1}, "export.checkpoint_every_frames"),
    ({"progress_every_s": 0.0}, "export.progress_every_s"),
    ({"file_name": "../x.h5"}, "export.file_name"),
    ({"max_speed_m_s": 0.0}, "guard.max_speed_m_s"),
    ({"max_kinetic_energy_per_mass_j_kg": 0.0}, "guard.max_kinetic_energy_per_mass_j_kg"),
    ({"check_every_steps": 0}, "guard.check_every_steps"),
])
def test_invalid_value_names_key_value_range(row, key):
    with pytest.raises(C.ConfigError) as ei:
        C.from_flat(row)
    msg = str(ei.value)
    assert key in msg
    assert "allowed" in msg or "expected" in msg


def test_screen_surface_field():
    assert C.SURFACES == ("facets", "boxes", "woven", "flat")
    assert C.RunConfig().screen.surface in C.SURFACES
    assert C.LEAVES["surface"] == "screen"                      # a unique leaf name
    for v in C.SURFACES:
        assert C.from_flat({"surface": v}).screen.surface == v
        assert C.from_dict({"screen": {"surface": v}}).screen.surface == v
    with pytest.raises(C.ConfigError) as ei:
        C.from_flat({"screen.surface": "Boxes"})
    msg = str(ei.value)
    assert "screen.surface" in msg and "'Boxes'" in msg and "facets" in msg and "boxes" in msg
    with pytest.raises(C.ConfigError, match="screen.surface"):
        C.from_dict({"screen": {"surface": 1}})


def test_small_may_exceed_aperture_without_screening():
    c = C.from_flat({"expect_screening": False, "d_small_m": 4e-3, "d_large_m": 6e-3})
    assert c.feed.d_small_m == 4e-3


@pytest.mark.parametrize("d,word", [
    ({"screen": {"colour": 1}}, "screen.colour"),
    ({"bogus": {}}, "bogus"),
    ({"screen": 3}, "screen"),
    ({"vibration": {"frequency_hz": "fast"}}, "vibration.frequency_hz"),
    ({"time": {"threads": 1.5}}, "time.threads"),
    ({"time": {"force_dt": "maybe"}}, "time.force_dt"),
])
def test_unknown_or_mistyped_keys(d, word):
    with pytest.raises(C.ConfigError, match=word.replace(".", r"\.")):
        C.from_dict(d)


def test_unknown_flat_key():
    with pytest.raises(C.ConfigError, match="frequency"):
        C.from_flat({"frequency": 4})


def test_missing_and_bad_toml(tmp_path):
    with pytest.raises(C.ConfigError, match="does not exist"):
        C.load(tmp_path / "nope.toml")
    p = tmp_path / "bad.toml"
    p.write_text("[screen\n")
    with pytest.raises(C.ConfigError, match="not valid TOML"):
        C.load(p)


# ---------------------------------------------------------------- fuzzing
_numbers = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**6, 10**6),
                     st.booleans(), st.text(max_size=8), st.sampled_from(["1e-3", "true", "nan", "-0"]),
                     st.none(), st.lists(st.integers(), max_size=2))
_keys = st.sampled_from(sorted(C.LEAVES) + ["name", "bogus", "screen.aperture_m", "x.y"])


@settings(max_examples=400, deadline=None)
@given(st.dictionaries(_keys, _numbers, max_size=6))
def test_fuzz_from_flat(row):
    try:
        c = C.from_flat(row)
    except C.ConfigError:
        return
    c.validate()
    for sec in C.SECTIONS:
        for v in vars(getattr(c, sec)).values():
            if isinstance(v, float):
                assert math.isfinite(v)


_tree = st.dictionaries(
    st.sampled_from(list(C.SECTIONS) + ["name", "nope"]),
    st.one_of(_numbers, st.dictionaries(st.sampled_from(sorted(C.LEAVES) + ["zz"]), _numbers, max_size=4)),
    max_size=4)


@settings(max_examples=400, deadline=None)
@given(st.one_of(_tree, _numbers))
def test_fuzz_from_dict(d):
    try:
        c = C.from_dict(d)
    except C.ConfigError:
        return
    c.validate()


@pytest.mark.parametrize("sets,ranks", [
    ((), 1),                                              # YADE: its threads, one process
    (("engine=liggghts",), 2),                            # LIGGGHTS: the example's 2 cores as ranks
    (("engine=liggghts", "threads=1"), 1),                # one core, one rank (docs/engines.md)
    (("engine=liggghts", "threads=1", "ranks=3"), 3),     # ranks set alone
])
def test_ranks_follow_the_cores_of_the_run_unless_set(project_root, sets, ranks):
    c = C.resolve(project_root + "/examples/full_screen.toml", sets)
    assert c.time.ranks == ranks and c.time.threads == (1 if "threads=1" in sets else 2)


def test_yade_refuses_mpi_ranks(project_root):
    with pytest.raises(C.ConfigError, match="time.ranks"):
        C.resolve(project_root + "/examples/full_screen.toml", ("ranks=2",))


def test_rolling_friction_per_pair_is_liggghts_only():
    """The deck pair's own rolling friction (issue 19): the LIGGGHTS input carries it per type
    pair (1-1 particle, 1-2 / 2-1 / 2-2 screen); YADE, whose eta is one value, refuses it."""
    from screenlib.liggghts import session as S
    cfg = C.from_flat({"engine": "liggghts", "rolling_friction": "0.01", "rolling_friction_ps": "0.1"})
    assert C.rolling_pairs(cfg.material) == (0.01, 0.1)
    line = [ln for ln in S.material_lines(cfg, 1e-5) if "coefficientRollingFriction" in ln][0]
    assert line.split()[-4:] == ["0.01", "0.1", "0.1", "0.1"]
    # no bulk rolling friction, the deck's alone: the model still carries the rolling keyword
    cfg = C.from_flat({"engine": "liggghts", "rolling_friction": "0", "rolling_friction_ps": "0.1"})
    assert "rolling_friction epsd2" in S.contact_model(cfg)
    assert C.rolling_pairs(C.from_flat({}).material) == (0.01, 0.01)     # default: one value
    with pytest.raises(C.ConfigError, match="material.rolling_friction_ps = 0.1.*liggghts"):
        C.from_flat({"rolling_friction_ps": "0.1"})
    C.from_flat({"rolling_friction_ps": "0.01"})          # the same value is no per-pair value
