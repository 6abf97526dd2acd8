"""The thesis's five robustness scenarios (SPEC 'Judging an evolved hand'; thesis ch. 5).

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

Each scenario x object is ONE batched evaluation (hundreds of trials in one `Evaluator` call).
The object scale of scenario 4 is a batched model field for the sphere, capsule and box; the
cylinder is a mesh whose vertices are fixed when the model compiles (MJX treats them as static),
so for the cylinder each distinct size gets its own compiled superset (`ScaledMeshRollout`).
That path always runs on MuJoCo C (compiles take milliseconds there; on MJX each size would be
a new XLA compile of the rollout); its rows say `backend = mujoco`.

`run_robustness(run_dir)` judges a run's best hand in all five and writes
`<run_dir>/robustness/<scenario>.csv` (one row per group), `<scenario>_trials.csv` (one row per
trial), `<scenario>.png` and `summary.json`.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import time
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .config import SHAPES, SIZES, Config, load_config
from .fitness import CLASS_NAMES, Outcome, classify
from .io import atomic
from .judging import class_counts
from .samples import Samples, make_samples, with_noise, without_replicas

if TYPE_CHECKING:
    from .genome import Genome

# Object sizes relative to the large one (scene.SIZE_FACTOR; repeated here so that importing
# this module, as the CLI does for its choices, loads neither jax nor mujoco).
SIZE_FACTOR = {"large": 1.0, "medium": 0.75, "small": 0.5}

SCENARIOS = ("angles", "solids", "random_angles", "size_increments", "sizes")
SCENARIO_TITLES = {
    "angles": "1. Angles: training angles with noise",
    "solids": "2. Different solids, same size",
    "random_angles": "3. Random angles in [0, 360) deg",
    "size_increments": "4. Size increments, small to large",
    "sizes": "5. Different sizes of the same shape",
}
DEFAULT_TRIALS = 100  # thesis: 100 trials per angle, 100 random angles, 100 sizes
DEFAULT_GROUPS = 10  # thesis: the 100 sizes in groups of ten
ANGLE_BIN_DEG = 30.0  # ours: random angles are reported in 12 bins of 30 deg
MAX_ANGLE_NOISE_DEG = 1.0  # thesis: rotation noise U(0, 1 deg) about x
MAX_OFFSET_NOISE = 0.001  # thesis: position noise U(0, 1 mm)
ROBUSTNESS_DIR = "robustness"

GROUP_FIELDS = ("scenario", "group", "shape", "size", "trials", "hold", "drop", "fail",
                "unstable", "success_rate", "drop_rate", "fail_rate", "credit", "backend")
TRIAL_FIELDS = ("scenario", "group", "shape", "size", "trial", "nominal_angle_deg", "angle_deg",
                "offset_x_mm", "offset_y_mm", "scale", "size_factor", "outcome",
                "max_height_cm", "final_height_cm", "fitness", "unstable")


@dataclasses.dataclass(frozen=True)
class TrialSet:
    """S trials in one object world, run as one batched evaluation."""

    cfg: Config  # the world: object shape and size (and everything else) of these trials
    samples: Samples  # S object placements (noise included)
    group: np.ndarray  # str[S], the reporting group of each trial
    columns: dict[str, np.ndarray]  # extra per-trial columns ([S] each), e.g. size_factor
    group_columns: dict[str, dict[str, Any]]  # extra columns of each group's row

    @property
    def num_trials(self) -> int:
        return self.samples.num_samples


@dataclasses.dataclass(frozen=True)
class ScenarioResult:
    """One scenario's tables: a row per group and a row per trial."""

    name: str
    groups: list[dict[str, Any]]
    trials: list[dict[str, Any]]
    seconds: float

    def overall(self) -> dict[str, Any]:
        """All the scenario's trials pooled: counts and rates."""
        codes = {v: k for k, v in CLASS_NAMES.items()}
        return class_counts(np.array([codes[t["outcome"]] for t in self.trials], np.int8))


# ------------------------------------------------------------------------ building trials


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
    extra = {f"{a:03.0f}-{a + ANGLE_BIN_DEG:03.0f}": {"angle_lo": a, "angle_hi": a + ANGLE_BIN_DEG}
             for a in np.arange(0.0, 360.0, ANGLE_BIN_DEG)}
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
    raise ValueError(f"scenario {name!r}: expected one of {', '.join(SCENARIOS)}")


# ------------------------------------------------------------------------------ evaluation


class ScaledMeshRollout:
    """MuJoCo C rollout of a mesh object (the cylinder) at per-world sizes.

    Each distinct scale gets its own compiled superset, the object mesh's vertices scaled (the
    same prism `scene.build_spec` makes, so scale 1 is the configured model exactly); every
    world then gets its hand applied to the superset of its scale, and all worlds run in one
    `mujoco.rollout` batch. The script and fitness take the object's half sizes from the
    configured size times the scale, as for the batched shapes.
    """

    def __init__(self, cfg: Config, num_threads: int = 0):
        from .mujoco_c import MujocoRollout

        self.cfg = cfg
        self._rollout = MujocoRollout(cfg, num_threads)
        self.idx = self._rollout.idx
        self._supersets: dict[float, Any] = {}

    def superset(self, scale: float):
        """The superset MjModel (with touch sensors) whose object mesh is `scale` x its size."""
        from .mujoco_c import build_spec_c

        key = float(np.float32(scale))
        m = self._supersets.get(key)
        if m is None:
            spec = build_spec_c(self.cfg)
            mesh = spec.mesh(self.cfg.object.shape)
            vert = np.asarray(mesh.uservert, np.float64)
            mesh.uservert = (vert * key).tolist()
            m = spec.compile()
            if (m.nq, m.nv, m.nu, m.nsensor) != (self._rollout.m.nq, self._rollout.m.nv,
                                                 self._rollout.m.nu, self._rollout.m.nsensor):
                raise RuntimeError("scaled-mesh model differs in structure from the superset")
            self._supersets[key] = m
        return m

    def __call__(self, active, length, height, angle, offset, scale, gap=None) -> Outcome:
        """W worlds (MujocoRollout's signature); world i's object is scale[i] x its size."""
        from .model import apply_genome_c

        active = np.asarray(active, bool)
        models = [apply_genome_c(self.superset(scale[i]), active[i], length[i], height[i], 1.0,
                                 self.cfg, self.idx)
                  for i in range(active.shape[0])]
        return self._rollout.simulate(models, self.idx, active, angle, offset, scale, gap)

    def close(self):
        self._rollout.close()


class Evaluators:
    """One Evaluator per object world (config), built on first use and closed together.

    Evaluations on MJX are padded to a power-of-two number of trials, and to at least
    `min_worlds`, so the scenarios' batches share compiled rollouts: run_robustness sets
    min_worlds to its largest batch, one compile per object world (STYLE 'Keeping compile
    time low'). MuJoCo C runs exactly the trials given.
    """

    def __init__(self, backend: str | None = None, num_threads: int = 0):
        self.backend = backend
        self.num_threads = num_threads
        self.min_worlds = 0
        self._evaluators: dict[Config, Any] = {}
        self._scaled: dict[Config, ScaledMeshRollout] = {}

    def get(self, cfg: Config):
        """The Evaluator of `cfg`'s world (run settings other than the backend ignored)."""
        from .evaluation import Evaluator

        key = world_key(cfg)
        ev = self._evaluators.get(key)
        if ev is None:
            ev = self._evaluators[key] = Evaluator(key, self.backend)
        return ev

    def evaluate(self, genome: Genome, ts: TrialSet) -> tuple[Outcome, str]:
        """The hand's outcome in every trial of `ts` ([S] fields) and the backend used."""
        scaled = ts.cfg.object.shape == "cylinder" and np.any(ts.samples.scale != 1.0)
        if scaled:
            return self._evaluate_scaled_mesh(genome, ts), "mujoco"
        ev = self.get(ts.cfg)
        samples = ts.samples
        s = samples.num_samples
        if ev.backend in ("mjx", "warp"):
            samples = _pad(samples, max(_pow2(s), self.min_worlds))
        out = ev.evaluate(genome, samples).outcome
        return Outcome(*(np.asarray(x)[:s] for x in out)), ev.backend

    def _evaluate_scaled_mesh(self, genome: Genome, ts: TrialSet) -> Outcome:
        key = world_key(ts.cfg)
        roll = self._scaled.get(key)
        if roll is None:
            roll = self._scaled[key] = ScaledMeshRollout(key, self.num_threads
                                                         or key.run.num_threads)
        s = ts.num_trials
        rep = lambda x: np.repeat(np.asarray(x)[None], s, axis=0)  # noqa: E731
        return roll(rep(genome.active), rep(genome.length), rep(genome.height),
                    ts.samples.angle, ts.samples.offset, ts.samples.scale)

    def close(self):
        for ev in self._evaluators.values():
            ev.close()
        for roll in self._scaled.values():
            roll.close()
        self._evaluators.clear()
        self._scaled.clear()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def world_key(cfg: Config) -> Config:
    """The config an Evaluator is built from: the run section reset except the backend and
    thread count, and the fitness replicas reset (seeds, output folders and the poses a run's
    fitness uses do not change the world)."""
    run = dataclasses.replace(type(cfg.run)(), backend=cfg.run.backend,
                              num_threads=cfg.run.num_threads)
    return without_replicas(cfg.replace(run=run, ga=type(cfg.ga)()))


def _pow2(n: int) -> int:
    """The smallest power of two >= n."""
    return 1 << max(0, (n - 1).bit_length())


def _pad(samples: Samples, n: int) -> Samples:
    """Samples padded to n by repeating the first one (results past S are discarded)."""
    s = samples.num_samples
    if n <= s:
        return samples
    idx = np.concatenate([np.arange(s), np.zeros(n - s, int)])
    return Samples(*(np.asarray(x)[idx] for x in samples))


def tabulate(name: str, ts: TrialSet, outcome: Outcome, backend: str,
             first_trial: int = 0) -> tuple[list[dict], list[dict]]:
    """(group rows, trial rows) of one TrialSet's outcomes."""
    cfg = ts.cfg
    classes = classify(outcome, cfg)
    unstable = np.asarray(outcome.unstable, bool)
    groups = []
    for label in dict.fromkeys(ts.group.tolist()):  # first-seen order
        sel = ts.group == label
        row = {"scenario": name, "group": label, "shape": cfg.object.shape,
               "size": cfg.object.size, **class_counts(classes[sel]),
               "unstable": int(unstable[sel].sum()), "backend": backend}
        row.update(ts.group_columns.get(label, {}))
        groups.append(row)
    smp = ts.samples
    factor = ts.columns.get("size_factor",
                            np.asarray(smp.scale, np.float64) * SIZE_FACTOR[cfg.object.size])
    trials = []
    for i in range(ts.num_trials):
        trials.append({
            "scenario": name, "group": str(ts.group[i]), "shape": cfg.object.shape,
            "size": cfg.object.size, "trial": first_trial + i,
            "angle_deg": float(np.rad2deg(np.float64(smp.angle[i]))),
            "offset_x_mm": float(smp.offset[i, 0]) * 1000.0,
            "offset_y_mm": float(smp.offset[i, 1]) * 1000.0,
            "scale": float(smp.scale[i]), "size_factor": float(factor[i]),
            "outcome": CLASS_NAMES[int(classes[i])],
            "max_height_cm": float(outcome.max_height[i]) * 100.0,
            "final_height_cm": float(outcome.final_height[i]) * 100.0,
            "fitness": float(outcome.fitness[i]), "unstable": bool(unstable[i]),
            **{k: float(v[i]) for k, v in ts.columns.items() if k != "size_factor"},
        })
    return groups, trials


def run_scenario(name: str, cfg: Config, genome: Genome, evaluators: Evaluators,
                 trials: int = DEFAULT_TRIALS, seed: int = 0, num_sizes: int | None = None,
                 num_groups: int = DEFAULT_GROUPS,
                 trial_sets: Sequence[TrialSet] | None = None) -> ScenarioResult:
    """Runs scenario `name` for one hand: one batched evaluation per object world
    (`trial_sets`, if given, are build_trials' for these arguments)."""
    start = time.perf_counter()
    groups, rows = [], []
    if trial_sets is None:
        trial_sets = build_trials(name, cfg, trials, seed, num_sizes, num_groups)
    for ts in trial_sets:
        outcome, backend = evaluators.evaluate(genome, ts)
        g, t = tabulate(name, ts, outcome, backend, first_trial=len(rows))
        groups += g
        rows += t
    return ScenarioResult(name, groups, rows, time.perf_counter() - start)


# ------------------------------------------------------------------------------- outputs


def write_csv(path: str | Path, rows: Sequence[dict[str, Any]],
              first: Sequence[str] = ()) -> Path:
    """Writes rows as CSV (columns: `first`, then any others in first-seen order)."""
    fields = list(first)
    for r in rows:
        fields += [k for k in r if k not in fields]
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=fields, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: _csv_value(r.get(k, "")) for k in fields})
    return atomic.write_text(path, buf.getvalue())


def _csv_value(v: Any) -> Any:
    return repr(v) if isinstance(v, float) else v


def read_csv(path: str | Path) -> list[dict[str, Any]]:
    """Rows of a CSV written by `write_csv`, numbers parsed back."""
    with open(path, newline="") as fh:
        return [{k: _parse(v) for k, v in r.items()} for r in csv.DictReader(fh)]


def _parse(v: str) -> Any:
    if v in ("True", "False"):
        return v == "True"
    for kind in (int, float):
        try:
            return kind(v)
        except ValueError:
            pass
    return v


def load_run(run_dir: str | Path) -> tuple[Config, Genome, dict]:
    """(config, best hand, best_genome.json record) of a run directory."""
    from .genome import load_json

    run_dir = Path(run_dir)
    cfg_path, hand_path = run_dir / "config.toml", run_dir / "best_genome.json"
    for p in (cfg_path, hand_path):
        if not p.exists():
            raise FileNotFoundError(f"{run_dir}: no {p.name}; is it a run directory?")
    return load_config(cfg_path), load_json(hand_path), json.loads(hand_path.read_text())


def run_robustness(run_dir: str | Path, trials: int = DEFAULT_TRIALS,
                   backend: str | None = None, seed: int = 0,
                   scenarios: Iterable[str] = SCENARIOS, num_sizes: int | None = None,
                   num_groups: int = DEFAULT_GROUPS, overrides: dict[str, Any] | None = None,
                   progress: Callable[[str], None] = print,
                   evaluators: Evaluators | None = None) -> dict[str, Any]:
    """Judges a run's best hand in the robustness scenarios; writes run_dir/robustness/.

    Args:
      run_dir: a run directory (config.toml + best_genome.json).
      trials: trials per angle (1, 2, 5), random angles (3), and sizes (4, unless num_sizes).
      backend: 'warp', 'mjx', 'mujoco' or 'auto'; None = the run's run.backend.
      seed: the noise seed (same seed, same trials, same tables).
      overrides: dotted config overrides applied to the run's config (e.g. world.num_steps).
      evaluators: Evaluators to reuse (e.g. across runs of one sweep); closed only if built here.

    Returns:
      The summary (also written to summary.json): per scenario its overall counts and rates,
      its groups' rows and its wall time.
    """
    from .genome import describe, num_blocks

    scenarios = list(scenarios)
    for name in scenarios:
        if name not in SCENARIOS:
            raise ValueError(f"scenario {name!r}: expected one of {', '.join(SCENARIOS)}")
    if trials < 1:
        raise ValueError(f"trials = {trials}: must be >= 1")
    run_dir = Path(run_dir)
    cfg, genome, record = load_run(run_dir)
    if overrides:
        cfg = cfg.with_overrides(overrides)
    if backend is not None:
        cfg = cfg.with_overrides({"run.backend": backend})
    out = run_dir / ROBUSTNESS_DIR
    own = evaluators is None
    evaluators = Evaluators() if own else evaluators
    summary: dict[str, Any] = {
        "run_dir": str(run_dir), "shape": cfg.object.shape, "size": cfg.object.size,
        "hand": describe(genome), "num_blocks": int(num_blocks(genome)),
        "hand_fitness": record.get("fitness"), "trials": trials,
        "num_sizes": num_sizes or trials, "num_groups": num_groups, "seed": seed,
        "num_steps": cfg.world.num_steps, "backend": cfg.run.backend, "scenarios": {},
    }
    try:
        from .scenario_plots import save_scenario_figure

        sets = {name: build_trials(name, cfg, trials, seed, num_sizes, num_groups)
                for name in scenarios}
        evaluators.min_worlds = _pow2(max(ts.num_trials for v in sets.values() for ts in v))
        for name in scenarios:
            result = run_scenario(name, cfg, genome, evaluators, trials, seed, num_sizes,
                                  num_groups, trial_sets=sets[name])
            write_csv(out / f"{name}.csv", result.groups, GROUP_FIELDS)
            write_csv(out / f"{name}_trials.csv", result.trials, TRIAL_FIELDS)
            save_scenario_figure(out / f"{name}.png", result, cfg, describe(genome))
            summary["scenarios"][name] = {"overall": result.overall(), "groups": result.groups,
                                          "seconds": result.seconds}
            o = result.overall()
            progress(f"{name:<16} {o['trials']:>5} trials  hold {o['success_rate']:6.1%}  "
                     f"drop {o['drop_rate']:6.1%}  fail {o['fail_rate']:6.1%}  "
                     f"({result.seconds:.1f} s)")
    finally:
        if own:
            evaluators.close()
    atomic.write_text(out / "summary.json", json.dumps(summary, indent=2, default=_json) + "\n")
    return summary


def _json(v: Any) -> Any:
    if isinstance(v, np.generic):
        return v.item()
    raise TypeError(f"not JSON serialisable: {type(v).__name__}")
