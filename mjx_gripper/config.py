"""Typed, validated configuration (SPEC.md, all sections).

Configs are TOML files in `configs/` loaded into frozen dataclasses. Every number the thesis leaves
open is marked *ours* in `configs/default.toml` with a one-line reason. This module imports neither
jax nor mujoco, so a bad value is reported before anything is compiled:

    >>> load_config(overrides={"object.shape": "cube"})
    ConfigError: object.shape = 'cube': expected one of capsule, cylinder, box, sphere
"""

from __future__ import annotations

import dataclasses
import tomllib
import typing
from pathlib import Path
from typing import Any

SHAPES = ("capsule", "cylinder", "box", "sphere")
SIZES = ("small", "medium", "large")
BACKENDS = ("auto", "mjx", "warp", "mujoco")
CONES = ("pyramidal", "elliptic")
CONTACT_MODELS = ("coulomb", "ode_slip")
GAP_RULES = ("width", "fixed")
SOLVERS = ("Newton", "CG")

CONFIG_DIR = Path(__file__).resolve().parent.parent / "configs"
DEFAULT_CONFIG = CONFIG_DIR / "default.toml"


class ConfigError(ValueError):
    """A config field has a bad value; the message names the field and what is allowed."""


@dataclasses.dataclass(frozen=True)
class WorldConfig:
    """The gripper and the world (SPEC 'The world'); SI units."""

    timestep: float = 0.0009  # s (thesis)
    num_steps: int = 4000  # physics steps per sample, 3.6 s (thesis)
    palm_radius: float = 0.05  # m (thesis: diameter 10 cm)
    palm_thickness: float = 0.005  # m
    palm_mass: float = 0.059  # kg
    block_width: float = 0.015  # m, along the hinge axis (fixed)
    block_mass: float = 0.014  # kg
    length_min: float = 0.066  # m, along the finger
    length_max: float = 0.099
    height_min: float = 0.0225  # m, radial thickness of the finger
    height_max: float = 0.03375
    palm_joint_range: tuple[float, float] = (-45.0, 90.0)  # deg, - = open (outward)
    block_joint_range: tuple[float, float] = (0.0, 30.0)  # deg
    torque: float = 0.156  # N m on a palm joint; depth d gets torque / d (ours)
    object_mass: float = 0.0152  # kg
    gap_factor: float = 1.6  # ours: palm underside starts gap_factor x object width above its top
    gap_min: float = 0.06  # ours: m, the gap is at least this
    gap_rule: str = "width"  # ours: "width" (gap_factor x width, at least gap_min) or "fixed"
    gap_fixed: float = 0.0825  # ours: m, the gap under gap_rule "fixed" (one mid-size block)


@dataclasses.dataclass(frozen=True)
class ObjectConfig:
    """Which object the hands grab (SPEC 'object', 'object sizes', 'samples')."""

    shape: str = "sphere"
    size: str = "medium"
    angles: tuple[float, ...] = (0.0, 45.0, 90.0, 135.0)  # deg about world x; sphere uses [0]


@dataclasses.dataclass(frozen=True)
class PhysicsConfig:
    """MuJoCo settings standing in for ODE's contact model (docs/physics.md says why)."""

    friction: float = 1.5  # sliding friction of every contact pair
    torsional_friction: float = 0.005
    rolling_friction: float = 0.0001
    condim: int = 4  # 3 = sliding only; 4 adds torsional friction
    cone: str = "elliptic"
    impratio: float = 10.0
    solver: str = "Newton"
    iterations: int = 50
    ls_iterations: int = 50
    tolerance: float = 1e-8  # MuJoCo's default; the solver stops when its improvement is below
    solref: tuple[float, float] = (0.005, 1.0)
    solimp: tuple[float, float, float, float, float] = (0.95, 0.99, 0.001, 0.5, 2.0)
    finger_finger_contacts: bool = False  # ours: 5 slots 72 deg apart; off for speed (NOTES-MJX)
    block_ground_contacts: bool = True  # fingertips can jam on the ground, as in the thesis
    tip_proxy: bool = True  # ours: block-ground contact through a sphere at each block's tip
    joint_damping: float = 0.002  # N m s/rad on each hinge: ODE's angular damping stand-in
    armature: float = 1e-5  # kg m^2 on each hinge, numerical stiffening
    servo_kv: float = 0.5  # N m s/rad, velocity servo gain (ODE motor: target speed, capped torque)
    # The thesis's ODE world (configs/thesis.toml; derivations in docs/physics.md, code in ode.py)
    contact_model: str = "coulomb"  # or "ode_slip": unbounded friction with force-dependent slip
    slip: float = 150.0  # m/(s N), ode_slip: tangential slip speed per newton of friction force
    soft_cfm: float = 1e-5  # s/kg, ode_slip: ODE's contact constraint force mixing
    linear_damping: float = 0.0  # 1/s, every body's linear velocity decays at this rate (ODE)
    angular_damping: float = 0.0  # 1/s, every body's angular velocity decays at this rate (ODE)


@dataclasses.dataclass(frozen=True)
class ControllerConfig:
    """The thesis's script (SPEC 'The script'), timed in control periods."""

    control_substeps: int = 10  # physics steps per control decision (9 ms)
    joint_speed: float = 3.0  # rad/s, velocity target when opening/closing
    open_tolerance: float = 2.0  # deg, a palm joint this close to -45 counts as open
    open_timeout: float = 0.5  # s, the object appears by then even if the hand is not open
    lift_speed: float = 0.05  # m/s (ours)
    lift_delay: float = 0.3  # s after first block-object contact before the lift (ours)
    lift_timeout: float = 1.5  # s after the object appears: lift anyway (ours)
    lift_height: float = 0.15  # m, the slide stops after lifting this far (ours)
    slide_kp: float = 2000.0  # N/m, the slide's position servo
    slide_kv: float = 60.0  # N s/m


@dataclasses.dataclass(frozen=True)
class FitnessConfig:
    """Thesis eq. 3 and the outcome thresholds used for judging (SPEC 'Fitness', 'Judging')."""

    ground_free_bonus: float = 0.1  # per step with the object off the ground
    ground_tolerance: float = 0.002  # m, lowest point this close to z=0 counts as touching
    lifted_height: float = 0.02  # m, max height gain that counts as 'lifted' (ours)
    held_height: float = 0.02  # m, final height gain that counts as 'held' (ours)
    unstable_fitness: float = -1000.0  # fitness of a sample whose simulation blew up
    replicas: int = 1  # ours: K noisy replicas per training sample, fitness their mean; 1 =
    # the thesis's single noise-free trial (samples.fitness_samples: noise drawn once per run)
    replica_angle_noise: float = 1.0  # deg, a replica's rotation about x is U(0, this) (thesis)
    replica_offset_noise: float = 0.001  # m, its horizontal offset is U(0, this) (thesis)


@dataclasses.dataclass(frozen=True)
class GAConfig:
    """The genetic algorithm (SPEC 'The genetic algorithm')."""

    population_size: int = 100
    num_generations: int = 250
    elite_fraction: float = 0.1  # the 10 best of 100 are each cloned 10 times
    keep_elite: bool = True  # ours: one clone of each elite stays unmutated
    initial_blocks: int = 3
    mutation_rate: float = 0.10  # per block: length or height redrawn within bounds
    removal_rate: float = 0.04  # per block, with the blocks below it
    addition_rate: float = 0.10  # per slot, when the finger has fewer than 3 blocks
    copy_rate: float = 0.04  # per empty slot: copy an existing finger into it
    mutation_scale: float = 0.5  # ours: redraw as min * (1 + scale * r), as in generation 0
    crossover: bool = False  # off by default, as in the thesis

    @property
    def num_elites(self) -> int:
        return max(1, round(self.population_size * self.elite_fraction))

    @property
    def clones_per_elite(self) -> int:
        return self.population_size // self.num_elites


@dataclasses.dataclass(frozen=True)
class RunConfig:
    """Where and how a run executes."""

    seed: int = 0
    backend: str = "auto"  # auto: Warp, else MJX, on a GPU; MuJoCo C on a CPU (evaluation.py)
    out_dir: str = "runs"
    checkpoint_every: int = 1  # generations
    num_threads: int = 0  # MuJoCo C backend threads, 0 = one per core
    warp_fused: bool = False  # MuJoCo Warp: a control period's steps in one call (warp_period.py)
    reuse_fitness: bool = True  # ours: a hand identical to one of the last generation is not
    # simulated again; it takes that hand's outcomes (evolve.RunSession)


@dataclasses.dataclass(frozen=True)
class Config:
    world: WorldConfig = WorldConfig()
    object: ObjectConfig = ObjectConfig()
    physics: PhysicsConfig = PhysicsConfig()
    controller: ControllerConfig = ControllerConfig()
    fitness: FitnessConfig = FitnessConfig()
    ga: GAConfig = GAConfig()
    run: RunConfig = RunConfig()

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


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return repr(v)


def _set_dotted(raw: dict, dotted: str, value: Any) -> None:
    section, _, key = dotted.partition(".")
    if section not in raw or not key:
        raise ConfigError(
            f"{dotted}: unknown setting; sections are {', '.join(raw)} (write section.key)"
        )
    if key not in raw[section]:
        raise ConfigError(
            f"{dotted}: unknown key in [{section}]; expected one of {', '.join(raw[section])}"
        )
    raw[section][key] = value


def _coerce(name: str, value: Any, hint: Any) -> Any:
    """Converts a TOML/CLI value to the field's type, or raises ConfigError naming the field."""
    origin = typing.get_origin(hint)
    if origin is tuple:
        args = typing.get_args(hint)
        if isinstance(value, str):
            value = [v for v in value.replace("[", "").replace("]", "").split(",") if v.strip()]
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{name} = {value!r}: expected a list")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(name, v, args[0]) for v in value)
        if len(value) != len(args):
            raise ConfigError(f"{name} = {value!r}: expected {len(args)} values")
        return tuple(_coerce(name, v, a) for v, a in zip(value, args, strict=True))
    if hint is bool:
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.lower() in ("true", "false", "1", "0", "yes", "no"):
            return value.lower() in ("true", "1", "yes")
        raise ConfigError(f"{name} = {value!r}: expected true or false")
    if hint is int:
        if isinstance(value, bool):
            raise ConfigError(f"{name} = {value!r}: expected an integer")
        try:
            f = float(value)
        except (TypeError, ValueError):
            raise ConfigError(f"{name} = {value!r}: expected an integer") from None
        if f != int(f):
            raise ConfigError(f"{name} = {value!r}: expected an integer")
        return int(f)
    if hint is float:
        if isinstance(value, bool):
            raise ConfigError(f"{name} = {value!r}: expected a number")
        try:
            return float(value)
        except (TypeError, ValueError):
            raise ConfigError(f"{name} = {value!r}: expected a number") from None
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"{name} = {value!r}: expected a string")
        return value
    raise TypeError(f"unsupported config type {hint!r} for {name}")


def from_dict(raw: dict[str, dict[str, Any]]) -> Config:
    """Builds and validates a Config from nested dicts; unknown keys are errors."""
    sections = {}
    hints_cfg = typing.get_type_hints(Config)
    for section, values in raw.items():
        if section not in hints_cfg:
            raise ConfigError(
                f"[{section}]: unknown section; expected one of {', '.join(hints_cfg)}"
            )
        cls = hints_cfg[section]
        hints = typing.get_type_hints(cls)
        kwargs = {}
        for key, value in values.items():
            if key not in hints:
                raise ConfigError(
                    f"{section}.{key}: unknown key; expected one of {', '.join(hints)}"
                )
            kwargs[key] = _coerce(f"{section}.{key}", value, hints[key])
        sections[section] = cls(**kwargs)
    cfg = Config(**sections)
    validate(cfg)
    return cfg


def _check(cond: bool, msg: str) -> None:
    if not cond:
        raise ConfigError(msg)


def _choice(name: str, value: str, allowed: tuple[str, ...]) -> None:
    _check(value in allowed, f"{name} = {value!r}: expected one of {', '.join(allowed)}")


def _positive(name: str, value: float) -> None:
    _check(value > 0, f"{name} = {value!r}: must be > 0")


def _fraction(name: str, value: float) -> None:
    _check(0.0 <= value <= 1.0, f"{name} = {value!r}: must be in [0, 1]")


def validate(cfg: Config) -> None:
    """Raises ConfigError (one message, naming the field and allowed values) for a bad config."""
    w, o, p, c, f, g, r = (
        cfg.world, cfg.object, cfg.physics, cfg.controller, cfg.fitness, cfg.ga, cfg.run,
    )
    _choice("object.shape", o.shape, SHAPES)
    _choice("object.size", o.size, SIZES)
    _check(len(o.angles) >= 1, "object.angles: give at least one angle")
    for name in ("timestep", "palm_radius", "palm_thickness", "palm_mass", "block_width",
                 "block_mass", "length_min", "height_min", "torque", "object_mass"):
        _positive(f"world.{name}", getattr(w, name))
    _check(w.num_steps >= 1, f"world.num_steps = {w.num_steps}: must be >= 1")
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
        _check(getattr(p, name) >= 0,
               f"physics.{name} = {getattr(p, name)!r}: must be >= 0 (1/s)")
    _choice("physics.solver", p.solver, SOLVERS)
    _check(p.condim in (3, 4, 6), f"physics.condim = {p.condim}: expected one of 3, 4, 6")
    for name in ("friction", "impratio", "tolerance"):
        _positive(f"physics.{name}", getattr(p, name))
    _check(p.iterations >= 1, f"physics.iterations = {p.iterations}: must be >= 1")
    _check(p.ls_iterations >= 1, f"physics.ls_iterations = {p.ls_iterations}: must be >= 1")
    _check(c.control_substeps >= 1,
           f"controller.control_substeps = {c.control_substeps}: must be >= 1")
    for name in ("joint_speed", "open_timeout", "lift_speed", "lift_timeout", "slide_kp"):
        _positive(f"controller.{name}", getattr(c, name))
    _check(c.lift_delay >= 0, f"controller.lift_delay = {c.lift_delay}: must be >= 0")
    _positive("fitness.ground_tolerance", f.ground_tolerance)
    _check(f.replicas >= 1, f"fitness.replicas = {f.replicas}: must be an integer >= 1")
    _check(f.replica_angle_noise >= 0,
           f"fitness.replica_angle_noise = {f.replica_angle_noise}: must be >= 0 (deg)")
    _check(f.replica_offset_noise >= 0,
           f"fitness.replica_offset_noise = {f.replica_offset_noise}: must be >= 0 (m)")
    _check(g.population_size >= 2, f"ga.population_size = {g.population_size}: must be >= 2")
    _check(g.num_generations >= 1, f"ga.num_generations = {g.num_generations}: must be >= 1")
    _check(0 < g.elite_fraction <= 1,
           f"ga.elite_fraction = {g.elite_fraction}: must be in (0, 1]")
    _check(g.population_size % g.num_elites == 0,
           f"ga.population_size = {g.population_size}: must be a multiple of the number of "
           f"elites ({g.num_elites} = elite_fraction {g.elite_fraction} x population)")
    _check(1 <= g.initial_blocks <= 15,
           f"ga.initial_blocks = {g.initial_blocks}: must be in 1..15")
    for name in ("mutation_rate", "removal_rate", "addition_rate", "copy_rate"):
        _fraction(f"ga.{name}", getattr(g, name))
    _check(g.mutation_scale >= 0, f"ga.mutation_scale = {g.mutation_scale}: must be >= 0")
    _choice("run.backend", r.backend, BACKENDS)
    _check(r.seed >= 0, f"run.seed = {r.seed}: must be >= 0")
    _check(r.checkpoint_every >= 1,
           f"run.checkpoint_every = {r.checkpoint_every}: must be >= 1")
    _check(r.num_threads >= 0, f"run.num_threads = {r.num_threads}: must be >= 0")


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
    if not path.exists():
        raise ConfigError(f"config file {path} does not exist")
    with open(path, "rb") as fh:
        try:
            raw = tomllib.load(fh)
        except tomllib.TOMLDecodeError as e:
            raise ConfigError(f"{path}: not valid TOML ({e})") from None
    cfg = from_dict(raw)
    return cfg.with_overrides(overrides) if overrides else cfg
