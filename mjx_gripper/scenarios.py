"""The robustness scenarios, run (docs/design.md, 'Robustness scenarios'; thesis ch. 5): the
thesis's five and our two grasp tests (pull and shake, grasp_tests.py).

The scenarios and their trials are defined in trials.py (`SCENARIOS`, `build_trials`), their
tables in tables.py and their figures in scenario_plots.py; this module evaluates them.

Each scenario x object is ONE batched evaluation (hundreds of trials in one `Evaluator` call).
The object scale of scenario 4 is a batched model field for the sphere, capsule and box; the
cylinder is a mesh whose vertices are fixed when the model compiles (MJX treats them as static),
so for the cylinder each distinct size gets its own compiled superset, on a backend that scales
meshes (MuJoCo C: compiles take milliseconds there; on MJX each size would be a new XLA compile
of the rollout); its rows say `backend = mujoco`.

The grasp tests run a longer episode (the test's periods after `world.num_steps`), a program
of its own on the backends that compile one: their batches are padded to their own power of two,
not to the other scenarios' largest batch.

`run_robustness(run_dir)` judges a run's best hand in all seven and writes, into the run
directory's `RunDir.robustness_dir`, per scenario its group table (`RunDir.robustness_csv`), its
trial table (`robustness_trials_csv`) and its figure (`robustness_figure_path`), and the summary
of all (`robustness_summary_path`). Importing this module loads neither jax nor mujoco.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
import time
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .config import Config
from .fitness import Outcome
from .io import atomic
from .io.run_dir import RunDir, damaged_file
from .samples import without_replicas
from .tables import (
    GROUP_FIELDS,
    TRIAL_FIELDS,
    ScenarioResult,
    summary_line,
    tabulate,
    write_csv,
)
from .trials import (
    DEFAULT_GROUPS,
    DEFAULT_TRIALS,
    GRASP_SCENARIOS,
    SCENARIOS,
    TrialSet,
    build_trials,
    scenario_trials,
)

if TYPE_CHECKING:
    from .genome import Genome


# ------------------------------------------------------------------------------ evaluation


class Evaluators:
    """One Evaluator per object world (config), built on first use and closed together.

    On backends that compile one program per world count, evaluations are padded to a
    power-of-two number of trials, and to at least `min_worlds`, so the scenarios' batches share
    compiled rollouts: run_robustness sets min_worlds to its largest batch without a grasp test,
    one compile per object world. A grasp test's batch (a longer episode: a program of its own)
    is padded to its own power of two only. Other backends run exactly the trials.

    A mesh object (the cylinder) at sizes other than its compiled one (scenario 4) runs on a
    backend that scales meshes (`Backend.scales_meshes`): the chosen one if it can, else
    `backends.MESH_SCALING` (MuJoCo C); its rows name the backend that ran them.
    """

    def __init__(self, backend: str | None = None, num_threads: int = 0):
        self.backend = backend
        self.num_threads = num_threads
        self.min_worlds = 0
        self._evaluators: dict[Config, Any] = {}

    def get(self, cfg: Config, backend: str | None = None):
        """The Evaluator of `cfg`'s world (run settings other than the backend ignored) on
        `backend` (default: this set's backend, else the config's)."""
        from .evaluation import Evaluator

        key = world_key(cfg, self.num_threads)
        backend = backend or self.backend
        ev = self._evaluators.get((key, backend))
        if ev is None:
            ev = self._evaluators[(key, backend)] = Evaluator(key, backend)
        return ev

    def evaluate(self, genome: Genome, ts: TrialSet) -> tuple[Outcome, str]:
        """The hand's outcome in every trial of `ts` ([S] fields) and the backend's name."""
        from .backends import MESH_SCALING
        from .objects import scales_at_run_time

        ev = self.get(ts.cfg)
        scaled_mesh = (not scales_at_run_time(ts.cfg.object.shape)
                       and np.any(ts.samples.scale != 1.0))
        if scaled_mesh and not ev.backend.scales_meshes:
            ev = self.get(ts.cfg, MESH_SCALING)
        s = ts.samples.num_samples
        floor = 0 if has_test(ts) else self.min_worlds
        out = ev.evaluate(genome, ts.samples, pad_to=max(_pow2(s), floor)).outcome
        return Outcome(*(np.asarray(x)[:s] for x in out)), ev.backend.name

    def close(self):
        for ev in self._evaluators.values():
            ev.close()
        self._evaluators.clear()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def world_key(cfg: Config, num_threads: int = 0) -> Config:
    """The config an Evaluator is built from: the run section reset except the backend and
    thread count (`num_threads` if given), and the fitness replicas and pull term reset (seeds,
    output folders and the poses a run's fitness uses do not change the world; the scenarios
    judge outcome classes, which the pull term does not change, at 7.8 x its cost)."""
    run = dataclasses.replace(type(cfg.run)(), backend=cfg.run.backend,
                              num_threads=num_threads or cfg.run.num_threads)
    fitness = dataclasses.replace(cfg.fitness, pull=type(cfg.fitness)().pull)
    return without_replicas(cfg.replace(run=run, ga=type(cfg.ga)(), fitness=fitness))


def has_test(ts: TrialSet) -> bool:
    """Whether a TrialSet's trials run a grasp test after the episode (grasp_tests.py)."""
    return ts.samples.has_test


def _pow2(n: int) -> int:
    """The smallest power of two >= n."""
    return 1 << max(0, (n - 1).bit_length())


# ------------------------------------------------------------------------------- the run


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


def load_run(run_dir: str | Path) -> tuple[Config, Genome, dict]:
    """(config, best hand, best hand's record: RunDir.read_best_genome) of a run directory."""
    from .genome import from_dict

    rd = RunDir(run_dir)
    for p in (rd.config_path, rd.best_genome_path):
        if not p.exists():
            raise FileNotFoundError(f"{rd.path}: no {p.name}; is it a run directory?")
    record = rd.read_best_genome()
    try:
        genome = from_dict(record)
    except (ValueError, KeyError, TypeError) as e:
        raise damaged_file(rd.best_genome_path, e) from None
    return rd.read_config(), genome, record


def run_robustness(run_dir: str | Path, trials: int = DEFAULT_TRIALS,
                   backend: str | None = None, seed: int = 0,
                   scenarios: Iterable[str] = SCENARIOS, num_sizes: int | None = None,
                   num_groups: int = DEFAULT_GROUPS, overrides: dict[str, Any] | None = None,
                   progress: Callable[[str], None] = print,
                   evaluators: Evaluators | None = None,
                   grasp_trials: int | None = None) -> dict[str, Any]:
    """Judges a run's best hand in the robustness scenarios; writes RunDir.robustness_dir.

    Args:
      run_dir: a run directory (its config and best hand: `load_run`).
      trials: trials per angle (1, 2, 5), random angles (3), and sizes (4, unless num_sizes).
      grasp_trials: trials per angle of the grasp tests (6 pull, 7 shake); None: their own
        defaults (trials.DEFAULT_GRASP_TRIALS: pull 5, shake 20) capped at `trials`.
      backend: 'warp', 'mjx', 'mujoco' or 'auto'; None = the run's run.backend.
      seed: the noise seed (same seed, same trials, same tables).
      overrides: dotted config overrides applied to the run's config (e.g. world.num_steps).
      evaluators: Evaluators to reuse (e.g. across runs of one sweep); closed only if built here.

    Returns:
      The summary (also written to RunDir.robustness_summary_path): per scenario its overall
      counts and rates, its groups' rows and its wall time.
    """
    scenarios = list(scenarios)
    for name in scenarios:
        if name not in SCENARIOS:
            raise ValueError(f"scenario {name!r}: expected one of {', '.join(SCENARIOS)}")
    if trials < 1 or (grasp_trials is not None and grasp_trials < 1):
        raise ValueError(f"trials = {trials}, grasp_trials = {grasp_trials}: must be >= 1")
    rd = RunDir(run_dir)
    cfg, genome, record = load_run(rd.path)
    if overrides:
        cfg = cfg.with_overrides(overrides)
    if backend is not None:
        cfg = cfg.with_overrides({"run.backend": backend})
    with rd.lock():  # one writer per run directory: not while the run evolves
        return _run_robustness(rd, cfg, genome, record, trials, seed, scenarios, num_sizes,
                               num_groups, progress, evaluators, grasp_trials)


def _run_robustness(rd: RunDir, cfg: Config, genome, record: dict, trials: int, seed: int,
                    scenarios: list[str], num_sizes: int | None, num_groups: int,
                    progress: Callable[[str], None],
                    evaluators: Evaluators | None,
                    grasp_trials: int | None = None) -> dict[str, Any]:
    from .genome import describe, num_blocks

    earlier = rd.current_robustness()  # None: none, or it judged an earlier best hand
    if earlier is None:
        shutil.rmtree(rd.robustness_dir, ignore_errors=True)  # stale tables go
    settings = {"trials": trials, "num_sizes": num_sizes or trials, "num_groups": num_groups,
                "seed": seed, "num_steps": cfg.world.num_steps, "backend": cfg.run.backend}
    summary: dict[str, Any] = {
        "run_dir": str(rd.path), "shape": cfg.object.shape, "size": cfg.object.size,
        "hand": describe(genome), "num_blocks": int(num_blocks(genome)),
        "hand_fitness": record.get("fitness"), "best_genome": record, **settings,
        # scenarios judged earlier on this same hand stay, each with its own settings
        "scenarios": dict(earlier["scenarios"]) if earlier else {},
    }
    own = evaluators is None
    evaluators = Evaluators() if own else evaluators
    try:
        from .scenario_plots import save_scenario_figure

        per_angle = {name: scenario_trials(name, trials, grasp_trials) for name in scenarios}
        sets = {name: build_trials(name, cfg, per_angle[name], seed, num_sizes, num_groups)
                for name in scenarios}
        plain = [ts.num_trials for v in sets.values() for ts in v if not has_test(ts)]
        evaluators.min_worlds = _pow2(max(plain)) if plain else 0
        for name in scenarios:
            result = run_scenario(name, cfg, genome, evaluators, per_angle[name], seed,
                                  num_sizes, num_groups, trial_sets=sets[name])
            write_csv(rd.robustness_csv(name), result.groups, GROUP_FIELDS)
            write_csv(rd.robustness_trials_csv(name), result.trials, TRIAL_FIELDS)
            save_scenario_figure(rd.robustness_figure_path(name), result, cfg, describe(genome))
            summary["scenarios"][name] = {"overall": result.overall(), "groups": result.groups,
                                          "seconds": result.seconds, **settings,
                                          **_grasp_settings(name, cfg, per_angle[name])}
            # after each scenario: an interrupted call keeps what it finished
            atomic.write_text(rd.robustness_summary_path,
                              json.dumps(summary, indent=2, default=_json) + "\n")
            progress(summary_line(result))
    finally:
        if own:
            evaluators.close()
    return summary


def _grasp_settings(name: str, cfg: Config, trials: int) -> dict[str, Any]:
    """A grasp test's own settings in the summary: its trials per angle and [grasp_test]."""
    if name not in GRASP_SCENARIOS:
        return {}
    return {"trials": trials, "grasp_test": dataclasses.asdict(cfg.grasp_test)}


def _json(v: Any) -> Any:
    if isinstance(v, np.generic):
        return v.item()
    raise TypeError(f"not JSON serialisable: {type(v).__name__}")
