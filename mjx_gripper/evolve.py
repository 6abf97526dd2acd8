"""The evolution's state and its one generation step (docs/design.md,
'The genetic algorithm').

A generation is two halves around one evaluation, so that the host loop (`runner.py`) can
evaluate several runs' hands in one batched call:

- `propose(cfg, root, state)`: the next population (generation 0: `random_population`; later:
  `next_population`, selection and variation, then with `refine.elites` the memetic rows of
  `refine.py`), and for each child the hand of the last
  generation it repeats bit for bit, if any (`run.reuse_fitness`);
- `accept(proposal, evaluation, state)`: the evaluated generation, repeated hands taking their
  earlier outcomes, and the best hand ever seen kept (ties keep the older hand).

`step(cfg, root, state, evaluate)` is the two composed around one evaluation; `runner.py` calls
`propose` and `accept`, and nothing else makes a generation.

Unstable samples: a hand with a blown-up or overflowed sample takes `fitness.unstable_fitness`
as its fitness (`evaluation.hand_fitness`), so selection and the best-ever rank it below every
hand whose samples all ran clean: it is never an elite while its generation has
`ga.num_elites` clean hands, nor the best once a clean hand has been seen.

Keys: root = jax.random.key(seed); generation g uses fold_in(root, g) (generation 0: the random
population; g >= 1: the variation). A resumed run therefore needs only the seed and the
checkpoint's generation, and replays the same bits. Evaluation itself draws no randomness: a
hand's fitness is the mean over `samples.fitness_samples(cfg)`, fixed for the whole run.

Repeated hands: a child identical to a hand of the last generation (each elite's unmutated
clone, and clones no variation touched: about 30% of a population) takes that hand's outcomes
instead of being simulated again. On MuJoCo C this is bit-identical to simulating it
(tests/test_evolve.py). Under MJX and Warp a world's last bits depend on where it sits in the
batch (seen on MJX on a CPU: benchmarks/NOTES.md section 17), so there the run differs from one
that simulates every hand as a reordered batch would, and an elite keeps its fitness rather than
redrawing it.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import NamedTuple

import jax
import numpy as np

from mjx_gripper.config import Config
from mjx_gripper.evaluation import Evaluation, evaluation_of
from mjx_gripper.fitness import HOLD, Outcome, classify
from mjx_gripper.genome import Genome, describe, index, num_blocks, random_population
from mjx_gripper.operators import next_population
from mjx_gripper.refine import refine_population
from mjx_gripper.types import Key, Metrics

EvaluateFn = Callable[[Genome], Evaluation]


class EvolutionState(NamedTuple):
    """One generation, evaluated; higher fitness is better."""

    population: Genome  # [P, 5, 3]
    fitness: np.ndarray  # float32[P], mean over the samples
    outcome: Outcome  # numpy fields [P, S]
    best: Genome  # [5, 3], the best hand of all generations so far
    best_fitness: np.ndarray  # float32[]
    generation: int  # 0 = the random population


class Proposal(NamedTuple):
    """The next generation before evaluation."""

    generation: int
    children: Genome  # [P], the whole population
    source: np.ndarray  # int64[P], the hand of the last generation each child repeats, or -1

    @property
    def to_simulate(self) -> Genome:
        """The children that repeat no hand (possibly none: 0 hands)."""
        return index(self.children, np.flatnonzero(self.source < 0))

    @property
    def num_simulated(self) -> int:
        return int(np.sum(self.source < 0))


def generation_key(root: Key, generation: int) -> Key:
    """The key of generation `generation`: fold_in(root, generation)."""
    return jax.random.fold_in(root, generation)


def ranked(fitness: np.ndarray) -> np.ndarray:
    """Fitness with NaN as -inf (NaN never becomes the best; evosax's rule, sign flipped)."""
    return np.where(np.isnan(fitness), -np.inf, fitness)


@functools.lru_cache(maxsize=8)
def _operators(ga, world, controller, refine) -> tuple[Callable, Callable, Callable]:
    """The jitted random population, variation and memetic refinement of one GA, world,
    controller and refine config (compiled once per process however many runs or seeds share
    them; the operators read no other section)."""
    cfg = Config().replace(ga=ga, world=world, controller=controller, refine=refine)
    return (jax.jit(functools.partial(random_population, cfg=cfg, n=ga.population_size)),
            jax.jit(functools.partial(next_population, cfg=cfg)),
            jax.jit(functools.partial(refine_population, cfg=cfg)))


def repeated_hands(children: Genome, previous: Genome) -> np.ndarray:
    """int64[P]: for each child, the index of a hand of `previous` identical to it (the same
    active mask, sizes and controller genes, bit for bit, inactive entries included), else -1."""
    def keys(g: Genome) -> list[bytes]:
        leaves = [np.asarray(x) for x in jax.tree.leaves(g)]
        return [b"".join(x[i].tobytes() for x in leaves) for i in range(leaves[0].shape[0])]

    seen: dict[bytes, int] = {}
    for j, k in enumerate(keys(previous)):
        seen.setdefault(k, j)
    return np.array([seen.get(k, -1) for k in keys(children)], np.int64)


def propose(cfg: Config, root: Key, state: EvolutionState | None) -> Proposal:
    """The next generation's population (generation 0 when `state` is None) and the hands it
    repeats (none unless run.reuse_fitness)."""
    random_fn, vary_fn, refine_fn = _operators(cfg.ga, cfg.world, cfg.controller, cfg.refine)
    if state is None:
        generation = 0
        children = random_fn(generation_key(root, 0))
    else:
        generation = state.generation + 1
        key = generation_key(root, generation)
        children = vary_fn(key, state.population, state.fitness)
        if cfg.refine.elites:  # the memetic step (refine.py): the last generation's
            # perturbations (it held some from generation 1 on) and this generation's
            previous = {} if state.generation < 1 else {
                "prev_key": generation_key(root, state.generation),
                "previous": state.population, "previous_fitness": state.fitness}
            children = refine_fn(key, children, **previous)
    p = cfg.ga.population_size
    source = (repeated_hands(children, state.population)
              if state is not None and cfg.run.reuse_fitness else np.full(p, -1, np.int64))
    return Proposal(generation, children, source)


def merged(source: np.ndarray, previous: Outcome | None, fresh: Evaluation | None
           ) -> Evaluation:
    """The whole population's Evaluation: hand i's outcomes are previous[source[i]] where
    source[i] >= 0, else the next of `fresh`'s (in order). A run's fitness samples (replicas
    included) are fixed and MuJoCo C's worlds independent of their batch, so there this is what
    simulating the repeated hands again gives, bit for bit."""
    if not np.any(source >= 0):
        return fresh
    new = source < 0
    fields = []
    for name in Outcome._fields:
        x = np.asarray(getattr(previous, name))[np.maximum(source, 0)]
        if fresh is not None:
            x[new] = np.asarray(getattr(fresh.outcome, name))
        fields.append(x)
    return evaluation_of(Outcome(*fields))


def accept(proposal: Proposal, evaluation: Evaluation | None,
           state: EvolutionState | None) -> EvolutionState:
    """The evaluated generation (`evaluation`: of `proposal.to_simulate`, None if it has no
    hands), best-ever updated (ties keep the older hand)."""
    evaluation = merged(proposal.source, None if state is None else state.outcome, evaluation)
    population = proposal.children
    fitness = np.asarray(evaluation.fitness, np.float32)
    i = int(np.argmax(ranked(fitness)))
    if state is None or ranked(fitness)[i] > ranked(state.best_fitness):
        best, best_fitness = index(population, i), fitness[i]
    else:
        best, best_fitness = state.best, state.best_fitness
    outcome = Outcome(*(np.asarray(x) for x in evaluation.outcome))
    return EvolutionState(population, fitness, outcome, best, np.float32(best_fitness),
                          proposal.generation)


def step(cfg: Config, root: Key, state: EvolutionState | None,
         evaluate: EvaluateFn) -> EvolutionState:
    """One generation: propose, evaluate the hands that repeat none, accept."""
    proposal = propose(cfg, root, state)
    hands = proposal.to_simulate
    evaluation = evaluate(hands) if hands.active.shape[0] else None
    return accept(proposal, evaluation, state)


def generation_metrics(state: EvolutionState, seconds: float, cfg: Config) -> Metrics:
    """The metrics row of an evaluated generation (io.run_dir.METRIC_FIELDS); `best_held`: in
    how many of its samples the generation's best hand holds (`fitness.classify` with cfg's
    thresholds), all of them when it solves the task."""
    fitness = np.asarray(state.fitness, np.float64)
    blocks = np.asarray(num_blocks(state.population))
    i = int(np.argmax(ranked(state.fitness)))
    return {
        "generation": int(state.generation),
        "best": float(state.fitness[i]),
        "mean": float(np.mean(fitness)),
        "median": float(np.median(fitness)),
        "best_ever": float(state.best_fitness),
        "mean_blocks": float(np.mean(blocks)),
        "best_blocks": int(blocks[i]),
        "seconds": float(seconds),
        "num_unstable": int(np.sum(state.outcome.unstable)),  # overflowed samples included
        "num_overflow": int(np.sum(state.outcome.overflow)),  # of which the engine overflowed
        "best_held": int(np.sum(classify(state.outcome, cfg)[i] == HOLD)),
    }


def best_summary(state: EvolutionState) -> str:
    """'best fitness 41.20: 12 blocks, fingers [3, 2, 3, 2, 2]'."""
    return f"best fitness {float(state.best_fitness):.2f}: {describe(state.best)}"
