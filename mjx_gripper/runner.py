"""The host loop: evolves runs into run directories (`run`, `run_many`).

Each generation is `evolve.propose`, one batched evaluation of the hands that need simulating
(of every run in lock-step: `run_many` fills a GPU that one population of 400 worlds leaves
nearly idle), then `evolve.accept`. Around that step the loop writes one progress line, one
metrics row and the best hands per generation, a checkpoint every `run.checkpoint_every`
generations, and the run directory's final files (io/run_dir.py). `run` is `run_many` of one run.

Backends that compile one program per world count get the remaining worlds padded to the next
multiple of a quarter of the generation's full count (`padded_worlds`): at most 4 sizes per run.
"""

from __future__ import annotations

import contextlib
import dataclasses
import time
from collections.abc import Callable
from pathlib import Path

import jax
import numpy as np

from mjx_gripper.config import Config
from mjx_gripper.evaluation import Evaluation, Evaluator
from mjx_gripper.evolve import (
    EvolutionState,
    Proposal,
    accept,
    generation_metrics,
    propose,
    ranked,
)
from mjx_gripper.genome import index, to_dict
from mjx_gripper.io import checkpoint
from mjx_gripper.io.mjcf_export import hand_mjcf
from mjx_gripper.io.run_dir import RunDir, RunDirError, check_run_dir, default_run_dir, make_meta
from mjx_gripper.plots import run_title, save_fitness_plot
from mjx_gripper.samples import fitness_samples, without_replicas
from mjx_gripper.types import Metrics

BATCHED_SECTIONS = ("world", "physics", "controller", "fitness")


@dataclasses.dataclass
class Deadline:
    """A time limit's end, `at` (a `time.monotonic()` value), shared by every batch of runs of
    one command: a generation starts only if one as long as the last generation measured (of
    any batch) would end by then; the command's first generation always runs."""

    at: float
    last: float | None = None  # s, the last batched generation's wall time

    def allows_another(self) -> bool:
        return self.last is None or time.monotonic() + self.last <= self.at


class TimeLimitError(Exception):
    """A time limit ended runs before their last generation (`run_many(deadline=)`): each is
    checkpointed at the last generation it completed and resumes from there, on any machine.

    `unfinished` lists (run directory, generations done, generations asked for) of every run
    left unfinished; `finished` the run directories that did finish (their final files
    written)."""

    def __init__(self, unfinished: list[tuple[Path, int, int]], finished: list[Path] = ()):
        self.unfinished, self.finished = list(unfinished), list(finished)
        runs = ", ".join(f"{path} at {done}/{total}" for path, done, total in self.unfinished)
        super().__init__(f"time limit reached: {len(self.unfinished)} run(s) not finished "
                         f"({runs})")


def _duration(seconds: float) -> str:
    seconds = max(0, round(seconds))
    if seconds < 60:
        return f"{seconds}s"
    minutes = round(seconds / 60)
    return f"{minutes}m" if minutes < 60 else f"{minutes // 60}h{minutes % 60:02d}m"


def progress_line(metrics: Metrics, num_generations: int, eta_seconds: float | None,
                  num_samples: int | None = None) -> str:
    """'gen  17/250  best 41.2  held 3/4  mean 12.9  median 3.1  blocks 7.4  1.8 s/gen  (eta 7m)'
    ("held": the best hand's samples held, of `num_samples`; left out when not given)."""
    width = len(str(num_generations))
    held = (f"held {metrics['best_held']}/{num_samples}  " if num_samples is not None
            and metrics.get("best_held", -1) >= 0 else "")
    line = (f"gen {metrics['generation']:>{width}}/{num_generations}  "
            f"best {metrics['best']:.1f}  {held}mean {metrics['mean']:.1f}  "
            f"median {metrics['median']:.1f}  blocks {metrics['mean_blocks']:.1f}  "
            f"{metrics['seconds']:.1f} s/gen")
    if eta_seconds is not None:
        line += f"  (eta {_duration(eta_seconds)})"
    return line


def padded_worlds(n: int, full: int) -> int:
    """Worlds a call that simulates n of a generation's `full` worlds is padded to on the
    compiling backends: the next multiple of a quarter of `full`, so that a run compiles at
    most 4 rollout sizes however many hands repeat."""
    quarter = -(-full // 4)
    return min(full, -(-n // quarter) * quarter) if n else 0


def _best_generation(rows: list[Metrics], best_fitness: float) -> int:
    """The first generation whose best equals the best ever."""
    return next((r["generation"] for r in rows if r["best"] == best_fitness),
                rows[-1]["generation"])


class RunSession:
    """One run's host-side bookkeeping around the generation step.

    `pending()` proposes the next generation and returns the hands that need simulating (None
    when the run is complete), `complete(evaluation)` accepts it and records it (metrics row,
    best hands, checkpoint, progress line), `finish()` writes the final files.
    """

    def __init__(self, cfg: Config, rd: RunDir, resume: bool, evaluator: Evaluator,
                 progress: Callable[[str], None] = print,
                 stop: Callable[[Metrics], bool] | None = None):
        self.cfg, self.rd, self.progress, self.stop = cfg, rd, progress, stop
        self.num_generations = cfg.ga.num_generations
        self.num_samples = fitness_samples(cfg).num_samples  # S x replicas
        self.full_worlds = cfg.ga.population_size * self.num_samples
        self.root = jax.random.key(cfg.run.seed)
        backend = evaluator.backend
        self.ckpt_info = {"num_generations": self.num_generations, "seed": cfg.run.seed,
                          "backend": backend.name}
        self.timed: list[float] = []
        self._proposal: Proposal | None = None
        self._start = 0.0
        if resume:
            self.state, _ = checkpoint.load(rd.checkpoint_dir)
            rd.resume(self.state.generation, cfg)
            self.rows = rd.read_metrics()
            progress(f"resuming {rd.path} after generation {self.state.generation}")
        else:
            rd.start(cfg, make_meta(cfg, backend.name, backend.device,
                                    bit_reproducible=backend.bit_reproducible))
            self.state, self.rows = None, []

    @property
    def stopped(self) -> bool:
        """Whether `stop` said so of the last generation's metrics row."""
        return self.stop is not None and bool(self.rows) and self.stop(self.rows[-1])

    @property
    def done(self) -> bool:
        return self.state is not None and (self.state.generation >= self.num_generations - 1
                                           or self.stopped)

    def pending(self):
        """The hands to simulate next (a Genome, possibly of 0 hands), or None when done."""
        if self.done:
            return None
        self._start = time.perf_counter()
        self._proposal = propose(self.cfg, self.root, self.state)
        return self._proposal.to_simulate

    def complete(self, evaluation: Evaluation | None) -> None:
        """Accepts the evaluation of `pending()`'s hands (None when it had none) and records
        the generation."""
        proposal, first = self._proposal, self.state is None
        self.state = accept(proposal, evaluation, self.state)
        seconds = time.perf_counter() - self._start
        self.rows.append(generation_metrics(self.state, seconds, self.cfg))
        self._record()
        g = self.state.generation
        if (g + 1) % self.cfg.run.checkpoint_every == 0 or self.done:
            checkpoint.save(self.rd.checkpoint_dir, self.state, self.ckpt_info)
        eta = None
        if not first:
            self.timed.append(seconds)
            # The first step of a process compiles next_population: leave it out of the rate.
            if len(self.timed) > 1:
                eta = float(np.mean(self.timed[1:])) * (self.num_generations - 1 - g)
        line = progress_line(self.rows[-1], self.num_generations, eta, self.num_samples)
        if proposal.num_simulated < len(proposal.source):
            line += f"  [{proposal.num_simulated}/{len(proposal.source)} simulated]"
        self.progress(line)

    def _record(self) -> None:
        """One generation's metrics row, its best hand and the best hand so far."""
        rd, state, rows = self.rd, self.state, self.rows
        rd.append_metrics(rows[-1])
        i = int(np.argmax(ranked(state.fitness)))
        rd.write_best(state.generation, to_dict(index(state.population, i)), state.fitness[i])
        rd.write_best_genome(_best_generation(rows, float(state.best_fitness)),
                             to_dict(state.best), state.best_fitness)

    def generations_done(self) -> int:
        """Generations completed so far (0 before the first)."""
        return 0 if self.state is None else self.state.generation + 1

    def checkpoint_now(self) -> None:
        """Saves the checkpoint of the last completed generation (a slice's end), unless
        `complete` just saved it."""
        if self.state is None:
            return
        if (self.state.generation + 1) % self.cfg.run.checkpoint_every != 0:
            checkpoint.save(self.rd.checkpoint_dir, self.state, self.ckpt_info)

    def finish(self) -> EvolutionState:
        """The final files: population.npz, the fitness plot, best_hand.xml."""
        rd, cfg, state = self.rd, self.cfg, self.state
        pop = state.population
        controller = {} if pop.controller is None else {  # the evolved controller's genes
            f"controller_{f.name}": np.asarray(getattr(pop.controller, f.name))
            for f in dataclasses.fields(pop.controller)}
        rd.write_population({
            "active": np.asarray(pop.active, bool),
            "length": np.asarray(pop.length, np.float32),
            "height": np.asarray(pop.height, np.float32),
            **controller,
            "fitness": np.asarray(state.fitness, np.float32),
            "generation": np.int64(state.generation),
        })
        o = cfg.object
        save_fitness_plot(rd.fitness_plot_path, self.rows,
                          run_title(o.shape, o.size, cfg.run.seed))
        rd.write_hand_xml(hand_mjcf(cfg, state.best))
        return state


def batch_compatible(cfgs: list[Config]) -> None:
    """Raises ValueError unless the runs can share one compiled rollout: the same world,
    physics, controller, fitness (so the same fitness.replicas: every run has S x K samples),
    shape and angles (sizes may differ, except for a mesh, whose size is fixed at compile
    time)."""
    from mjx_gripper.objects import scales_at_run_time

    base = cfgs[0]
    for cfg in cfgs[1:]:
        for section in BATCHED_SECTIONS:
            if getattr(cfg, section) != getattr(base, section):
                raise ValueError(f"runs differ in [{section}]: they cannot share a rollout")
        if (cfg.object.shape, cfg.object.angles) != (base.object.shape, base.object.angles):
            raise ValueError("runs of different shapes or angles cannot share a rollout")
        if not scales_at_run_time(cfg.object.shape) and cfg.object.size != base.object.size:
            raise ValueError(f"{cfg.object.shape} runs of different sizes cannot share a "
                             "rollout (a mesh, fixed at compile time)")


def _check_evaluator(evaluator: Evaluator, cfg: Config, same_size: bool) -> None:
    """ValueError unless `evaluator` simulates `cfg`'s world (any fitness.replicas: the same
    world), object shape and, if `same_size`, object size (batched runs may differ in size)."""
    world, own = without_replicas(evaluator.cfg), without_replicas(cfg)
    if (any(getattr(world, s) != getattr(own, s) for s in BATCHED_SECTIONS)
            or world.object.shape != own.object.shape
            or (same_size and world.object != own.object)):
        raise ValueError("the evaluator was built for another world, object, physics, "
                         "controller or fitness config than the run's")


def _evolve(sessions: list[RunSession], evaluator: Evaluator,
            deadline: Deadline | None = None) -> None:
    """Steps every session to its last generation, one batched evaluation per generation.

    `deadline`: where it allows no other generation (`Deadline.allows_another`), every
    unfinished session is checkpointed and TimeLimitError raised."""
    while True:
        now = time.monotonic()
        if (deadline is not None and not deadline.allows_another()
                and any(not s.done for s in sessions)):
            for s in sessions:
                s.checkpoint_now()
            raise TimeLimitError(
                [(s.rd.path, s.generations_done(), s.num_generations) for s in sessions
                 if not s.done], [s.rd.path for s in sessions if s.done])
        live = [(s, pop) for s in sessions if (pop := s.pending()) is not None]
        if not live:
            return
        need = [(s, p) for s, p in live if p.active.shape[0]]  # 0: every hand repeated
        worlds = sum(p.active.shape[0] * s.num_samples for s, p in need)
        pad = padded_worlds(worlds, sum(s.full_worlds for s, _ in live))
        evals = (evaluator.evaluate_many([p for _, p in need], [s.cfg for s, _ in need],
                                         pad_to=pad) if need else [])
        by_session = {id(s): ev for (s, _), ev in zip(need, evals, strict=True)}
        for session, _ in live:
            session.complete(by_session.get(id(session)))
        if deadline is not None:
            deadline.last = time.monotonic() - now


def run_many(cfgs: list[Config], run_dirs: list[str | Path] | None = None, resume: bool = False,
             progress: Callable[[str], None] = print, evaluator: Evaluator | None = None,
             labels: bool = True, stop: Callable[[Metrics], bool] | None = None,
             deadline: Deadline | None = None) -> list[tuple[EvolutionState, Path]]:
    """Evolves several runs (seeds, sizes of one shape) in lock-step, one batched evaluation
    per generation. Each run writes its own run directory, exactly as alone; runs may be at
    different generations when resumed (`resume`: each run with a checkpoint continues from it).

    Args:
      run_dirs: one per config (default io.run_dir.default_run_dir of each).
      progress: called with one line per generation and run (prefixed by the run's object and
        seed when `labels`).
      evaluator: an Evaluator for cfgs[0]'s world (built, and closed at the end, if None).
      stop: called with each generation's metrics row; a run it returns True for ends there
        (checkpointed, its final files written), as if that were its last generation.
      deadline: no generation starts that would end after it (`Deadline`); the runs it leaves
        unfinished are checkpointed, the finished ones get their final files, and
        TimeLimitError is raised.
    """
    batch_compatible(cfgs)
    rds = [RunDir(p) for p in (run_dirs or [default_run_dir(c) for c in cfgs])]
    own_evaluator = evaluator is None
    evaluator = Evaluator(cfgs[0]) if own_evaluator else evaluator
    locks = contextlib.ExitStack()
    try:
        for rd in rds:  # one writer per run directory (RunDir.lock)
            locks.enter_context(rd.lock())
        sessions = []
        for cfg, rd in zip(cfgs, rds, strict=True):
            _check_evaluator(evaluator, cfg, same_size=False)
            info = checkpoint.read_info(rd.checkpoint_dir)
            go_on = resume and bool(info)
            check_run_dir(rd, cfg, go_on, info)
            if go_on and info.get("backend") != evaluator.backend.name:
                raise RunDirError(f"{rd.path}: the run used backend {info.get('backend')!r}; "
                                  f"resume it with --backend {info.get('backend')}")
            label = f"{cfg.object.size} {cfg.object.shape} seed {cfg.run.seed}"
            say = progress if not labels else (
                lambda line, label=label: progress(f"[{label}] {line}"))
            sessions.append(RunSession(cfg, rd, go_on, evaluator, say, stop))
        try:
            _evolve(sessions, evaluator, deadline)
        except TimeLimitError:
            for s in sessions:
                if s.done:
                    s.finish()
            raise
        return [(s.finish(), s.rd.path) for s in sessions]
    finally:
        locks.close()
        if own_evaluator:
            evaluator.close()


def run(cfg: Config, run_dir: str | Path | None = None, resume: bool = False,
        progress: Callable[[str], None] = print, evaluator: Evaluator | None = None,
        stop: Callable[[Metrics], bool] | None = None,
        deadline: Deadline | None = None) -> tuple[EvolutionState, Path]:
    """Evolves generations 0..num_generations-1 into a run directory; returns (state, run dir).

    Args:
      run_dir: the run directory (default io.run_dir.default_run_dir(cfg)).
      resume: continue from the run directory's checkpoint (the config may differ only in
        io.run_dir.RESUMABLE_KEYS, e.g. more generations); an error if there is none.
      progress: called with one line per generation.
      evaluator: an Evaluator for cfg (built, and closed at the end, if None).
      stop, deadline: as run_many's.
    """
    rd = RunDir(run_dir if run_dir is not None else default_run_dir(cfg))
    check_run_dir(rd, cfg, resume, checkpoint.read_info(rd.checkpoint_dir))
    if evaluator is not None:
        _check_evaluator(evaluator, cfg, same_size=True)
    ((state, path),) = run_many([cfg], [rd.path], resume, progress, evaluator, labels=False,
                                stop=stop, deadline=deadline)
    return state, path
