"""MJX's MuJoCo Warp implementation (`run.backend = "warp"`, here on Warp's CPU device) against
the MuJoCo C backend on the reference hands: same classes, touch and lift times, held heights.
The same eight worlds as tests/test_physics_mjx.py (large sphere, the full 4000 steps)."""

import numpy as np
import pytest

pytest.importorskip("warp", reason="warp-lang is part of the dev extras")

from test_physics_mjx import CFG, EXPECT, NAMES  # noqa: E402

from mjx_gripper.backends.mujoco_c import MujocoC  # noqa: E402
from mjx_gripper.evaluation import Evaluator  # noqa: E402
from mjx_gripper.fitness import CLASS_NAMES, classify  # noqa: E402
from mjx_gripper.reference import reference_worlds  # noqa: E402

pytestmark = pytest.mark.slow  # the slower tier (pytest --all): Warp on its CPU device


@pytest.fixture(scope="module")
def outs():
    worlds = reference_worlds(CFG, NAMES, n_random=4, seed=11)
    return Evaluator(CFG, backend="warp").simulate(worlds), MujocoC(CFG).simulate(worlds)


def test_reference_hands_warp(outs):
    warp, _ = outs
    classes = classify(warp, CFG)
    for name, expect, got in zip(NAMES, EXPECT, classes[:4], strict=True):
        assert got == expect, f"{name}: expected {CLASS_NAMES[expect]}, got {CLASS_NAMES[got]}"
    assert not warp.unstable.any()
    assert not warp.overflow.any()  # MJX's contact slots and constraint_rows suffice
    assert warp.final_height[0] > CFG.controller.lift_height - 0.02


def test_warp_and_mujoco_c_agree(outs):
    warp, c = outs
    np.testing.assert_array_equal(classify(warp, CFG), classify(c, CFG))
    np.testing.assert_array_equal(warp.touched, c.touched)
    touched = c.touched
    assert np.abs(warp.touch_time[touched] - c.touch_time[touched]).max() < 0.05
    np.testing.assert_allclose(warp.final_height, c.final_height, atol=0.02)
