"""The grasp tests after the lift (grasp_tests.py): the pull's and the shake's inputs, the
largest force held, the test phase leaving the thesis episode untouched, the pull term of the
fitness (slower tier), and the physics check of the issue: a hand that cradles the large
sphere (the `full` reference hand, every fingertip below the sphere's centre) survives larger
pulls than one that pinches it (`long_pinch`, every fingertip above). MuJoCo C; the JAX
backends' agreement is in tests/test_grasp_tests_jax.py (slower tier)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from mjx_gripper import grasp_tests as gt
from mjx_gripper.backends.mujoco_c import MujocoC, restore_period
from mjx_gripper.config import ConfigError, load_config
from mjx_gripper.evaluation import Evaluator, pull_term, pull_worlds
from mjx_gripper.fitness import HOLD, classify
from mjx_gripper.reference import reference_worlds
from mjx_gripper.worlds import concat

# a short episode and short tests: the medium sphere is held by 1500 steps (1.35 s)
SHORT = {"object.shape": "sphere", "object.size": "medium", "world.num_steps": 1500,
         "run.backend": "mujoco", "grasp_test.pull_ramp": 0.05, "grasp_test.pull_hold": 0.05,
         "grasp_test.shake_duration": 0.1}


def test_pull_force_ramps_to_its_peak_and_stops_once_the_object_slipped_out():
    cfg = load_config()
    pull = np.array([0.0, 0.0, -3.0])
    ramp = cfg.grasp_test.pull_ramp
    f = gt.pull_force(np, np.array([0.0, ramp / 2, ramp, 2 * ramp]), pull, 0.0, cfg)
    w = cfg.world.object_mass * gt.GRAVITY
    np.testing.assert_allclose(f[:, 2], [0.0, -1.5 * w, -3 * w, -3 * w])
    np.testing.assert_array_equal(f[:, :2], 0.0)
    out = gt.pull_force(np, ramp, pull, cfg.grasp_test.tolerance * 1.01, cfg)
    np.testing.assert_array_equal(out, 0.0)


def test_shake_offset_is_a_sine_of_the_configured_amplitude_for_its_duration():
    cfg = load_config()
    g = cfg.grasp_test
    quarter = 0.25 / g.shake_frequency
    np.testing.assert_allclose(gt.shake_offset(np, np.array([0.0, quarter, 3 * quarter]),
                                               0.02, cfg), [0.0, 0.02, -0.02], atol=1e-12)
    assert gt.shake_offset(np, g.shake_duration + quarter, 0.02, cfg) == 0.0


def test_test_phase_length_in_whole_control_periods():
    cfg = load_config()
    dt = cfg.controller.control_substeps * cfg.world.timestep
    g = cfg.grasp_test
    assert gt.num_periods(cfg, False, False) == 0
    n = gt.num_periods(cfg, True, False)
    assert (n - 1) * dt < g.pull_ramp + g.pull_hold <= n * dt
    n = gt.num_periods(cfg, False, True)
    assert (n - 1) * dt < g.shake_duration <= n * dt


def test_largest_held_needs_every_lower_level():
    levels = [1.0, 2.0, 5.0]
    s = np.array([[True, True, True], [True, False, True], [False, True, True],
                  [True, True, False]])
    np.testing.assert_array_equal(gt.largest_held(levels, s), [5.0, 1.0, 0.0, 2.0])


def test_directions_are_six_unit_vectors_and_named_back():
    v = gt.direction_vectors()
    assert v.shape == (6, 3)
    np.testing.assert_allclose(np.linalg.norm(v, axis=1), 1.0)
    for name, u in zip(gt.DIRECTION_NAMES, v, strict=True):
        assert gt.describe_pull(4.0 * u) == (name, 4.0)


@pytest.mark.parametrize("override, field", [
    ({"grasp_test.pull_levels": [2.0, 1.0]}, "grasp_test.pull_levels"),
    ({"grasp_test.pull_levels": [0.0, 1.0]}, "grasp_test.pull_levels"),
    ({"grasp_test.tolerance": 0.0}, "grasp_test.tolerance"),
    ({"fitness.pull": 1.5}, "fitness.pull"),
    ({"fitness.pull_level": -1.0}, "fitness.pull_level"),
    ({"fitness.lifted_bonus": -1.0}, "fitness.lifted_bonus"),
])
def test_bad_grasp_test_settings_are_one_line_naming_the_field(override, field):
    with pytest.raises(ConfigError) as e:
        load_config(overrides=override)
    assert str(e.value).startswith(field) and "\n" not in str(e.value)


@pytest.fixture(scope="module")
def short():
    cfg = load_config(overrides=SHORT)
    backend = MujocoC(cfg)
    yield cfg, backend
    backend.close()


def test_a_batch_runs_one_kind_of_test(short):
    cfg, backend = short
    w = reference_worlds(cfg, ["medium_sphere"])
    with pytest.raises(ValueError, match="one grasp test"):
        backend.simulate(w._replace(pull=np.zeros((1, 3), np.float32),
                                    shake=np.zeros(1, np.float32)))


def test_the_test_phase_leaves_the_thesis_episode_alone_and_the_next_call_clean(short):
    """With a pull or a shake after it, the episode's fitness and touches are those without a
    test, bit for bit; without a test the slip is 0; and a call after a pulled one (the
    threads' MjData keep the last applied force unless cleared) gives the first call's bits."""
    cfg, backend = short
    w = reference_worlds(cfg, ["medium_sphere", "short_fingers", "one_block"], n_random=2)
    plain = backend.simulate(w)
    assert not np.any(plain.slip)
    n = w.num_worlds
    pulled = backend.simulate(w._replace(pull=np.tile(np.float32([0, 0, -3]), (n, 1))))
    shaken = backend.simulate(w._replace(shake=np.full(n, 0.02, np.float32)))
    for out in (pulled, shaken):
        for name in ("fitness", "touched", "touch_time", "lift_time", "max_height", "unstable"):
            np.testing.assert_array_equal(getattr(out, name), getattr(plain, name), name)
    held = classify(plain, cfg) == HOLD
    assert held.sum() >= 2 and np.all(pulled.slip[held] > 0)
    again = backend.simulate(w)
    for a, b in zip(again, plain, strict=True):
        np.testing.assert_array_equal(a, b)


@pytest.mark.slow  # two evaluations with pulls (3 s): the slower tier
def test_pull_term_scales_a_sample_by_the_share_of_pulls_survived(short):
    cfg, backend = short
    w = reference_worlds(cfg, ["medium_sphere", "short_fingers", "one_block"], n_random=2)
    c = cfg.with_overrides({"fitness.pull": 0.5, "fitness.pull_level": 20.0})
    ev = Evaluator(c, "mujoco")
    try:
        out = ev.simulate_fitness(w)
        plain = ev.simulate(w)
        tested = ev.simulate(pull_worlds(w, c))
    finally:
        ev.close()
    h = gt.survived(tested, c).reshape(-1, 6).mean(-1)
    f = plain.fitness
    expect = np.where(f > 0, f * np.float32(0.5 + 0.5 * h), f).astype(np.float32)
    np.testing.assert_array_equal(out.fitness, expect)
    np.testing.assert_array_equal(out.final_height, plain.final_height)
    assert np.any(h[f > 0] < 1) and np.any(h[f > 0] > 0)  # some hands lose fitness, some not
    folded = pull_term(plain, tested, cfg.with_overrides({"fitness.pull": 0.0}))
    np.testing.assert_array_equal(folded.fitness, plain.fitness)


def _fingertip_heights(cfg, backend, name):
    """The block-object contacts' heights relative to the object's centre at the end of the
    episode (m), from the recorded state (MuJoCo C)."""
    w = reference_worlds(cfg, [name])
    hm = backend.hand_model(w.active[0], w.length[0], w.height[0], 1.0)
    record: list = []
    backend.simulate_models([hm], backend.idx, w, record=record)
    d = mujoco.MjData(hm)
    restore_period(hm, d, record, len(record) - 1, 0)
    mujoco.mj_forward(hm, d)
    z0 = d.xpos[backend.idx.object_body][2]
    blocks = set(backend.idx.block_geom.reshape(-1).tolist())
    obj = backend.idx.object_geom
    return np.array([c.pos[2] - z0 for c in d.contact[:d.ncon]
                     if obj in (c.geom1, c.geom2) and ({c.geom1, c.geom2} - {obj}) <= blocks])


def test_a_cradle_survives_larger_pulls_than_a_pinch():
    """The large sphere: `full` cradles it (its five fingertips below the centre), `long_pinch`
    pinches it (all five above). Pulled at 10 and 20 x the weight in six directions, the
    cradle holds more on average over the directions, and more upward and in every sideways
    direction (measured with the default ladder: the cradle holds 20 x up and sideways and 5 x
    down, the pinch 10 x in every direction)."""
    cfg = load_config(overrides={"object.shape": "sphere", "object.size": "large",
                                 "run.backend": "mujoco",
                                 "grasp_test.pull_levels": [10.0, 20.0]})
    backend = MujocoC(cfg)
    try:
        cradle = _fingertip_heights(cfg, backend, "full")
        pinch = _fingertip_heights(cfg, backend, "long_pinch")
        assert len(cradle) == 5 and np.all(cradle < 0), cradle
        assert len(pinch) == 5 and np.all(pinch > 0), pinch
        base = reference_worlds(cfg, ["full", "long_pinch"])
        levels = cfg.grasp_test.pull_levels
        parts = [base._replace(pull=np.tile(np.float32(k * d), (2, 1)))
                 for d in gt.direction_vectors() for k in levels]
        out = backend.simulate(concat(parts))
    finally:
        backend.close()
    s = gt.survived(out, cfg).reshape(6, len(levels), 2)
    best = np.array([[gt.largest_held(levels, s[i, :, h]) for h in range(2)] for i in range(6)])
    assert best[:, 0].mean() > best[:, 1].mean(), best
    up_and_sideways = [gt.DIRECTION_NAMES.index(n) for n in ("up", "+x", "-x", "+y", "-y")]
    assert np.all(best[up_and_sideways, 0] > best[up_and_sideways, 1]), best
