"""Physics sanity on the MuJoCo C backend: reference hands, resting objects, random hands.

The MJX backend gets the same checks on a compiled sphere rollout in test_physics_mjx.py.
"""

import numpy as np
import pytest

from mjx_gripper.backends.mujoco_c import MujocoC
from mjx_gripper.bench import bench_worlds
from mjx_gripper.config import SHAPES, Config, ObjectConfig
from mjx_gripper.fitness import CLASS_NAMES, classify
from mjx_gripper.objects import palm_gap, size_scale
from mjx_gripper.reference import load_reference_hands
from mjx_gripper.worlds import as_worlds

HANDS = load_reference_hands()


def cfg_for(shape, size):
    return Config(object=ObjectConfig(shape=shape, size=size))


def expectation_groups():
    groups = {}
    for h in HANDS.values():
        for e in h.expect:
            for a in e.angles:
                groups.setdefault((e.shape, e.size), []).append((h, a, e.outcome))
    return groups


@pytest.mark.parametrize("shape_size", sorted(expectation_groups()), ids="-".join)
def test_reference_hands(shape_size):
    items = expectation_groups()[shape_size]
    cfg = cfg_for(*shape_size)
    n = len(items)
    out = MujocoC(cfg).simulate(as_worlds(
        np.stack([h.active for h, _, _ in items]), np.stack([h.length for h, _, _ in items]),
        np.stack([h.height for h, _, _ in items]), np.deg2rad([a for _, a, _ in items]),
        np.zeros((n, 2)), np.full(n, size_scale(cfg)), np.full(n, palm_gap(cfg))))
    classes = classify(out, cfg)
    got = [CLASS_NAMES[int(c)] for c in classes]
    for (h, a, expect), g, i in zip(items, got, range(n), strict=True):
        ok = g == expect or (expect == "lifts" and g in ("hold", "drop"))
        assert ok, (f"{h.name} on {shape_size} at {a} deg: expected {expect}, got {g} "
                    f"(max {out.max_height[i]:.3f} m, final {out.final_height[i]:.3f} m)")
        if expect == "fail":
            # never lifted at all, not merely below the 'lifted' threshold
            assert out.max_height[i] < 0.015
    assert not out.unstable.any()
    assert not out.overflow.any()  # no MuJoCo warning stopped a world (mujoco_c.warned_worlds)


def test_full_hand_lifts_large_sphere_most_of_the_way():
    cfg = cfg_for("sphere", "large")
    h = HANDS["full"]
    out = MujocoC(cfg).simulate(as_worlds(h.active[None], h.length[None], h.height[None],
                                          np.zeros(1), np.zeros((1, 2)), np.ones(1),
                                          np.full(1, palm_gap(cfg))))
    # the slide lifts 15 cm; a held sphere rides along (gap to it < 2 cm of slip)
    assert out.final_height[0] > cfg.controller.lift_height - 0.02
    assert out.touched[0] and 0 <= out.touch_time[0] < 0.5
    assert out.lift_time[0] == pytest.approx(out.touch_time[0] + cfg.controller.lift_delay,
                                             abs=0.01)
    assert out.fitness[0] > 1000


@pytest.mark.parametrize("shape", SHAPES)
def test_object_alone_stays_put(shape):
    """An empty hand: the object, resting upright or on its side, does not move."""
    cfg = cfg_for(shape, "medium")
    roll = MujocoC(cfg)
    h = HANDS["empty"]
    record = []
    k = size_scale(cfg)
    worlds = as_worlds(np.stack([h.active] * 2), np.stack([h.length] * 2),
                       np.stack([h.height] * 2), np.deg2rad([0.0, 90.0]), np.zeros((2, 2)),
                       np.full(2, k), np.full(2, palm_gap(cfg)))
    roll.simulate_models([roll.hand_model(h.active, h.length, h.height, k)] * 2, roll.idx,
                         worlds, record=record)
    qadr, oq = 1, roll.idx.object_qpos
    start = record[1][0][:, qadr + oq:qadr + oq + 7]  # just after it appeared
    end = record[-1][0][:, qadr + oq:qadr + oq + 7]
    np.testing.assert_allclose(end[:, :3], start[:, :3], atol=1e-3)  # < 1 mm
    # orientation unchanged: |<q_start, q_end>| = 1
    np.testing.assert_allclose(np.abs(np.sum(start[:, 3:] * end[:, 3:], 1)), 1.0, atol=1e-5)


SLOWER_TIER_SHAPES = ("box", "cylinder", "capsule")  # the sphere runs in the core tier


@pytest.mark.parametrize("shape", [
    pytest.param(s, marks=[pytest.mark.slow] if s in SLOWER_TIER_SHAPES else []) for s in SHAPES])
def test_random_hands_never_blow_up(shape):
    """50 random hands (0-3 blocks per finger) in the training angles: no NaN, no runaway, no
    object thrown (its speed stays below 3 m/s; the slide lifts at 0.05 m/s)."""
    cfg = cfg_for(shape, "medium")
    out = MujocoC(cfg).simulate(bench_worlds(cfg, 50, seed=7))
    assert not out.unstable.any()
    for name in ("fitness", "max_height", "final_height", "final_distance", "max_speed"):
        assert np.isfinite(getattr(out, name)).all(), name
    assert out.max_speed.max() < 3.0


def test_hand_only_model_of_an_empty_hand_runs():
    """A model built with only the active blocks of an empty hand has no touch sensors; the
    script still runs and the object stays on the ground."""
    from mjx_gripper.scene import build_hand_sensor_model

    cfg = cfg_for("sphere", "medium")
    h = HANDS["empty"]
    model, idx = build_hand_sensor_model(cfg, h.active, h.length, h.height)
    assert model.nsensor == 0
    worlds = as_worlds(h.active[None], h.length[None], h.height[None], np.zeros(1),
                       np.zeros((1, 2)), np.ones(1), np.full(1, palm_gap(cfg)))
    out = MujocoC(cfg).simulate_models([model], idx, worlds)
    assert classify(out, cfg)[0] == 0 and not out.touched[0]
    assert abs(out.final_height[0]) < 1e-3
