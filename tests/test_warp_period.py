"""The scratch actuators that carry the fused Warp period's fitness state (warp_period.py) are
inert: MuJoCo C steps a model with them exactly as the model without, and leaves their
activations as they were set. (The fused path against the per-step one: tests/test_warp.py.)"""

import mujoco
import numpy as np

from mjx_gripper.config import Config, ObjectConfig
from mjx_gripper.mujoco_c import build_spec_c
from mjx_gripper.warp_period import SCRATCH, add_scratch_actuators, scratch_adr

CFG = Config(object=ObjectConfig(shape="capsule", size="large"))


def _model(scratch: bool) -> mujoco.MjModel:
    spec = build_spec_c(CFG)
    if scratch:
        add_scratch_actuators(spec, "slide")
    return spec.compile()


def test_scratch_actuators_are_inert():
    plain, with_scratch = _model(False), _model(True)
    assert with_scratch.nu == plain.nu + len(SCRATCH)
    adr = scratch_adr(with_scratch)
    rng = np.random.default_rng(0)
    ctrl = rng.uniform(-1, 1, (300, plain.nu))
    d0, d1 = mujoco.MjData(plain), mujoco.MjData(with_scratch)
    state = np.arange(1, len(SCRATCH) + 1, dtype=float) * 0.37
    d1.act[adr:adr + len(SCRATCH)] = state
    for c in ctrl:
        d0.ctrl[:] = c
        d1.ctrl[:plain.nu] = c
        mujoco.mj_step(plain, d0)
        mujoco.mj_step(with_scratch, d1)
    assert np.abs(d0.qpos - plain.qpos0).max() > 1e-3  # the hand moved
    np.testing.assert_array_equal(d0.qpos, d1.qpos)
    np.testing.assert_array_equal(d0.qvel, d1.qvel)
    np.testing.assert_array_equal(d1.act[adr:adr + len(SCRATCH)], state)
