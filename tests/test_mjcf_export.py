"""Tests of the hand -> MJCF export (io/mjcf_export.py)."""

from __future__ import annotations

import dataclasses

import jax
import mujoco
import numpy as np
import pytest

from mjx_gripper import controller_genes as cg
from mjx_gripper import self_contacts
from mjx_gripper.config import load_config
from mjx_gripper.genome import empty_genome, from_fingers, index, num_blocks, random_population
from mjx_gripper.io.mjcf_export import hand_mjcf
from mjx_gripper.model import apply_genome_c
from mjx_gripper.objects import half_sizes, slide_start, start_pose
from mjx_gripper.scene import build_model
from mjx_gripper.types import MAX_DEPTH, N_SLOTS

XML_ATOL = 1e-6  # MJCF prints 6 significant digits

FULL = from_fingers([[(0.099, 0.03375), (0.08, 0.025), (0.066, 0.0225)]] * N_SLOTS)
MIXED = from_fingers([[(0.07, 0.025), (0.08, 0.03), (0.09, 0.0225)], [], [(0.066, 0.03)],
                      [(0.099, 0.03375), (0.07, 0.024)]])


def hands(cfg):
    randoms = random_population(jax.random.key(1), cfg, 3)
    return [("empty", empty_genome()), ("full", FULL), ("mixed", MIXED),
            *((f"random{i}", index(randoms, i)) for i in range(3))]


def named(model, kind, name):
    return mujoco.mj_name2id(model, kind, name)


@pytest.mark.parametrize("shape", ["sphere", "capsule", "cylinder", "box"])
def test_export_loads_with_exactly_the_genomes_blocks(shape):
    cfg = load_config(overrides={"object.shape": shape, "object.size": "large"})
    for label, genome in hands(cfg):
        model = mujoco.MjModel.from_xml_string(hand_mjcf(cfg, genome))
        n = int(num_blocks(genome))
        bodies = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b)
                  for b in range(model.nbody)]
        active = np.asarray(genome.active)
        expected = {f"block_{s}_{d}" for s in range(N_SLOTS) for d in range(MAX_DEPTH)
                    if active[s, d]}
        assert {b for b in bodies if b.startswith("block_")} == expected, label
        assert model.njnt == n + 2, label  # hinges + slide + the object's free joint
        assert model.nu == n + 1, label  # servos + lift
        # object-ground/palm + block-object/ground + the hand's own pairs of its blocks
        assert model.npair == 2 + 2 * n + len(self_contacts.pairs(cfg, active)), label
        assert model.nsensor == 0


def test_block_sizes_match_the_batched_model_fields():
    """The same numbers as model.hand_fields (through apply_genome_c)."""
    cfg = load_config(overrides={"object.shape": "capsule"})
    superset, idx = build_model(cfg)
    for label, genome in hands(cfg):
        hand = apply_genome_c(superset, genome.active, genome.length, genome.height, 1.0, cfg,
                              idx)
        exported = mujoco.MjModel.from_xml_string(hand_mjcf(cfg, genome))
        active = np.asarray(genome.active)
        for s in range(N_SLOTS):
            for d in range(MAX_DEPTH):
                if not active[s, d]:
                    continue
                g_hand = idx.block_geom[s, d]
                g_out = named(exported, mujoco.mjtObj.mjOBJ_GEOM, f"block_{s}_{d}")
                b_out = named(exported, mujoco.mjtObj.mjOBJ_BODY, f"block_{s}_{d}")
                for field in ("geom_size", "geom_pos"):
                    np.testing.assert_allclose(getattr(exported, field)[g_out],
                                               getattr(hand, field)[g_hand], atol=XML_ATOL,
                                               err_msg=f"{label} {field} {s},{d}")
                np.testing.assert_allclose(exported.body_pos[b_out],
                                           hand.body_pos[idx.block_body[s, d]], atol=XML_ATOL)
                np.testing.assert_allclose(exported.body_mass[b_out], cfg.world.block_mass)
                h, ln = float(genome.height[s, d]), float(genome.length[s, d])
                np.testing.assert_allclose(exported.geom_size[g_out],
                                           [h / 2, cfg.world.block_width / 2, ln / 2],
                                           atol=XML_ATOL)
                if d > 0:
                    np.testing.assert_allclose(exported.body_pos[b_out],
                                               [0, 0, -float(genome.length[s, d - 1])],
                                               atol=XML_ATOL)


@pytest.mark.parametrize("shape", ["box", "sphere"])
def test_object_in_sample_0_pose_and_start_keyframe(shape):
    cfg = load_config(overrides={"object.shape": shape, "object.angles": "90, 0"})
    _, idx = build_model(cfg)
    model = mujoco.MjModel.from_xml_string(hand_mjcf(cfg, MIXED))
    angle = np.deg2rad(90.0)  # sample 0 (the sphere's only sample is the first angle too)
    half = half_sizes(shape, cfg.object.size)  # the configured size, not the compiled
    pose = start_pose(np, shape, angle, np.zeros(2), half)
    body = named(model, mujoco.mjtObj.mjOBJ_BODY, "object")
    np.testing.assert_allclose(model.body_pos[body], pose[:3], atol=XML_ATOL)
    np.testing.assert_allclose(model.body_quat[body], pose[3:], atol=XML_ATOL)
    key = named(model, mujoco.mjtObj.mjOBJ_KEY, "start")
    assert key >= 0
    q = model.key_qpos[key]
    for s in (0, 2, 3):  # the slots with fingers
        j = named(model, mujoco.mjtObj.mjOBJ_JOINT, f"hinge_{s}_0")
        assert q[model.jnt_qposadr[j]] == pytest.approx(np.deg2rad(-45.0), abs=XML_ATOL)
    slide = named(model, mujoco.mjtObj.mjOBJ_JOINT, "slide")
    expected = slide_start(np, shape, angle, half, idx.palm_height, idx.gap)
    assert q[model.jnt_qposadr[slide]] == pytest.approx(float(expected), abs=XML_ATOL)


def test_exported_hand_simulates():
    """Five one-block fingers close freely (longer fingers jam their tips on the ground)."""
    cfg = load_config(overrides={"object.shape": "sphere"})
    model = mujoco.MjModel.from_xml_string(hand_mjcf(cfg, from_fingers([[(0.07, 0.025)]] * 5)))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    slide = model.jnt_qposadr[named(model, mujoco.mjtObj.mjOBJ_JOINT, "slide")]
    lift = named(model, mujoco.mjtObj.mjOBJ_ACTUATOR, "lift")
    data.ctrl[:] = cfg.controller.joint_speed  # close every finger
    data.ctrl[lift] = data.qpos[slide]  # hold the slide where it starts
    for _ in range(300):
        mujoco.mj_step(model, data)
    assert np.all(np.isfinite(data.qpos))
    hinge = named(model, mujoco.mjtObj.mjOBJ_JOINT, "hinge_0_0")
    assert data.qpos[model.jnt_qposadr[hinge]] > np.deg2rad(-45.0) + 0.5  # it closed


def test_self_contact_pairs_of_deleted_blocks_go_too():
    cfg = load_config()
    model = mujoco.MjModel.from_xml_string(hand_mjcf(cfg, MIXED))
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_PAIR, i) for i in range(model.npair)]
    own = sorted(p for p in names if p.startswith(("block_block_", "block_palm_")))
    # MIXED has fingers of 3, 1 and 2 blocks at slots 0, 2, 3: the depth-1 blocks against the
    # palm (a depth-2 block never reaches it), and every pair of blocks of two fingers
    assert own == sorted(["block_palm_0_1", "block_palm_3_1"]
                         + [f"block_block_0_{d}_2_0" for d in range(3)]
                         + [f"block_block_0_{d}_3_{e}" for d in range(3) for e in range(2)]
                         + [f"block_block_2_0_3_{e}" for e in range(2)])


def test_a_batch_is_refused():
    cfg = load_config()
    with pytest.raises(ValueError, match="one genome"):
        hand_mjcf(cfg, random_population(jax.random.key(0), cfg, 2))


def evolved_hand(cfg, genome, key=7):
    """`genome` with random evolved controller genes, some blocks stopping on touch."""
    genes = cg.random_genes(jax.random.key(key), genome.active, cfg)
    press = np.asarray(genes.press).copy()
    press[0, 0], press[2, 0] = True, False  # MIXED: one block presses, one stops at least
    return dataclasses.replace(genome, controller=cg.canonical(
        dataclasses.replace(genes, press=press), genome.active))


def test_an_evolved_hand_carries_its_controller():
    """Servo force ranges at the close-phase caps; per block numeric [speed, close, hold, lift
    N m, press]; the lift rule; a text naming every block press or stop."""
    cfg = load_config(overrides={"controller.kind": "evolved"})
    genome = evolved_hand(cfg, MIXED)
    genes, active = genome.controller, np.asarray(genome.active)
    model = mujoco.MjModel.from_xml_string(hand_mjcf(cfg, genome))
    assert model.nnumeric == int(active.sum()) + 1 and model.ntext == 1
    text = model.text_data[model.text_adr[0]:model.text_adr[0] + model.text_size[0] - 1]
    assert text.decode().startswith("mjx_gripper evolved controller")
    for s in range(N_SLOTS):
        for d in range(MAX_DEPTH):
            n = named(model, mujoco.mjtObj.mjOBJ_NUMERIC, f"controller_{s}_{d}")
            assert (n >= 0) == bool(active[s, d]), (s, d)
            if not active[s, d]:
                continue
            stall = cfg.world.torque / (d + 1)
            caps = [float(np.asarray(getattr(genes, p))[s, d]) * stall for p in cg.PHASES]
            press = bool(np.asarray(genes.press)[s, d])
            expected = [float(np.asarray(genes.speed)[s, d]), *caps, float(press)]
            adr, size = model.numeric_adr[n], model.numeric_size[n]
            np.testing.assert_allclose(model.numeric_data[adr:adr + size], expected, rtol=1e-5)
            a = named(model, mujoco.mjtObj.mjOBJ_ACTUATOR, f"servo_{s}_{d}")
            np.testing.assert_allclose(model.actuator_forcerange[a], [-caps[0], caps[0]],
                                       rtol=1e-5)
            assert f"{s}_{d}: " in text.decode()
            assert caps[0] < stall + 1e-9  # never above the stall cap
    assert "press" in text.decode() and "stop" in text.decode()
    n = named(model, mujoco.mjtObj.mjOBJ_NUMERIC, "controller_lift")
    adr = model.numeric_adr[n]
    np.testing.assert_allclose(model.numeric_data[adr:adr + 2],
                               [float(genes.lift_delay), float(genes.lift_blocks)], rtol=1e-5)
    lift = named(model, mujoco.mjtObj.mjOBJ_ACTUATOR, "lift")
    assert not model.actuator_forcelimited[lift]  # the slide's servo is not the controller's


def test_the_scripts_export_has_no_controller():
    """Under the script: no custom elements and every servo at its stall cap, as before."""
    cfg = load_config()
    xml = hand_mjcf(cfg, MIXED)
    assert "<custom" not in xml and "controller" not in xml
    model = mujoco.MjModel.from_xml_string(xml)
    assert model.nnumeric == model.ntext == 0
    for s, d in zip(*np.nonzero(np.asarray(MIXED.active)), strict=True):
        a = named(model, mujoco.mjtObj.mjOBJ_ACTUATOR, f"servo_{s}_{d}")
        t = cfg.world.torque / (d + 1)
        np.testing.assert_allclose(model.actuator_forcerange[a], [-t, t])
    # the script's genes as an evolved controller: the same body, the same stall caps
    evolved = dataclasses.replace(MIXED, controller=cg.script_genes(cfg, MIXED.active))
    with_genes = mujoco.MjModel.from_xml_string(hand_mjcf(cfg, evolved))
    np.testing.assert_allclose(with_genes.actuator_forcerange, model.actuator_forcerange,
                               rtol=1e-6)
