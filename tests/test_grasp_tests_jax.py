"""The grasp tests on MJX's JAX backend and on MuJoCo Warp (Warp's CPU device) against MuJoCo C:
the same outcome classes and the same pulls and shakes survived. The worlds: the large sphere at
the full 4000 steps, the cradling and the pinching reference hands (`full`, `long_pinch`; the
physics check is tests/test_grasp_tests.py), pulled in the six directions at 2 x the weight
(which both survive) and 50 x (which neither does: they hold 5-20 x), and shaken. Slower tier:
each backend compiles two rollouts (the pull's and the shake's)."""

from __future__ import annotations

import numpy as np
import pytest

from mjx_gripper import grasp_tests as gt
from mjx_gripper.backends.mujoco_c import MujocoC
from mjx_gripper.config import load_config
from mjx_gripper.evaluation import Evaluator
from mjx_gripper.fitness import classify
from mjx_gripper.reference import reference_worlds
from mjx_gripper.worlds import concat

pytestmark = pytest.mark.slow

CFG = load_config(overrides={"object.shape": "sphere", "object.size": "large"})
LEVELS = (2.0, 50.0)


def _worlds():
    base = reference_worlds(CFG, ["full", "long_pinch"])
    n = base.num_worlds
    pulled = concat([base._replace(pull=np.tile(np.float32(k * d), (n, 1)))
                     for d in gt.direction_vectors() for k in LEVELS])
    shaken = base._replace(shake=np.full(n, CFG.grasp_test.shake_amplitude, np.float32))
    return pulled, shaken


@pytest.fixture(scope="module")
def c_out():
    backend = MujocoC(CFG)
    try:
        return [backend.simulate(w) for w in _worlds()]
    finally:
        backend.close()


def test_mujoco_c_sees_what_the_levels_were_chosen_for(c_out):
    pulled, shaken = c_out
    s = gt.survived(pulled, CFG).reshape(6, len(LEVELS), 2)
    assert np.all(s[:, 0]) and not np.any(s[:, 1])
    assert np.all(gt.survived(shaken, CFG))


@pytest.mark.parametrize("backend", ["mjx", "warp"])
def test_jax_backends_agree_with_mujoco_c(backend, c_out):
    ev = Evaluator(CFG, backend)
    try:
        outs = [ev.simulate(w) for w in _worlds()]
    finally:
        ev.close()
    for out, ref in zip(outs, c_out, strict=True):
        np.testing.assert_array_equal(classify(out, CFG), classify(ref, CFG))
        np.testing.assert_array_equal(gt.survived(out, CFG), gt.survived(ref, CFG))
        held = gt.survived(ref, CFG)
        np.testing.assert_allclose(out.final_height[held], ref.final_height[held], atol=0.02)
