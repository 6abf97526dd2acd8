"""Overflowed worlds are invalid (episode.py, 'Overflow'; docs/physics.md, "Overflowed worlds").

A world whose contacts or constraint rows overflowed, or whose solver stopped at its iteration
cap on most steps, is flagged `unstable` (scored fitness.unstable_fitness) and `overflow`, and a
hand with such a sample is never an elite nor the best while clean hands exist. The core tests
here run MuJoCo C (a few hundred steps, two worlds) or no simulation at all; the Warp ones (its
CPU device, tiny naconmax / njmax) are in the slower tier.
"""

import numpy as np
import pytest

from mjx_gripper import episode, evolve
from mjx_gripper.backends.mujoco_c import MujocoC, warned_worlds
from mjx_gripper.config import Config, ObjectConfig
from mjx_gripper.evaluation import evaluation_of, hand_fitness
from mjx_gripper.fitness import FAIL, HOLD, Outcome, classify
from mjx_gripper.genome import Genome
from mjx_gripper.reference import reference_worlds
from mjx_gripper.scene import build_model

CFG = Config(object=ObjectConfig(shape="sphere", size="large"))
SHORT = CFG.with_overrides({"world.num_steps": 300})  # the hand opens; the sphere appears
NAMES = ["full", "one_block"]


def outcomes(fitness, unstable, overflow) -> Outcome:
    """A synthetic Outcome [P, S] with these fields and neutral others."""
    fitness = np.asarray(fitness, np.float32)
    z = np.zeros(fitness.shape, np.float32)
    b = np.zeros(fitness.shape, bool)
    return Outcome(fitness=fitness, max_height=z, final_height=z, touched=b, touch_time=z - 1,
                   lift_time=z - 1, ground_contact_end=b, final_distance=z,
                   unstable=np.asarray(unstable, bool), max_speed=z,
                   overflow=np.asarray(overflow, bool), slip=z, palm_clearance=z + 0.05,
                   touch_end=~b)


# ------------------------------------------------------------------ the rule, no simulation

def test_iteration_cap_on_most_steps_is_an_overflow():
    n = episode.num_physics_steps(SHORT)
    assert n == 300
    ep = episode.start(np, (4,), np.float64)
    # per step or in bulk: world 1 at the cap on exactly half the steps, world 2 on one more
    for _ in range(n // 2):
        ep = episode.engine_flags(np, ep, np.zeros(4, bool), np.array([0, 1, 1, 0]))
    ep = episode.engine_flags(np, ep, np.array([False, False, False, True]),
                              np.array([0, 0, 1, 0]))
    assert ep.unstable.tolist() == [False, False, False, True]  # an overflow counts at once
    _, idx = build_model(SHORT)
    qpos = np.zeros((4, idx.object_qpos + 7))
    qpos[:, idx.object_qpos + 3] = 1.0  # the object upright (unit quaternion)
    out = episode.outcome(np, ep, qpos, np.zeros((4, 6)), np.full((4, 3), 0.03), SHORT, idx)
    assert out.overflow.tolist() == [False, False, True, True]
    assert out.unstable.tolist() == [False, False, True, True]
    assert (out.fitness[2:] == SHORT.fitness.unstable_fitness).all()
    assert (out.fitness[:2] != SHORT.fitness.unstable_fitness).all()


def test_warned_worlds_from_the_rollout_time():
    dt, n_sub = 0.0009, 10
    start = np.full(3, 0.09)
    end = start + np.array([n_sub, 4, 0]) * dt
    end[2] = dt  # MuJoCo's bad-state check reset the data (time 0), then the step ended
    overflowed, reset = warned_worlds(start, end, n_sub, dt)
    assert overflowed.tolist() == [False, True, False]
    assert reset.tolist() == [False, False, True]


def test_an_overflowed_sample_is_never_an_elite_or_the_best():
    # hand 0 held in one sample (29,000) and overflowed in the other; its mean would win
    f = SHORT.fitness.unstable_fitness
    out = outcomes([[f, 29000.0], [10.0, 20.0], [5.0, 6.0], [-3.0, 1.0]],
                   unstable=[[True, False], [False] * 2, [False] * 2, [False] * 2],
                   overflow=[[True, False], [False] * 2, [False] * 2, [False] * 2])
    fitness = hand_fitness(out)
    assert fitness[0] == f and fitness.dtype == np.float32
    np.testing.assert_array_equal(fitness[1:], [15.0, 5.5, -1.0])  # the others: the mean
    assert int(np.argmin(evolve.ranked(fitness))) == 0  # below every clean hand
    p = 4
    pop = Genome(active=np.ones((p, 5, 3), bool), length=np.full((p, 5, 3), 0.07, np.float32),
                 height=np.full((p, 5, 3), 0.025, np.float32))
    proposal = evolve.Proposal(0, pop, np.full(p, -1, np.int64))
    state = evolve.accept(proposal, evaluation_of(out), None)
    assert float(state.best_fitness) == 15.0  # hand 1, not hand 0
    elites = np.argsort(-evolve.ranked(state.fitness), kind="stable")[:3]
    assert 0 not in elites
    m = evolve.generation_metrics(state, 0.0, SHORT)
    assert m["num_overflow"] == 1 and m["num_unstable"] == 1 and m["best"] == 15.0
    assert m["best_held"] == int(np.sum(classify(state.outcome, SHORT)[1] == HOLD))
    assert classify(state.outcome, SHORT)[0, 0] == FAIL
    # a later generation whose best overflowed keeps the clean best ever
    worse = outcomes([[f, 40000.0]] * p, unstable=[[True, False]] * p,
                     overflow=[[True, False]] * p)
    later = evolve.accept(evolve.Proposal(1, pop, np.full(p, -1, np.int64)),
                          evaluation_of(worse), state)
    assert float(later.best_fitness) == 15.0


# ------------------------------------------------------------------ MuJoCo C

@pytest.fixture(scope="module")
def mujoco_c():
    backend = MujocoC(SHORT, num_threads=1)
    yield backend
    backend.close()


def test_mujoco_c_normal_run_has_no_overflow(mujoco_c):
    out = mujoco_c.simulate(reference_worlds(SHORT, NAMES))
    assert not out.overflow.any() and not out.unstable.any()


def test_mujoco_c_world_stopped_by_a_warning_is_overflow_and_unstable():
    # A MuJoCo warning stops the world inside mujoco.rollout. The arena's own warnings
    # (CONTACTFULL / CNSTRFULL) cannot be forced in this scene: MuJoCo 3.17 ignores the legacy
    # nconmax / njmax sizes, and a smaller `memory` runs out of solver stack first, which is a
    # fatal error. A control beyond MuJoCo's 1e10 (mjWARN_BADCTRL, zeroed, no reset) stops the
    # world the same way, so the same detection runs: every world, every period.
    cfg = SHORT.with_overrides({"controller.joint_speed": 1e11})
    backend = MujocoC(cfg, num_threads=1)
    try:
        out = backend.simulate(reference_worlds(cfg, NAMES))
    finally:
        backend.close()
    assert out.overflow.all() and out.unstable.all()
    assert (out.fitness == cfg.fitness.unstable_fitness).all()


# ------------------------------------------------------------------ MuJoCo Warp (slower tier)

@pytest.mark.slow
def test_warp_overflow_bits():
    pytest.importorskip("warp", reason="warp-lang is part of the dev extras")
    from mujoco.mjx.third_party.mujoco_warp import OverflowType as Bit

    from mjx_gripper.backends.warp import engine_flags

    class Impl:
        def __init__(self, bits):
            self.overflow = bits

    class FakeData:  # the two things engine_flags touches
        def __init__(self, bits):
            self._impl = Impl(bits)

        def tree_replace(self, fields):
            return FakeData(fields["_impl.overflow"])

    bits = np.array([0, Bit.ITERATIONS, Bit.NEFC, Bit.NARROWPHASE | Bit.ITERATIONS,
                     Bit.LS_ITERATIONS], np.int32)
    d, overflow, capped = engine_flags()(FakeData(bits))
    assert overflow.tolist() == [False, False, True, True, False]
    assert capped.tolist() == [False, True, False, True, False]
    np.testing.assert_array_equal(d._impl.overflow, bits & ~np.int32(Bit.ITERATIONS))


@pytest.mark.slow
@pytest.mark.parametrize("capacity", [{"contacts_per_world": 1}, {"constraints_per_world": 4}],
                         ids=["naconmax", "njmax"])
def test_warp_tiny_capacity_overflows(capacity):
    pytest.importorskip("warp", reason="warp-lang is part of the dev extras")
    from mjx_gripper.backends.warp import WarpBackend

    # 300 steps: the full hand's blocks touch the sphere (~0.13 s after it appears), so the two
    # worlds need more than 2 contacts; at rest a world has more than 4 constraint rows
    backend = WarpBackend(SHORT, **capacity)
    out = backend.simulate(reference_worlds(SHORT, NAMES))
    assert out.overflow.all() and out.unstable.all()
    assert (out.fitness == SHORT.fitness.unstable_fitness).all()


@pytest.mark.slow
def test_warp_iteration_cap_on_most_steps_is_an_overflow():
    pytest.importorskip("warp", reason="warp-lang is part of the dev extras")
    from mjx_gripper.backends.warp import WarpBackend

    # one Newton iteration and a tolerance nothing meets: the full hand's solver stops at the
    # cap, unconverged, on (nearly) every step (the one-block world was seen less often)
    cfg = SHORT.with_overrides({"physics.iterations": 1, "physics.tolerance": 1e-30})
    out = WarpBackend(cfg).simulate(reference_worlds(cfg, NAMES))
    assert out.overflow[0] and out.unstable[0]
    assert out.fitness[0] == cfg.fitness.unstable_fitness


def test_mjx_contact_cap_overflows_a_world_whose_kept_contacts_all_penetrate():
    """backends/mjx.py keeps the MAX_CONTACTS deepest contacts a step: when every kept one
    penetrates, one may have been dropped, and the step reports an overflow; one fewer does
    not. The model of a hand with its own pairs has the cap, one without them none."""
    from types import SimpleNamespace

    import jax.numpy as jnp

    from mjx_gripper.backends.mjx import MAX_CONTACTS, capped_model, contact_cap_flags
    from mjx_gripper.config import load_config

    def data(penetrating):
        dist = jnp.where(jnp.arange(MAX_CONTACTS) < penetrating, -1e-4, 1e-3)
        return SimpleNamespace(_impl=SimpleNamespace(contact=SimpleNamespace(dist=dist)))

    assert bool(contact_cap_flags(data(MAX_CONTACTS))[1])
    assert not bool(contact_cap_flags(data(MAX_CONTACTS - 1))[1])
    assert not bool(contact_cap_flags(data(MAX_CONTACTS))[2])  # no iteration count
    numeric = lambda m: [m.numeric(i).name for i in range(m.nnumeric)]  # noqa: E731
    assert "max_contact_points" in numeric(capped_model(load_config())[0])
    off = load_config(overrides={"physics.self_contacts": False})
    assert "max_contact_points" not in numeric(capped_model(off)[0])
