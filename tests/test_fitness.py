"""Thesis eq. 3 on crafted height sequences, and the outcome classes on crafted outcomes."""

import numpy as np
import pytest

from mjx_gripper.config import Config
from mjx_gripper.fitness import (
    DROP,
    FAIL,
    HOLD,
    RIDING,
    Outcome,
    classify,
    credit,
    sequence_fitness,
    step_fitness,
)
from mjx_gripper.objects import lowest_point

R = 0.05  # palm radius, m
BONUS = 0.1


def fit(heights, dist=0.0, on_ground=False):
    n = len(heights)
    return sequence_fitness(heights, np.full(n, dist), np.full(n, on_ground), R, BONUS)


def test_rising_object_scores_height_above_start_each_step():
    # I = 0.10 m; steps at 0.11, 0.12 m: (11-10) + (12-10) cm
    assert fit([0.10, 0.11, 0.12], on_ground=True) == pytest.approx(1.0 + 2.0)


def test_falling_object_loses_the_fall():
    # up 2 cm (+2), then down 1.5 cm (-1.5), then down 0.5 cm (-0.5)
    assert fit([0.10, 0.12, 0.105, 0.10], on_ground=True) == pytest.approx(2.0 - 1.5 - 0.5)


def test_still_object_scores_zero_without_bonus():
    assert fit([0.10] * 5, on_ground=True) == 0.0


def test_ground_free_bonus_each_step_off_the_ground():
    # four steps after the first, none moving: 4 x 0.1
    assert fit([0.10] * 5, on_ground=False) == pytest.approx(4 * BONUS)


def test_kicked_away_scores_nothing_not_even_the_bonus():
    assert fit([0.10, 0.12, 0.15], dist=R + 0.001, on_ground=False) == 0.0
    # inside the radius the same sequence scores
    assert fit([0.10, 0.12, 0.15], dist=R - 0.001, on_ground=False) > 0


def test_kicked_away_per_step():
    heights = np.array([0.10, 0.12, 0.14])
    dist = np.array([0.0, 0.0, 0.2])  # only the last step is out of range
    got = sequence_fitness(heights, dist, np.zeros(3, bool), R, BONUS)
    assert got == pytest.approx(2.0 + BONUS)


def test_step_fitness_broadcasts_over_worlds():
    j = np.array([0.11, 0.09, 0.10])
    term = step_fitness(np, j, 0.10, 0.10, np.zeros(3), np.ones(3, bool), R, BONUS)
    np.testing.assert_allclose(term, [1.0, -1.0, 0.0])


def test_lowest_point_of_each_shape():
    up, side = np.array([0.0, 0.0, 1.0]), np.array([0.0, 1.0, 0.0])
    assert lowest_point(np, "sphere", 0.3, up, np.array([0.05, 0, 0])) == pytest.approx(0.25)
    cap = np.array([0.03, 0.02, 0.0])
    assert lowest_point(np, "capsule", 0.3, up, cap) == pytest.approx(0.25)
    assert lowest_point(np, "capsule", 0.3, side, cap) == pytest.approx(0.27)
    assert lowest_point(np, "cylinder", 0.3, side, cap) == pytest.approx(0.27)
    tilt = np.array([0.0, np.sqrt(0.5), np.sqrt(0.5)])
    got = lowest_point(np, "cylinder", 0.3, tilt, cap)
    assert got == pytest.approx(0.3 - 0.02 * np.sqrt(0.5) - 0.03 * np.sqrt(0.5))
    box = np.array([0.01, 0.02, 0.03])
    assert lowest_point(np, "box", 0.3, up, box) == pytest.approx(0.27)


def outcome(**kw):
    base = dict(fitness=0.0, max_height=0.0, final_height=0.0, touched=False, touch_time=-1.0,
                lift_time=-1.0, ground_contact_end=True, final_distance=0.0, unstable=False,
                max_speed=0.0, overflow=False, slip=0.0, palm_clearance=0.08, touch_end=True)
    base.update(kw)
    return Outcome(**{k: np.asarray([v]) for k, v in base.items()})


def test_classes_on_crafted_outcomes():
    cfg = Config()
    held = dict(max_height=0.15, final_height=0.14, ground_contact_end=False)
    assert classify(outcome(**held), cfg)[0] == HOLD
    assert classify(outcome(max_height=0.15, final_height=0.0), cfg)[0] == DROP
    # lifted, ended off the ground but kicked outside the palm radius: dropped
    assert classify(outcome(**held, final_distance=0.2), cfg)[0] == DROP
    assert classify(outcome(max_height=0.005), cfg)[0] == FAIL
    assert classify(outcome(**held, unstable=True), cfg)[0] == FAIL
    # thresholds come from the config
    assert classify(outcome(max_height=0.019, final_height=0.019,
                            ground_contact_end=False), cfg)[0] == FAIL


def test_a_hold_on_the_hands_back_or_untouched_is_riding():
    """The planted loopholes of the judging rule: an object resting on top of the palm (its
    centre above the palm's underside) and one in flight at the end (no block touches it) pass
    every old test of a hold and are judged riding, with no credit."""
    cfg = Config()
    held = dict(max_height=0.15, final_height=0.14, ground_contact_end=False)
    on_top = outcome(**held, palm_clearance=-0.0295)  # 2.95 cm above the underside
    in_flight = outcome(**held, touch_end=False)
    for o in (on_top, in_flight, outcome(**held, palm_clearance=0.0)):
        assert classify(o, cfg)[0] == RIDING
        assert credit(classify(o, cfg)[None]) == 0.0
    assert classify(outcome(**held, palm_clearance=1e-4), cfg)[0] == HOLD
    # a riding sample that was never lifted high enough stays a fail; one that fell, a drop
    assert classify(outcome(max_height=0.01, palm_clearance=-0.03), cfg)[0] == FAIL
    assert classify(outcome(max_height=0.15, palm_clearance=-0.03), cfg)[0] == DROP


def test_credit_full_half_none_averaged():
    classes = np.array([[HOLD, HOLD, HOLD, HOLD], [HOLD, DROP, FAIL, FAIL], [FAIL] * 4])
    np.testing.assert_allclose(credit(classes), [1.0, 0.375, 0.0])
