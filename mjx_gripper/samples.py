"""Object poses a hand is tested in (docs/design.md, 'Samples', 'Robustness scenarios').

A sample is one placement of the object: a rotation about the world x axis (0 deg = long axis
vertical), a horizontal offset from the palm axis, and a size scale relative to the configured
size. Every hand of a population sees the same samples (common random numbers), so ranks reflect
the genome, not luck. Samples carry no randomness themselves: noise is drawn once, here, from an
explicit key.

A hand's fitness is the mean over `fitness_samples(cfg)`: the training samples themselves (the
thesis's single noise-free trial per sample) when `fitness.replicas` is 1, else each training
sample as K = `fitness.replicas` replicas with the thesis's trial noise (`with_noise`, bounds
`fitness.replica_angle_noise` and `fitness.replica_offset_noise`; spheres get offset noise only,
as in robustness scenario 1). The replicas are drawn once per run from `run.seed` (its own
stream, `replica_rng`), so every hand of every generation of a run sees the same S x K poses:
repeated hands may reuse their outcomes (`run.reuse_fitness`) and a resumed run redraws exactly
the same poses.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numpy as np

from .config import Config


class Samples(NamedTuple):
    """S object placements; numpy or jax arrays."""

    angle: np.ndarray  # float32[S], rad, rotation about world x
    offset: np.ndarray  # float32[S, 2], m, horizontal (x, y) offset of the object's centre
    scale: np.ndarray  # float32[S], size relative to cfg.object.size (1 = as configured)
    pull: np.ndarray | None = None  # float32[S, 3], the grasp test's pull (grasp_tests.py):
    # its peak force in object weights, world frame; None: no pull
    shake: np.ndarray | None = None  # float32[S], m, the grasp test's shake amplitude; None:
    # no shake

    @property
    def num_samples(self) -> int:
        return int(np.shape(self.angle)[0])

    @property
    def has_test(self) -> bool:
        """Whether the samples run a grasp test after the episode (grasp_tests.py)."""
        return self.pull is not None or self.shake is not None


def training_samples(cfg: Config) -> Samples:
    """The thesis's training samples: the configured angles, no noise; the sphere has one."""
    angles = cfg.object.angles[:1] if cfg.object.shape == "sphere" else cfg.object.angles
    return make_samples(np.deg2rad(np.asarray(angles, np.float32)))


REPLICA_STREAM = 0x5245504C  # ours: "REPL"; robustness scenarios use streams 0..4 (trials.py)
REPLICA_KEYS = ("replicas", "replica_angle_noise", "replica_offset_noise")  # in [fitness]


def replica_rng(seed: int) -> np.random.Generator:
    """The noise stream of a run's fitness replicas: fixed by the seed, independent of the
    robustness scenarios' streams."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), REPLICA_STREAM]))


def fitness_samples(cfg: Config) -> Samples:
    """The S x K samples a hand's fitness is the mean over (S training samples, K =
    cfg.fitness.replicas), sample-major: replica k of training sample s is sample s * K + k.

    K = 1: `training_samples(cfg)` itself, no noise (the thesis). K > 1: every replica gets the
    thesis's trial noise, rotation U(0, fitness.replica_angle_noise deg) about x (none for the
    sphere) and offset U(0, fitness.replica_offset_noise m), drawn from `replica_rng(run.seed)`:
    the same poses for every hand and generation of the run.
    """
    base = training_samples(cfg)
    k = cfg.fitness.replicas
    if k == 1:
        return base
    repeated = Samples(np.repeat(base.angle, k), np.repeat(base.offset, k, axis=0),
                       np.repeat(base.scale, k))
    f = cfg.fitness
    return with_noise(repeated, replica_rng(cfg.run.seed), f.replica_angle_noise,
                      f.replica_offset_noise, rotate=cfg.object.shape != "sphere")


def without_replicas(cfg: Config) -> Config:
    """cfg with the replica settings at their defaults: what an Evaluator depends on (the
    replicas choose the poses it is given, not the world it simulates)."""
    default = type(cfg.fitness)()
    fitness = dataclasses.replace(cfg.fitness,
                                  **{k: getattr(default, k) for k in REPLICA_KEYS})
    return cfg.replace(fitness=fitness)


def make_samples(angle, offset=None, scale=None, pull=None, shake=None) -> Samples:
    """Builds Samples from angles (rad) with zero offset and unit scale by default, and no
    grasp test unless `pull` ([S, 3], object weights) or `shake` ([S], m) is given."""
    angle = np.asarray(angle, np.float32).reshape(-1)
    n = angle.shape[0]
    offset = np.zeros((n, 2), np.float32) if offset is None else np.asarray(offset, np.float32)
    scale = np.ones((n,), np.float32) if scale is None else np.asarray(scale, np.float32)
    if pull is not None:
        pull = np.asarray(pull, np.float32).reshape(n, 3)
    if shake is not None:
        shake = np.asarray(shake, np.float32).reshape(n)
    return Samples(angle, offset.reshape(n, 2), scale.reshape(n), pull, shake)


def with_noise(samples: Samples, rng: np.random.Generator, max_angle_deg: float = 1.0,
               max_offset: float = 0.001, rotate: bool = True) -> Samples:
    """Adds the thesis's trial noise: rotation U(0, 1 deg) about x, offset U(0, 1 mm).

    The offset's direction is uniform in the horizontal plane (ours: the thesis gives only the
    magnitude).
    """
    n = samples.num_samples
    d_angle = np.deg2rad(rng.uniform(0.0, max_angle_deg, n)) if rotate else np.zeros(n)
    r = rng.uniform(0.0, max_offset, n)
    phi = rng.uniform(0.0, 2 * np.pi, n)
    offset = np.stack([r * np.cos(phi), r * np.sin(phi)], -1)
    return samples._replace(angle=(samples.angle + d_angle).astype(np.float32),
                            offset=(samples.offset + offset).astype(np.float32))
