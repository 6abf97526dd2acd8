"""The evolved controller on MJX's JAX backend and on MuJoCo Warp (Warp's CPU device) against
MuJoCo C, within the tolerances the script is held to (tests/test_physics_mjx.py,
tests/test_warp.py): the same classes and touches, touch times within 0.05 s, held heights within
2 cm. The worlds: the large sphere at the full 4000 steps, the reference hands with controllers
unlike the script's (every block stopping on touch; half caps while closing, full in the lift;
lift once two blocks touched) and random hands with random genes. On both JAX backends the
script's genes reproduce the script's outcomes. Slower tier: each backend compiles a rollout.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_gripper import controller_genes as cg
from mjx_gripper.backends.mujoco_c import MujocoC
from mjx_gripper.config import Config, ObjectConfig, load_config
from mjx_gripper.evaluation import Evaluator
from mjx_gripper.fitness import classify
from mjx_gripper.reference import reference_worlds

pytestmark = pytest.mark.slow

CFG = Config(object=ObjectConfig(shape="sphere", size="large")).with_overrides(
    {"controller.kind": "evolved"})
NAMES = ["full", "short_fingers", "full", "full"]


def controllers(worlds) -> cg.ControllerGenes:
    """Row 0: the script; 1 and 2: every block stops on touch; 3: half caps while closing and
    holding, lift once two blocks touched; the random hands: random genes."""
    script = cg.script_genes(CFG, worlds.active)
    stop = dataclasses.replace(script, press=jnp.zeros_like(script.press))
    soft = dataclasses.replace(script, close=script.close * 0.5, hold=script.hold * 0.5,
                               lift_blocks=jnp.full_like(script.lift_blocks, 2))
    keys = jax.random.split(jax.random.key(21), worlds.num_worlds)
    rand = jax.vmap(lambda k, a: cg.random_genes(k, a, CFG))(keys, worlds.active)
    rows = [script, stop, stop, soft] + [rand] * (worlds.num_worlds - 4)
    return jax.tree.map(lambda *xs: np.stack([np.asarray(x)[i] for i, x in enumerate(xs)]),
                        *rows)


@pytest.fixture(scope="module")
def worlds():
    w = reference_worlds(CFG, NAMES, n_random=4, seed=11)
    return w._replace(controller=controllers(w))


@pytest.fixture(scope="module")
def c_out(worlds):
    return MujocoC(CFG).simulate(worlds)


def agree(out, c_out):
    np.testing.assert_array_equal(classify(out, CFG), classify(c_out, CFG))
    np.testing.assert_array_equal(out.touched, c_out.touched)
    t = c_out.touched
    assert np.abs(out.touch_time[t] - c_out.touch_time[t]).max() < 0.05
    np.testing.assert_allclose(out.final_height, c_out.final_height, atol=0.02)
    assert not out.unstable.any()


@pytest.mark.parametrize("backend", ["mjx", pytest.param("warp", marks=pytest.mark.skipif(
    __import__("importlib").util.find_spec("warp") is None, reason="needs warp-lang"))])
def test_evolved_controller_agrees_with_mujoco_c(backend, worlds, c_out):
    ev = Evaluator(CFG, backend=backend)
    out = ev.simulate(worlds)
    agree(out, c_out)
    # the script's genes give the script's outcome on this backend too
    script_cfg = load_config(overrides={"object.shape": "sphere", "object.size": "large"})
    first = worlds.first(1)
    script = Evaluator(script_cfg, backend="mujoco").simulate(first._replace(controller=None))
    assert classify(out, CFG)[0] == classify(script, script_cfg)[0]
    assert abs(out.final_height[0] - script.final_height[0]) < 0.02
    ev.close()
