"""Typed, validated configuration (docs/design.md, all sections).

Configs are TOML files in `configs/` loaded into frozen dataclasses. `configs/default.toml` is the
one place each default is stated, with its unit and source: the thesis's, or *ours* with a one-line
reason. The dataclasses here hold the typed fields and read their defaults from that file on import
(`_defaults`), so `Config() == load_config()`; a profile (`configs/thesis.toml`) overlays them.
This module imports neither jax nor mujoco, so a bad value is reported before anything is compiled:

    >>> load_config(overrides={"object.shape": "cube"})
    ConfigError: object.shape = 'cube': expected one of capsule, cylinder, box, sphere
"""

from __future__ import annotations

import dataclasses
import functools
import math
import re
import tomllib
import typing
from pathlib import Path
from typing import Any

from .backends import CHOICES as BACKEND_CHOICES

SHAPES = ("capsule", "cylinder", "box", "sphere")
SIZES = ("small", "medium", "large")
CONES = ("pyramidal", "elliptic")
CONTACT_MODELS = ("coulomb", "ode_slip")
GAP_RULES = ("width", "fixed")
CONTROLLER_KINDS = ("script", "evolved")
CONTROLLER_STARTS = ("random", "script")
SOLVERS = ("Newton", "CG")
INT32_MAX = 2**31 - 1  # the int fields' upper bound: JAX's default integers are 32-bit
SEED_MAX = 2**32 - 1  # jax.random.key keeps a seed's low 32 bits: 2**32 would repeat seed 0

CONFIG_DIR = Path(__file__).resolve().parent.parent / "configs"
DEFAULT_CONFIG = CONFIG_DIR / "default.toml"


class ConfigError(ValueError):
    """A config field has a bad value; the message names the field and what is allowed."""


def show_name(text: Any) -> str:
    """`text` for a one-line message: as it is if printable, else its repr (a newline or other
    control character in a key or a path cannot break the line; an empty name or one with
    spaces at an end shows its quotes)."""
    text = str(text)
    return text if text.isprintable() and text and text.strip() == text else repr(text)


def show(value: Any, limit: int = 80) -> str:
    """repr(value) for a one-line message, shortened to about `limit` characters; never raises
    (an int of more than 4300 digits has no repr, a deeply nested list overflows it)."""
    try:
        text = repr(value)
    except (ValueError, RecursionError):
        return ("<an integer of more than 4300 digits>" if isinstance(value, int)
                else f"<a {type(value).__name__}>")
    return text if len(text) <= limit else text[:limit - 3] + "..."


def read_toml(path: str | Path) -> dict[str, Any]:
    """The parsed TOML file, or ConfigError (one line naming the file) if it is missing, a
    directory, unreadable, not UTF-8 or not valid TOML."""
    path = Path(path)
    name = show_name(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise ConfigError(f"config file {name} does not exist") from None
    except IsADirectoryError:
        raise ConfigError(f"{name}: is a directory, expected a TOML config file") from None
    except PermissionError:
        raise ConfigError(f"{name}: permission denied, cannot read the config file") from None
    except (OSError, ValueError) as e:  # ValueError: a NUL character in the path
        reason = e.strerror if isinstance(e, OSError) and e.strerror else str(e)
        raise ConfigError(f"{name}: cannot read the config file ({show_name(reason)})") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        line = data[:e.start].count(b"\n") + 1
        raise ConfigError(f"{name}: not UTF-8 text (byte 0x{data[e.start]:02x} on line {line}); "
                          "a TOML config file is UTF-8") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{name}: not valid TOML ({show_name(e)})") from None
    except ValueError:  # tomllib's int() of a literal of more than 4300 digits
        raise ConfigError(f"{name}: not valid TOML (an integer of more than 4300 digits)") from None
    except RecursionError:
        raise ConfigError(f"{name}: not valid TOML (arrays or tables nested too deeply)") from None


def _coerce(name: str, value: Any, hint: Any) -> Any:
    """Converts a TOML/CLI value to the field's type, or raises ConfigError naming the field."""
    origin = typing.get_origin(hint)
    if origin is tuple:
        args = typing.get_args(hint)
        if isinstance(value, str):
            value = [v for v in value.replace("[", "").replace("]", "").split(",") if v.strip()]
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{name} = {show(value)}: expected a list of numbers")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(name, v, args[0]) for v in value)
        if len(value) != len(args):
            raise ConfigError(f"{name} = {show(value)}: expected {len(args)} values")
        return tuple(_coerce(name, v, a) for v, a in zip(value, args, strict=True))
    if hint is bool:
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.lower() in ("true", "false", "1", "0", "yes", "no"):
            return value.lower() in ("true", "1", "yes")
        raise ConfigError(f"{name} = {show(value)}: expected true or false")
    if hint is int:
        return _coerce_int(name, value)
    if hint is float:
        if isinstance(value, bool):
            raise ConfigError(f"{name} = {show(value)}: expected a number")
        try:
            f = float(value)
        except OverflowError:  # an int beyond float's range
            f = math.inf
        except (TypeError, ValueError):
            raise ConfigError(f"{name} = {show(value)}: expected a number") from None
        if not math.isfinite(f):
            raise ConfigError(f"{name} = {show(value)}: expected a finite number")
        return f
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"{name} = {show(value)}: expected a string")
        try:
            value.encode("utf-8")
        except UnicodeEncodeError:  # a lone surrogate (an undecodable byte of a command line)
            raise ConfigError(f"{name} = {show(value)}: expected UTF-8 text") from None
        return value
    raise TypeError(f"unsupported config type {hint!r} for {name}")


def _coerce_int(name: str, value: Any) -> int:
    """An int field's value: an int, an integral finite float, or a string of either;
    ConfigError naming the field otherwise (its range is checked by `validate`)."""
    if isinstance(value, int) and not isinstance(value, bool):
        return value
    if isinstance(value, str) and _INT_LITERAL.fullmatch(value):
        try:
            return int(value)  # exactly: float() would round an integer of over 15 digits
        except ValueError:  # over 4300 digits, which Python does not convert: as large
            return (-1 if "-" in value else 1) * 10**4300  # (validate says how large it may be)
    try:
        f = float(value) if not isinstance(value, bool) else math.nan
    except (TypeError, ValueError, OverflowError):
        f = math.nan
    if not math.isfinite(f) or f != int(f):
        raise ConfigError(f"{name} = {show(value)}: expected an integer")
    return int(f)


_INT_LITERAL = re.compile(r"\s*[-+]?[0-9]+\s*")


try:
    _DEFAULTS = read_toml(DEFAULT_CONFIG)
except ConfigError as e:
    raise ConfigError(f"{e}: it states every config default, so mjx_gripper.config cannot load "
                      "without it") from None


def _defaults(section: str, table: dict[str, Any] | None = None):
    """Class decorator, placed under `@dataclasses.dataclass`: gives each field of the section
    class its default, `[section] field = ...` of configs/default.toml (or of `table`), converted
    to the field's type. ConfigError if a field states its own default, a field has no key in the
    file, or a key of the file is no field: each default is stated once, in the file."""

    def fill(cls: type) -> type:
        values = (_DEFAULTS if table is None else table).get(section)
        if not isinstance(values, dict):
            raise ConfigError(f"[{section}]: missing from {DEFAULT_CONFIG} (the defaults of "
                              f"{cls.__name__})")
        hints = typing.get_type_hints(cls)
        for name, hint in hints.items():
            if name in vars(cls):
                raise ConfigError(f"{section}.{name}: {cls.__name__} states a default; state it "
                                  f"only in {DEFAULT_CONFIG}")
            if name not in values:
                raise ConfigError(f"{section}.{name}: no default in {DEFAULT_CONFIG}")
            try:
                setattr(cls, name, _coerce(f"{section}.{name}", values[name], hint))
            except ConfigError as e:
                raise ConfigError(f"{DEFAULT_CONFIG}: {e}") from None
        for key in values:
            if key not in hints:
                raise ConfigError(f"{section}.{show_name(key)}: in {DEFAULT_CONFIG} but no "
                                  f"field of {cls.__name__}; expected one of {', '.join(hints)}")
        return cls

    return fill


# The section classes: typed fields, each default (and its unit, source and reason) stated once,
# in configs/default.toml. A comment here only says what a field means where its name does not.


@dataclasses.dataclass(frozen=True)
@_defaults("world")
class WorldConfig:
    """The gripper and the world (docs/design.md, 'The world'); SI units."""

    timestep: float
    num_steps: int  # physics steps per sample
    palm_radius: float
    palm_thickness: float
    palm_mass: float
    block_width: float  # along the hinge axis
    block_mass: float
    length_min: float  # a block's length, along the finger
    length_max: float
    height_min: float  # a block's height, the finger's radial thickness
    height_max: float
    palm_joint_range: tuple[float, float]  # deg, - = open
    block_joint_range: tuple[float, float]  # deg
    torque: float  # on a palm joint; depth d gets torque / d
    object_mass: float
    gap_factor: float  # palm underside starts gap_factor x object width above its top
    gap_min: float  # the gap is at least this
    gap_rule: str  # "width" (gap_factor x width, at least gap_min) or "fixed" (gap_fixed)
    gap_fixed: float


@dataclasses.dataclass(frozen=True)
@_defaults("object")
class ObjectConfig:
    """Which object the hands grab (docs/design.md, 'The object and its sizes', 'Samples')."""

    shape: str
    size: str
    angles: tuple[float, ...]  # deg about world x, the training samples; sphere uses [0]


@dataclasses.dataclass(frozen=True)
@_defaults("physics")
class PhysicsConfig:
    """MuJoCo settings standing in for ODE's contact model (docs/physics.md says why)."""

    friction: float  # sliding friction of every contact pair
    torsional_friction: float
    rolling_friction: float
    condim: int  # 3 = sliding only, 4 adds torsional, 6 rolling friction
    cone: str
    impratio: float
    solver: str
    iterations: int
    ls_iterations: int
    tolerance: float
    solref: tuple[float, float]
    self_solref: tuple[float, float]  # the hand's own pairs (self_contacts.py)
    solimp: tuple[float, float, float, float, float]
    self_contacts: bool  # the hand's own pairs ODE collided: block-palm, block-block
    block_ground_contacts: bool
    tip_proxy: bool  # block-ground contact through a sphere at each block's tip
    joint_damping: float  # on each hinge
    armature: float  # on each hinge
    servo_kv: float  # velocity servo gain (ODE motor: target speed, capped torque)
    # The thesis's ODE world (configs/thesis.toml; derivations in docs/physics.md, code in ode.py)
    contact_model: str  # "coulomb" or "ode_slip": unbounded friction with force-dependent slip
    slip: float  # ode_slip: tangential slip speed per newton of friction force
    soft_cfm: float  # ode_slip: ODE's contact constraint force mixing
    linear_damping: float  # every body's linear velocity decays at this rate
    angular_damping: float  # every body's angular velocity decays at this rate


@dataclasses.dataclass(frozen=True)
@_defaults("controller")
class ControllerConfig:
    """The thesis's script (docs/design.md, 'The script'), timed in control periods."""

    control_substeps: int  # physics steps per control decision
    joint_speed: float  # velocity target when opening/closing
    open_tolerance: float  # a palm joint this close to fully open counts as open
    open_timeout: float  # the object appears by then even if the hand is not open
    lift_speed: float
    lift_delay: float  # after the first block-object contact, before the lift
    lift_timeout: float  # after the object appears: lift anyway
    lift_height: float  # the slide stops after lifting this far
    slide_kp: float  # the slide's position servo
    slide_kv: float
    kind: str  # "script" (the thesis) or "evolved" (controller_genes.py)
    speed_range: tuple[float, float]  # an evolved block's closing speed
    torque_range: tuple[float, float]  # an evolved block's cap per phase, x its stall cap
    lift_delay_range: tuple[float, float]
    max_lift_blocks: int
    initial: str  # an evolved controller's generation 0: "random" or "script"


@dataclasses.dataclass(frozen=True)
@_defaults("fitness")
class FitnessConfig:
    """Thesis eq. 3 and the outcome thresholds used for judging (docs/design.md, 'Fitness',
    'Judging an evolved hand')."""

    ground_free_bonus: float  # per step with the object off the ground
    score_above_palm: bool  # eq. 3 also pays where the object's centre is above the palm
    ground_tolerance: float  # lowest point this close to z = 0 counts as touching
    lifted_height: float  # max height gain that counts as 'lifted'
    held_height: float  # final height gain that counts as 'held'
    unstable_fitness: float  # fitness of a sample whose simulation blew up
    replicas: int  # K noisy replicas per training sample, fitness their mean
    # (samples.fitness_samples: the noise is drawn once per run)
    replica_angle_noise: float  # a replica's rotation about x is U(0, this)
    replica_offset_noise: float  # its horizontal offset is U(0, this)
    lifted_bonus: float  # added to a lifted sample's eq. 3 (0 = the thesis's fitness)
    pull: float  # weight of the pull term in [0, 1] (0 = off)
    pull_level: float  # the pull term's force, x the object's weight


@dataclasses.dataclass(frozen=True)
@_defaults("grasp_test")
class GraspTestConfig:
    """The pull and shake tests after the episode (grasp_tests.py)."""

    pull_levels: tuple[float, ...]  # x the object's weight
    pull_ramp: float  # s
    pull_hold: float  # s
    shake_amplitude: float  # m
    shake_frequency: float  # Hz
    shake_duration: float  # s
    tolerance: float  # m, the object's allowed displacement relative to the palm


@dataclasses.dataclass(frozen=True)
@_defaults("ga")
class GAConfig:
    """The genetic algorithm (docs/design.md, 'The genetic algorithm')."""

    population_size: int
    num_generations: int
    elite_fraction: float
    keep_elite: bool  # one clone of each elite stays unmutated
    initial_blocks: int
    mutation_rate: float  # per block: length or height redrawn within bounds
    removal_rate: float  # per block, with the blocks below it
    addition_rate: float  # per slot, when the finger has fewer than 3 blocks
    copy_rate: float  # per empty slot: copy an existing finger into it
    mutation_scale: float  # redraw as min * (1 + scale * r), as in generation 0
    crossover: bool
    controller_mutation_rate: float  # controller.kind = "evolved": per block and per hand

    @property
    def num_elites(self) -> int:
        return max(1, round(self.population_size * self.elite_fraction))

    @property
    def clones_per_elite(self) -> int:
        return self.population_size // self.num_elites


@dataclasses.dataclass(frozen=True)
@_defaults("refine")
class RefineConfig:
    """The memetic refinement of the elites (refine.py); off when elites = 0."""

    elites: int  # the best this many elites are refined each generation
    pairs: int  # antithetic perturbation pairs per refined elite
    sigma: float  # perturbation, x each gene's range
    learning_rate: float  # step length, x each gene's range


@dataclasses.dataclass(frozen=True)
@_defaults("run")
class RunConfig:
    """Where and how a run executes."""

    seed: int
    backend: str  # one of backends.CHOICES; auto picks by device (backends/registry.py)
    out_dir: str
    checkpoint_every: int  # generations
    num_threads: int  # MuJoCo C backend threads, 0 = one per core
    reuse_fitness: bool  # a hand identical to one of the last generation is not simulated
    # again; it takes that hand's outcomes (evolve.propose)


@dataclasses.dataclass(frozen=True)
@_defaults("print")
class PrintConfig:
    """The printable parts (printing.py, `mjx-gripper export`); SI units, the files are in mm."""

    servo_length: float  # the servo body, along the block's length
    servo_width: float  # across the block's width (the hinge axis)
    servo_height: float  # along the block's height
    servo_clearance: float  # per side
    pin_diameter: float
    pin_clearance: float  # radial
    knuckle_radius: float
    knuckle_width: float  # along the hinge axis
    hinge_clearance: float  # knuckle to the part it turns in, axial and radial
    wall: float  # thinnest wall
    density: float  # kg/m^3
    circular_segments: int  # a multiple of 4


@dataclasses.dataclass(frozen=True)
class Config:
    world: WorldConfig = WorldConfig()
    object: ObjectConfig = ObjectConfig()
    physics: PhysicsConfig = PhysicsConfig()
    controller: ControllerConfig = ControllerConfig()
    fitness: FitnessConfig = FitnessConfig()
    grasp_test: GraspTestConfig = GraspTestConfig()
    ga: GAConfig = GAConfig()
    refine: RefineConfig = RefineConfig()
    run: RunConfig = RunConfig()
    print: PrintConfig = PrintConfig()

    def replace(self, **sections: Any) -> Config:
        return dataclasses.replace(self, **sections)

    def with_overrides(self, overrides: dict[str, Any]) -> Config:
        """Returns a validated copy with dotted overrides applied ({'ga.population_size': 20})."""
        raw = to_dict(self)
        for dotted, value in overrides.items():
            _set_dotted(raw, dotted, value)
        return from_dict(raw)


def to_dict(cfg: Config) -> dict[str, dict[str, Any]]:
    """The config as nested plain dicts (tuples become lists), ready for TOML/JSON."""

    def plain(v: Any) -> Any:
        return list(v) if isinstance(v, tuple) else v

    return {
        f.name: {k: plain(v) for k, v in dataclasses.asdict(getattr(cfg, f.name)).items()}
        for f in dataclasses.fields(cfg)
    }


def to_toml(cfg: Config) -> str:
    """Serialises a config as TOML (the resolved config a run directory keeps)."""
    lines = []
    for section, values in to_dict(cfg).items():
        lines.append(f"[{section}]")
        for key, value in values.items():
            lines.append(f"{key} = {_toml_value(value)}")
        lines.append("")
    return "\n".join(lines)


_TOML_ESCAPES = {"\\": "\\\\", '"': '\\"', "\b": "\\b", "\t": "\\t", "\n": "\\n",
                 "\f": "\\f", "\r": "\\r"}


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):  # a basic string: TOML forbids raw control characters in one
        return '"' + "".join(
            _TOML_ESCAPES.get(ch) or (f"\\u{ord(ch):04x}" if ch < " " or ch == "\x7f" else ch)
            for ch in v) + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return repr(v)


def _set_dotted(raw: dict, dotted: str, value: Any) -> None:
    if not isinstance(dotted, str):
        raise ConfigError(f"{show(dotted)}: a setting is named by a string, section.key")
    section, _, key = dotted.partition(".")
    if section not in raw or not key:
        raise ConfigError(f"{show_name(dotted)}: unknown setting; sections are "
                          f"{', '.join(raw)} (write section.key)")
    if key not in raw[section]:
        raise ConfigError(f"{show_name(dotted)}: unknown key in [{section}]; expected one of "
                          f"{', '.join(raw[section])}")
    raw[section][key] = value


@functools.cache
def _hints(cls: type) -> dict[str, Any]:
    """The typed fields of a config class (typing.get_type_hints, evaluated once: it was most
    of load_config's time)."""
    return typing.get_type_hints(cls)


def from_dict(raw: dict[str, dict[str, Any]]) -> Config:
    """Builds and validates a Config from nested dicts; unknown keys are errors."""
    sections = {}
    hints_cfg = _hints(Config)
    for section, values in raw.items():
        if section not in hints_cfg:
            raise ConfigError(f"[{show_name(section)}]: unknown section; expected one of "
                              f"{', '.join(hints_cfg)}")
        cls = hints_cfg[section]
        hints = _hints(cls)
        if not isinstance(values, dict):
            raise ConfigError(f"{section} = {show(values)}: expected a [{section}] table of "
                              f"keys, some of {', '.join(hints)}")
        kwargs = {}
        for key, value in values.items():
            if key not in hints:
                raise ConfigError(f"{section}.{show_name(key)}: unknown key; expected one of "
                                  f"{', '.join(hints)}")
            kwargs[key] = _coerce(f"{section}.{key}", value, hints[key])
        sections[section] = cls(**kwargs)
    cfg = Config(**sections)
    validate(cfg)
    return cfg


def _check(cond: bool, msg: str) -> None:
    if not cond:
        raise ConfigError(msg)


def _choice(name: str, value: str, allowed: tuple[str, ...]) -> None:
    _check(value in allowed, f"{name} = {show(value)}: expected one of {', '.join(allowed)}")


def _positive(name: str, value: float) -> None:
    _check(value > 0, f"{name} = {value!r}: must be > 0")


def _non_negative(name: str, value: float, unit: str = "") -> None:
    _check(value >= 0, f"{name} = {value!r}: must be >= 0" + (f" ({unit})" if unit else ""))


def _fraction(name: str, value: float) -> None:
    _check(0.0 <= value <= 1.0, f"{name} = {value!r}: must be in [0, 1]")


# Every int field but physics.condim (one of 3, 4, 6): its range, checked first, so no later
# check or message meets an integer of a thousand digits.
INT_RANGES = {
    "world.num_steps": (1, INT32_MAX),
    "physics.iterations": (1, INT32_MAX),
    "physics.ls_iterations": (1, INT32_MAX),
    "controller.control_substeps": (1, INT32_MAX),
    "fitness.replicas": (1, INT32_MAX),
    "ga.population_size": (2, INT32_MAX),
    "ga.num_generations": (1, INT32_MAX),
    "ga.initial_blocks": (1, 15),
    "controller.max_lift_blocks": (1, 15),
    "refine.elites": (0, INT32_MAX),
    "refine.pairs": (1, INT32_MAX),
    "run.seed": (0, SEED_MAX),
    "run.checkpoint_every": (1, INT32_MAX),
    "run.num_threads": (0, INT32_MAX),
    "print.circular_segments": (8, 1024),
}
INT_LIMIT_REASON = {INT32_MAX: "JAX's integers are 32-bit",
                    SEED_MAX: "jax.random.key keeps 32 bits of a seed"}


def _int_range(name: str, value: int, lo: int, hi: int) -> None:
    if lo <= value <= hi:
        return
    if hi in INT_LIMIT_REASON:
        bound = f">= {lo}" if value < lo else f"<= {hi} ({INT_LIMIT_REASON[hi]})"
        raise ConfigError(f"{name} = {show(value)}: must be {bound}")
    raise ConfigError(f"{name} = {show(value)}: must be in {lo}..{hi}")


def validate(cfg: Config) -> None:
    """Raises ConfigError (one message, naming the field and allowed values) for a bad config."""
    w, o, p, c, f, g, r = (
        cfg.world, cfg.object, cfg.physics, cfg.controller, cfg.fitness, cfg.ga, cfg.run,
    )
    for dotted, (lo, hi) in INT_RANGES.items():
        section, key = dotted.split(".")
        _int_range(dotted, getattr(getattr(cfg, section), key), lo, hi)
    _check(p.condim in (3, 4, 6), f"physics.condim = {show(p.condim)}: expected one of 3, 4, 6")
    _choice("object.shape", o.shape, SHAPES)
    _choice("object.size", o.size, SIZES)
    _check(len(o.angles) >= 1, "object.angles: give at least one angle")
    for name in ("timestep", "palm_radius", "palm_thickness", "palm_mass", "block_width",
                 "block_mass", "length_min", "height_min", "torque", "object_mass"):
        _positive(f"world.{name}", getattr(w, name))
    _check(w.length_max >= w.length_min,
           f"world.length_max = {w.length_max}: must be >= world.length_min ({w.length_min})")
    _check(w.height_max >= w.height_min,
           f"world.height_max = {w.height_max}: must be >= world.height_min ({w.height_min})")
    _check(w.palm_joint_range[0] < 0 < w.palm_joint_range[1],
           f"world.palm_joint_range = {list(w.palm_joint_range)}: must be [negative, positive] deg")
    _check(w.block_joint_range[0] <= 0 < w.block_joint_range[1],
           f"world.block_joint_range = {list(w.block_joint_range)}: must be [<=0, positive] deg")
    _check(w.gap_factor >= 0, f"world.gap_factor = {w.gap_factor}: must be >= 0")
    _check(w.gap_min >= 0, f"world.gap_min = {w.gap_min}: must be >= 0")
    _choice("world.gap_rule", w.gap_rule, GAP_RULES)
    _check(w.gap_fixed >= 0, f"world.gap_fixed = {w.gap_fixed}: must be >= 0")
    _choice("physics.cone", p.cone, CONES)
    _choice("physics.contact_model", p.contact_model, CONTACT_MODELS)
    _check(p.contact_model != "ode_slip" or p.cone == "elliptic",
           f"physics.cone = {p.cone!r}: physics.contact_model = 'ode_slip' needs the elliptic "
           "cone (its friction softness is set through impratio)")
    for name in ("slip", "soft_cfm"):
        _positive(f"physics.{name}", getattr(p, name))
    for name in ("linear_damping", "angular_damping"):
        _non_negative(f"physics.{name}", getattr(p, name), "1/s")
    _choice("physics.solver", p.solver, SOLVERS)
    for name in ("friction", "impratio", "tolerance", "servo_kv"):
        _positive(f"physics.{name}", getattr(p, name))
    # MuJoCo takes these negative without a word, and the hinges or contacts then gain energy
    for name in ("torsional_friction", "rolling_friction", "joint_damping", "armature"):
        _non_negative(f"physics.{name}", getattr(p, name))
    for name in ("joint_speed", "open_timeout", "lift_speed", "slide_kp"):
        _positive(f"controller.{name}", getattr(c, name))
    for name in ("lift_delay", "lift_timeout", "lift_height", "slide_kv"):
        _non_negative(f"controller.{name}", getattr(c, name))
    _choice("controller.kind", c.kind, CONTROLLER_KINDS)
    _choice("controller.initial", c.initial, CONTROLLER_STARTS)
    for name in ("speed_range", "torque_range", "lift_delay_range"):
        lo, hi = getattr(c, name)
        _check(0 <= lo <= hi, f"controller.{name} = {[lo, hi]}: must be [low, high] with "
               "0 <= low <= high")
    _check(c.speed_range[0] > 0, f"controller.speed_range = {list(c.speed_range)}: the "
           "closing speed must be > 0")
    _check(c.torque_range[0] > 0 and c.torque_range[1] <= 1,
           f"controller.torque_range = {list(c.torque_range)}: must lie in (0, 1], a fraction "
           "of the servo's stall torque")
    _positive("fitness.ground_tolerance", f.ground_tolerance)
    for name in ("lifted_height", "held_height"):
        _non_negative(f"fitness.{name}", getattr(f, name), "m")
    _non_negative("fitness.replica_angle_noise", f.replica_angle_noise, "deg")
    _non_negative("fitness.lifted_bonus", f.lifted_bonus)
    _fraction("fitness.pull", f.pull)
    _positive("fitness.pull_level", f.pull_level)
    gt = cfg.grasp_test
    _check(len(gt.pull_levels) >= 1 and all(k > 0 for k in gt.pull_levels)
           and list(gt.pull_levels) == sorted(set(gt.pull_levels)),
           f"grasp_test.pull_levels = {list(gt.pull_levels)}: give one or more forces > 0 "
           "(x the object's weight), increasing")
    for name in ("pull_ramp", "shake_amplitude", "shake_frequency", "tolerance"):
        _positive(f"grasp_test.{name}", getattr(gt, name))
    for name in ("pull_hold", "shake_duration"):
        _non_negative(f"grasp_test.{name}", getattr(gt, name), "s")
    _non_negative("fitness.replica_offset_noise", f.replica_offset_noise, "m")
    _check(0 < g.elite_fraction <= 1,
           f"ga.elite_fraction = {g.elite_fraction}: must be in (0, 1]")
    _check(g.population_size % g.num_elites == 0,
           f"ga.population_size = {g.population_size}: must be a multiple of the number of "
           f"elites ({g.num_elites} = ga.elite_fraction {g.elite_fraction} x population)")
    for name in ("mutation_rate", "removal_rate", "addition_rate", "copy_rate"):
        _fraction(f"ga.{name}", getattr(g, name))
    _check(g.mutation_scale >= 0, f"ga.mutation_scale = {g.mutation_scale}: must be >= 0")
    _fraction("ga.controller_mutation_rate", g.controller_mutation_rate)
    rf = cfg.refine
    if rf.elites:
        _check(rf.elites <= g.num_elites, f"refine.elites = {rf.elites}: must be <= the number "
               f"of elites ({g.num_elites})")
        _check(g.keep_elite, f"refine.elites = {rf.elites}: needs ga.keep_elite = true (an elite's "
               "unmutated clone is the centre its perturbations are measured from)"
               )
        room = g.clones_per_elite - 1
        _check(2 * rf.pairs + 1 <= room, f"refine.pairs = {rf.pairs}: a refined elite takes "
               f"2 x pairs + 1 = {2 * rf.pairs + 1} of its varied clones' places, but it has "
               f"{room} (ga.population_size / elites - 1)")
    _check(0 < rf.sigma <= 0.5, f"refine.sigma = {rf.sigma}: must be in (0, 0.5]")
    _check(0 < rf.learning_rate <= 1,
           f"refine.learning_rate = {rf.learning_rate}: must be in (0, 1]")
    _choice("run.backend", r.backend, BACKEND_CHOICES)
    pr = cfg.print
    for name in ("servo_length", "servo_width", "servo_height", "pin_diameter",
                 "knuckle_radius", "knuckle_width", "wall", "density"):
        _positive(f"print.{name}", getattr(pr, name))
    for name in ("servo_clearance", "pin_clearance", "hinge_clearance"):
        _non_negative(f"print.{name}", getattr(pr, name), "m")
    _check(pr.circular_segments % 4 == 0, f"print.circular_segments = {pr.circular_segments}: "
           "must be a multiple of 4 (a cylinder's extent is then exact)")
    hole = pr.pin_diameter / 2 + pr.pin_clearance
    _check(pr.knuckle_radius >= hole + pr.wall,
           f"print.knuckle_radius = {pr.knuckle_radius}: must be >= the pin hole's radius + wall "
           f"({hole + pr.wall:.6g} m), or the knuckle's wall around the pin is too thin")
    _check("\0" not in r.out_dir,
           f"run.out_dir = {show(r.out_dir)}: a folder name cannot hold a NUL character")


try:  # on import: the default file has no section Config lacks, and its values are valid
    from_dict(_DEFAULTS)
except ConfigError as e:
    raise ConfigError(f"{DEFAULT_CONFIG}: {e}") from None


def parse_sets(items) -> dict[str, str]:
    """{'ga.population_size': '20'} from ['ga.population_size=20'] (the CLI's `--set`);
    ConfigError if one is malformed. The values are checked when the overrides are applied."""
    overrides = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip() or "." not in key:
            raise ConfigError(f"--set {item!r}: expected SECTION.KEY=VALUE, "
                              "e.g. --set ga.population_size=20")
        overrides[key.strip()] = value.strip()
    return overrides


def load_config(
    path: str | Path | None = None, overrides: dict[str, Any] | None = None
) -> Config:
    """Loads `path` (default `configs/default.toml`), applies dotted overrides, validates."""
    path = Path(path) if path is not None else DEFAULT_CONFIG
    cfg = from_dict(read_toml(path))
    return cfg.with_overrides(overrides) if overrides else cfg
