"""The genome: a fixed-size padded hand (docs/design.md, 'The genetic algorithm', generation 0).

A hand has N_SLOTS = 5 slots on the palm rim, each holding a finger: a chain of at most
MAX_DEPTH = 3 blocks. The genome stores every possible block, slot s x depth d, with an `active`
mask and per-block `length` and `height`, so that a whole population is one pytree of arrays with a
leading batch axis ([P, 5, 3], or [seeds, P, 5, 3]) and every operator is jit/vmap-able.

Invariants of a valid genome (`is_valid`):

- prefix rule: a block is active only if its parent is (active[..., d] implies active[..., d - 1]),
  so a finger's depth is `active.sum(-1)`;
- an active block's sizes lie within [world.length_min, world.length_max] and
  [world.height_min, world.height_max] (compared in float32);
- canonical form: inactive entries have length = height = 0.0 exactly, so equal hands are equal
  arrays (`canonicalize`).

With `controller.kind = "evolved"` a genome also carries its controller's genes
(`controller_genes.ControllerGenes`, per block and per hand) in `controller`; under the script it
is None. They share the body's mask: canonical and valid as `controller_genes` says.

The JSON form (`to_dict`, `save_json`) is for one genome and is written in centimetres, as the
thesis reports sizes; it round-trips exactly to float32.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from mjx_gripper import controller_genes as cg
from mjx_gripper.config import Config
from mjx_gripper.types import MAX_DEPTH, N_SLOTS, Key

CM = 100.0  # metres -> centimetres (JSON form)
INITIAL_SCALE = 0.5  # generation 0 (docs/design.md): size = min * (1 + 0.5 r), r uniform in [0, 1)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Genome:
    """A padded hand: slot s (0..4) x depth d (0..2). Leading batch dims: [], [P], [seeds, P]."""

    active: jax.Array  # bool[..., 5, 3]; active[..., d] implies active[..., d-1]
    length: jax.Array  # float32[..., 5, 3], m, along the finger, in [0.066, 0.099]; 0 if off
    height: jax.Array  # float32[..., 5, 3], m, radial thickness, in [0.0225, 0.03375]; 0 if off
    controller: cg.ControllerGenes | None = None  # the evolved controller's genes; None: script

    @property
    def batch_shape(self) -> tuple[int, ...]:
        """The leading batch dimensions (() for one hand)."""
        return tuple(self.active.shape[:-2])


def empty_genome(batch_shape: tuple[int, ...] = ()) -> Genome:
    """A hand (or a batch of hands) with no blocks."""
    shape = (*batch_shape, N_SLOTS, MAX_DEPTH)
    return Genome(
        active=jnp.zeros(shape, bool),
        length=jnp.zeros(shape, jnp.float32),
        height=jnp.zeros(shape, jnp.float32),
    )


def _bounds(cfg: Config) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
    """(length_min, length_max, height_min, height_max) as float32 scalars."""
    w = cfg.world
    return tuple(  # type: ignore[return-value]
        jnp.float32(v) for v in (w.length_min, w.length_max, w.height_min, w.height_max)
    )


def random_block_sizes(
    key: Key, shape: tuple[int, ...], cfg: Config
) -> tuple[jax.Array, jax.Array]:
    """Fresh block sizes as in generation 0: (length, height), float32[*shape], m, within bounds."""
    l_min, l_max, h_min, h_max = _bounds(cfg)
    key_height, key_length = jax.random.split(key)
    r_height = jax.random.uniform(key_height, shape, jnp.float32)
    r_length = jax.random.uniform(key_length, shape, jnp.float32)
    height = jnp.clip(h_min * (1.0 + INITIAL_SCALE * r_height), h_min, h_max)
    length = jnp.clip(l_min * (1.0 + INITIAL_SCALE * r_length), l_min, l_max)
    return length, height


def random_genome(key: Key, cfg: Config) -> Genome:
    """Generation 0: cfg.ga.initial_blocks blocks, each appended to a uniformly random slot.

    A slot whose chain is full (MAX_DEPTH blocks) is skipped: the block goes to a uniformly random
    non-full slot, which has the same distribution as redrawing among the non-full slots.
    """
    key_slots, key_sizes = jax.random.split(key)
    slot_keys = jax.random.split(key_slots, cfg.ga.initial_blocks)

    def place(active: jax.Array, key_slot: Key) -> tuple[jax.Array, None]:
        depth = active.sum(-1)  # int[5]
        logits = jnp.where(depth < MAX_DEPTH, 0.0, -jnp.inf)
        slot = jax.random.categorical(key_slot, logits)
        new = jax.nn.one_hot(slot, N_SLOTS, dtype=bool)[:, None] & jax.nn.one_hot(
            depth, MAX_DEPTH, dtype=bool
        )
        return active | new, None

    active, _ = jax.lax.scan(place, jnp.zeros((N_SLOTS, MAX_DEPTH), bool), slot_keys)
    length, height = random_block_sizes(key_sizes, (N_SLOTS, MAX_DEPTH), cfg)
    controller = None
    if cfg.controller.kind == "evolved":  # a static choice; the body's keys are the script's
        controller = (cg.script_genes(cfg, active) if cfg.controller.initial == "script"
                      else cg.random_genes(jax.random.fold_in(key, 1), active, cfg))
    return canonicalize(Genome(active=active, length=length, height=height,
                               controller=controller))


def random_population(key: Key, cfg: Config, n: int) -> Genome:
    """n generation-0 hands, Genome[n], one subkey each."""
    return jax.vmap(random_genome, in_axes=(0, None))(jax.random.split(key, n), cfg)


def canonicalize(g: Genome) -> Genome:
    """Enforces the prefix rule (drops blocks whose parent is inactive), zeros inactive sizes."""
    active = jnp.cumprod(jnp.asarray(g.active, bool), axis=-1).astype(bool)
    zero = jnp.float32(0.0)
    return Genome(
        active=active,
        length=jnp.where(active, jnp.asarray(g.length, jnp.float32), zero),
        height=jnp.where(active, jnp.asarray(g.height, jnp.float32), zero),
        controller=None if g.controller is None else cg.canonical(g.controller, active),
    )


def is_valid(g: Genome, cfg: Config) -> jax.Array:
    """bool[...]: prefix rule, dtypes, shapes, sizes within bounds if active, zeros if not."""
    active, length, height = (jnp.asarray(x) for x in (g.active, g.length, g.height))
    batch = active.shape[:-2]
    shapes_ok = (
        active.ndim >= 2
        and active.shape[-2:] == (N_SLOTS, MAX_DEPTH)
        and length.shape == active.shape
        and height.shape == active.shape
    )
    # The leaves' own dtypes (jnp.asarray would silently turn float64 into float32).
    dtypes = [x.dtype if hasattr(x, "dtype") else np.asarray(x).dtype
              for x in (g.active, g.length, g.height)]
    dtypes_ok = dtypes == [np.dtype(bool), np.dtype(np.float32), np.dtype(np.float32)]
    if not (shapes_ok and dtypes_ok):  # static: shapes and dtypes are known at trace time
        return jnp.zeros(batch, bool)
    l_min, l_max, h_min, h_max = _bounds(cfg)
    prefix = jnp.all(active[..., 1:] <= active[..., :-1], axis=(-2, -1))
    in_bounds = (length >= l_min) & (length <= l_max) & (height >= h_min) & (height <= h_max)
    sizes_ok = jnp.all(jnp.where(active, in_bounds, True), axis=(-2, -1))
    zeros_ok = jnp.all(jnp.where(active, True, (length == 0.0) & (height == 0.0)), axis=(-2, -1))
    ok = prefix & sizes_ok & zeros_ok
    if g.controller is not None:
        ok &= cg.is_valid(g.controller, active, cfg)
    return ok


def num_blocks(g: Genome) -> jax.Array:
    """int32[...]: the number of active blocks of each hand."""
    return jnp.sum(g.active, axis=(-2, -1), dtype=jnp.int32)


def finger_depths(g: Genome) -> jax.Array:
    """int32[..., 5]: the number of blocks in each slot's finger."""
    return jnp.sum(g.active, axis=-1, dtype=jnp.int32)


def from_fingers(fingers: Sequence[Sequence[tuple[float, float]]]) -> Genome:
    """One genome from per-slot lists of (length_m, height_m), palm to tip; up to 5 lists."""
    if len(fingers) > N_SLOTS:
        raise ValueError(f"{len(fingers)} fingers given: a hand has {N_SLOTS} slots")
    active = np.zeros((N_SLOTS, MAX_DEPTH), bool)
    length = np.zeros((N_SLOTS, MAX_DEPTH), np.float32)
    height = np.zeros((N_SLOTS, MAX_DEPTH), np.float32)
    for slot, blocks in enumerate(fingers):
        if len(blocks) > MAX_DEPTH:
            raise ValueError(
                f"slot {slot}: {len(blocks)} blocks given: a finger has at most {MAX_DEPTH}"
            )
        for depth, (block_length, block_height) in enumerate(blocks):
            active[slot, depth] = True
            length[slot, depth] = block_length
            height[slot, depth] = block_height
    return Genome(active=jnp.asarray(active), length=jnp.asarray(length),
                  height=jnp.asarray(height))


def _one(g: Genome, what: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The genome's leaves as numpy arrays; raises unless it is one hand."""
    active, length, height = (np.asarray(x) for x in (g.active, g.length, g.height))
    if active.shape != (N_SLOTS, MAX_DEPTH):
        raise ValueError(
            f"{what} takes one genome [{N_SLOTS}, {MAX_DEPTH}], got batch shape "
            f"{active.shape[:-2]} (use index(g, i))"
        )
    return active, length.astype(np.float32), height.astype(np.float32)


def _cm(metres: np.float32) -> float:
    """The shortest decimal in cm that converts back to exactly the same float32 metres."""
    for digits in range(1, 18):
        cm = float(f"{float(metres) * CM:.{digits}g}")
        if np.float32(cm / CM) == metres:
            return cm
    return float(metres) * CM  # unreachable: 17 digits always round-trip


def to_dict(g: Genome) -> dict[str, Any]:
    """One genome as a readable JSON-ready dict, sizes in centimetres, all 5 slots listed."""
    active, length, height = _one(g, "to_dict")
    fingers = []
    for slot in range(N_SLOTS):
        blocks = [
            {"length_cm": _cm(length[slot, d]), "height_cm": _cm(height[slot, d])}
            for d in range(MAX_DEPTH)
            if active[slot, d]
        ]
        fingers.append({"slot": slot, "blocks": blocks})
    d = {"num_blocks": int(active.sum()), "fingers": fingers}
    if g.controller is not None:
        d["controller"] = cg.to_dict(g.controller, active)
    return d


def from_dict(d: dict[str, Any]) -> Genome:
    """The genome of a `to_dict` dict (slots left out are empty); exact to float32."""
    fingers: list[list[tuple[float, float]]] = [[] for _ in range(N_SLOTS)]
    seen = set()
    for finger in d.get("fingers", []):
        slot = int(finger["slot"])
        if not 0 <= slot < N_SLOTS or slot in seen:
            raise ValueError(f"finger slot {slot}: expected distinct slots in 0..{N_SLOTS - 1}")
        seen.add(slot)
        fingers[slot] = [
            (np.float32(b["length_cm"] / CM), np.float32(b["height_cm"] / CM))
            for b in finger["blocks"]
        ]
    g = from_fingers(fingers)
    n = sum(len(f) for f in fingers)
    if "num_blocks" in d and int(d["num_blocks"]) != n:
        raise ValueError(f"num_blocks = {d['num_blocks']} but the fingers hold {n} blocks")
    if "controller" in d:
        g = dataclasses.replace(g, controller=cg.from_dict(d["controller"], g.active))
    return g


def save_json(path: str | Path, g: Genome) -> None:
    """Writes one genome as JSON (`to_dict` form)."""
    Path(path).write_text(json.dumps(to_dict(g), indent=2) + "\n")


def load_json(path: str | Path) -> Genome:
    """Reads one genome written by `save_json`."""
    return from_dict(json.loads(Path(path).read_text()))


def describe(g: Genome) -> str:
    """One line for one genome, e.g. '12 blocks, fingers [3, 2, 3, 2, 2]' (with an evolved
    controller: '...; lift 0.31 s after 2 blocks touch; 4 of 12 blocks stop on touch')."""
    active, _, _ = _one(g, "describe")
    n = int(active.sum())
    depths = [int(x) for x in active.sum(-1)]
    text = f"{n} block{'' if n == 1 else 's'}, fingers {depths}"
    if g.controller is not None:
        text += "; " + cg.describe(g.controller, active)
    return text


def stack(genomes: Sequence[Genome]) -> Genome:
    """Stacks genomes of equal batch shape along a new leading axis."""
    return jax.tree.map(lambda *xs: jnp.stack(xs), *genomes)


def index(g: Genome, i: Any) -> Genome:
    """g[i] on the leading batch axes (an int, slice or index array)."""
    return jax.tree.map(lambda x: x[i], g)
