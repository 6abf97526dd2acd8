"""The evolution (SPEC 'The genetic algorithm'; STYLE 'The GA step as a pure function').

`init_state` evaluates generation 0 (`random_population`); `make_step` returns the step
of one generation, `next_population` (jitted once) then `evaluate_fn`, and keeps the best hand
ever seen. `run` is the host loop: one progress line, one metrics row and one best-hand file per
generation, a checkpoint every `run.checkpoint_every` generations, and the run directory's final
files (io/run_dir.py).

Keys: root = jax.random.key(seed); generation g uses fold_in(root, g) (generation 0: the random
population; g >= 1: the variation). A resumed run therefore needs only the seed and the
checkpoint's generation, and replays the same bits: its metrics (all but `seconds`) and best hand
equal an uninterrupted run's. Evaluation itself draws no randomness (training samples are fixed).
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import NamedTuple

import jax
import numpy as np

from mjx_gripper.config import Config
from mjx_gripper.evaluation import Evaluation, Evaluator
from mjx_gripper.fitness import Outcome
from mjx_gripper.genome import Genome, describe, index, num_blocks, random_population, to_dict
from mjx_gripper.io import checkpoint
from mjx_gripper.io.mjcf_export import hand_mjcf
from mjx_gripper.io.run_dir import (
    RunDir,
    RunDirError,
    check_run_dir,
    default_run_dir,
    make_meta,
)
from mjx_gripper.operators import next_population
from mjx_gripper.plots import run_title, save_fitness_plot
from mjx_gripper.samples import training_samples
from mjx_gripper.types import Key, Metrics

SIMULATION_SECTIONS = ("world", "object", "physics", "controller", "fitness")
EvaluateFn = Callable[[Genome], Evaluation]
StepFn = Callable[["EvolutionState", Key], tuple["EvolutionState", Metrics]]


class EvolutionState(NamedTuple):
    """One generation, evaluated; higher fitness is better."""

    population: Genome  # [P, 5, 3]
    fitness: np.ndarray  # float32[P], mean over the samples
    outcome: Outcome  # numpy fields [P, S]
    best: Genome  # [5, 3], the best hand of all generations so far
    best_fitness: np.ndarray  # float32[]
    generation: int  # 0 = the random population


def generation_key(root: Key, generation: int) -> Key:
    """The key of generation `generation`: fold_in(root, generation)."""
    return jax.random.fold_in(root, generation)


def _ranked(fitness: np.ndarray) -> np.ndarray:
    """Fitness with NaN as -inf (NaN never becomes the best; evosax's rule, sign flipped)."""
    return np.where(np.isnan(fitness), -np.inf, fitness)


def _evaluated(population: Genome, evaluation: Evaluation, generation: int,
               previous: EvolutionState | None) -> EvolutionState:
    """The state of an evaluated population, best-ever updated (ties keep the older hand)."""
    fitness = np.asarray(evaluation.fitness, np.float32)
    i = int(np.argmax(_ranked(fitness)))
    if previous is None or _ranked(fitness)[i] > _ranked(previous.best_fitness):
        best, best_fitness = index(population, i), fitness[i]
    else:
        best, best_fitness = previous.best, previous.best_fitness
    outcome = Outcome(*(np.asarray(x) for x in evaluation.outcome))
    return EvolutionState(population, fitness, outcome, best, np.float32(best_fitness),
                          generation)


def generation_metrics(state: EvolutionState, seconds: float) -> Metrics:
    """The metrics row of an evaluated generation (io.run_dir.METRIC_FIELDS)."""
    fitness = np.asarray(state.fitness, np.float64)
    blocks = np.asarray(num_blocks(state.population))
    i = int(np.argmax(_ranked(state.fitness)))
    return {
        "generation": int(state.generation),
        "best": float(state.fitness[i]),
        "mean": float(np.mean(fitness)),
        "median": float(np.median(fitness)),
        "best_ever": float(state.best_fitness),
        "mean_blocks": float(np.mean(blocks)),
        "best_blocks": int(blocks[i]),
        "seconds": float(seconds),
        "num_unstable": int(np.sum(state.outcome.unstable)),
    }


def init_state(cfg: Config, key: Key, evaluate_fn: EvaluateFn) -> EvolutionState:
    """Generation 0: cfg.ga.population_size random hands, evaluated."""
    population = jax.jit(random_population, static_argnums=(1, 2))(
        key, cfg, cfg.ga.population_size)
    return _evaluated(population, evaluate_fn(population), 0, None)


def make_step(cfg: Config, evaluate_fn: EvaluateFn) -> StepFn:
    """step(state, key) -> (state, metrics): one generation (selection, variation, evaluation)."""
    vary_fn = jax.jit(partial(next_population, cfg=cfg))

    def step(state: EvolutionState, key: Key) -> tuple[EvolutionState, Metrics]:
        start = time.perf_counter()
        children = vary_fn(key, state.population, state.fitness)
        new = _evaluated(children, evaluate_fn(children), state.generation + 1, state)
        return new, generation_metrics(new, time.perf_counter() - start)

    return step


# ------------------------------------------------------------------------- the host loop


def device_name(backend: str, cfg: Config) -> str:
    """Where the evaluation runs, in words."""
    if backend == "mujoco":
        threads = cfg.run.num_threads or os.cpu_count() or 1
        return f"cpu (MuJoCo C, {threads} thread{'s' if threads > 1 else ''})"
    device = jax.devices()[0]
    return f"{device.platform}:{device.id} ({device.device_kind})"


def _duration(seconds: float) -> str:
    seconds = max(0, round(seconds))
    if seconds < 60:
        return f"{seconds}s"
    minutes = round(seconds / 60)
    return f"{minutes}m" if minutes < 60 else f"{minutes // 60}h{minutes % 60:02d}m"


def progress_line(metrics: Metrics, num_generations: int, eta_seconds: float | None) -> str:
    """'gen  17/250  best 41.2  mean 12.9  median 3.1  blocks 7.4  1.8 s/gen  (eta 7m)'."""
    width = len(str(num_generations))
    line = (f"gen {metrics['generation']:>{width}}/{num_generations}  "
            f"best {metrics['best']:.1f}  mean {metrics['mean']:.1f}  "
            f"median {metrics['median']:.1f}  blocks {metrics['mean_blocks']:.1f}  "
            f"{metrics['seconds']:.1f} s/gen")
    if eta_seconds is not None:
        line += f"  (eta {_duration(eta_seconds)})"
    return line


def _best_generation(rows: list[Metrics], best_fitness: float) -> int:
    """The first generation whose best equals the best ever."""
    return next((r["generation"] for r in rows if r["best"] == best_fitness),
                rows[-1]["generation"])


def _record(rd: RunDir, state: EvolutionState, rows: list[Metrics]) -> None:
    """Writes one generation's metrics row, its best hand and the best hand so far."""
    metrics = rows[-1]
    rd.append_metrics(metrics)
    i = int(np.argmax(_ranked(state.fitness)))
    rd.write_best(state.generation, to_dict(index(state.population, i)), state.fitness[i])
    rd.write_best_genome(_best_generation(rows, float(state.best_fitness)), to_dict(state.best),
                         state.best_fitness)


def _finish(rd: RunDir, cfg: Config, state: EvolutionState, rows: list[Metrics]) -> None:
    """The final files: population.npz, plots/fitness.png, best_hand.xml."""
    rd.write_population({
        "active": np.asarray(state.population.active, bool),
        "length": np.asarray(state.population.length, np.float32),
        "height": np.asarray(state.population.height, np.float32),
        "fitness": np.asarray(state.fitness, np.float32),
        "generation": np.int64(state.generation),
    })
    o = cfg.object
    save_fitness_plot(rd.fitness_plot_path, rows, run_title(o.shape, o.size, cfg.run.seed))
    rd.write_hand_xml(hand_mjcf(cfg, state.best))


def run(cfg: Config, run_dir: str | Path | None = None, resume: bool = False,
        progress: Callable[[str], None] = print,
        evaluator: Evaluator | None = None) -> tuple[EvolutionState, Path]:
    """Evolves generations 0..num_generations-1 into a run directory; returns (state, run dir).

    Args:
      run_dir: the run directory (default io.run_dir.default_run_dir(cfg)).
      resume: continue from the run directory's checkpoint (the config may differ only in
        io.run_dir.RESUMABLE_KEYS, e.g. more generations).
      progress: called with one line per generation.
      evaluator: an Evaluator for cfg (built, and closed at the end, if None).
    """
    rd = RunDir(run_dir if run_dir is not None else default_run_dir(cfg))
    info = checkpoint.read_info(rd.checkpoint_dir)
    check_run_dir(rd, cfg, resume, info)
    own_evaluator = evaluator is None
    evaluator = Evaluator(cfg) if own_evaluator else evaluator
    if any(getattr(evaluator.cfg, s) != getattr(cfg, s) for s in SIMULATION_SECTIONS):
        raise ValueError("the evaluator was built for another world, object, physics, "
                         "controller or fitness config than the run's")
    try:
        if resume and info.get("backend") != evaluator.backend:
            raise RunDirError(f"{rd.path}: the run used backend {info.get('backend')!r}; "
                              f"resume it with --backend {info.get('backend')}")
        return _loop(cfg, rd, resume, progress, evaluator), rd.path
    finally:
        if own_evaluator:
            evaluator.close()


def _loop(cfg: Config, rd: RunDir, resume: bool, progress: Callable[[str], None],
          evaluator: Evaluator) -> EvolutionState:
    num_generations = cfg.ga.num_generations
    samples = training_samples(cfg)
    evaluate_fn = partial(evaluator.evaluate, samples=samples)
    step = make_step(cfg, evaluate_fn)
    root = jax.random.key(cfg.run.seed)
    ckpt_info = {"num_generations": num_generations, "seed": cfg.run.seed,
                 "backend": evaluator.backend}

    def checkpoint_due(generation: int) -> bool:
        return ((generation + 1) % cfg.run.checkpoint_every == 0
                or generation == num_generations - 1)

    if resume:
        state, _ = checkpoint.load(rd.checkpoint_dir)
        rd.resume(state.generation, cfg)
        rows = rd.read_metrics()
        progress(f"resuming {rd.path} after generation {state.generation}")
    else:
        rd.start(cfg, make_meta(cfg, evaluator.backend, device_name(evaluator.backend, cfg)))
        start = time.perf_counter()
        state = init_state(cfg, generation_key(root, 0), evaluate_fn)
        rows = [generation_metrics(state, time.perf_counter() - start)]
        _record(rd, state, rows)
        if checkpoint_due(0):
            checkpoint.save(rd.checkpoint_dir, state, ckpt_info)
        progress(progress_line(rows[-1], num_generations, None))

    timed: list[float] = []
    while state.generation < num_generations - 1:
        state, metrics = step(state, generation_key(root, state.generation + 1))
        rows.append(metrics)
        _record(rd, state, rows)
        if checkpoint_due(state.generation):
            checkpoint.save(rd.checkpoint_dir, state, ckpt_info)
        timed.append(metrics["seconds"])
        # The first step of a process compiles next_population: leave it out of the rate.
        eta = (float(np.mean(timed[1:])) * (num_generations - 1 - state.generation)
               if len(timed) > 1 else None)
        progress(progress_line(metrics, num_generations, eta))
    _finish(rd, cfg, state, rows)
    return state


def best_summary(state: EvolutionState) -> str:
    """'best fitness 41.20: 12 blocks, fingers [3, 2, 3, 2, 2]'."""
    return f"best fitness {float(state.best_fitness):.2f}: {describe(state.best)}"
