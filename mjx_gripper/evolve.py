"""The evolution (SPEC 'The genetic algorithm'; STYLE 'The GA step as a pure function').

`init_state` evaluates generation 0 (`random_population`); `make_step` returns the step
of one generation, `next_population` (jitted once) then `evaluate_fn`, and keeps the best hand
ever seen. `run` is the host loop: one progress line, one metrics row and one best-hand file per
generation, a checkpoint every `run.checkpoint_every` generations, and the run directory's final
files (io/run_dir.py).

Keys: root = jax.random.key(seed); generation g uses fold_in(root, g) (generation 0: the random
population; g >= 1: the variation). A resumed run therefore needs only the seed and the
checkpoint's generation, and replays the same bits: its metrics (all but `seconds`) and best hand
equal an uninterrupted run's. Evaluation itself draws no randomness: a hand's fitness is the mean
over `samples.fitness_samples(cfg)`, the training samples (`fitness.replicas = 1`, the thesis) or
K noisy replicas of each, drawn once per run from the seed, so fixed for the whole run too.

Repeated hands (`run.reuse_fitness`, on by default): in `run` and `run_many`, a child identical
to a hand of the last generation (each elite's unmutated clone, and clones no variation
touched: about 30% of a population) takes that hand's outcomes instead of being simulated again
(`repeated_hands`). On MuJoCo C this is bit-identical to simulating it (tests/test_evolve.py).
Under MJX and Warp a world's last bits depend on where it sits in the batch (seen on MJX on a
CPU: benchmarks/NOTES.md section 17), so there the run differs from one that simulates every
hand as a reordered batch would, and an elite keeps its fitness rather than redrawing it. The
compiling backends pad the remaining worlds to a quarter of the population's (`padded_worlds`).
`make_step`, the pure step, always simulates every child.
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
from mjx_gripper.samples import fitness_samples, without_replicas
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
    impl = ", MuJoCo Warp" if backend == "warp" else ""
    return f"{device.platform}:{device.id} ({device.device_kind}{impl})"


def bit_reproducible(backend: str) -> bool | None:
    """Whether a rerun of a seed gives the same bits here: MuJoCo C and MJX on a CPU do (tested);
    on a GPU neither MuJoCo Warp (it orders contacts by GPU atomics) nor MJX's JAX backend
    (XLA's GPU reductions; benchmarks/NOTES.md section 16) does, both seen on an H100; None
    where it is not measured (Warp on a CPU)."""
    if backend == "mujoco":
        return True
    cpu = jax.devices()[0].platform == "cpu"
    if backend == "mjx":
        return cpu
    if backend == "warp" and not cpu:
        return False
    return None


def not_reproducible_note(backend: str) -> str:
    """Why a rerun on this GPU backend agrees in outcome but not in bits (cli's evolve line)."""
    why = ("MuJoCo Warp orders contacts by GPU atomics" if backend == "warp" else
           "XLA's GPU reductions are not run-to-run deterministic")
    return (f"{why}: a rerun of this seed agrees in outcome, not bit for bit "
            "(--backend mujoco for bit-identical reruns)")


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
    world, own = without_replicas(evaluator.cfg), without_replicas(cfg)  # any K: same world
    if any(getattr(world, s) != getattr(own, s) for s in SIMULATION_SECTIONS):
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


class RunSession:
    """One run's host-side bookkeeping, driven one evaluation at a time.

    `pending()` gives the population that needs evaluating next (generation 0's random hands, or
    the next generation's children), `complete(evaluation)` records it (metrics row, best hands,
    checkpoint, progress line), `finish()` writes the final files. `run` drives one session with
    its own evaluator; `run_many` drives several with one batched evaluation per generation.
    """

    def __init__(self, cfg: Config, rd: RunDir, resume: bool, backend: str,
                 progress: Callable[[str], None] = print):
        self.cfg, self.rd, self.progress = cfg, rd, progress
        self.num_generations = cfg.ga.num_generations
        self.num_samples = fitness_samples(cfg).num_samples  # S x replicas
        self.full_worlds = cfg.ga.population_size * self.num_samples
        self._source = np.zeros(0, np.int64)  # pending(): each child's repeated hand, or -1
        self.root = jax.random.key(cfg.run.seed)
        self.vary_fn = jax.jit(partial(next_population, cfg=cfg))
        self.ckpt_info = {"num_generations": self.num_generations, "seed": cfg.run.seed,
                          "backend": backend}
        self.timed: list[float] = []
        self._children: Genome | None = None
        self._start = 0.0
        if resume:
            self.state, _ = checkpoint.load(rd.checkpoint_dir)
            rd.resume(self.state.generation, cfg)
            self.rows = rd.read_metrics()
            progress(f"resuming {rd.path} after generation {self.state.generation}")
        else:
            rd.start(cfg, make_meta(cfg, backend, device_name(backend, cfg),
                                    bit_reproducible=bit_reproducible(backend)))
            self.state, self.rows = None, []

    @property
    def done(self) -> bool:
        return self.state is not None and self.state.generation >= self.num_generations - 1

    def pending(self) -> Genome | None:
        """The hands to simulate next, or None when the run is complete: the next population
        (generation 0's random hands, or the children), less those that repeat a hand of the
        last generation when run.reuse_fitness (possibly none left: 0 hands)."""
        if self.done:
            return None
        self._start = time.perf_counter()
        if self.state is None:
            self._children = jax.jit(random_population, static_argnums=(1, 2))(
                generation_key(self.root, 0), self.cfg, self.cfg.ga.population_size)
        else:
            key = generation_key(self.root, self.state.generation + 1)
            self._children = self.vary_fn(key, self.state.population, self.state.fitness)
        p = self.cfg.ga.population_size
        self._source = (repeated_hands(self._children, self.state.population)
                        if self.state is not None and self.cfg.run.reuse_fitness
                        else np.full(p, -1, np.int64))
        return index(self._children, np.flatnonzero(self._source < 0))

    def complete(self, evaluation: Evaluation | None) -> None:
        """Takes the evaluation of `pending()`'s hands (None when it gave none) and records
        the generation; repeated hands take their earlier outcomes."""
        first = self.state is None
        generation = 0 if first else self.state.generation + 1
        simulated = int(np.sum(self._source < 0))
        if simulated < len(self._source):
            evaluation = _merged(self._source, self.state.outcome, evaluation)
        self.state = _evaluated(self._children, evaluation, generation, self.state)
        seconds = time.perf_counter() - self._start
        self.rows.append(generation_metrics(self.state, seconds))
        _record(self.rd, self.state, self.rows)
        g = self.state.generation
        if (g + 1) % self.cfg.run.checkpoint_every == 0 or g == self.num_generations - 1:
            checkpoint.save(self.rd.checkpoint_dir, self.state, self.ckpt_info)
        eta = None
        if not first:
            self.timed.append(seconds)
            # The first step of a process compiles next_population: leave it out of the rate.
            if len(self.timed) > 1:
                eta = float(np.mean(self.timed[1:])) * (self.num_generations - 1 - g)
        line = progress_line(self.rows[-1], self.num_generations, eta)
        if simulated < len(self._source):
            line += f"  [{simulated}/{len(self._source)} simulated]"
        self.progress(line)

    def finish(self) -> EvolutionState:
        _finish(self.rd, self.cfg, self.state, self.rows)
        return self.state


def repeated_hands(children: Genome, previous: Genome) -> np.ndarray:
    """int64[P]: for each child, the index of a hand of `previous` identical to it (the same
    active mask and sizes, bit for bit, inactive entries included), else -1."""
    def keys(g: Genome) -> list[bytes]:
        a, ln, h = (np.asarray(x) for x in (g.active, g.length, g.height))
        return [a[i].tobytes() + ln[i].tobytes() + h[i].tobytes() for i in range(a.shape[0])]

    seen: dict[bytes, int] = {}
    for j, k in enumerate(keys(previous)):
        seen.setdefault(k, j)
    return np.array([seen.get(k, -1) for k in keys(children)], np.int64)


def _merged(source: np.ndarray, previous: Outcome, fresh: Evaluation | None) -> Evaluation:
    """The whole population's Evaluation: hand i's outcomes are previous[source[i]] where
    source[i] >= 0, else the next of `fresh`'s (in order). A run's fitness samples (replicas
    included) are fixed and MuJoCo C's worlds independent of their batch, so there this is what
    simulating the repeated hands again gives, bit for bit."""
    new = source < 0
    fields = []
    for name in Outcome._fields:
        x = np.asarray(getattr(previous, name))[np.maximum(source, 0)]
        if fresh is not None:
            x[new] = np.asarray(getattr(fresh.outcome, name))
        fields.append(x)
    outcome = Outcome(*fields)
    return Evaluation(np.asarray(outcome.fitness, np.float32).mean(-1), outcome)


def padded_worlds(n: int, full: int) -> int:
    """Worlds a call that simulates n of a generation's `full` worlds is padded to on the
    compiling backends: the next multiple of a quarter of `full`, so that a run compiles at
    most 4 rollout sizes however many hands repeat."""
    quarter = -(-full // 4)
    return min(full, -(-n // quarter) * quarter) if n else 0


def _loop(cfg: Config, rd: RunDir, resume: bool, progress: Callable[[str], None],
          evaluator: Evaluator) -> EvolutionState:
    samples = fitness_samples(cfg)
    session = RunSession(cfg, rd, resume, evaluator.backend, progress)
    while (population := session.pending()) is not None:
        n = population.active.shape[0]
        pad = padded_worlds(n * samples.num_samples, session.full_worlds)
        session.complete(evaluator.evaluate(population, samples, pad_to=pad) if n else None)
    return session.finish()


def best_summary(state: EvolutionState) -> str:
    """'best fitness 41.20: 12 blocks, fingers [3, 2, 3, 2, 2]'."""
    return f"best fitness {float(state.best_fitness):.2f}: {describe(state.best)}"


# ------------------------------------------------------- several runs in one evaluation


def batch_compatible(cfgs: list[Config]) -> None:
    """Raises ValueError unless the runs can share one compiled rollout: the same world,
    physics, controller, fitness (so the same fitness.replicas: every run has S x K samples),
    shape and angles (sizes may differ, except for the cylinder, whose mesh size is fixed at
    compile time)."""
    base = cfgs[0]
    for cfg in cfgs[1:]:
        for section in ("world", "physics", "controller", "fitness"):
            if getattr(cfg, section) != getattr(base, section):
                raise ValueError(f"runs differ in [{section}]: they cannot share a rollout")
        if (cfg.object.shape, cfg.object.angles) != (base.object.shape, base.object.angles):
            raise ValueError("runs of different shapes or angles cannot share a rollout")
        if cfg.object.shape == "cylinder" and cfg.object.size != base.object.size:
            raise ValueError("cylinder runs of different sizes cannot share a rollout "
                             "(the cylinder is a mesh, fixed at compile time)")


def evaluate_many(evaluator: Evaluator, populations: list[Genome],
                  cfgs: list[Config], pad_to: int | None = None) -> list[Evaluation]:
    """Evaluates several runs' populations (each in its own config's fitness samples: its
    seed's replicas, size and palm gap) in ONE call of the evaluator; returns one Evaluation
    per run (`pad_to`: Evaluator.worlds').

    Each world is independent of the others, so every run's numbers are those it gets alone
    (tests/test_evolve_batch.py checks this bit for bit).
    """
    from mjx_gripper.evaluation import world_layout

    parts, shapes = [], []
    for pop, cfg in zip(populations, cfgs, strict=True):
        samples = fitness_samples(cfg)
        parts.append(world_layout(pop, samples, cfg))  # sizes share the compiled object
        shapes.append((pop.active.shape[0], samples.num_samples))
    out = evaluator.worlds(*(np.concatenate(cols) for cols in zip(*parts, strict=True)),
                           pad_to=pad_to)
    results, at = [], 0
    for p, s in shapes:
        o = Outcome(*(np.asarray(x)[at:at + p * s].reshape(p, s) for x in out))
        results.append(Evaluation(np.asarray(o.fitness, np.float32).mean(-1), o))
        at += p * s
    return results


def run_many(cfgs: list[Config], run_dirs: list[str | Path] | None = None, resume: bool = False,
             progress: Callable[[str], None] = print, evaluator: Evaluator | None = None
             ) -> list[tuple[EvolutionState, Path]]:
    """Evolves several runs (seeds, sizes of one shape) in lock-step, one batched evaluation
    per generation: fills a GPU that one population (400 worlds) leaves nearly idle.

    Each run writes its own run directory, exactly as `run` would; runs may be at different
    generations when resumed.
    """
    batch_compatible(cfgs)
    run_dirs = run_dirs or [default_run_dir(c) for c in cfgs]
    rds = [RunDir(p) for p in run_dirs]
    own_evaluator = evaluator is None
    evaluator = Evaluator(cfgs[0]) if own_evaluator else evaluator
    try:
        sessions = []
        for cfg, rd in zip(cfgs, rds, strict=True):
            info = checkpoint.read_info(rd.checkpoint_dir)
            go_on = resume and bool(info)
            check_run_dir(rd, cfg, go_on, info)
            label = f"{cfg.object.size} {cfg.object.shape} seed {cfg.run.seed}"
            sessions.append(RunSession(cfg, rd, go_on, evaluator.backend,
                                       lambda line, label=label: progress(f"[{label}] {line}")))
        while True:
            live = [(s, pop) for s in sessions if (pop := s.pending()) is not None]
            if not live:
                break
            need = [(s, p) for s, p in live if p.active.shape[0]]  # 0: every hand repeated
            worlds = sum(p.active.shape[0] * s.num_samples for s, p in need)
            pad = padded_worlds(worlds, sum(s.full_worlds for s, _ in live))
            evals = (evaluate_many(evaluator, [p for _, p in need], [s.cfg for s, _ in need],
                                   pad_to=pad) if need else [])
            by_session = {id(s): ev for (s, _), ev in zip(need, evals, strict=True)}
            for session, _ in live:
                session.complete(by_session.get(id(session)))
        return [(s.finish(), s.rd.path) for s in sessions]
    finally:
        if own_evaluator:
            evaluator.close()
