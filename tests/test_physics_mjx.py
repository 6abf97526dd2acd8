"""The MJX rollout (JAX backend, here on the JAX CPU device) against the reference hands and the
MuJoCo C backend. One compiled rollout (large sphere, the 4 reference hands, the full 4000 steps:
conftest.mjx_large_sphere) serves this module and tests/test_evolve_mjx.py, whose evolution
also checks random hands on MJX; the slower tier (tests/test_agreement_mjx.py) compares random
hands with MuJoCo C world by world.
"""

import numpy as np
import pytest

from mjx_gripper.backends.mujoco_c import MujocoC
from mjx_gripper.config import Config, ObjectConfig
from mjx_gripper.evaluation import Evaluator
from mjx_gripper.fitness import CLASS_NAMES, FAIL, HOLD, classify
from mjx_gripper.reference import reference_worlds

pytestmark = pytest.mark.slow  # the MJX compile (~55 s cold on 2 cores): the slower tier

CFG = Config(object=ObjectConfig(shape="sphere", size="large"))
NAMES = ["full", "short_fingers", "one_block", "empty"]
EXPECT = [HOLD, FAIL, FAIL, FAIL]


@pytest.fixture(scope="module")
def worlds():
    return reference_worlds(CFG, NAMES)  # 4 worlds: the shared compile (conftest)


@pytest.fixture(scope="module")
def mjx_out(worlds, mjx_large_sphere):
    assert mjx_large_sphere.cfg == CFG and worlds.num_worlds == 4  # the shared compile
    return mjx_large_sphere.simulate(worlds)


def test_reference_hands_mjx(mjx_out):
    classes = classify(mjx_out, CFG)
    for name, expect, got in zip(NAMES, EXPECT, classes[:4], strict=True):
        assert got == expect, f"{name}: expected {CLASS_NAMES[expect]}, got {CLASS_NAMES[got]}"
    assert mjx_out.final_height[0] > CFG.controller.lift_height - 0.02


def test_no_nan_no_blow_up_mjx(mjx_out):
    assert not mjx_out.unstable.any()
    for f in mjx_out:
        assert np.isfinite(np.asarray(f, np.float64)).all()
    assert mjx_out.max_speed.max() < 3.0


def test_object_alone_stays_put_mjx(mjx_out):
    empty = NAMES.index("empty")
    assert abs(mjx_out.final_height[empty]) < 1e-3
    assert mjx_out.final_distance[empty] < 1e-3
    assert not mjx_out.touched[empty]


def test_mjx_and_mujoco_c_agree_on_reference_outcomes(worlds, mjx_out):
    c_out = MujocoC(CFG).simulate(worlds)
    np.testing.assert_array_equal(classify(mjx_out, CFG)[:4], classify(c_out, CFG)[:4])
    # touch and lift happen within a few control periods of each other
    for i in range(4):
        assert mjx_out.touched[i] == c_out.touched[i]
        if c_out.touched[i]:
            assert abs(mjx_out.touch_time[i] - c_out.touch_time[i]) < 0.05
    # a held sphere is held at nearly the same height (2 cm, the held threshold)
    assert abs(mjx_out.final_height[0] - c_out.final_height[0]) < 0.02


@pytest.mark.slow
def test_medium_sphere_holds_the_tilted_large_capsule_mjx():
    """MuJoCo C (tests/test_physics.py) and MuJoCo Warp hold it at all four angles, and so does
    the JAX backend with both `mjx_fixes` corrections (MJX 3.17 as it is lost it at 45 and 135
    deg; with the servo correction only, at 135; benchmarks/NOTES.md 13, 15, 20, 21). ~3 min
    with compile on the shared 2-core CPU."""
    from mjx_gripper.config import load_config
    from mjx_gripper.objects import palm_gap, size_scale
    from mjx_gripper.reference import load_reference_hands
    from mjx_gripper.worlds import as_worlds

    cfg = load_config(overrides={"object.shape": "capsule", "object.size": "large"})
    h = load_reference_hands()["medium_sphere"]
    angles = np.deg2rad(np.array([0, 45, 90, 135], np.float32))
    k = len(angles)
    out = Evaluator(cfg, backend="mjx").simulate(as_worlds(
        np.stack([h.active] * k), np.stack([h.length] * k), np.stack([h.height] * k), angles,
        np.zeros((k, 2)), np.full(k, size_scale(cfg)), np.full(k, palm_gap(cfg))))
    assert [CLASS_NAMES[int(c)] for c in classify(out, cfg)] == ["hold"] * 4
