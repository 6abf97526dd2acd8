"""The world layout: P hands x S samples laid out as W = P x S independent worlds.

A *world* is one hand in one sample. Every backend (`backends/`) simulates a `Worlds` batch and
returns one `Outcome` per world; `layout` is the one place where hands and samples become worlds
(world = hand x S + sample) and `pad` the one padding rule (copies of the last world, whose
results the caller drops). With an evolved controller each world also carries its hand's
controller genes (`controller`, a `controller_genes.ControllerGenes` with leading [W]); under
the script it is None. A world may carry a grasp test after its episode (`pull`, `shake`, from
the samples: grasp_tests.py); without one they are None.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import numpy as np

from . import objects
from .config import Config
from .fitness import Outcome
from .samples import Samples


class Worlds(NamedTuple):
    """W worlds as flat arrays (a pytree; numpy on the host, jax arrays on a device)."""

    active: Any  # bool[W, 5, 3], the hand's blocks
    length: Any  # float32[W, 5, 3], m
    height: Any  # float32[W, 5, 3], m
    angle: Any  # float32[W], rad, the object's turn about world x
    offset: Any  # float32[W, 2], m, the object's horizontal offset from the palm axis
    scale: Any  # float32[W], the object's size relative to the compiled one (idx.half_sizes)
    gap: Any  # float32[W], m, palm underside above the object's top at the start
    controller: Any = None  # ControllerGenes [W] of the evolved controller; None: the script
    pull: Any = None  # float32[W, 3], the grasp test's pull peak in object weights; None: none
    shake: Any = None  # float32[W], m, the grasp test's shake amplitude; None: none

    @property
    def has_test(self) -> bool:
        """Whether the worlds run a grasp test after the episode (grasp_tests.py)."""
        return self.pull is not None or self.shake is not None

    @property
    def num_worlds(self) -> int:
        return int(np.shape(self.active)[0])

    def first(self, n: int) -> Worlds:
        """The first n worlds."""
        return self.select(slice(0, n))

    def select(self, index) -> Worlds:
        """The worlds at `index` (a slice or an index array), controller genes included."""
        return jax.tree.map(lambda x: np.asarray(x)[index], self)


def as_worlds(active, length, height, angle, offset, scale, gap, controller=None, pull=None,
              shake=None) -> Worlds:
    """Worlds with the layout's dtypes (bool masks, float32 sizes, poses and grasp tests; the
    controller genes as numpy arrays)."""
    if controller is not None:
        controller = jax.tree.map(np.asarray, controller)
    f32 = lambda x: None if x is None else np.asarray(x, np.float32)  # noqa: E731
    return Worlds(np.asarray(active, bool),
                  *(np.asarray(x, np.float32) for x in (length, height, angle, offset, scale,
                                                         gap)), controller, f32(pull), f32(shake))


def layout(genomes, samples: Samples, cfg: Config) -> Worlds:
    """Every hand of `genomes` (any leading batch shape, flattened to P) in every sample.

    The object scale is the samples' scale times the config's size against the compiled object
    (`objects.size_scale`); the palm gap is the config's (`objects.palm_gap`).
    """
    active = np.asarray(genomes.active, bool)
    p = int(np.prod(active.shape[:-2]))
    s = samples.num_samples

    def rep(x):
        return np.repeat(np.asarray(x).reshape(p, 5, 3), s, axis=0)

    def tile(x):
        return np.tile(np.asarray(x), (p,) + (1,) * (np.ndim(x) - 1))

    controller = None
    if genomes.controller is not None:
        controller = jax.tree.map(
            lambda x: np.repeat(np.asarray(x).reshape((p,) + np.shape(x)[len(active.shape) - 2:]),
                                s, axis=0), genomes.controller)
    opt = lambda x: None if x is None else tile(x)  # noqa: E731
    return as_worlds(rep(active), rep(genomes.length), rep(genomes.height), tile(samples.angle),
                     tile(samples.offset), tile(samples.scale) * objects.size_scale(cfg),
                     np.full(p * s, objects.palm_gap(cfg), np.float32), controller,
                     opt(samples.pull), opt(samples.shake))


def concat(parts: list[Worlds]) -> Worlds:
    """One batch of several layouts, in order."""
    return jax.tree.map(lambda *cols: np.concatenate(cols), *parts)


def pad(worlds: Worlds, n: int) -> Worlds:
    """`worlds` with copies of the last world appended up to n worlds (no-op if n <= W)."""
    have = worlds.num_worlds
    if n <= have:
        return worlds
    return jax.tree.map(lambda a: np.concatenate([a, np.repeat(np.asarray(a)[-1:], n - have,
                                                               axis=0)]), worlds)


def take(outcome: Outcome, n: int) -> Outcome:
    """The first n worlds of an Outcome (numpy), dropping padded worlds."""
    return Outcome(*(np.asarray(x)[:n] for x in outcome))


def per_hand(outcome: Outcome, batch: tuple[int, ...], num_samples: int) -> Outcome:
    """A flat [W] Outcome reshaped to [*batch, S] (the inverse of `layout`'s flattening)."""
    return Outcome(*(np.asarray(x).reshape(batch + (num_samples,)) for x in outcome))
