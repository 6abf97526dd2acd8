"""Judging (judging.py): classes, credit, categories on crafted outcomes; the reference hands."""

import numpy as np
import pytest

from mjx_gripper.config import load_config
from mjx_gripper.fitness import DROP, FAIL, HOLD, Outcome
from mjx_gripper.judging import (
    ALL,
    NONE,
    SOME,
    category_breakdown,
    class_counts,
    judge,
    judge_classes,
)
from mjx_gripper.reference import load_reference_hands

CFG = load_config(overrides={"object.shape": "sphere", "object.size": "large",
                             "run.backend": "mujoco"})


def outcome(**fields) -> Outcome:
    """An Outcome of n samples: held 10 cm up on the axis, unless fields say otherwise."""
    n = len(next(iter(fields.values()))) if fields else 1
    base = dict(fitness=np.zeros(n, np.float32), max_height=np.full(n, 0.10, np.float32),
                final_height=np.full(n, 0.10, np.float32), touched=np.ones(n, bool),
                touch_time=np.full(n, 0.2, np.float32), lift_time=np.full(n, 0.5, np.float32),
                ground_contact_end=np.zeros(n, bool), final_distance=np.zeros(n, np.float32),
                unstable=np.zeros(n, bool), max_speed=np.zeros(n, np.float32),
                overflow=np.zeros(n, bool), slip=np.zeros(n, np.float32),
                palm_clearance=np.full(n, 0.05, np.float32), touch_end=np.ones(n, bool))
    base.update({k: np.asarray(v) for k, v in fields.items()})
    return Outcome(**base)


def test_categories_and_credit_of_crafted_classes():
    classes = np.array([
        [HOLD, HOLD, HOLD, HOLD],  # held in all samples
        [FAIL, FAIL, FAIL, FAIL],  # never lifted
        [HOLD, FAIL, DROP, FAIL],  # held in some
        [DROP, DROP, DROP, DROP],  # lifted in every sample, held in none: thesis "some"
        [HOLD, HOLD, HOLD, DROP],
    ])
    j = judge_classes(classes)
    assert j.category.tolist() == [ALL, NONE, SOME, SOME, SOME]
    np.testing.assert_allclose(j.credit, [1.0, 0.0, 0.375, 0.5, 0.875])
    np.testing.assert_allclose(j.success_rate, [1.0, 0.0, 0.25, 0.0, 0.75])
    np.testing.assert_allclose(j.drop_rate, [0.0, 0.0, 0.25, 1.0, 0.25])
    np.testing.assert_allclose(j.success_rate + j.drop_rate + j.fail_rate, 1.0)


def test_one_sample_hand_sphere():
    j = judge_classes(np.array([[HOLD], [DROP], [FAIL]]))
    assert j.category.tolist() == [ALL, SOME, NONE]
    np.testing.assert_allclose(j.credit, [1.0, 0.5, 0.0])  # the thesis's 100% / 50% / 0%


def test_judge_thresholds_from_config():
    f = CFG.fitness
    out = outcome(
        max_height=[f.lifted_height, f.lifted_height - 1e-4, 0.1, 0.1, 0.1, 0.1, 0.1],
        final_height=[f.held_height, 0.0, f.held_height - 1e-4, 0.1, 0.1, 0.1, 0.1],
        ground_contact_end=[False, False, False, True, False, False, False],
        final_distance=[0.0, 0.0, 0.0, 0.0, CFG.world.palm_radius + 1e-3, 0.0, 0.0],
        unstable=[False, False, False, False, False, True, False],
    )
    j = judge(out, CFG)
    # at the thresholds: hold; below 'lifted': fail; lifted but below 'held', on the ground,
    # or carried outside the palm radius: drop; blown up: fail; the default: hold
    assert j.classes.tolist() == [HOLD, FAIL, DROP, DROP, DROP, FAIL, HOLD]
    assert j.category == SOME


def test_judge_keeps_batch_shape():
    flat = outcome(max_height=np.where(np.arange(24) % 4 == 3, 0.0, 0.1))  # sample 3 fails
    out = Outcome(*(np.reshape(x, (2, 3, 4)) for x in flat))
    j = judge(out, CFG)
    assert j.classes.shape == (2, 3, 4)
    assert j.credit.shape == j.category.shape == (2, 3)
    np.testing.assert_allclose(j.credit, 0.75)
    assert (j.category == SOME).all()


def test_class_counts_and_breakdown():
    row = class_counts(np.array([HOLD, HOLD, DROP, FAIL, FAIL, FAIL], np.int8))
    assert (row["trials"], row["hold"], row["drop"], row["fail"]) == (6, 2, 1, 3)
    assert row["success_rate"] == pytest.approx(2 / 6)
    assert row["credit"] == pytest.approx(2.5 / 6)
    empty = class_counts(np.zeros(0, np.int8))
    assert empty["trials"] == 0 and np.isnan(empty["success_rate"])
    b = category_breakdown([ALL, SOME, SOME, NONE])
    assert b == {ALL: 0.25, SOME: 0.5, NONE: 0.25}


def test_judge_rejects_no_samples():
    with pytest.raises(ValueError, match="sample axis"):
        judge_classes(np.zeros((3, 0), np.int8))


def test_reference_hands_judged_as_expected_large_sphere():
    """MuJoCo C, full 4000 steps: 'full' holds (credit 1, held in all), 'one_block' and
    'empty' never lift (credit 0, never lifted)."""
    from mjx_gripper.evaluation import Evaluator
    from mjx_gripper.genome import Genome
    from mjx_gripper.samples import training_samples

    assert CFG.world.num_steps == 4000
    hands = load_reference_hands()
    names = ["full", "one_block", "empty"]
    genomes = Genome(*(np.stack([getattr(hands[n], f) for n in names])
                       for f in ("active", "length", "height")))
    ev = Evaluator(CFG, "mujoco")
    try:
        j = judge(ev.evaluate(genomes, training_samples(CFG)).outcome, CFG)
    finally:
        ev.close()
    assert j.classes.tolist() == [[HOLD], [FAIL], [FAIL]]
    np.testing.assert_allclose(j.credit, [1.0, 0.0, 0.0])
    assert j.category.tolist() == [ALL, NONE, NONE]
