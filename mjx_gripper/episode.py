"""One world's episode: the script once per control period, the thesis fitness every physics
step, the outcome at the end. Written once against an array module `xp` (numpy or jax.numpy)
and used by every backend (`backends/`): the JAX rollout calls it on one world inside
vmap/scan, MuJoCo C on all W worlds between `mujoco.rollout` calls.

A backend's loop over the `n_ctrl = num_steps // control_substeps` control periods is:

    ep, sv = start(xp, batch), start_values(xp, angle, offset, scale, gap, idx)
    for k in range(n_ctrl):
        ep = check(xp, ep, qpos, qvel)           # flag NaN / runaway worlds
        (reset the unstable worlds to their start state: keeps the solver cheap)
        ep, act = control(xp, ep, k * dt_ctrl, qpos, qvel, active, block_touch, sv,
                          cfg, idx, genes)
        qpos, qvel = place_object(xp, qpos, qvel, act.appear, sv.pose, idx)
        (set the servo targets act.joint_target, where given the servos' force ranges
         +-act.force_cap, and the slide target act.slide_target, then step the physics
         control_substeps times; after each step:)
            ep = score_step(xp, ep, *measure(xp, qpos, sv.half, cfg, idx), cfg)
        (where the backend sees them, per step or per period, the engine's reports:)
            ep = engine_flags(xp, ep, overflow, capped)
        (block_touch = which active blocks touch the object now)
    if the worlds carry a grasp test (grasp_tests.py): ep = begin_test(xp, ep, qpos, idx), then
    grasp_tests.num_periods more control periods as above, with the pull's force on the object
    (`grasp_tests.pull_force`) and the shake's offset on the slide target
    (`grasp_tests.shake_offset`), and after each physics step
            ep = test_step(xp, ep, qpos, idx)      # instead of score_step: fitness frozen
    return outcome(xp, ep, qpos, qvel, sv.half, cfg, idx)

No Python control flow depends on array values, so the JAX rollout traces it as it stands.

Overflow. A world is invalid, not merely unlucky, when the engine ran it on a truncated problem:
a contact or constraint buffer overflowed (contacts or constraint rows dropped: the physics is
silently wrong or NaN), or the solver stopped at its iteration cap, unconverged, on more than
half of the episode's physics steps. Such a world is flagged like a blow-up (`unstable`, scored
`fitness.unstable_fitness`) and also recorded in `Outcome.overflow`, so that it can be counted.
What the engine reports depends on the backend (`engine_flags` is fed where a signal exists;
docs/physics.md, "Overflowed worlds"):

- MJX's JAX backend: one fixed contact slot per pair and collision function, constraint rows
  sized from them: nothing can overflow. Its solver does not write `solver_niter` back, so the
  iteration cap is not observed there.
- MuJoCo Warp: the per-world overflow bitmask (`mujoco_warp` `OverflowType`): any capacity bit
  (contacts, constraint rows, CCD, ...) is an overflow; the ITERATIONS bit, read and cleared
  after every step, counts the steps at the cap.
- MuJoCo C: `mujoco.rollout` stops a world at its first MuJoCo warning, which its `time` shows
  (`backends.mujoco_c.warned_worlds`): a bad-state reset is a blow-up, any other warning (the
  arena full: mjWARN_CONTACTFULL / mjWARN_CNSTRFULL) an overflow. The iteration cap is not
  observed there (the rollout returns states and sensor data only).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from . import controller as ctl
from . import grasp_tests as gt
from . import objects
from .config import Config
from .fitness import Outcome, step_fitness
from .types import MAX_DEPTH

MAX_SPEED = 1e3  # rad/s or m/s: a state moving faster than this has blown up


class Episode(NamedTuple):
    """What a world remembers between steps; every field has the batch shape [...]."""

    script: ctl.ScriptState
    fitness: Any  # thesis eq. 3 so far
    init_h: Any  # m, object height when it appeared
    prev_h: Any  # m, object height at the previous step
    max_h: Any  # m, highest object height since it appeared
    max_speed: Any  # m/s, the object's highest speed at a control step
    unstable: Any  # bool, the state went non-finite or ran away, or the world overflowed
    overflow: Any  # bool, the engine reported a buffer overflow (module doc, 'Overflow')
    capped: Any  # int32, physics steps whose solver stopped at its iteration cap unconverged
    place: Any  # [..., 3], m, the object's place in the hand when a grasp test began
    slip: Any  # m, the object's largest displacement from `place` during the grasp test
    touching: Any  # bool, an active block touched the object at the last control decision


class StartValues(NamedTuple):
    """A world's sample, resolved: the object's half extents, its start pose, the slide's start."""

    half: Any  # [..., 3], m
    pose: Any  # [..., 7], object qpos when it appears
    slide0: Any  # [...], m


class Action(NamedTuple):
    """One control decision."""

    appear: Any  # bool [...], the object appears now
    joint_target: Any  # float [..., 15], rad/s, each hinge servo's velocity target
    slide_target: Any  # float [...], m, the slide's position target
    force_cap: Any  # float [..., 15], N m, each hinge servo's torque cap; None: the compiled
    # caps (the script)


def start(xp, shape=(), dtype=None) -> Episode:
    """A fresh episode of batch shape `shape` (float32 unless `dtype`)."""
    dtype = dtype or xp.float32
    zero = xp.zeros(shape, dtype)
    return Episode(ctl.initial_state(xp, shape), zero, zero, zero, zero, zero,
                   xp.zeros(shape, bool), xp.zeros(shape, bool), xp.zeros(shape, xp.int32),
                   xp.zeros(tuple(shape) + (3,), dtype), zero, xp.zeros(shape, bool))


def start_values(xp, angle, offset, scale, gap, idx) -> StartValues:
    """The start values of worlds with these samples (angle [...], offset [..., 2], scale [...],
    gap [...]) on a model with static indices `idx` (scene.SceneIndex)."""
    half = xp.asarray(idx.half_sizes, dtype=xp.asarray(angle).dtype) * scale[..., None]
    pose = objects.start_pose(xp, idx.shape, angle, offset, half)
    slide0 = objects.slide_start(xp, idx.shape, angle, half, idx.palm_height, gap)
    return StartValues(half, pose, slide0)


def _all_finite(xp, x):
    return xp.all(xp.isfinite(x), axis=-1)


def check(xp, ep: Episode, qpos, qvel) -> Episode:
    """Flags worlds whose state is non-finite or faster than MAX_SPEED (they stay flagged)."""
    if xp is np:  # NaN comparisons are expected here
        with np.errstate(invalid="ignore"):
            fast = np.max(np.abs(qvel), axis=-1) < MAX_SPEED
    else:
        fast = xp.max(xp.abs(qvel), axis=-1) < MAX_SPEED
    bad = ~(_all_finite(xp, qpos) & _all_finite(xp, qvel) & fast)
    return ep._replace(unstable=ep.unstable | bad)


def control(xp, ep: Episode, t, qpos, qvel, active, block_touch, sv: StartValues,
            cfg: Config, idx, genes=None) -> tuple[Episode, Action]:
    """The controller's decision at time t (s) from the state at the start of the period (after
    the unstable worlds were reset): the object's speed is sampled, the object may appear, the
    servo and slide targets are set. active: bool [..., 15], the hand's blocks (slot-major);
    block_touch: bool [..., 15], which of them touch the object now; genes: the worlds'
    `controller_genes.ControllerGenes` with block fields [..., 15] (evolved controller), or None
    (the script)."""
    od = idx.object_dof
    closing = (ep.script.phase == ctl.CLOSE) & ~ep.unstable
    speed = xp.where(closing, xp.linalg.norm(qvel[..., od:od + 3], axis=-1), 0.0)
    palm_qpos = idx.block_qpos[:, 0]
    palm_qpos = palm_qpos * (palm_qpos >= 0)  # absent slots (-1) are masked by palm_active
    palm_active = active[..., ::MAX_DEPTH]
    if genes is None:  # a static choice: the config's controller.kind
        script, joint_target, slide_target, appear = ctl.script_step(
            xp, ep.script, t, qpos[..., palm_qpos], palm_active, block_touch, sv.slide0, cfg)
        joint_target = xp.broadcast_to(joint_target[..., None], block_touch.shape)
        force_cap = None
    else:
        script, joint_target, force_cap, slide_target, appear = ctl.reactive_step(
            xp, ep.script, t, qpos[..., palm_qpos], palm_active, block_touch, active,
            sv.slide0, genes, cfg)
    z0 = sv.pose[..., 2]
    ep = ep._replace(
        script=script,
        max_speed=xp.fmax(ep.max_speed, speed),
        init_h=xp.where(appear, z0, ep.init_h),
        prev_h=xp.where(appear, z0, ep.prev_h),
        max_h=xp.where(appear, z0, ep.max_h),
        touching=xp.any(block_touch & active, axis=-1),
    )
    return ep, Action(appear, joint_target, slide_target, force_cap)


def place_object(xp, qpos, qvel, appear, pose, idx):
    """qpos/qvel with the object put at `pose`, at rest, in the worlds where it appears."""
    oq, od = idx.object_qpos, idx.object_dof
    nq, nv = qpos.shape[-1], qvel.shape[-1]
    batch = qpos.shape[:-1]
    pose_q = xp.concatenate([xp.zeros(batch + (oq,), qpos.dtype), pose.astype(qpos.dtype),
                             xp.zeros(batch + (nq - oq - 7,), qpos.dtype)], -1)
    in_q = (xp.arange(nq) >= oq) & (xp.arange(nq) < oq + 7)
    in_v = (xp.arange(nv) >= od) & (xp.arange(nv) < od + 6)
    here = appear[..., None]
    return (xp.where(here & in_q, pose_q, qpos),
            xp.where(here & in_v, xp.zeros((), qvel.dtype), qvel))


def measure(xp, qpos, half, cfg: Config, idx):
    """(height, horizontal distance from the palm axis, on the ground, palm clearance) of the
    object; qpos [..., nq], half broadcastable to [..., 3]. The palm clearance is the palm's
    underside height less the object centre's (m): > 0 where the object hangs below the palm."""
    oq = idx.object_qpos
    z = qpos[..., oq + 2]
    rot_zz = objects.quat_zrow(xp, qpos[..., oq + 3:oq + 7])
    low = objects.lowest_point(xp, idx.shape, z, rot_zz, half)
    return (z, xp.linalg.norm(qpos[..., oq:oq + 2], axis=-1),
            low <= cfg.fitness.ground_tolerance, palm_underside(qpos, idx) - z)


def palm_underside(qpos, idx):
    """The palm's underside height, m: its start height plus the slide's travel."""
    return idx.palm_height + qpos[..., idx.slide_qpos]


def score_step(xp, ep: Episode, z, distance, on_ground, clearance, cfg: Config) -> Episode:
    """The thesis fitness of one physics step, counted from the object's appearance. Unless
    `fitness.score_above_palm`, a step whose object centre is above the palm's underside
    scores 0, as one outside the palm's radius does (judging.py, 'riding')."""
    live = ep.script.phase == ctl.CLOSE
    if not cfg.fitness.score_above_palm:  # a static choice
        distance = xp.where(clearance > 0, distance, xp.inf)
    term = step_fitness(xp, z, ep.prev_h, ep.init_h, distance, on_ground,
                        cfg.world.palm_radius, cfg.fitness.ground_free_bonus)
    return ep._replace(
        fitness=ep.fitness + xp.where(live, xp.nan_to_num(term), 0.0),
        prev_h=xp.where(live, z, ep.prev_h),
        max_h=xp.where(live, xp.fmax(ep.max_h, z), ep.max_h),
    )


def begin_test(xp, ep: Episode, qpos, idx) -> Episode:
    """A grasp test begins (grasp_tests.py): the object's place in the hand is recorded."""
    return ep._replace(place=gt.hand_place(xp, qpos, idx).astype(ep.place.dtype))


def test_step(xp, ep: Episode, qpos, idx) -> Episode:
    """One physics step of a grasp test: the object's displacement from its place in the hand
    (the thesis fitness is not scored during a test)."""
    moved = xp.linalg.norm(gt.hand_place(xp, qpos, idx) - ep.place, axis=-1)
    return ep._replace(slip=xp.fmax(ep.slip, moved.astype(ep.slip.dtype)))


def engine_flags(xp, ep: Episode, overflow, capped) -> Episode:
    """Records what the physics engine reported for a world's last step(s) (module doc,
    'Overflow'): `overflow` (bool), a contact or constraint buffer overflowed; `capped` (bool or
    int), whether (how many of) the steps' solver stopped at its iteration cap unconverged. An
    overflowed world is unstable from now on, so it is reset like a blow-up; the iteration cap
    is judged at the end (`outcome`)."""
    return ep._replace(overflow=ep.overflow | overflow, unstable=ep.unstable | overflow,
                       capped=ep.capped + xp.asarray(capped, xp.int32))


def num_physics_steps(cfg: Config) -> int:
    """The physics steps of an episode: whole control periods (`world.num_steps` rounded down)."""
    n_sub = cfg.controller.control_substeps
    return cfg.world.num_steps // n_sub * n_sub


def outcome(xp, ep: Episode, qpos, qvel, half, cfg: Config, idx) -> Outcome:
    """The world's Outcome from its final state (float32 / bool fields). A world that overflowed,
    or whose solver stopped at its iteration cap on more than half of the steps, is unstable."""
    z, dist, on_ground, clearance = measure(xp, qpos, half, cfg, idx)
    overflow = ep.overflow | (2 * ep.capped > num_physics_steps(cfg))
    unstable = ep.unstable | overflow | ~(_all_finite(xp, qpos) & _all_finite(xp, qvel))
    s = ep.script
    appeared = s.phase == ctl.CLOSE
    f32 = xp.float32
    max_height = xp.where(appeared, ep.max_h - ep.init_h, 0.0)
    fitness = ep.fitness
    if cfg.fitness.lifted_bonus:  # a static choice (0: the thesis's eq. 3, bit for bit)
        lifted = max_height.astype(f32) >= cfg.fitness.lifted_height
        fitness = xp.where(lifted, fitness + cfg.fitness.lifted_bonus, fitness)
    return Outcome(
        fitness=xp.where(unstable, cfg.fitness.unstable_fitness, fitness).astype(f32),
        max_height=max_height.astype(f32),
        final_height=xp.where(appeared, z - ep.init_h, 0.0).astype(f32),
        touched=s.t_touch >= 0,
        touch_time=s.t_touch.astype(f32),
        lift_time=s.t_lift.astype(f32),
        ground_contact_end=on_ground,
        final_distance=dist.astype(f32),
        unstable=unstable,
        max_speed=ep.max_speed.astype(f32),
        overflow=overflow,
        slip=ep.slip.astype(f32),
        palm_clearance=xp.where(appeared, clearance, 0.0).astype(f32),
        touch_end=ep.touching,
    )
