"""The grasp tests after the lift: a pull of a known force and a shake of the wrist
(docs/design.md, 'Grasp tests'; config `[grasp_test]`).

An episode (`episode.py`) ends after `world.num_steps`; a world that carries a test
(`Worlds.pull` or `Worlds.shake`, from `Samples.pull` / `Samples.shake`) then runs
`num_periods` more control periods with the controller going on as before (the fingers keep
their targets, the slide stays where the lift left it) and the thesis fitness frozen:

- **pull**: an external force on the object's centre (MuJoCo's `xfrc_applied`) along a
  direction, rising linearly from 0 to k x the object's weight over `pull_ramp`, then held for
  `pull_hold`. A world's `pull` is the force's peak as a vector in object weights (k times a
  unit direction of `DIRECTIONS`). Once the object has slipped out of the hand (beyond
  `tolerance`) the force stops, from the next control period: the object falls.
- **shake**: the slide's position target oscillates `shake_amplitude` x sin(2 pi f t) about its
  lifted place for `shake_duration` (vertical only: the scene has no horizontal wrist joint).

Each physics step of the test measures the object's displacement from its place in the hand
(relative to the palm, from the test's start); `Outcome.slip` is its largest value. A world
**survived** its test (`survived`) when it held the object before (its class at the end is
hold: lifted, still up, off the ground, within the palm radius) and the slip stayed within
`tolerance`. The pull's result per hand, sample and direction is the largest level k survived
with every lower level survived too (`largest_held`).

Written against an array module `xp` like the episode, so every backend runs the same test.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .config import Config
from .fitness import HOLD, Outcome, classify

GRAVITY = 9.81  # m/s2, the scene's (MuJoCo's default gravity)
# The six pull directions (world frame): up, down and four sideways.
DIRECTIONS = {
    "up": (0.0, 0.0, 1.0),
    "down": (0.0, 0.0, -1.0),
    "+x": (1.0, 0.0, 0.0),
    "-x": (-1.0, 0.0, 0.0),
    "+y": (0.0, 1.0, 0.0),
    "-y": (0.0, -1.0, 0.0),
}
DIRECTION_NAMES = tuple(DIRECTIONS)


def weight(cfg: Config) -> float:
    """N, the object's weight (its mass is the same at every size: world.object_mass)."""
    return cfg.world.object_mass * GRAVITY


def direction_vectors(names=DIRECTION_NAMES) -> np.ndarray:
    """float64[D, 3], the unit vectors of the named directions."""
    return np.asarray([DIRECTIONS[n] for n in names], np.float64)


def num_periods(cfg: Config, pull: bool, shake: bool) -> int:
    """Control periods the test phase lasts: the pull's ramp and hold or the shake's duration
    (a batch runs one of them: `Backend.simulate`), rounded up to whole periods; 0 without a
    test."""
    g = cfg.grasp_test
    seconds = max((g.pull_ramp + g.pull_hold) if pull else 0.0,
                  g.shake_duration if shake else 0.0)
    dt_ctrl = cfg.controller.control_substeps * cfg.world.timestep
    return int(np.ceil(seconds / dt_ctrl - 1e-9)) if seconds > 0 else 0


def pull_force(xp, tau, pull, slip, cfg: Config):
    """float [..., 3], N: the pull's force `tau` s into the test; pull [..., 3] in object
    weights (its peak), tau [...] or a scalar; slip [...], the world's slip so far (at the start
    of the control period): a world whose object has slipped out of the hand (beyond
    `tolerance`) is pulled no more, so the object falls instead of flying off."""
    g = cfg.grasp_test
    ramp = xp.clip(xp.asarray(tau) / g.pull_ramp, 0.0, 1.0)
    on = xp.asarray(slip) <= g.tolerance
    return (xp.where(on, ramp, 0.0) * weight(cfg))[..., None] * pull


def shake_offset(xp, tau, shake, cfg: Config):
    """float [...], m: the slide target's offset `tau` s into the test; shake [...] the
    amplitude (m; 0 = no shake)."""
    g = cfg.grasp_test
    on = xp.asarray(tau) < g.shake_duration
    return xp.where(on, shake * xp.sin(2 * np.pi * g.shake_frequency * xp.asarray(tau)), 0.0)


def hand_place(xp, qpos, idx):
    """float [..., 3], m: the object's centre relative to the palm (the palm moves on the
    vertical slide only)."""
    oq = idx.object_qpos
    pos = qpos[..., oq:oq + 3]
    return pos - xp.stack([xp.zeros_like(pos[..., 0]), xp.zeros_like(pos[..., 0]),
                           qpos[..., idx.slide_qpos]], -1)


def survived(outcome: Outcome, cfg: Config) -> np.ndarray:
    """bool[...]: the world held its object through its test (module doc)."""
    held = classify(outcome, cfg) == HOLD
    return held & (np.asarray(outcome.slip) <= cfg.grasp_test.tolerance)


def largest_held(levels, survived_at) -> np.ndarray:
    """float64[...]: the largest level k whose test was survived with every lower level
    survived too; 0 where the lowest was not. survived_at: bool[..., L], levels increasing."""
    s = np.asarray(survived_at, bool)
    run = np.cumprod(s, axis=-1).astype(bool)  # survived this level and all below it
    levels = np.asarray(levels, np.float64)
    n = run.sum(-1)
    return np.where(n > 0, levels[np.maximum(n - 1, 0)], 0.0)


def describe_pull(pull: Any) -> tuple[str, float]:
    """(direction name, k) of a pull vector in object weights."""
    v = np.asarray(pull, np.float64)
    k = float(np.linalg.norm(v))
    if k == 0:
        return "none", 0.0
    u = v / k
    name = min(DIRECTIONS, key=lambda n: np.linalg.norm(np.asarray(DIRECTIONS[n]) - u))
    return name, k
