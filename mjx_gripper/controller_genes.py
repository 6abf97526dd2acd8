"""The controller genome: what evolves of a hand's controller when `controller.kind = "evolved"`
(the thesis's future work, chapter 6: "add a controller to each block").

Per block (slot x depth, masked like the blocks; `genome.Genome.controller`):

- `speed`: rad/s, the block's closing speed (its servo's velocity target while it closes);
- `close`, `hold`, `lift`: the block's torque cap in each phase, as a fraction of its stall cap
  (`world.torque / depth`, the thesis's HXT900 at 0.156 N m divided by depth), so a cap is
  never above the servo's stall torque. Close: before the block touches the object; hold: once
  it has touched, until the lift; lift: from the lift on;
- `press`: what the block does once it has touched the object: keep pushing inward at its
  closing speed, capped at its hold (then lift) torque (True), or stop: its servo holds the
  angle it touched at, with up to the same cap (False).

Per hand:

- `lift_delay`: s, from the lift condition to the lift;
- `lift_blocks`: the lift condition: this many active blocks have touched the object (at most
  the hand's active blocks, so every hand can meet it).

The thesis's script is one point of this space (`script_genes`): every block closes at
`controller.joint_speed` with its full stall cap in every phase and keeps pushing; the hand
lifts `controller.lift_delay` after its first contact. Evolved with these genes, a hand runs
the script's physics exactly (tests/test_controller.py checks it bit for bit on MuJoCo C).

Canonical form (as the body's): an inactive block's genes are 0 (speed, caps) and False (press),
so equal hands are equal arrays; they are inert (an inactive block has no actuator force).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from mjx_gripper.config import Config
from mjx_gripper.types import MAX_DEPTH, N_SLOTS, Key

BLOCK_GENES = ("speed", "close", "hold", "lift")  # the continuous per-block genes
PHASES = ("close", "hold", "lift")  # the torque-cap genes, in phase order


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class ControllerGenes:
    """One hand's controller genes (leading batch dims as the Genome's: [], [P], ...)."""

    speed: jax.Array  # float32[..., 5, 3], rad/s, closing speed; 0 if inactive
    close: jax.Array  # float32[..., 5, 3], torque cap while closing, x the stall cap
    hold: jax.Array  # float32[..., 5, 3], cap once the block touched, until the lift
    lift: jax.Array  # float32[..., 5, 3], cap from the lift on
    press: jax.Array  # bool[..., 5, 3], after touching: keep pushing (True) or stop (False)
    lift_delay: jax.Array  # float32[...], s, from the lift condition to the lift
    lift_blocks: jax.Array  # int32[...], blocks that must have touched (>= 1)


def ranges(cfg: Config) -> dict[str, tuple[float, float]]:
    """The continuous genes' bounds (config `[controller]`), by field name."""
    c = cfg.controller
    lo, hi = c.torque_range
    return {"speed": tuple(c.speed_range), "close": (lo, hi), "hold": (lo, hi),
            "lift": (lo, hi), "lift_delay": tuple(c.lift_delay_range)}


def _uniform(key: Key, shape, lo: float, hi: float) -> jax.Array:
    return jnp.float32(lo) + (jnp.float32(hi) - jnp.float32(lo)) * jax.random.uniform(
        key, shape, jnp.float32)


def random_block_genes(key: Key, shape: tuple[int, ...], cfg: Config) -> dict[str, jax.Array]:
    """Fresh per-block genes, uniform in their ranges (press: 50/50), arrays of `shape`."""
    r = ranges(cfg)
    keys = jax.random.split(key, len(BLOCK_GENES) + 1)
    genes = {name: _uniform(k, shape, *r[name]) for name, k in zip(BLOCK_GENES, keys)}
    genes["press"] = jax.random.bernoulli(keys[-1], 0.5, shape)
    return genes


def random_hand_genes(key: Key, cfg: Config) -> dict[str, jax.Array]:
    """Fresh per-hand genes: lift_delay uniform in its range, lift_blocks in 1..max."""
    k_delay, k_blocks = jax.random.split(key)
    return {"lift_delay": _uniform(k_delay, (), *ranges(cfg)["lift_delay"]),
            "lift_blocks": jax.random.randint(k_blocks, (), 1, cfg.controller.max_lift_blocks + 1,
                                              jnp.int32)}


def random_genes(key: Key, active: jax.Array, cfg: Config) -> ControllerGenes:
    """Generation 0's genes for a hand with this `active` mask (bool[5, 3]), canonical."""
    k_block, k_hand = jax.random.split(key)
    genes = ControllerGenes(**random_block_genes(k_block, (N_SLOTS, MAX_DEPTH), cfg),
                            **random_hand_genes(k_hand, cfg))
    return canonical(genes, active)


def script_genes(cfg: Config, active) -> ControllerGenes:
    """The thesis's script as controller genes for hands with this `active` mask (any leading
    batch shape): full speed and full stall cap in every phase, keep pushing, lift
    `controller.lift_delay` after the first contact."""
    c = cfg.controller
    active = jnp.asarray(active, bool)
    one = jnp.ones(active.shape, jnp.float32)
    batch = active.shape[:-2]
    genes = ControllerGenes(speed=one * jnp.float32(c.joint_speed), close=one, hold=one,
                            lift=one, press=jnp.ones(active.shape, bool),
                            lift_delay=jnp.full(batch, c.lift_delay, jnp.float32),
                            lift_blocks=jnp.ones(batch, jnp.int32))
    return canonical(genes, active)


def canonical(genes: ControllerGenes, active) -> ControllerGenes:
    """Inactive blocks' genes zeroed (False for press); dtypes fixed."""
    active = jnp.asarray(active, bool)
    zero = jnp.float32(0.0)
    block = {name: jnp.where(active, jnp.asarray(getattr(genes, name), jnp.float32), zero)
             for name in BLOCK_GENES}
    return ControllerGenes(**block, press=jnp.asarray(genes.press, bool) & active,
                           lift_delay=jnp.asarray(genes.lift_delay, jnp.float32),
                           lift_blocks=jnp.asarray(genes.lift_blocks, jnp.int32))


def is_valid(genes: ControllerGenes, active, cfg: Config) -> jax.Array:
    """bool[...]: active blocks' genes within their ranges, inactive ones canonical, the hand's
    genes within theirs."""
    active = jnp.asarray(active, bool)
    r = ranges(cfg)
    ok = jnp.ones(active.shape[:-2], bool)
    for name in BLOCK_GENES:
        x = jnp.asarray(getattr(genes, name))
        lo, hi = (jnp.float32(v) for v in r[name])
        inside = jnp.where(active, (x >= lo) & (x <= hi), x == 0.0)
        ok &= jnp.all(inside, axis=(-2, -1))
    ok &= jnp.all(jnp.where(active, True, ~jnp.asarray(genes.press, bool)), axis=(-2, -1))
    lo, hi = (jnp.float32(v) for v in r["lift_delay"])
    delay = jnp.asarray(genes.lift_delay)
    blocks = jnp.asarray(genes.lift_blocks)
    return (ok & (delay >= lo) & (delay <= hi) & (blocks >= 1)
            & (blocks <= cfg.controller.max_lift_blocks))


def to_dict(genes: ControllerGenes, active) -> dict[str, Any]:
    """One hand's controller genes as JSON: per slot, its blocks' genes palm to tip (the torque
    caps as fractions of the block's stall cap, `<phase>_torque`), and the lift rule."""
    active = np.asarray(active, bool)
    fingers = []
    for slot in range(N_SLOTS):
        blocks = []
        for d in range(MAX_DEPTH):
            if not active[slot, d]:
                continue
            blocks.append({"speed_rad_s": float(np.asarray(genes.speed)[slot, d]),
                           **{f"{p}_torque": float(np.asarray(getattr(genes, p))[slot, d])
                              for p in PHASES},
                           "on_touch": "press" if bool(np.asarray(genes.press)[slot, d])
                           else "stop"})
        fingers.append({"slot": slot, "blocks": blocks})
    return {"fingers": fingers, "lift_delay_s": float(np.asarray(genes.lift_delay)),
            "lift_blocks": int(np.asarray(genes.lift_blocks))}


def from_dict(d: dict[str, Any], active) -> ControllerGenes:
    """The genes of a `to_dict` dict for a hand with this `active` mask (exact to float32)."""
    active = np.asarray(active, bool)
    arrays = {name: np.zeros((N_SLOTS, MAX_DEPTH), np.float32) for name in BLOCK_GENES}
    press = np.zeros((N_SLOTS, MAX_DEPTH), bool)
    for finger in d.get("fingers", []):
        slot = int(finger["slot"])
        blocks = finger["blocks"]
        if len(blocks) != int(active[slot].sum()):
            raise ValueError(f"controller slot {slot}: {len(blocks)} blocks' genes for a finger "
                             f"of {int(active[slot].sum())} blocks")
        for depth, b in enumerate(blocks):
            arrays["speed"][slot, depth] = b["speed_rad_s"]
            for p in PHASES:
                arrays[p][slot, depth] = b[f"{p}_torque"]
            if b["on_touch"] not in ("press", "stop"):
                raise ValueError(f"controller slot {slot} depth {depth}: on_touch = "
                                 f"{b['on_touch']!r}: expected press or stop")
            press[slot, depth] = b["on_touch"] == "press"
    return ControllerGenes(**{k: jnp.asarray(v) for k, v in arrays.items()},
                           press=jnp.asarray(press),
                           lift_delay=jnp.float32(d["lift_delay_s"]),
                           lift_blocks=jnp.int32(d["lift_blocks"]))


def describe(genes: ControllerGenes, active) -> str:
    """One line: 'lift 0.31 s after 2 blocks touch; 4 of 12 blocks stop on touch'."""
    active = np.asarray(active, bool)
    n = int(active.sum())
    stops = int((active & ~np.asarray(genes.press, bool)).sum())
    k = int(np.asarray(genes.lift_blocks))
    return (f"lift {float(np.asarray(genes.lift_delay)):.2f} s after {min(k, max(n, 1))} "
            f"block{'' if k == 1 else 's'} touch; {stops} of {n} blocks stop on touch")


def flat_blocks(genes: ControllerGenes) -> ControllerGenes:
    """The genes with the block fields [..., 5, 3] flattened to [..., 15] (slot-major, the
    controller's layout); the hand fields as they are."""
    def flat(x):
        return x.reshape(tuple(x.shape[:-2]) + (N_SLOTS * MAX_DEPTH,))

    return dataclasses.replace(genes, **{name: flat(getattr(genes, name))
                                         for name in (*BLOCK_GENES, "press")})
