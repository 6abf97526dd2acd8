"""MJX's JAX backend against MuJoCo C on random sphere hands: the same outcome class where C's
class is stable under tiny perturbations (benchmarks/agreement.py; benchmarks/NOTES.md 20).

Before `mjx_fixes` (MJX 3.17 damps a servo saturated at its force cap, C does not) the JAX
backend threw the medium sphere from hands that C holds: 56 of 64 C-stable worlds agreed (seed
0), 64 of 64 with it. Always on: the one-hinge step (seconds). Under `pytest --all`: 8 of those
worlds (~2.5 min) and all 64 (~12 min).
"""

import sys
from pathlib import Path

import numpy as np
import pytest

from mjx_gripper.config import Config, ObjectConfig, load_config
from mjx_gripper.evaluation import Evaluator
from mjx_gripper.fitness import CLASS_NAMES, classify


def _agreement():
    """benchmarks/agreement.py, the module the slow tests share their worlds with."""
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))
    import agreement

    return agreement

MEDIUM = load_config(overrides={"object.shape": "sphere", "object.size": "medium"})
# The compiled rollout of tests/test_physics_mjx.py (large sphere, 8 worlds) runs the medium
# sphere too: size and gap are per-world arguments.
LARGE = Config(object=ObjectConfig(shape="sphere", size="large"))
# Worlds of `agreement.py --n 64 --seed 0` (medium sphere): 13, 16 and 52 are held by C and
# thrown by MJX 3.17 as it is (peak object speed 0.9, 0.6, 1.5 m/s against C's 0.15, 0.11,
# 0.23); 11 and 26 were class changes too; the others agree either way.
SMALL_WORLDS = [13, 16, 52, 11, 26, 0, 3, 7]


HINGE = """
<mujoco><option timestep="0.0009" integrator="implicitfast"/>
<worldbody><body><joint name="h" type="hinge" axis="0 1 0" armature="1e-5" damping="0.002"/>
<geom type="box" size="0.01 0.0075 0.04" pos="0 0 -0.04" mass="0.014"/></body></worldbody>
<actuator><velocity joint="h" kv="0.5" forcelimited="true" forcerange="-0.156 0.156"/></actuator>
</mujoco>"""


# saturated (0.5 x 3 > 0.156 N m) in the core tier; not saturated in the slower tier
@pytest.mark.parametrize("qvel0", [0.0, pytest.param(2.9, marks=pytest.mark.slow)])
def test_saturated_servo_steps_as_in_mujoco_c(qvel0):
    """One finger block on its hinge with our servo (kv 0.5, capped at 0.156 N m), driven at
    3 rad/s: one implicitfast step in MJX with `mjx_fixes` equals MuJoCo C's. MJX 3.17's own
    derivative damps the saturated servo (C: 3.33 rad/s after the step from rest, MJX 0.29)."""
    import jax
    import mujoco
    from mujoco import mjx
    from mujoco.mjx._src import derivative

    from mjx_gripper import mjx_fixes

    m = mujoco.MjModel.from_xml_string(HINGE)
    d = mujoco.MjData(m)
    d.qvel[0], d.ctrl[0] = qvel0, 3.0
    mujoco.mj_step(m, d)
    saturated = abs(d.actuator_force[0]) >= 0.156
    assert saturated == (qvel0 == 0.0)
    mx = mjx.put_model(m)
    dx = mjx.make_data(mx).replace(qvel=jax.numpy.array([qvel0]), ctrl=jax.numpy.array([3.0]))
    mjx_own = mjx_fixes.MJX_DERIV_SMOOTH_VEL or derivative.deriv_smooth_vel
    installed = derivative.deriv_smooth_vel
    try:
        got = {}
        for name, fn in (("fixed", mjx_fixes.deriv_smooth_vel), ("mjx", mjx_own)):
            derivative.deriv_smooth_vel = fn
            got[name] = float(jax.jit(lambda m_, d_: mjx.step(m_, d_).qvel[0])(mx, dx))
    finally:
        derivative.deriv_smooth_vel = installed
    assert got["fixed"] == pytest.approx(d.qvel[0], rel=1e-5)
    if saturated:  # MJX's own rule: remove mjx_fixes once this fails (MJX fixed upstream)
        assert abs(got["mjx"] - d.qvel[0]) > 1.0
    else:
        assert got["mjx"] == pytest.approx(d.qvel[0], rel=1e-5)


def _describe(c_out, x_out, cfg, idx):
    cc, cx = classify(c_out, cfg), classify(x_out, cfg)
    return "; ".join(f"world {i}: C {CLASS_NAMES[int(cc[j])]} MJX {CLASS_NAMES[int(cx[j])]} "
                     f"(peak speed {c_out.max_speed[j]:.2f} / {x_out.max_speed[j]:.2f} m/s)"
                     for j, i in enumerate(idx) if cc[j] != cx[j])


@pytest.mark.slow
def test_mjx_agrees_with_c_on_grasps_it_used_to_throw():
    """8 worlds x 4000 steps: 150 s on the shared 2-core CPU with the compiled rollout from the
    persistent cache (too slow to run always; the hinge test above is the always-on check)."""
    agreement = _agreement()
    full = agreement.agreement_worlds(MEDIUM, 64, 0)
    worlds = full.select(SMALL_WORLDS)
    _, c_out, stable = agreement.c_stability(MEDIUM, worlds)
    assert stable.all()
    x_out = Evaluator(LARGE, backend="mjx").simulate(worlds)
    cc, cx = classify(c_out, MEDIUM), classify(x_out, MEDIUM)
    assert (cc == cx).all(), _describe(c_out, x_out, MEDIUM, SMALL_WORLDS)
    # the sphere is not thrown: peak speeds within 0.3 m/s of C's on the worlds C holds
    held = cc == 2
    assert np.abs(x_out.max_speed[held] - c_out.max_speed[held]).max() < 0.3


@pytest.mark.slow
def test_mjx_class_agreement_with_c_on_64_random_hands():
    """64 random hands on the medium sphere, 4000 steps: >= 95% class agreement on >= 50
    C-stable worlds (~12 min on the shared 2-core CPU). Seed 0: 64 of 64 agree with mjx_fixes,
    56 (87.5%) with MJX as it is. (Seed 1, a held-out check: 64 of 64, and 61 as it is, too
    close to the threshold to tell the two apart.)"""
    agreement = _agreement()
    worlds = agreement.agreement_worlds(MEDIUM, 64, 0)
    _, c_out, stable = agreement.c_stability(MEDIUM, worlds)
    assert stable.sum() >= 50
    x_out = Evaluator(MEDIUM, backend="mjx").simulate(worlds)
    cc, cx = classify(c_out, MEDIUM)[stable], classify(x_out, MEDIUM)[stable]
    agree = float((cc == cx).mean())
    idx = np.flatnonzero(stable)
    assert agree >= 0.95, (f"{agree:.1%} of {stable.sum()} C-stable worlds: "
                           + _describe(*(type(o)(*(np.asarray(f)[stable] for f in o))
                                         for o in (c_out, x_out)), MEDIUM, idx))
