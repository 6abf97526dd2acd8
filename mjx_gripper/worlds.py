"""The world layout: P hands x S samples laid out as W = P x S independent worlds.

A *world* is one hand in one sample. Every backend (`backends/`) simulates a `Worlds` batch and
returns one `Outcome` per world; `layout` is the one place where hands and samples become worlds
(world = hand x S + sample) and `pad` the one padding rule (copies of the last world, whose
results the caller drops).
"""

from __future__ import annotations

from typing import Any, NamedTuple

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

    @property
    def num_worlds(self) -> int:
        return int(np.shape(self.active)[0])


def as_worlds(active, length, height, angle, offset, scale, gap) -> Worlds:
    """Worlds with the layout's dtypes (bool masks, float32 sizes and poses)."""
    return Worlds(np.asarray(active, bool),
                  *(np.asarray(x, np.float32) for x in (length, height, angle, offset, scale,
                                                         gap)))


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

    return as_worlds(rep(active), rep(genomes.length), rep(genomes.height), tile(samples.angle),
                     tile(samples.offset), tile(samples.scale) * objects.size_scale(cfg),
                     np.full(p * s, objects.palm_gap(cfg), np.float32))


def concat(parts: list[Worlds]) -> Worlds:
    """One batch of several layouts, in order."""
    return Worlds(*(np.concatenate(cols) for cols in zip(*parts, strict=True)))


def pad(worlds: Worlds, n: int) -> Worlds:
    """`worlds` with copies of the last world appended up to n worlds (no-op if n <= W)."""
    have = worlds.num_worlds
    if n <= have:
        return worlds
    return Worlds(*(np.concatenate([a, np.repeat(np.asarray(a)[-1:], n - have, axis=0)])
                    for a in worlds))


def take(outcome: Outcome, n: int) -> Outcome:
    """The first n worlds of an Outcome (numpy), dropping padded worlds."""
    return Outcome(*(np.asarray(x)[:n] for x in outcome))


def per_hand(outcome: Outcome, batch: tuple[int, ...], num_samples: int) -> Outcome:
    """A flat [W] Outcome reshaped to [*batch, S] (the inverse of `layout`'s flattening)."""
    return Outcome(*(np.asarray(x).reshape(batch + (num_samples,)) for x in outcome))
