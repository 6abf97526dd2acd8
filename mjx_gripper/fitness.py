"""The thesis's fitness (docs/design.md, 'Fitness'; eq. 2/3) and the per-sample outcome record.

Accumulated every physics step from the start of Close. With I the object's height when it
appeared, J the current height and P the previous one, all in centimetres as in the thesis:

- a step where the object's centre is farther from the palm axis, horizontally, than the palm
  radius scores 0 (kicked away), bonus included;
- otherwise it scores J - I if the object moved up (J > P), J - P (< 0) if it fell (J < P),
  0 if it did not move;
- plus 0.1 when the object does not touch the ground.

The functions here take an array module `xp` (numpy or jax.numpy) so that the MJX rollout and the
MuJoCo C backend share one definition.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

CM = 100.0  # metres -> centimetres


class Outcome(NamedTuple):
    """Per-sample measurements of one rollout; every field float32/bool[..., P, S].

    An `unstable` sample (a blow-up, or an `overflow`: a contact or constraint buffer overflowed,
    or the solver stopped at its iteration cap on most steps) scores `fitness.unstable_fitness`,
    and a hand with one takes that as its fitness (`evaluation.hand_fitness`), so it ranks below
    every hand whose samples all ran clean (no elite while its generation has num_elites clean
    hands, nor the best once a clean hand was seen)."""

    fitness: Any  # thesis eq. 3 summed over the steps of Close and Lift (+ fitness.lifted_bonus
    # if the object was lifted)
    max_height: Any  # m, highest object centre height gain over its start
    final_height: Any  # m, object centre height gain at the end
    touched: Any  # bool, a block touched the object at some control step
    touch_time: Any  # s, time of the first block-object contact; -1 if none
    lift_time: Any  # s, when the slide started to lift; -1 if never
    ground_contact_end: Any  # bool, the object touches the ground at the end
    final_distance: Any  # m, horizontal distance of the object's centre from the palm axis
    unstable: Any  # bool, the simulation blew up (NaN or runaway state) or is invalid (overflow)
    max_speed: Any  # m/s, the object's highest speed at a control step (a throw shows here)
    overflow: Any  # bool, a buffer overflowed or the solver capped (episode.py); implies unstable
    slip: Any  # m, the object's largest displacement in the hand during a grasp test
    # (grasp_tests.py); 0 without one
    palm_clearance: Any  # m, the palm's underside above the object's centre at the end (> 0:
    # the object hangs below the palm; <= 0: it rides on or above it)
    touch_end: Any  # bool, an active block touched the object at the last control decision


HOLD, DROP, FAIL = 2, 1, 0  # outcome classes (thesis ch. 4): grab and hold / grab then drop / fail
RIDING = 3  # ours: "held" by the old test but not as a hand holds (judging.py): no credit
CLASS_NAMES = {HOLD: "hold", DROP: "drop", FAIL: "fail", RIDING: "riding"}
CREDIT = {HOLD: 1.0, DROP: 0.5, FAIL: 0.0, RIDING: 0.0}


def classify(outcome: Outcome, cfg) -> np.ndarray:
    """Outcome class per sample (numpy int8[...]), thresholds from `cfg.fitness`:

    - hold: lifted (highest gain >= lifted_height) and still held at the end (final gain >=
      held_height, off the ground, within the palm radius of the axis) as a hand holds: the
      object's centre below the palm's underside, and a block touching it;
    - riding: held by the test before, but above the palm (carried on the hand's back, on
      blocks passing through the palm) or touched by no block (in flight after a throw);
    - drop: lifted, then not held at the end;
    - fail: never lifted, or the simulation blew up.
    """
    f = cfg.fitness
    lifted = np.asarray(outcome.max_height) >= f.lifted_height
    up = ((np.asarray(outcome.final_height) >= f.held_height)
          & ~np.asarray(outcome.ground_contact_end, bool)
          & (np.asarray(outcome.final_distance) <= cfg.world.palm_radius))
    in_hand = (np.asarray(outcome.palm_clearance) > 0) & np.asarray(outcome.touch_end, bool)
    ok = ~np.asarray(outcome.unstable, bool)
    return np.where(ok & lifted & up, np.where(in_hand, HOLD, RIDING),
                    np.where(ok & lifted, DROP, FAIL)).astype(np.int8)


def credit(classes) -> np.ndarray:
    """Thesis credit per hand: full (hold), half (drop), none (fail), averaged over the last
    axis (samples)."""
    c = np.asarray(classes)
    return np.where(c == HOLD, 1.0, np.where(c == DROP, 0.5, 0.0)).mean(-1)  # riding: 0


def step_fitness(xp, height, prev_height, init_height, distance, on_ground, palm_radius,
                 bonus: float):
    """Thesis eq. 3 for one step; heights in metres (converted to cm here), arrays broadcast."""
    j, p, i = height * CM, prev_height * CM, init_height * CM
    moved = xp.where(j > p, j - i, xp.where(j < p, j - p, 0.0))
    term = moved + xp.where(on_ground, 0.0, bonus)
    return xp.where(distance > palm_radius, 0.0, term)


def sequence_fitness(heights, distances, on_ground, palm_radius: float, bonus: float) -> float:
    """Fitness of a recorded sequence (numpy). heights[0] is the object's height when it
    appeared (I); steps 1.. are scored, each against the one before (P)."""
    heights = np.asarray(heights, np.float64)
    terms = step_fitness(np, heights[1:], heights[:-1], heights[0], np.asarray(distances)[1:],
                         np.asarray(on_ground, bool)[1:], palm_radius, bonus)
    return float(np.sum(terms))
