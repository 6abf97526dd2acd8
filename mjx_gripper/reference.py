"""Reference hands: hand-designed genomes with expected outcomes (`configs/reference_hands.toml`).

They are the physics sanity checks of the simulator (tests/test_physics.py) and the ground
truth that judging (outcome classes) is checked against.
"""

from __future__ import annotations

import dataclasses
import tomllib
from pathlib import Path

import numpy as np

from .config import CONFIG_DIR

REFERENCE_FILE = CONFIG_DIR / "reference_hands.toml"


@dataclasses.dataclass(frozen=True)
class Expectation:
    shape: str
    size: str
    angles: tuple[float, ...]  # deg
    outcome: str  # hold, drop, fail or lifts


@dataclasses.dataclass(frozen=True)
class ReferenceHand:
    name: str
    about: str
    active: np.ndarray  # bool[5, 3]
    length: np.ndarray  # float32[5, 3], m
    height: np.ndarray  # float32[5, 3], m
    expect: tuple[Expectation, ...]


def load_reference_hands(path: str | Path = REFERENCE_FILE) -> dict[str, ReferenceHand]:
    """Reads the reference hands, by name."""
    with open(path, "rb") as fh:
        raw = tomllib.load(fh)
    hands = {}
    for h in raw["hand"]:
        if "fingers" in h:  # explicit [[length_cm, height_cm], ...] per slot
            active = np.zeros((5, 3), bool)
            length = np.zeros((5, 3), np.float32)
            height = np.zeros((5, 3), np.float32)
            for s, finger in enumerate(h["fingers"]):
                for d, (ln, ht) in enumerate(finger):
                    active[s, d], length[s, d], height[s, d] = True, ln / 100, ht / 100
        else:
            depths = np.asarray(h["depths"])
            active = np.arange(3)[None, :] < depths[:, None]
            length = np.where(active, h["length_cm"] / 100, 0.0).astype(np.float32)
            height = np.where(active, h["height_cm"] / 100, 0.0).astype(np.float32)
        expect = tuple(
            Expectation(e["shape"], e["size"], tuple(e.get("angles", [0.0])), e["outcome"])
            for e in h["expect"])
        hands[h["name"]] = ReferenceHand(h["name"], h["about"], active, length, height, expect)
    return hands


def random_hands(cfg, n: int, seed: int = 0):
    """n random hands (active, length, height): each finger 0..3 blocks, drawn uniformly, so
    that checks and benchmarks see realistic contact loads, not generation 0's three-block hands
    only; sizes uniform in the config's bounds."""
    rng = np.random.default_rng(seed)
    w = cfg.world
    depth = rng.integers(0, 4, (n, 5))
    active = np.arange(3)[None, None, :] < depth[:, :, None]
    length = np.where(active, rng.uniform(w.length_min, w.length_max, (n, 5, 3)), 0.0)
    height = np.where(active, rng.uniform(w.height_min, w.height_max, (n, 5, 3)), 0.0)
    return active, length.astype(np.float32), height.astype(np.float32)


def reference_worlds(cfg, names, n_random: int = 0, seed: int = 11):
    """Worlds (`worlds.Worlds`) of the named reference hands then `n_random` bench hands
    (`random_hands`), object at angle 0, no offset, the compiled size, the config's gap."""
    from .objects import palm_gap
    from .worlds import as_worlds

    hands = load_reference_hands()
    a, ln, h = random_hands(cfg, n_random, seed=seed)
    active = np.concatenate([np.stack([hands[n].active for n in names]), a])
    length = np.concatenate([np.stack([hands[n].length for n in names]), ln])
    height = np.concatenate([np.stack([hands[n].height for n in names]), h])
    w = len(active)
    return as_worlds(active, length, height, np.zeros(w), np.zeros((w, 2)), np.ones(w),
                     np.full(w, palm_gap(cfg)))
