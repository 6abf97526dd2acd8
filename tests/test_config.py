"""Tests of the typed config (config.py): defaults, validation messages, overrides, TOML."""

from __future__ import annotations

import ast
import dataclasses
import importlib.util
import re
import shutil
import sys
import tomllib
from pathlib import Path

import pytest

import mjx_gripper.config as config_module
from mjx_gripper.config import (
    DEFAULT_CONFIG,
    Config,
    ConfigError,
    _defaults,
    load_config,
    to_dict,
    to_toml,
)

SECTIONS = {f.name: f.type for f in dataclasses.fields(Config)}  # {'world': 'WorldConfig', ...}


def test_default_file_equals_dataclass_defaults():
    assert load_config() == Config()
    assert load_config(DEFAULT_CONFIG) == Config()
    assert hash(load_config()) == hash(Config())
    assert type(Config().run)() == Config().run


def test_every_default_is_stated_once_in_default_toml():
    """Each section's keys in configs/default.toml are exactly its dataclass's fields, and each
    field's default is the file's value (a default stated apart from the file would drift)."""
    with open(DEFAULT_CONFIG, "rb") as fh:
        raw = tomllib.load(fh)
    assert set(raw) == set(SECTIONS)
    for section, values in raw.items():
        cls = type(getattr(Config(), section))
        fields = {f.name: f for f in dataclasses.fields(cls)}
        assert set(fields) == set(values), section
        for name, value in values.items():
            default = fields[name].default
            assert default is not dataclasses.MISSING, f"{section}.{name}"
            expected = tuple(value) if isinstance(value, list) else value
            assert default == expected, f"{section}.{name}: {default!r} != {expected!r}"


def test_config_py_states_no_default_of_its_own():
    """No section dataclass in config.py writes a default (`x: float = 0.1` or `field(...)`):
    each takes them from default.toml through `@_defaults("<its section>")`."""
    tree = ast.parse(Path(config_module.__file__).read_text())
    classes = {node.name: node for node in tree.body if isinstance(node, ast.ClassDef)}
    for section, class_name in SECTIONS.items():
        cls = classes[class_name]
        stated = [node.target.id for node in cls.body
                  if isinstance(node, ast.AnnAssign) and node.value is not None]
        assert not stated, f"{class_name} states defaults of {stated}: state them in default.toml"
        decorators = [ast.unparse(d) for d in cls.decorator_list]  # _defaults runs first
        assert decorators == ["dataclasses.dataclass(frozen=True)", f"_defaults({section!r})"]


def test_defaults_decorator_refuses_a_default_stated_twice_or_missing():
    table = {"s": {"a": 1, "b": [1, 2]}}

    @dataclasses.dataclass(frozen=True)
    @_defaults("s", table)
    class Good:
        a: float
        b: tuple[float, ...]

    assert Good() == Good(a=1.0, b=(1.0, 2.0)) and isinstance(Good().a, float)
    cases = [  # (class body, words of the one-line error)
        ("a: float = 1.0\n    b: tuple[float, ...]", ["s.a", "states a default", "only in"]),
        ("a: float = dataclasses.field(default=1.0)\n    b: tuple[float, ...]",
         ["s.a", "states a default"]),
        ("a: float\n    b: tuple[float, ...]\n    c: int", ["s.c", "no default in"]),
        ("a: float", ["s.b", "no field of", "expected one of a"]),
        ("a: str\n    b: tuple[float, ...]", ["s.a = 1", "expected a string"]),
    ]
    for body, words in cases:
        namespace = {"dataclasses": dataclasses, "_defaults": _defaults, "table": table}
        with pytest.raises(ConfigError) as err:
            exec(f"@_defaults('s', table)\nclass C:\n    {body}\n", namespace)
        message = str(err.value)
        assert "\n" not in message
        for word in words:
            assert word in message, (body, message)
    with pytest.raises(ConfigError, match=r"\[t\]: missing from"):
        _defaults("t", table)(type("C", (), {}))


def _import_config_beside(tmp_path, monkeypatch, default_toml: str | None):
    """Imports a copy of config.py (in a copy of its package: config.py and the backend names it
    validates against) beside a configs/default.toml of `default_toml` (None: none)."""
    import mjx_gripper.backends as backends_module

    name = "cfgcopy_" + re.sub(r"\W", "_", tmp_path.name)
    pkg = tmp_path / name
    (pkg / "backends").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    shutil.copy(config_module.__file__, pkg / "config.py")
    shutil.copy(backends_module.__file__, pkg / "backends" / "__init__.py")
    if default_toml is not None:
        (tmp_path / "configs").mkdir()
        (tmp_path / "configs" / "default.toml").write_text(default_toml)
    monkeypatch.syspath_prepend(str(tmp_path))
    for mod in (name, f"{name}.backends", f"{name}.config"):
        monkeypatch.delitem(sys.modules, mod, raising=False)
    try:
        return importlib.import_module(f"{name}.config")
    finally:
        for mod in (name, f"{name}.backends", f"{name}.config"):
            sys.modules.pop(mod, None)


DEFAULT_TEXT = DEFAULT_CONFIG.read_text()


def _with_line(key: str, line: str) -> str:
    """default.toml's text with the line of `key` (one key of that name) replaced by `line`."""
    text, count = re.subn(rf"(?m)^{key} = .*$", line, DEFAULT_TEXT)
    assert count == 1, key
    return text


BAD_DEFAULT_FILES = [  # (default.toml's text or None, words of the one-line import error)
    (None, ["default.toml does not exist", "cannot load without it"]),
    ("[world\ntimestep = ", ["default.toml: not valid TOML", "cannot load without it"]),
    (_with_line("timestep", ""), ["world.timestep: no default in"]),
    (DEFAULT_TEXT.replace("[ga]\n", "[ga]\nfoo = 1\n"), ["ga.foo", "no field of GAConfig"]),
    (_with_line("timestep", "timestep = -1.0"),
     ["default.toml: world.timestep = -1.0: must be > 0"]),
    (_with_line("shape", "shape = 3"), ["default.toml: object.shape = 3: expected a string"]),
    (DEFAULT_TEXT + "\n[nonsense]\nx = 1\n", ["[nonsense]: unknown section"]),
]


@pytest.mark.parametrize(("text", "words"), BAD_DEFAULT_FILES,
                         ids=["missing", "not-toml", "key-missing", "extra-key", "bad-value",
                              "bad-type", "extra-section"])
def test_a_missing_or_bad_default_file_is_one_line_on_import(tmp_path, monkeypatch, text, words):
    with pytest.raises(Exception) as err:  # the copy has its own ConfigError class
        _import_config_beside(tmp_path, monkeypatch, text)
    assert type(err.value).__name__ == "ConfigError"
    message = str(err.value)
    assert "\n" not in message
    for word in words:
        assert word in message, message


def test_the_copy_of_the_default_file_imports(tmp_path, monkeypatch):
    module = _import_config_beside(tmp_path, monkeypatch, DEFAULT_TEXT)
    assert to_dict(module.Config()) == to_dict(Config())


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
