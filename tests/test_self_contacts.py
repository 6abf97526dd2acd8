"""The hand's own collisions and the rules a loophole cannot pass (self_contacts.py, reach.py,
fitness.classify's riding class, configs/thesis.toml's script), on MuJoCo C.

Each rule is checked where it can fail: the same measurement on the world without the rule (the
planted loophole) must find what the rule forbids."""

from __future__ import annotations

import numpy as np
import pytest

from mjx_gripper import episode, reach
from mjx_gripper import self_contacts as sc
from mjx_gripper.backends.mujoco_c import MujocoC
from mjx_gripper.config import ConfigError, WorldConfig, load_config
from mjx_gripper.fitness import HOLD, RIDING, classify
from mjx_gripper.objects import palm_gap
from mjx_gripper.reference import random_hands
from mjx_gripper.scene import build_model
from mjx_gripper.worlds import as_worlds

PENETRATION_LIMIT = 0.002  # m: no block goes deeper into the palm or another finger


def test_the_stored_reachable_pairs_are_what_sampling_derives():
    """self_contacts.REACHABLE is reach.derive's answer for the default geometry, and the
    superset holds exactly those pairs."""
    assert reach.derive(WorldConfig()) == sc.REACHABLE
    m, idx = build_model(load_config())
    assert len(idx.pair_self) == len(sc.REACHABLE) == 95
    off, _ = build_model(load_config(overrides={"physics.self_contacts": False}))
    assert m.npair - off.npair == 95


def test_another_geometry_gets_every_candidate_pair():
    world = WorldConfig(length_max=0.12)
    assert sc.reachable_pairs(world) == sc.candidate_pairs()


def grasp_worlds(cfg, n: int, angle: float):
    a, ln, h = random_hands(cfg, n, seed=5)
    a[:, :, 0] = True  # every finger at least one block: crowded hands
    ln = np.where(a, np.where(ln > 0, ln, cfg.world.length_max), 0.0).astype(np.float32)
    h = np.where(a, np.where(h > 0, h, cfg.world.height_max), 0.0).astype(np.float32)
    return as_worlds(a, ln, h, np.full(n, angle), np.zeros((n, 2)), np.ones(n),
                     np.full(n, palm_gap(cfg)))


def deepest(cfg, worlds):
    c = MujocoC(cfg)
    record: list = []
    c.simulate_models(c.hand_models(worlds), c.idx, worlds, record=record)
    c.close()
    return reach.penetration(cfg, worlds, np.stack([s for s, _ in record]))


@pytest.mark.parametrize("profile", [None, "configs/thesis.toml"])
def test_no_block_passes_through_the_palm_or_another_finger(profile):
    """Random crowded hands closing on the medium capsule lying down: with the hand's own
    collisions no deeper block goes more than 2 mm into the palm, nor a block into another
    finger's; without them (the planted loophole) the same hands go centimetres deep. A pair left
    out as unreachable never touches."""
    over = {"object.shape": "capsule", "world.num_steps": 1500, "run.num_threads": 2}
    cfg = load_config(profile, overrides=over)
    worlds = grasp_worlds(cfg, 12, 90.0)
    on = deepest(cfg, worlds)
    off = deepest(cfg.with_overrides({"physics.self_contacts": False}), worlds)
    for kind in ("palm", "finger"):
        assert on[kind].max() <= PENETRATION_LIMIT, (kind, on[kind])
        assert off[kind].max() > 5 * PENETRATION_LIMIT, (kind, off[kind])
    assert on["own"].max() == off["own"].max() == 0.0


def above_palm_pose(monkeypatch, cfg):
    """Plants an object that appears resting on top of the palm (centred on its axis)."""
    real = episode.objects.start_pose

    def on_top(xp, shape, angle, offset, half):
        pose = real(xp, shape, angle, offset, half)
        top = cfg.world.palm_thickness + half[..., 2]
        z = episode.objects.palm_start_height(cfg) + top
        return xp.concatenate([pose[..., :2], z[..., None], pose[..., 3:]], -1)

    monkeypatch.setattr(episode.objects, "start_pose", on_top)


def one_block_worlds(cfg):
    a = np.zeros((1, 5, 3), bool)
    a[0, 0, 0] = True
    ln = np.where(a, 0.066, 0.0).astype(np.float32)
    return as_worlds(a, ln, ln * 0 + np.float32(0.0225) * a, np.zeros(1), np.zeros((1, 2)),
                     np.ones(1), np.full(1, palm_gap(cfg)))


def test_an_object_carried_on_the_palm_is_riding_and_scores_nothing(monkeypatch):
    """The planted loophole: the medium box put upright on top of the palm rides up with it,
    pressed by the one block's inner edge through its slot's notch (the thesis-profile exploit's
    picture). Under eq. 3 as written (`fitness.score_above_palm`) it is paid far above a hold
    and the old judging calls it a hold (a block touches it at the end); the riding rule calls
    it riding, and eq. 3 pays nothing above the palm."""
    cfg = load_config(overrides={"object.shape": "box", "object.angles": [0.0],
                                 "run.num_threads": 1})
    above_palm_pose(monkeypatch, cfg)
    worlds = one_block_worlds(cfg)
    c = MujocoC(cfg)
    out = c.simulate(worlds)
    c.close()
    assert out.max_height[0] > 0.1 and out.palm_clearance[0] < 0  # lifted, above the palm
    assert classify(out, cfg)[0] == RIDING
    assert classify(out._replace(palm_clearance=out.palm_clearance * 0 + 0.05), cfg)[0] == HOLD
    assert abs(out.fitness[0]) < 1.0
    assert out.touch_end[0]
    paid = cfg.with_overrides({"fitness.score_above_palm": True})
    c = MujocoC(paid)
    assert c.simulate(worlds).fitness[0] > 10_000
    c.close()


def test_the_thesis_script_never_lifts_without_a_touch():
    """configs/thesis.toml lifts on the first touch only: a hand whose one block never reaches
    the object never lifts there (lift_time -1), while the default profile's timeout lifts it."""
    cfg = load_config("configs/thesis.toml", overrides={"object.shape": "sphere",
                                                        "object.size": "small"})
    assert cfg.controller.lift_timeout == 0 and cfg.controller.lift_delay == 0
    worlds = one_block_worlds(cfg)
    c = MujocoC(cfg)
    out = c.simulate(worlds)
    c.close()
    assert not out.touched[0] and out.lift_time[0] == -1
    default = load_config(overrides={"object.shape": "sphere", "object.size": "small"})
    c = MujocoC(default)
    out = c.simulate(worlds)
    c.close()
    assert not out.touched[0]
    assert out.lift_time[0] == pytest.approx(default.controller.lift_timeout, abs=0.05)


def test_ode_contacts_refuse_a_timestep_where_the_impedance_cap_binds():
    """Under ode_slip at configs/fast.toml's 1.8 ms MuJoCo's cap on d would raise the soft CFM
    to 1.59e-5: one line naming world.timestep, before any simulation."""
    fast = {"world.timestep": 0.0018, "world.num_steps": 2000,
            "controller.control_substeps": 5}
    with pytest.raises(ConfigError, match=r"world\.timestep = 0\.0018: .* 1\.59e-05"):
        build_model(load_config("configs/thesis.toml", overrides=fast))
    build_model(load_config(overrides=fast))  # the default profile's contacts allow it


@pytest.mark.slow
def test_the_kept_reproductions_best_hands_pass_through_nothing():
    """The evolved best hands of docs/reproduction (thesis profile, medium objects): none of
    their blocks goes more than 2 mm into the palm or another finger in its training samples."""
    from mjx_gripper.genome import stack
    from mjx_gripper.provenance import ROOT
    from mjx_gripper.samples import training_samples
    from mjx_gripper.scenarios import load_run
    from mjx_gripper.worlds import layout

    for shape in ("sphere", "capsule", "box", "cylinder"):
        for seed in range(3):
            cfg, genome, _ = load_run(ROOT / "docs/reproduction/thesis" / f"{shape}-medium"
                                      / f"seed-{seed}")
            cfg = cfg.with_overrides({"run.num_threads": 2})
            worlds = layout(stack([genome]), training_samples(cfg), cfg)
            pen = deepest(cfg, worlds)
            for kind in ("palm", "finger"):
                assert pen[kind].max() <= PENETRATION_LIMIT, (shape, seed, kind, pen[kind])
