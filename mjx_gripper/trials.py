"""The trial sets of the robustness scenarios (docs/design.md, 'Robustness scenarios'): the
thesis's five (ch. 5) and two grasp tests of ours; their names, and for each the object worlds
and noisy placements to try.

Every trial places the object with the thesis's noise (`samples.with_noise`): a rotation about
world x of U(0, 1 deg) and a horizontal offset of U(0, 1 mm) in a uniformly random direction,
drawn from an explicit seed (one independent stream per scenario, so a scenario's trials do not
depend on which other scenarios run). Spheres get position noise only, as in the thesis.

1. `angles`: the training angles (0, 45, 90, 135 deg; the sphere: 0), `trials` noisy trials each.
2. `solids`: the other three shapes at the same size, their training angles x `trials` each.
3. `random_angles`: `trials` angles drawn from U[0, 360) deg about x, reported in 30 deg bins.
4. `size_increments`: `num_sizes` object sizes evenly from the shape's small size to its large
   size, both included (*ours*: the thesis's increment (large - small) / 100 reaches one end
   only), each in the training angles, reported in `num_groups` groups of consecutive sizes.
   Only the object changes: the palm starts the configured size's gap above the object's top,
   as in the hand's own training world.
5. `sizes`: the same shape in the other two sizes, each in its own world (that size's start
   height, as hands evolved for that size saw it), training angles x `trials`.

Two more (*ours*), the grasp tests after the episode (grasp_tests.py, config `[grasp_test]`):

6. `pull`: the training angles x `trials` noisy placements, each pulled in the six directions of
   `grasp_tests.DIRECTIONS` (up, down, +x, -x, +y, -y) at every level of
   `grasp_test.pull_levels` (k x the object's weight): one world per placement x direction x
   level, all in one TrialSet (one batched evaluation). Groups: the direction; per trial the
   columns placement (the (angle, trial) index), direction and k. A placement's result per
   direction is the largest k survived with every lower level survived too
   (`grasp_tests.largest_held`; tables.py).
7. `shake`: the training angles x `trials` noisy trials, each shaken vertically with amplitude
   `grasp_test.shake_amplitude` (groups: the angle in deg, as scenario 1).

The grasp tests have their own, smaller defaults (`DEFAULT_GRASP_TRIALS`, used by
`scenario_trials`): a pull trial is 6 x len(pull_levels) worlds (48 with the default ladder),
each running the test's 0.5 s after the episode, so the thesis's 100 trials per angle would be
19,200 worlds for a four-angle object: 5 trials per angle (960 worlds for four angles, 240 for
the sphere) costs about as much as scenario 2 at 100 trials. A shake trial is one world (1 s
after the episode): 20 per angle. Both are capped at the run's `trials`, so a quick `--trials 2`
stays quick.

`build_trials(name, cfg, ...)` gives a scenario's `TrialSet`s, one per object world (each run as
one batched evaluation by scenarios.py). Pure numpy: importing this module, as the CLI does for
its choices, loads neither jax nor mujoco.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np

from .config import SHAPES, SIZES, Config
from .grasp_tests import DIRECTION_NAMES, direction_vectors
from .objects import SIZE_FACTOR
from .samples import Samples, make_samples, with_noise

# appended, never reordered: a scenario's noise stream is its index here (scenario_rng)
SCENARIOS = ("angles", "solids", "random_angles", "size_increments", "sizes", "pull", "shake")
GRASP_SCENARIOS = ("pull", "shake")  # the grasp tests after the episode (grasp_tests.py)
SCENARIO_TITLES = {
    "angles": "1. Angles: training angles with noise",
    "solids": "2. Different solids, same size",
    "random_angles": "3. Random angles in [0, 360) deg",
    "size_increments": "4. Size increments, small to large",
    "sizes": "5. Different sizes of the same shape",
    "pull": "6. Pull: a force on the held object, six directions x force levels",
    "shake": "7. Shake: the wrist shaken vertically",
}
DEFAULT_TRIALS = 100  # thesis: 100 trials per angle, 100 random angles, 100 sizes
DEFAULT_GROUPS = 10  # thesis: the 100 sizes in groups of ten
# ours: trials per angle of the grasp tests (module doc: a pull trial is 48 worlds, a shake
# trial one world running 1 s longer than scenario 1's), each capped at the run's `trials`
DEFAULT_GRASP_TRIALS = {"pull": 5, "shake": 20}
ANGLE_BIN_DEG = 30.0  # ours: random angles are reported in 12 bins of 30 deg
MAX_ANGLE_NOISE_DEG = 1.0  # thesis: rotation noise U(0, 1 deg) about x
MAX_OFFSET_NOISE = 0.001  # thesis: position noise U(0, 1 mm)


@dataclasses.dataclass(frozen=True)
class TrialSet:
    """S trials in one object world, run as one batched evaluation."""

    cfg: Config  # the world: object shape and size (and everything else) of these trials
    samples: Samples  # S object placements (noise included)
    group: np.ndarray  # str[S], the reporting group of each trial
    columns: dict[str, np.ndarray]  # extra per-trial columns ([S] each, numbers or str), e.g.
    # size_factor, the pull's direction
    group_columns: dict[str, dict[str, Any]]  # extra columns of each group's row

    @property
    def num_trials(self) -> int:
        return self.samples.num_samples


def scenario_rng(seed: int, scenario: str) -> np.random.Generator:
    """The noise stream of one scenario: independent of the other scenarios, fixed by seed."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), SCENARIOS.index(scenario)]))


def world_config(cfg: Config, shape: str | None = None, size: str | None = None) -> Config:
    """cfg with another object shape and/or size (everything else, angles included, kept)."""
    obj = dataclasses.replace(cfg.object, shape=shape or cfg.object.shape,
                              size=size or cfg.object.size)
    return cfg.replace(object=obj)


def _noisy(cfg: Config, samples: Samples, rng: np.random.Generator) -> Samples:
    """The thesis's trial noise; spheres get position noise only."""
    return with_noise(samples, rng, MAX_ANGLE_NOISE_DEG, MAX_OFFSET_NOISE,
                      rotate=cfg.object.shape != "sphere")


def training_angles(cfg: Config) -> np.ndarray:
    """The training angles of cfg's object, deg (float64; the sphere has one sample)."""
    angles = cfg.object.angles[:1] if cfg.object.shape == "sphere" else cfg.object.angles
    return np.asarray(angles, np.float64)  # as samples.training_samples, without float32


def _training_trials(cfg: Config, trials: int, rng: np.random.Generator,
                     group: Callable[[float], str] | None = None) -> TrialSet:
    """`trials` noisy trials at each training angle of cfg's object (sphere: one angle)."""
    nominal = np.repeat(training_angles(cfg), trials)
    samples = _noisy(cfg, make_samples(np.deg2rad(nominal)), rng)
    labels = np.array([group(a) if group else cfg.object.shape for a in nominal])
    return TrialSet(cfg, samples, labels, {"nominal_angle_deg": nominal}, {})


def _angle_label(a: float) -> str:
    return f"{a:g}"


def angle_trials(cfg: Config, trials: int = DEFAULT_TRIALS, seed: int = 0) -> list[TrialSet]:
    """Scenario 1: each training angle `trials` times with noise (groups: the angle in deg)."""
    ts = _training_trials(cfg, trials, scenario_rng(seed, "angles"), _angle_label)
    extra = {_angle_label(a): {"angle_deg": float(a)} for a in training_angles(cfg)}
    return [dataclasses.replace(ts, group_columns=extra)]


def solid_trials(cfg: Config, trials: int = DEFAULT_TRIALS, seed: int = 0) -> list[TrialSet]:
    """Scenario 2: the other three shapes at the same size, training angles x `trials` each
    (groups: the shape). One TrialSet (one compiled world) per shape."""
    rng = scenario_rng(seed, "solids")
    return [_training_trials(world_config(cfg, shape=s), trials, rng)
            for s in SHAPES if s != cfg.object.shape]


def random_angle_trials(cfg: Config, trials: int = DEFAULT_TRIALS,
                        seed: int = 0) -> list[TrialSet]:
    """Scenario 3: `trials` angles U[0, 360) deg with noise (groups: 30 deg bins)."""
    rng = scenario_rng(seed, "random_angles")
    angle = rng.uniform(0.0, 2 * np.pi, trials)
    samples = _noisy(cfg, make_samples(angle), rng)
    deg = np.rad2deg(samples.angle.astype(np.float64)) % 360.0
    lo = np.floor(deg / ANGLE_BIN_DEG) * ANGLE_BIN_DEG
    labels = np.array([f"{a:03.0f}-{a + ANGLE_BIN_DEG:03.0f}" for a in lo])
    extra = {f"{a:03.0f}-{a + ANGLE_BIN_DEG:03.0f}": {"angle_lo": float(a),
                                                      "angle_hi": float(a + ANGLE_BIN_DEG)}
             for a in np.arange(0.0, 360.0, ANGLE_BIN_DEG)}  # in angle order: the rows' order
    return [TrialSet(cfg, samples, labels, {}, extra)]


def size_factors(num_sizes: int = DEFAULT_TRIALS) -> np.ndarray:
    """The sizes of scenario 4, relative to the large object: small (0.5) to large (1.0)."""
    return np.linspace(SIZE_FACTOR["small"], SIZE_FACTOR["large"], num_sizes)


def size_increment_trials(cfg: Config, num_sizes: int = DEFAULT_TRIALS, seed: int = 0,
                          num_groups: int = DEFAULT_GROUPS) -> list[TrialSet]:
    """Scenario 4: `num_sizes` sizes from small to large, each in the training angles with
    noise; groups of consecutive sizes ('01'..'10'; fewer if there are fewer sizes than
    groups). Scale is relative to cfg's size."""
    if num_groups < 1 or num_sizes < 1:
        raise ValueError(f"size increments: num_sizes = {num_sizes} and num_groups = "
                         f"{num_groups} must be >= 1")
    num_groups = min(num_groups, num_sizes)
    rng = scenario_rng(seed, "size_increments")
    factors = size_factors(num_sizes)
    angles = training_angles(cfg)
    s = angles.shape[0]
    factor = np.repeat(factors, s)
    scale = factor / SIZE_FACTOR[cfg.object.size]
    nominal = np.tile(angles, num_sizes)
    samples = _noisy(cfg, make_samples(np.deg2rad(nominal), scale=scale), rng)
    group_of_size = np.arange(num_sizes) * num_groups // num_sizes
    width = len(str(num_groups))
    labels = np.array([f"{g + 1:0{width}d}" for g in np.repeat(group_of_size, s)])
    extra = {}
    for g in range(num_groups):
        f = factors[group_of_size == g]
        extra[f"{g + 1:0{width}d}"] = {"size_lo": float(f.min()), "size_hi": float(f.max())}
    return [TrialSet(cfg, samples, labels, {"nominal_angle_deg": nominal, "size_factor": factor},
                     extra)]


def size_trials(cfg: Config, trials: int = DEFAULT_TRIALS, seed: int = 0) -> list[TrialSet]:
    """Scenario 5: the same shape in the other two sizes (each its own world), training
    angles x `trials` with noise (groups: the size)."""
    rng = scenario_rng(seed, "sizes")
    out = []
    for size in SIZES:
        if size == cfg.object.size:
            continue
        ts = _training_trials(world_config(cfg, size=size), trials, rng,
                              lambda _a, size=size: size)
        out.append(ts)
    return out


def with_pulls(samples: Samples, levels) -> Samples:
    """Each of S samples pulled in every direction of grasp_tests.DIRECTIONS at every level
    (x the object's weight): S x D x L samples, sample-major, then direction, then level (the
    same pose for all of a sample's pulls)."""
    levels = np.asarray(levels, np.float64)
    units = direction_vectors()  # [D, 3]
    per = len(units) * len(levels)
    pull = np.tile((units[:, None, :] * levels[None, :, None]).reshape(per, 3),
                   (samples.num_samples, 1))
    return make_samples(*(np.repeat(np.asarray(x), per, axis=0)
                          for x in (samples.angle, samples.offset, samples.scale)), pull=pull)


def pull_trials(cfg: Config, trials: int = DEFAULT_GRASP_TRIALS["pull"],
                seed: int = 0) -> list[TrialSet]:
    """Scenario 6: `trials` noisy placements per training angle, each pulled in every direction
    of grasp_tests.DIRECTIONS at every level of cfg.grasp_test.pull_levels (groups: the
    direction). Trial ((a * trials + t) * D + d) * L + l is placement a * trials + t, direction
    d, level l: every direction and level of a placement sees the same pose."""
    placements = _training_trials(cfg, trials, scenario_rng(seed, "pull"))
    n = placements.num_trials
    levels = np.asarray(cfg.grasp_test.pull_levels, np.float64)
    samples = with_pulls(placements.samples, levels)
    per = samples.num_samples // n  # worlds per placement
    direction = np.tile(np.repeat(np.array(DIRECTION_NAMES), len(levels)), n)
    columns = {"nominal_angle_deg": np.repeat(placements.columns["nominal_angle_deg"], per),
               "placement": np.repeat(np.arange(n), per), "direction": direction,
               "k": np.tile(levels, n * len(DIRECTION_NAMES))}
    extra = {name: {"pull_x": float(u[0]), "pull_y": float(u[1]), "pull_z": float(u[2])}
             for name, u in zip(DIRECTION_NAMES, direction_vectors(), strict=True)}
    return [TrialSet(cfg, samples, direction.copy(), columns, extra)]


def shake_trials(cfg: Config, trials: int = DEFAULT_GRASP_TRIALS["shake"],
                 seed: int = 0) -> list[TrialSet]:
    """Scenario 7: each training angle `trials` times with noise, shaken vertically with
    amplitude cfg.grasp_test.shake_amplitude (groups: the angle in deg)."""
    ts = _training_trials(cfg, trials, scenario_rng(seed, "shake"), _angle_label)
    amplitude = np.full(ts.num_trials, cfg.grasp_test.shake_amplitude)
    extra = {_angle_label(a): {"angle_deg": float(a)} for a in training_angles(cfg)}
    return [dataclasses.replace(ts, samples=ts.samples._replace(
        shake=amplitude.astype(np.float32)), columns={**ts.columns, "shake_mm": amplitude * 1e3},
        group_columns=extra)]


def scenario_trials(name: str, trials: int = DEFAULT_TRIALS,
                    grasp_trials: int | None = None) -> int:
    """The trials per angle scenario `name` runs when a run asks for `trials`: `trials`, except
    the grasp tests: `grasp_trials` if given, else DEFAULT_GRASP_TRIALS capped at `trials`."""
    if name not in GRASP_SCENARIOS:
        return trials
    return grasp_trials if grasp_trials is not None else min(trials,
                                                             DEFAULT_GRASP_TRIALS[name])


def build_trials(name: str, cfg: Config, trials: int = DEFAULT_TRIALS, seed: int = 0,
                 num_sizes: int | None = None, num_groups: int = DEFAULT_GROUPS
                 ) -> list[TrialSet]:
    """The TrialSets of scenario `name` (one per object world)."""
    if name == "angles":
        return angle_trials(cfg, trials, seed)
    if name == "solids":
        return solid_trials(cfg, trials, seed)
    if name == "random_angles":
        return random_angle_trials(cfg, trials, seed)
    if name == "size_increments":
        return size_increment_trials(cfg, num_sizes or trials, seed, num_groups)
    if name == "sizes":
        return size_trials(cfg, trials, seed)
    if name == "pull":
        return pull_trials(cfg, trials, seed)
    if name == "shake":
        return shake_trials(cfg, trials, seed)
    raise ValueError(f"scenario {name!r}: expected one of {', '.join(SCENARIOS)}")
