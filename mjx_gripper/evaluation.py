"""`Evaluator.evaluate(genomes, samples)`: the fitness of P hands over S samples in one call.

The hands and samples are laid out as worlds (`worlds.layout`), simulated by the config's
backend (`backends/`, `run.backend`: auto, mjx, warp or mujoco) and folded back into one
Evaluation per hand: the mean fitness over the samples (`hand_fitness`: unstable_fitness for a
hand with an unstable sample) and the per-sample outcomes. Genomes may carry any leading batch
shape ([P], [seeds, P]); every hand sees every sample.

The pull term (`fitness.pull` > 0, off by default): every world also runs the pull test at
`fitness.pull_level` x the object's weight in the six directions of `grasp_tests.DIRECTIONS`
(a second call of 6 x the worlds, `pull_worlds`), and a sample's fitness is scaled by the share
it survived (`pull_term`); its other outcome fields stay the thesis episode's.

`pad_to`: backends that compile one program per world count (`Backend.compiles_per_size`) get
fewer worlds padded up to this many (copies of the last, whose results are dropped), so that
calls of varying size share a compiled rollout; the others run exactly the worlds given.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .backends.registry import make_backend
from .config import Config
from .fitness import Outcome
from .grasp_tests import DIRECTIONS, direction_vectors, survived
from .samples import Samples, fitness_samples
from .worlds import Worlds, concat, layout, pad, per_hand, take


class Evaluation(NamedTuple):
    fitness: np.ndarray  # float32[..., P], mean of the samples' fitness (`hand_fitness`)
    outcome: Outcome  # fields [..., P, S]


def hand_fitness(outcome: Outcome) -> np.ndarray:
    """float32[..., P]: each hand's fitness, the mean of its samples' fitness [..., P, S]; a
    hand with an unstable sample (a blow-up or an overflow, scored `fitness.unstable_fitness`)
    takes that sample's fitness instead, however well its other samples did. A mean would let a
    hand holding in 3 of 4 samples (~27,000 each) stay an elite with the fourth blown up; so
    every such hand ranks below every hand whose samples all ran clean (whose fitness, thesis
    eq. 3, goes below 0 only by the centimetres its object fell): it is no elite while its
    generation has `ga.num_elites` clean hands, nor the best once a clean hand was seen."""
    f = np.asarray(outcome.fitness, np.float32)
    bad = np.asarray(outcome.unstable, bool)
    return np.where(bad.any(-1), np.where(bad, f, np.inf).min(-1), f.mean(-1)).astype(np.float32)


def evaluation_of(outcome: Outcome) -> Evaluation:
    """The Evaluation of per-sample outcomes [..., P, S] (`hand_fitness` per hand)."""
    return Evaluation(hand_fitness(outcome), outcome)


def pull_worlds(worlds: Worlds, cfg: Config) -> Worlds:
    """The pull term's worlds: each world six times (world-major), pulled at
    `fitness.pull_level` x the object's weight in each of `grasp_tests.DIRECTIONS`."""
    d = len(DIRECTIONS)
    rep = worlds.select(np.repeat(np.arange(worlds.num_worlds), d))
    pull = np.tile(direction_vectors() * cfg.fitness.pull_level, (worlds.num_worlds, 1))
    return rep._replace(pull=pull.astype(np.float32))


def pull_term(outcome: Outcome, tested: Outcome, cfg: Config) -> Outcome:
    """`outcome` [W] (the thesis's episode) with the pull term in its fitness: a sample's eq. 3
    value f > 0 (and stable) becomes f x (1 - w + w x h), w = fitness.pull, h = the share of
    its six pulls (`tested` [W x 6], `pull_worlds`) survived (`grasp_tests.survived`); its
    `slip` is the largest of the six. Other fields are the episode's own."""
    d = len(DIRECTIONS)
    n = np.shape(outcome.fitness)[0]
    held = survived(tested, cfg).reshape(n, d).mean(-1)
    w = cfg.fitness.pull
    f = np.asarray(outcome.fitness, np.float32)
    good = (f > 0) & ~np.asarray(outcome.unstable, bool)
    fitness = np.where(good, f * np.float32(1 - w + w * held), f).astype(np.float32)
    slip = np.asarray(tested.slip, np.float32).reshape(n, d).max(-1)
    return outcome._replace(fitness=fitness, slip=slip)


class Evaluator:
    """Evaluates populations for one config (object shape, size, physics) on one backend
    (`backend`: a name of backends.CHOICES; None: the config's run.backend)."""

    def __init__(self, cfg: Config, backend: str | None = None):
        self.cfg = cfg
        self.backend = make_backend(cfg, backend)

    def simulate(self, worlds: Worlds, pad_to: int | None = None) -> Outcome:
        """Runs W independent worlds; numpy Outcome with fields [W]."""
        n = worlds.num_worlds
        if pad_to is not None and self.backend.compiles_per_size:
            worlds = pad(worlds, pad_to)
        return take(self.backend.simulate(worlds), n)

    def simulate_fitness(self, worlds: Worlds, pad_to: int | None = None) -> Outcome:
        """`simulate`, with the pull term (`fitness.pull` > 0, worlds without a grasp test of
        their own) folded into each world's fitness (`pull_term`)."""
        out = self.simulate(worlds, pad_to)
        if not self.cfg.fitness.pull or worlds.has_test:
            return out
        pulls = pull_worlds(worlds, self.cfg)
        tested = self.simulate(pulls, None if pad_to is None else pad_to * len(DIRECTIONS))
        return pull_term(out, tested, self.cfg)

    def evaluate(self, genomes, samples: Samples, pad_to: int | None = None) -> Evaluation:
        """Fitness (mean over samples) and per-sample outcomes of every hand in every sample."""
        batch = np.shape(genomes.active)[:-2]
        out = self.simulate_fitness(layout(genomes, samples, self.cfg), pad_to)
        return evaluation_of(per_hand(out, batch, samples.num_samples))

    def evaluate_many(self, populations, cfgs: list[Config],
                      pad_to: int | None = None) -> list[Evaluation]:
        """Several runs' populations, each in its own config's fitness samples (its seed's
        replicas, its size and palm gap), in ONE call of the backend; one Evaluation per run.

        Each world is independent of the others, so every run's numbers are those it gets alone
        (tests/test_evolve_batch.py checks this bit for bit on MuJoCo C)."""
        parts, shapes = [], []
        for pop, cfg in zip(populations, cfgs, strict=True):
            samples = fitness_samples(cfg)
            parts.append(layout(pop, samples, cfg))  # sizes share the compiled object
            shapes.append((pop.active.shape[0], samples.num_samples))
        out = self.simulate_fitness(concat(parts), pad_to)
        results, at = [], 0
        for p, s in shapes:
            o = Outcome(*(np.asarray(x)[at:at + p * s].reshape(p, s) for x in out))
            results.append(evaluation_of(o))
            at += p * s
        return results

    def close(self) -> None:
        self.backend.close()
