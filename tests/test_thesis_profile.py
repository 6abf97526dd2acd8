"""The thesis profile (configs/thesis.toml): its values follow from the thesis's numbers, and its
contacts and damping behave as derived (docs/physics.md, "The thesis profile"; ode.py).

Measured on MuJoCo C with the object parked on the ground, away from the hand: a box resting on
its four corner contacts, pushed sideways by a known force (`xfrc_applied`).
"""

import math

import mujoco
import numpy as np
import pytest

from mjx_gripper.config import CONFIG_DIR, load_config
from mjx_gripper.model import apply_genome_c
from mjx_gripper.ode import damping_rate, per_step_scale
from mjx_gripper.scene import build_sensor_model

THESIS = CONFIG_DIR / "thesis.toml"
ODE_STEP = 0.0009  # s, the thesis's world step (Table 3.3)


def thesis_cfg(**overrides):
    return load_config(THESIS, overrides={"object.shape": "box", "object.size": "large",
                                          **overrides})


def empty_hand_model(cfg):
    """The superset with no blocks (the object is parked on the ground at scene.PARK_XY)."""
    m, idx = build_sensor_model(cfg)
    z = np.zeros((5, 3))
    return apply_genome_c(m, np.zeros((5, 3), bool), z, z, 1.0, cfg, idx), idx


def test_values_follow_from_the_thesis_numbers():
    cfg = load_config(THESIS)
    p = cfg.physics
    assert p.contact_model == "ode_slip" and p.condim == 3
    assert p.slip == 150.0 and p.soft_cfm == 1e-5  # Table 3.4, in kg, cm, s
    # Table 3.3's damping scales per 0.0009 s step
    assert per_step_scale(p.linear_damping, ODE_STEP) == pytest.approx(0.01832, abs=1e-7)
    assert per_step_scale(p.angular_damping, ODE_STEP) == pytest.approx(0.00673, abs=1e-7)
    assert damping_rate(0.01832, ODE_STEP) == pytest.approx(p.linear_damping, rel=1e-5)
    # ERP 0.8: 80% of a penetration corrected per step
    assert p.solref[0] == pytest.approx(ODE_STEP / -math.log(1 - 0.8), rel=2e-3)
    assert cfg.controller.lift_delay == 0.0  # "as soon as the blocks collide"
    assert cfg.world.timestep == ODE_STEP and cfg.world.num_steps == 4000


def sliding_speed(cfg, force: float, steps: int) -> tuple[float, int]:
    """The parked box's x speed after `steps` steps under a sideways force, and its contact
    count."""
    m, idx = empty_hand_model(cfg)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    d.xfrc_applied[idx.object_body, 0] = force
    for _ in range(steps):
        mujoco.mj_step(m, d)
    return float(d.qvel[idx.object_dof]), int(d.ncon)


@pytest.mark.parametrize("timestep", [0.00045, 0.0009])  # 1.8 ms is refused (test_self_contacts)
def test_creep_speed_is_slip_times_force(timestep):
    """ODE's force-dependent slip: each of the n contacts slides at slip x its share of the
    tangential load, whatever the timestep. Damping off, the box reaches slip x F / n with the
    time constant m slip / n (0.57 s); after 10 of them it is there to 1e-4."""
    cfg = thesis_cfg(**{"physics.linear_damping": 0.0, "physics.angular_damping": 0.0,
                        "world.timestep": timestep})
    force = 0.01  # N, 7% of the box's weight
    tau = cfg.world.object_mass * cfg.physics.slip / 4
    v, n = sliding_speed(cfg, force, int(10 * tau / timestep))
    assert n == 4
    assert v == pytest.approx(cfg.physics.slip * force / n, rel=2e-4)


def test_sliding_speed_with_world_damping():
    """With the object's linear damping m c the same push settles at F / (n / slip + m c)."""
    cfg = thesis_cfg()
    force = 0.05
    v, n = sliding_speed(cfg, force, 2000)
    drag = n / cfg.physics.slip + cfg.world.object_mass * cfg.physics.linear_damping
    assert v == pytest.approx(force / drag, rel=1e-6)
    # the pick of the force unit matters: read in newtons (slip 1.5) the box barely moves
    v_n, _ = sliding_speed(thesis_cfg(**{"physics.slip": 1.5}), force, 2000)
    assert v_n == pytest.approx(force / (n / 1.5 + cfg.world.object_mass
                                         * cfg.physics.linear_damping), rel=1e-6)
    assert v_n < v / 4


def test_contact_rows_are_odes():
    """MuJoCo's own constraint rows of the resting box: each normal row's regulariser is ODE's
    soft CFM / h, each friction row's regulariser over its damping is the slip."""
    cfg = thesis_cfg()
    m, _ = empty_hand_model(cfg)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    for _ in range(5):
        mujoco.mj_step(m, d)
    assert d.ncon == 4
    rows = d.efc_type == mujoco.mjtConstraint.mjCNSTR_CONTACT_ELLIPTIC
    r, b = d.efc_R[rows].reshape(4, 3), d.efc_KBIP[rows, 1].reshape(4, 3)
    h = cfg.world.timestep
    np.testing.assert_allclose(r[:, 0], cfg.physics.soft_cfm / h, rtol=1e-6)
    np.testing.assert_allclose(r[:, 1:] / b[:, 1:], cfg.physics.slip, rtol=1e-6)
    np.testing.assert_allclose(b[:, 1:], 1 / h, rtol=1e-9)


@pytest.mark.parametrize("axis", [0, 2])
def test_world_damping_scales_velocities_per_step_as_ode(axis):
    """Gravity off, the capsule in the air, spinning about one principal axis (no gyroscopic
    torque): one step scales its linear velocity by (1 - 0.01832) and its angular velocity by
    (1 - 0.00673), as ODE's world damping does (Table 3.3)."""
    cfg = thesis_cfg(**{"object.shape": "capsule"})
    m, idx = empty_hand_model(cfg)
    m.opt.gravity[:] = 0.0
    d = mujoco.MjData(m)
    d.qpos[idx.object_qpos + 2] = 1.0  # well above the ground and the hand
    od = idx.object_dof
    v0 = np.array([0.3, -0.2, 0.1, 0.0, 0.0, 0.0])
    v0[3 + axis] = 2.0
    d.qvel[od:od + 6] = v0
    mujoco.mj_step(m, d)
    v1 = d.qvel[od:od + 6]
    np.testing.assert_allclose(v1[:3] / v0[:3], 1 - 0.01832, atol=1e-6)
    assert v1[3 + axis] / v0[3 + axis] == pytest.approx(1 - 0.00673, abs=1e-6)


def test_hand_damping_is_the_blocks_share():
    """Each active hinge gets its block's own world damping about the hinge, the slide the
    damping of the palm and the active blocks; parked blocks keep the configured damping."""
    cfg = thesis_cfg()
    m, idx = build_sensor_model(cfg)
    active = np.zeros((5, 3), bool)
    active[0, :2] = active[3, 0] = True
    length = np.full((5, 3), 0.08)
    height = np.full((5, 3), 0.025)
    hm = apply_genome_c(m, active, length, height, 1.0, cfg, idx)
    p, w = cfg.physics, cfg.world
    share = w.block_mass * (0.08**2 + 0.025**2) * (p.angular_damping / 12 + p.linear_damping / 4)
    np.testing.assert_allclose(hm.dof_damping[idx.block_dof[active]], p.joint_damping + share)
    np.testing.assert_allclose(hm.dof_damping[idx.block_dof[~active]], p.joint_damping)
    assert hm.dof_damping[idx.slide_dof] == pytest.approx(
        p.linear_damping * (w.palm_mass + 3 * w.block_mass))


def test_default_profile_has_no_world_damping():
    cfg = load_config(overrides={"object.shape": "box"})
    m, idx = build_sensor_model(cfg)
    z = np.zeros((5, 3))
    hm = apply_genome_c(m, np.zeros((5, 3), bool), z, z, 1.0, cfg, idx)
    np.testing.assert_array_equal(hm.dof_damping, m.dof_damping)
    assert hm.dof_damping[idx.object_dof:idx.object_dof + 6].max() == 0.0


@pytest.mark.slow
def test_creep_on_mjx_matches_mujoco_c():
    """The JAX backend builds the same rows from the same pair parameters: the pushed box
    settles at the speed it has in MuJoCo C, within float32's rounding (measured: 0.2% apart in
    float32; 3e-10 apart with jax_enable_x64). ~1-3 min on 2 cores."""
    import jax
    from mujoco import mjx

    # without the hand's own pairs: the empty hand's parked blocks carry a -1 m margin on their
    # pairs with the palm's mesh, which mjx.put_model refuses for box-mesh pairs (the MJX
    # backend applies a genome in JAX, past put_model); the creep is the object's alone
    cfg = thesis_cfg().with_overrides({"physics.self_contacts": False})
    m, idx = empty_hand_model(cfg)
    force, steps = 0.05, 600
    v_c, _ = sliding_speed(cfg, force, steps)
    mx = mjx.put_model(m)
    d = mjx.make_data(mx)
    d = d.replace(xfrc_applied=d.xfrc_applied.at[idx.object_body, 0].set(force))

    def body(d, _):
        return mjx.step(mx, d), None

    d, _ = jax.jit(lambda d: jax.lax.scan(body, mjx.forward(mx, d), None, length=steps))(d)
    assert float(d.qvel[idx.object_dof]) == pytest.approx(v_c, rel=5e-3)
