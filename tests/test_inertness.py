"""Inactive blocks are inert: the superset with a genome applied behaves as a model compiled with
only the genome's active blocks.

Whole trajectories are no equality test here (the grasp is chaotic: docs/physics.md, "Prototype
measurements"), so we compare (1) joint accelerations at states sampled along real grasps and
(2) outcome statistics over many noisy trials.

Tolerances. Accelerations are compared as ||a_superset - a_reduced|| / (||a_reduced|| + 1), in
the model's units (m/s^2, rad/s^2): the +1 keeps resting states (a ~ 0) from dividing by noise.
MuJoCo C (float64) measured median 2e-6 and at most 1.3e-4 over 3,200 states of 40 hands and all
four shapes (the constraint solver's tolerance; parked blocks weigh 1e-9 kg), so 1e-3 is 8x above
what we see and 100x below the error stale derived fields cause (18% median, docs/physics.md,
"Prototype measurements").
MJX runs in float32: 1e-2.
"""

import mujoco
import numpy as np
import pytest
from mujoco import mjx

from mjx_gripper.backends.mujoco_c import MujocoC
from mjx_gripper.config import Config, ObjectConfig
from mjx_gripper.fitness import HOLD, classify
from mjx_gripper.objects import palm_gap
from mjx_gripper.reference import load_reference_hands, random_hands
from mjx_gripper.samples import make_samples, with_noise
from mjx_gripper.scene import build_hand_sensor_model
from mjx_gripper.worlds import as_worlds

TOL_C = 1e-3
TOL_MJX = 1e-2


def state_maps(sidx, ridx, active):
    """Index lists mapping superset qpos/qvel/ctrl entries to the reduced model's."""
    q_s = [sidx.slide_qpos, *range(sidx.object_qpos, sidx.object_qpos + 7)]
    q_r = [ridx.slide_qpos, *range(ridx.object_qpos, ridx.object_qpos + 7)]
    v_s = [sidx.slide_dof, *range(sidx.object_dof, sidx.object_dof + 6)]
    v_r = [ridx.slide_dof, *range(ridx.object_dof, ridx.object_dof + 6)]
    u_s, u_r = [sidx.slide_actuator], [ridx.slide_actuator]
    for s, d in zip(*np.nonzero(active), strict=True):
        q_s.append(sidx.block_qpos[s, d])
        q_r.append(ridx.block_qpos[s, d])
        v_s.append(sidx.block_dof[s, d])
        v_r.append(ridx.block_dof[s, d])
        u_s.append(sidx.block_actuator[s, d])
        u_r.append(ridx.block_actuator[s, d])
    return (np.array(q_s), np.array(q_r)), (np.array(v_s), np.array(v_r)), (
        np.array(u_s), np.array(u_r))


def hand_worlds(cfg, hand, angle, offset, scale):
    """Worlds of one hand (active, length, height) in the given samples, the config's gap."""
    n = len(angle)
    return as_worlds(*(np.stack([x] * n) for x in hand), angle, offset, scale,
                     np.full(n, palm_gap(cfg)))


def grasp_states(roll, hand_model, hand, angle, every=10):
    """(qpos, qvel, ctrl) of the superset sampled every `every` control periods of one grasp
    of `hand` (active, length, height), `hand_model` its model."""
    record = []
    roll.simulate_models([hand_model], roll.idx,
                         hand_worlds(roll.cfg, hand, np.array([angle]), np.zeros((1, 2)),
                                     np.ones(1)), record=record)
    m = hand_model
    out = []
    for state, ctrl in record[1::every]:
        s = state[0]
        out.append((s[1:1 + m.nq], s[1 + m.nq:1 + m.nq + m.nv], ctrl[0]))
    return out


def rel_err(a, b):
    return np.linalg.norm(a - b) / (np.linalg.norm(b) + 1.0)


def genomes(cfg, n, seed):
    a, ln, h = random_hands(cfg, n, seed)
    keep = a.sum((1, 2)) > 0
    return a[keep], ln[keep], h[keep]


@pytest.mark.parametrize("shape", ["sphere", "box"])
def test_accelerations_match_reduced_model_mujoco_c(shape):
    cfg = Config(object=ObjectConfig(shape=shape, size="large"))
    roll = MujocoC(cfg)
    hands = load_reference_hands()
    cases = [(h.active, h.length, h.height) for h in (hands["medium_sphere"], hands["one_block"])]
    cases += list(zip(*genomes(cfg, 4, seed=3), strict=True))
    worst = 0.0
    for active, length, height in cases:
        sup = roll.hand_model(active, length, height, 1.0)
        red, ridx = build_hand_sensor_model(cfg, active, length, height)
        (q_s, q_r), (v_s, v_r), (u_s, u_r) = state_maps(roll.idx, ridx, active)
        ds, dr = mujoco.MjData(sup), mujoco.MjData(red)
        states = grasp_states(roll, sup, (active, length, height), 0.0)
        assert len(states) > 20
        for qpos, qvel, ctrl in states:
            ds.qpos[:], ds.qvel[:], ds.ctrl[:] = qpos, qvel, ctrl
            dr.qpos[q_r], dr.qvel[v_r], dr.ctrl[u_r] = qpos[q_s], qvel[v_s], ctrl[u_s]
            mujoco.mj_forward(sup, ds)
            mujoco.mj_forward(red, dr)
            assert ds.ncon == dr.ncon  # parked blocks make no contacts
            worst = max(worst, rel_err(ds.qacc[v_s], dr.qacc[v_r]))
    assert worst < TOL_C, worst


def test_stale_derived_fields_would_fail_the_same_check():
    """The check has teeth: without mj_setConst on the hand, accelerations are off."""
    cfg = Config(object=ObjectConfig(shape="sphere", size="large"))
    roll = MujocoC(cfg)
    h = load_reference_hands()["medium_sphere"]
    sup = roll.hand_model(h.active, h.length, h.height, 1.0)
    stale = mujoco.MjModel.__copy__(sup)
    for f in ("body_invweight0", "dof_invweight0", "body_subtreemass"):
        getattr(stale, f)[...] = getattr(roll.m, f)
    red, ridx = build_hand_sensor_model(cfg, h.active, h.length, h.height)
    (q_s, q_r), (v_s, v_r), (u_s, u_r) = state_maps(roll.idx, ridx, h.active)
    ds, dr = mujoco.MjData(stale), mujoco.MjData(red)
    worst = 0.0
    for qpos, qvel, ctrl in grasp_states(roll, sup, (h.active, h.length, h.height), 0.0):
        ds.qpos[:], ds.qvel[:], ds.ctrl[:] = qpos, qvel, ctrl
        dr.qpos[q_r], dr.qvel[v_r], dr.ctrl[u_r] = qpos[q_s], qvel[v_s], ctrl[u_s]
        mujoco.mj_forward(stale, ds)
        mujoco.mj_forward(red, dr)
        worst = max(worst, rel_err(ds.qacc[v_s], dr.qacc[v_r]))
    assert worst > 10 * TOL_C, worst


@pytest.mark.slow
def test_accelerations_match_reduced_model_mjx():
    """The same check in MJX (float32): the JAX genome path (apply_genome + set_const) against
    mjx.put_model of the reduced model, at states from a MuJoCo C grasp."""
    import jax
    import jax.numpy as jnp

    from mjx_gripper.model import apply_genome
    from mjx_gripper.scene import build_model

    cfg = Config(object=ObjectConfig(shape="sphere", size="large"))
    roll = MujocoC(cfg)
    m_sup, idx = build_model(cfg)
    mx = mjx.put_model(m_sup)
    h = load_reference_hands()["medium_sphere"]
    sup_c = roll.hand_model(h.active, h.length, h.height, 1.0)
    states = grasp_states(roll, sup_c, (h.active, h.length, h.height), 0.0,
                          every=20)
    red, ridx = build_hand_sensor_model(cfg, h.active, h.length, h.height)
    (q_s, q_r), (v_s, v_r), (u_s, u_r) = state_maps(idx, ridx, h.active)
    rx = mjx.put_model(red)

    qpos = np.stack([s[0] for s in states]).astype(np.float32)
    qvel = np.stack([s[1] for s in states]).astype(np.float32)
    ctrl = np.stack([s[2] for s in states]).astype(np.float32)

    @jax.jit
    def qacc_pair(qpos, qvel, ctrl):
        hand = apply_genome(mx, jnp.asarray(h.active), jnp.asarray(h.length),
                            jnp.asarray(h.height), 1.0, cfg, idx)

        def sup_fn(q, v, u):
            d = mjx.make_data(hand).replace(qpos=q, qvel=v, ctrl=u)
            return mjx.forward(hand, d).qacc[v_s]

        def red_fn(q, v, u):
            d = mjx.make_data(rx)
            d = d.replace(qpos=d.qpos.at[q_r].set(q[q_s]), qvel=d.qvel.at[v_r].set(v[v_s]),
                          ctrl=d.ctrl.at[u_r].set(u[u_s]))
            return mjx.forward(rx, d).qacc[v_r]

        return jax.vmap(sup_fn)(qpos, qvel, ctrl), jax.vmap(red_fn)(qpos, qvel, ctrl)

    a_s, a_r = (np.asarray(x) for x in qacc_pair(qpos, qvel, ctrl))
    errs = [rel_err(a, b) for a, b in zip(a_s, a_r, strict=True)]
    assert np.all(np.isfinite(a_s))
    assert max(errs) < TOL_MJX, max(errs)


@pytest.mark.slow  # 96 noisy trials: the slower tier
def test_outcome_statistics_match_reduced_model():
    """Over noisy trials (the thesis's angle and position noise), the superset and the reduced
    model give the same hold rate and mean final height."""
    cfg = Config(object=ObjectConfig(shape="capsule", size="large"))
    roll = MujocoC(cfg)
    n = 24
    rng = np.random.default_rng(0)
    base = make_samples(np.deg2rad(np.repeat([0.0, 45.0, 90.0, 135.0], n // 4)))
    trials = with_noise(base, rng)
    hands = load_reference_hands()
    for h in (hands["medium_sphere"], hands["short_fingers"]):
        sup = roll.hand_model(h.active, h.length, h.height, 1.0)
        red, ridx = build_hand_sensor_model(cfg, h.active, h.length, h.height)
        worlds = hand_worlds(cfg, (h.active, h.length, h.height), trials.angle, trials.offset,
                             trials.scale)
        o_s = roll.simulate_models([sup] * n, roll.idx, worlds)
        o_r = roll.simulate_models([red] * n, ridx, worlds)
        p_s = np.mean(classify(o_s, cfg) == HOLD)
        p_r = np.mean(classify(o_r, cfg) == HOLD)
        # two-proportion tolerance at ~3 sigma for n trials, plus one trial's worth
        sigma = np.sqrt(max(p_r * (1 - p_r), 0.05) * 2 / n)
        assert abs(p_s - p_r) <= 3 * sigma + 1 / n, (h.name, p_s, p_r)
        assert abs(o_s.final_height.mean() - o_r.final_height.mean()) < 0.02, h.name
