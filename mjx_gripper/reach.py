"""Which of the hand's own pairs can meet (self_contacts.py): derived by sampling poses.

Hinge angles are drawn over their ranges (15% of draws at each limit), block sizes over their
bounds (every other size draw at the bounds' corners, a new draw every 20 poses), and a pair
counts as reachable if its geoms ever come within `REACH_MARGIN` (MuJoCo C's collision test with
that margin on every candidate pair), it or one of its turns by the palm's 72 deg symmetry.
`self_contacts.REACHABLE` is this function's answer for the default geometry;
tests/test_self_contacts.py derives it again and checks, on random hands, that no pair left out
ever touches. `penetration` measures how deep the hand's parts went into each other in recorded
episodes.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from . import model as mdl
from . import scene
from . import self_contacts as sc
from .config import Config, WorldConfig
from .types import MAX_DEPTH, N_SLOTS

REACH_MARGIN = 0.005  # m: a pair is kept if its geoms come this close in any sampled pose
REACH_SAMPLES = 20000  # poses
REACH_SEED = 0


def candidate_model(world: WorldConfig) -> tuple[mujoco.MjModel, scene.SceneIndex, list]:
    """The superset without self-contact pairs, plus every candidate pair at REACH_MARGIN."""
    cfg = Config(world=world)
    cfg = cfg.replace(physics=dataclasses.replace(cfg.physics, self_contacts=False))
    spec = scene.build_spec(cfg)
    cands = list(sc.candidate_pairs())
    for a, b in cands:
        g1, g2 = sc.geom_names(a, b)
        spec.add_pair(name=sc.pair_name(a, b), geomname1=g1, geomname2=g2, margin=REACH_MARGIN)
    m = spec.compile()
    return m, scene.index(m, cfg, cfg.object.size), cands


def derive(world: WorldConfig, samples: int = REACH_SAMPLES, seed: int = REACH_SEED):
    """The candidate pairs (self_contacts.candidate_pairs order) that come within REACH_MARGIN
    in some sampled pose and size (module doc)."""
    m, idx, cands = candidate_model(world)
    cfg = Config(world=world)
    d = mujoco.MjData(m)
    base = {f: np.array(getattr(m, f)) for f in mdl.GENOME_FIELDS}
    geom = lambda name: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, name)  # noqa: E731
    which = {}
    for i, (a, b) in enumerate(cands):
        g1, g2 = (geom(n) for n in sc.geom_names(a, b))
        which[min(g1, g2), max(g1, g2)] = i
    rng = np.random.default_rng(seed)
    lo_p, hi_p = np.deg2rad(world.palm_joint_range)
    lo_b, hi_b = np.deg2rad(world.block_joint_range)
    shape = (N_SLOTS, MAX_DEPTH)
    met = np.zeros(len(cands), bool)
    for k in range(samples):
        if k % 20 == 0:
            if k % 40 == 0:
                length = rng.choice([world.length_min, world.length_max], shape)
                height = rng.choice([world.height_min, world.height_max], shape)
            else:
                length = rng.uniform(world.length_min, world.length_max, shape)
                height = rng.uniform(world.height_min, world.height_max, shape)
            fields = mdl.hand_fields(np, base, np.ones(shape, bool), length, height, cfg, idx)
            for name in ("body_pos", "geom_size", "geom_pos", "geom_rbound", "geom_aabb"):
                getattr(m, name)[...] = fields[name]
        u = rng.uniform(size=N_SLOTS * MAX_DEPTH)
        u = np.where(u < 0.15, 0.0, np.where(u > 0.85, 1.0, (u - 0.15) / 0.7))
        d.qpos[:] = m.qpos0
        d.qpos[idx.block_qpos[:, 0]] = lo_p + (hi_p - lo_p) * u[:N_SLOTS]
        d.qpos[idx.block_qpos[:, 1:].ravel()] = lo_b + (hi_b - lo_b) * u[N_SLOTS:]
        mujoco.mj_kinematics(m, d)
        mujoco.mj_collision(m, d)
        for g1, g2 in d.contact.geom[:d.ncon]:
            i = which.get((min(g1, g2), max(g1, g2)))
            if i is not None:
                met[i] = True
    met_kind = {kind(c) for c, ok in zip(cands, met, strict=True) if ok}
    return tuple(c for c in cands if kind(c) in met_kind)


def kind(pair) -> tuple:
    """A pair up to the palm's 5-fold rotation: every rotation of a pair met if one did."""
    a, b = pair
    return min(tuple(sorted([((a[0] - r) % N_SLOTS, a[1]),
                             (-1, -1) if b is sc.PALM else ((b[0] - r) % N_SLOTS, b[1])]))
               for r in range(N_SLOTS))


NOTCH = "notch"  # a depth-0 block in its own slot's notch of the palm (not a contact pair)
KINDS = ("palm", "finger", "own", NOTCH)


def pair_class(a, b) -> str:
    """How a candidate pair (or a depth-0 block with the palm) is reported: 'palm' (a deeper
    block in the palm), 'finger' (blocks of two fingers), 'own' (blocks of one finger), NOTCH."""
    if b is sc.PALM:
        return NOTCH if a[1] == 0 else "palm"
    return "own" if a[0] == b[0] else "finger"


def penetration(cfg: Config, worlds, states: np.ndarray) -> dict[str, np.ndarray]:
    """How deep the hand's parts went into each other: per world, the largest depth (m, 0 if
    none) of each pair class (`pair_class`) over recorded states.

    Args:
      worlds: the worlds (worlds.Worlds) whose episodes were recorded;
      states: float [T, W, nstate], MuJoCo C's full physics state of each world at the start of
        each control period (`MujocoC.simulate_models(record=...)`).
    """
    world_cfg = cfg.world
    sub = Config(world=world_cfg)
    spec = scene.build_spec(sub.replace(physics=dataclasses.replace(sub.physics,
                                                                    self_contacts=False)))
    pairs = list(sc.candidate_pairs()) + [((s, 0), sc.PALM) for s in range(N_SLOTS)]
    for a, b in pairs:
        g1, g2 = sc.geom_names(a, b)
        spec.add_pair(name=f"probe_{sc.pair_name(a, b)}", geomname1=g1, geomname2=g2)
    m = spec.compile()
    idx = scene.index(m, sub, sub.object.size)
    d = mujoco.MjData(m)
    base = {f: np.array(getattr(m, f)) for f in mdl.GENOME_FIELDS}
    geom = lambda name: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, name)  # noqa: E731
    which = {}
    for a, b in pairs:
        g1, g2 = (geom(n) for n in sc.geom_names(a, b))
        which[min(g1, g2), max(g1, g2)] = (a, b)
    nq = m.nq
    out = {k: np.zeros(worlds.num_worlds) for k in KINDS}
    for w in range(worlds.num_worlds):
        active = np.asarray(worlds.active[w], bool)
        fields = mdl.hand_fields(np, base, active, np.asarray(worlds.length[w], np.float64),
                                 np.asarray(worlds.height[w], np.float64), sub, idx)
        for name in ("body_pos", "geom_size", "geom_pos", "geom_rbound", "geom_aabb"):
            getattr(m, name)[...] = fields[name]
        for t in range(states.shape[0]):
            d.qpos[:] = states[t, w, 1:1 + nq]
            mujoco.mj_kinematics(m, d)
            mujoco.mj_collision(m, d)
            for (g1, g2), dist in zip(d.contact.geom[:d.ncon], d.contact.dist[:d.ncon],
                                      strict=True):
                pair = which.get((min(g1, g2), max(g1, g2)))
                if pair is None or dist >= 0:
                    continue
                a, b = pair
                if not active[a] or (b is not sc.PALM and not active[b]):
                    continue
                k = pair_class(a, b)
                out[k][w] = max(out[k][w], -float(dist))
    return out
