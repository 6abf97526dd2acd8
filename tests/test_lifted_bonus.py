"""The lifted bonus (`fitness.lifted_bonus`, episode.outcome; thesis ch. 6: tell a drop from a
miss) on MuJoCo C: a lifted sample scores eq. 3 + B, a never-lifted one eq. 3, nothing else of
the outcome changes; a negative bonus is one config error line.

Five worlds of the medium sphere, 1500 steps (the hand has lifted 4.5 cm by then): the
`medium_sphere` reference hand (hold), `one_block` and `empty` (fail), and two of
`reference.random_hands` (seed 11) that lift the sphere and lose it: bench hand 3 throws it
(eq. 3 scores it below the misses: the steps it spends farther than the palm radius score 0,
its fall back counts) and bench hand 12 ends with it outside the palm radius.
"""

import numpy as np
import pytest

from mjx_gripper.backends.mujoco_c import MujocoC
from mjx_gripper.config import ConfigError, load_config
from mjx_gripper.fitness import DROP, FAIL, HOLD, classify
from mjx_gripper.reference import reference_worlds

# The bench hands were picked for what they do in the world without the hand's own collisions
# (docs/physics.md): the test is of the bonus's arithmetic, so it keeps that world.
CFG = load_config(overrides={"object.shape": "sphere", "object.size": "medium",
                             "world.num_steps": 1500, "run.backend": "mujoco",
                             "physics.self_contacts": False, "fitness.score_above_palm": True})
NAMES = ["medium_sphere", "one_block", "empty"]
BENCH = [3, 12]  # of reference_worlds' 24 bench hands (seed 11)
CLASSES = [HOLD, FAIL, FAIL, DROP, DROP]
BONUS = 1000.0


def simulate(bonus: float):
    cfg = CFG.with_overrides({"fitness.lifted_bonus": bonus})
    worlds = reference_worlds(cfg, NAMES, n_random=24, seed=11)
    backend = MujocoC(cfg, num_threads=1)
    try:
        out = backend.simulate(worlds.select(np.r_[0:len(NAMES), len(NAMES) + np.array(BENCH)]))
    finally:
        backend.close()
    return out, classify(out, cfg)


@pytest.fixture(scope="module")
def outcomes():
    return simulate(0.0), simulate(BONUS)


def test_lifted_samples_score_eq3_plus_the_bonus(outcomes):
    (base, classes), (bonus, bonus_classes) = outcomes
    assert classes.tolist() == CLASSES and bonus_classes.tolist() == CLASSES
    assert not base.unstable.any()
    lifted = base.max_height >= CFG.fitness.lifted_height
    assert lifted.tolist() == [c != FAIL for c in CLASSES]
    f0, f1 = base.fitness.astype(np.float64), bonus.fitness.astype(np.float64)
    # eq. 3 + B, summed before the float32 cast: equal to within one float32 ulp
    np.testing.assert_allclose(f1[lifted], f0[lifted] + BONUS, rtol=0,
                               atol=float(np.spacing(np.float32(f1.max()))))
    np.testing.assert_array_equal(bonus.fitness[~lifted], base.fitness[~lifted])  # bit for bit
    for name in base._fields:  # the bonus changes the fitness and nothing else
        if name != "fitness":
            np.testing.assert_array_equal(getattr(bonus, name), getattr(base, name), err_msg=name)


def test_a_drop_scores_the_bonus_above_a_miss(outcomes):
    (base, _), (bonus, _) = outcomes
    drops, misses = base.fitness[3:], base.fitness[1:3]
    # eq. 3 alone: the thrown sphere scores below the misses, the other drop above them
    assert drops[0] < misses.min() and drops[1] > misses.max()
    gap0 = drops[:, None].astype(np.float64) - misses[None, :]
    gap1 = bonus.fitness[3:, None].astype(np.float64) - bonus.fitness[None, 1:3]
    np.testing.assert_allclose(gap1, gap0 + BONUS, rtol=0, atol=1e-3)
    assert (gap1[1] >= BONUS).all()  # a drop eq. 3 put above a miss is now B above it
    assert (gap1 > 0).all()  # and every drop outranks every miss once B exceeds eq. 3's gap
    assert bonus.fitness[0] > bonus.fitness[3:].max()  # the hold still ranks first


def test_a_negative_bonus_is_one_error_line():
    with pytest.raises(ConfigError) as e:
        load_config(overrides={"fitness.lifted_bonus": -1.0})
    message = str(e.value)
    assert "\n" not in message
    assert "fitness.lifted_bonus" in message and ">= 0" in message
