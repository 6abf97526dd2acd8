"""Tests of the typed config (config.py): defaults, validation messages, overrides, TOML."""

from __future__ import annotations

import dataclasses

import pytest

from mjx_gripper.config import (
    DEFAULT_CONFIG,
    Config,
    ConfigError,
    load_config,
    to_dict,
    to_toml,
)


def test_default_file_equals_dataclass_defaults():
    assert load_config() == Config()
    assert load_config(DEFAULT_CONFIG) == Config()


# (override, value, words the one-line message must contain: the field and what is allowed)
BAD_VALUES = [
    ("object.shape", "cube", ["object.shape", "'cube'", "capsule, cylinder, box, sphere"]),
    ("object.size", "huge", ["object.size", "small, medium, large"]),
    ("run.backend", "gpu", ["run.backend", "auto, mjx, warp, mujoco"]),
    ("physics.cone", "round", ["physics.cone", "pyramidal, elliptic"]),
    ("physics.solver", "PGS", ["physics.solver", "Newton, CG"]),
    ("physics.condim", "5", ["physics.condim", "3, 4, 6"]),
    ("physics.tolerance", "0", ["physics.tolerance", "> 0"]),
    ("ga.population_size", "abc", ["ga.population_size", "'abc'", "integer"]),
    ("ga.population_size", "2.5", ["ga.population_size", "integer"]),
    ("ga.population_size", "15", ["ga.population_size", "multiple"]),
    ("ga.num_generations", "0", ["ga.num_generations", ">= 1"]),
    ("ga.mutation_rate", "1.5", ["ga.mutation_rate", "[0, 1]"]),
    ("ga.keep_elite", "maybe", ["ga.keep_elite", "true or false"]),
    ("ga.initial_blocks", "16", ["ga.initial_blocks", "1..15"]),
    ("world.num_steps", "0", ["world.num_steps", ">= 1"]),
    ("world.timestep", "-1", ["world.timestep", "> 0"]),
    ("world.length_max", "0.01", ["world.length_max", "world.length_min"]),
    ("world.palm_joint_range", "10,20", ["world.palm_joint_range", "negative"]),
    ("world.palm_joint_range", "1,2,3", ["world.palm_joint_range", "2 values"]),
    ("run.seed", "-1", ["run.seed", ">= 0"]),
    ("run.checkpoint_every", "0", ["run.checkpoint_every", ">= 1"]),
    ("ga.nonsense", "1", ["ga.nonsense", "population_size"]),
    ("nonsense.key", "1", ["nonsense.key", "world", "ga"]),
    ("ga", "1", ["ga", "section.key"]),
]


@pytest.mark.parametrize(("field", "value", "words"), BAD_VALUES,
                         ids=[f"{f}={v}" for f, v, _ in BAD_VALUES])
def test_bad_value_gives_one_line_naming_field_and_allowed(field, value, words):
    with pytest.raises(ConfigError) as err:
        load_config(overrides={field: value})
    message = str(err.value)
    assert "\n" not in message
    assert message.startswith(field)
    for word in words:
        assert word in message, message


def test_bad_value_in_a_file_names_the_field(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text('[object]\nshape = "cube"\n')
    with pytest.raises(ConfigError, match=r"object\.shape = 'cube': expected one of"):
        load_config(path)
    path.write_text("[ga]\npopulation_size = 20\nfoo = 3\n")
    with pytest.raises(ConfigError, match=r"ga\.foo: unknown key"):
        load_config(path)


def test_missing_and_malformed_files(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        load_config(tmp_path / "nope.toml")
    bad = tmp_path / "broken.toml"
    bad.write_text("[ga\npopulation_size = ")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(bad)


def test_overrides_are_typed_and_leave_the_original_alone():
    base = Config()
    cfg = base.with_overrides({
        "ga.population_size": "20", "ga.keep_elite": "false", "world.timestep": "0.001",
        "object.angles": "0, 90", "object.shape": "box", "run.out_dir": "elsewhere",
    })
    assert cfg.ga.population_size == 20 and isinstance(cfg.ga.population_size, int)
    assert cfg.ga.keep_elite is False
    assert cfg.world.timestep == 0.001
    assert cfg.object.angles == (0.0, 90.0)
    assert cfg.object.shape == "box"
    assert cfg.run.out_dir == "elsewhere"
    assert base == Config()
    assert load_config(overrides={"ga.population_size": 20}) == base.with_overrides(
        {"ga.population_size": "20"})


def test_overrides_apply_on_top_of_a_file(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text('[object]\nshape = "capsule"\n[ga]\npopulation_size = 40\n')
    cfg = load_config(path, {"ga.population_size": 30})
    assert cfg.object.shape == "capsule"
    assert cfg.ga.population_size == 30
    assert cfg.world == Config().world  # sections not in the file keep their defaults


@pytest.mark.parametrize("changes", [
    {},
    {"object.shape": "cylinder", "object.size": "small", "object.angles": [10.0, 20.5]},
    {"ga.keep_elite": False, "ga.crossover": True, "physics.armature": 3e-7,
     "physics.tolerance": 1e-6, "physics.solimp": [0.9, 0.95, 0.002, 0.4, 3.0],
     "run.out_dir": 'we"ird\\dir',
     "world.palm_joint_range": [-30.0, 60.0], "controller.lift_speed": 0.1234567890123},
])
def test_toml_round_trip(tmp_path, changes):
    cfg = Config().with_overrides(changes)
    path = tmp_path / "cfg.toml"
    path.write_text(to_toml(cfg))
    back = load_config(path)
    assert back == cfg
    assert to_dict(back) == to_dict(cfg)


def test_every_field_is_in_the_toml():
    text = to_toml(Config())
    for section in dataclasses.fields(Config):
        assert f"[{section.name}]" in text
        for field in dataclasses.fields(getattr(Config(), section.name)):
            assert f"\n{field.name} = " in text
