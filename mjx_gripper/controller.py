"""The thesis's scripted controller (docs/design.md, 'The script') as an array state machine.

Decisions are taken once per control period (`controller.control_substeps` physics steps) from
the state at its start, so the MJX rollout and the MuJoCo C backend (which applies controls
between `mujoco.rollout` chunks) run the same script:

1. OPEN: every hinge's velocity servo is driven outward (-joint_speed). When every active palm
   joint is within `open_tolerance` of its open limit (or `open_timeout` has passed), the object
   appears at its sample pose and the phase becomes CLOSE. The hand is built open, so for most
   hands Open ends after one period; the rule still stands for any start pose.
2. CLOSE: every hinge is driven inward (+joint_speed) with its capped torque (0.156 / depth).
3. LIFT: `lift_delay` after the first block-object contact (ours; 0 = the thesis's "as soon
   as"), or `lift_timeout` after the object appeared without contact (ours; 0 = never, the
   thesis's script), the slide's position
   target rises at `lift_speed` up to `lift_height`. Fingers keep closing while lifting.

With `controller.kind = "evolved"` (`reactive_step`) each block follows its own genes
(`controller_genes.py`): it closes at its own speed with its own torque cap per phase (close,
then hold once it has touched the object, then lift), and once it has touched it either keeps
pushing or stops (its servo holds the angle). The hand lifts its `lift_delay` after `lift_blocks`
of its active blocks have touched (or at `lift_timeout`, as the script). Opening is the script's.
The caps reach the physics as each hinge servo's force range for the control period
(`Action.force_cap`); the script leaves the compiled ones (the full stall cap) in place.

All functions take `xp` (numpy or jax.numpy) and work on any leading batch shape.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from .config import Config
from .types import MAX_DEPTH, N_BLOCKS, N_SLOTS

OPEN, CLOSE = 0, 1


class ScriptState(NamedTuple):
    """Controller memory; every field has the batch shape [...]."""

    phase: Any  # int32, OPEN or CLOSE
    t_appear: Any  # float32, s, when the object appeared; -1 before
    t_touch: Any  # float32, s, first block-object contact; -1 before
    t_lift: Any  # float32, s, when the lift started; -1 before
    touched: Any  # bool [..., 15], which blocks have touched the object since it appeared
    t_ready: Any  # float32, s, when the lift condition was met (evolved controller); -1 before


def initial_state(xp, shape=()) -> ScriptState:
    neg = xp.full(shape, -1.0, dtype=xp.float32)
    return ScriptState(xp.full(shape, OPEN, dtype=xp.int32), neg, neg, neg,
                       xp.zeros(tuple(shape) + (N_BLOCKS,), bool), neg)


def _appearance(xp, state: ScriptState, t, palm_angle, palm_active, cfg: Config):
    """The opening phase's end: (appear, phase, t_appear, closing). The object appears once
    every active palm hinge is within `open_tolerance` of its open limit (or at
    `open_timeout`); contacts count from the period after it appeared (`closing`)."""
    c, w = cfg.controller, cfg.world
    lo = np.deg2rad(w.palm_joint_range[0])
    tol = np.deg2rad(c.open_tolerance)
    at_limit = xp.where(palm_active, palm_angle <= lo + tol, True)
    is_open = xp.all(at_limit, axis=-1)
    appear = (state.phase == OPEN) & (is_open | (t >= c.open_timeout))
    phase = xp.where(appear, CLOSE, state.phase)
    t_appear = xp.where(appear, t, state.t_appear)
    return appear, phase, t_appear, (phase == CLOSE) & ~appear


def _timed_out(closing, t, t_appear, cfg: Config):
    """Whether the lift is due without a touch: `lift_timeout` after the object appeared
    (0 = never, the thesis's script)."""
    timeout = cfg.controller.lift_timeout
    if timeout == 0:  # a static choice
        return closing & False
    return closing & (t >= t_appear + timeout)


def _slide_target(xp, t, t_lift, slide0, cfg: Config):
    """The slide's position target: slide0 plus the lift so far (lift_speed, up to
    lift_height) once the lift started."""
    c = cfg.controller
    return xp.where(t_lift >= 0, xp.minimum(c.lift_speed * (t - t_lift), c.lift_height),
                    0.0).astype(xp.float32) + slide0


def script_step(xp, state: ScriptState, t, palm_angle, palm_active, block_touch, slide0,
                cfg: Config):
    """One control decision.

    Args:
      state: the controller memory.
      t: float [...], s, time at the start of this control period.
      palm_angle: float [..., 5], rad, the palm (depth-0) hinge angles.
      palm_active: bool [..., 5], which slots hold a finger.
      block_touch: bool [..., 15], which active blocks touch the object now.
      slide0: float [...], m, the slide's start position (`slide_start`).

    Returns:
      (state, joint_target, slide_target, appear): the new memory; the velocity target of every
      hinge servo, float [...], rad/s (inactive hinges have no gear); the slide's position
      target, float [...], m (slide0 + the lift so far); bool [...], the object appears now.
    """
    c = cfg.controller
    appear, phase, t_appear, closing = _appearance(xp, state, t, palm_angle, palm_active, cfg)
    touching = xp.any(block_touch, axis=-1)
    t_touch = xp.where(closing & touching & (state.t_touch < 0), t, state.t_touch)
    lift_due = ((t_touch >= 0) & (t >= t_touch + c.lift_delay)) | _timed_out(
        closing, t, t_appear, cfg)
    t_lift = xp.where(closing & (state.t_lift < 0) & lift_due, t, state.t_lift)
    joint_target = xp.where(phase == CLOSE, c.joint_speed, -c.joint_speed).astype(xp.float32)
    slide_target = _slide_target(xp, t, t_lift, slide0, cfg)
    new = ScriptState(phase.astype(xp.int32), t_appear.astype(xp.float32),
                      t_touch.astype(xp.float32), t_lift.astype(xp.float32),
                      state.touched | (closing[..., None] & block_touch), state.t_ready)
    return new, joint_target, slide_target, appear


def stall_caps(cfg: Config) -> np.ndarray:
    """float64[15]: each block's stall torque cap, N m, slot-major: world.torque / depth (the
    hinge servos' compiled force range)."""
    depth = np.tile(np.arange(1, MAX_DEPTH + 1, dtype=np.float64), N_SLOTS)
    return cfg.world.torque / depth


def reactive_step(xp, state: ScriptState, t, palm_angle, palm_active, block_touch, active,
                  slide0, genes, cfg: Config):
    """One control decision of the evolved controller (module doc).

    Args: as `script_step`, and
      block_touch: bool [..., 15], which active blocks touch the object now;
      active: bool [..., 15], the hand's blocks (slot-major);
      genes: `controller_genes.ControllerGenes` of the worlds, block fields [..., 15].

    Returns:
      (state, joint_target [..., 15] rad/s, force_cap [..., 15] N m, slide_target, appear).
    """
    c = cfg.controller
    appear, phase, t_appear, closing = _appearance(xp, state, t, palm_angle, palm_active, cfg)
    touching = xp.any(block_touch, axis=-1)
    t_touch = xp.where(closing & touching & (state.t_touch < 0), t, state.t_touch)
    touched = state.touched | (closing[..., None] & block_touch)
    n_active = xp.sum(active, axis=-1)
    need = xp.clip(genes.lift_blocks, 1, xp.maximum(n_active, 1))
    ready = closing & (xp.sum(touched & active, axis=-1) >= need)
    t_ready = xp.where(ready & (state.t_ready < 0), t, state.t_ready)
    lift_due = ((t_ready >= 0) & (t >= t_ready + genes.lift_delay)) | _timed_out(
        closing, t, t_appear, cfg)
    t_lift = xp.where(closing & (state.t_lift < 0) & lift_due, t, state.t_lift)
    lifting = (t_lift >= 0)[..., None]
    shut = (phase == CLOSE)[..., None]
    stopped = touched & ~genes.press
    speed = xp.where(active, xp.where(stopped, 0.0, genes.speed), c.joint_speed)
    joint_target = xp.where(shut, speed, -c.joint_speed).astype(xp.float32)
    frac = xp.where(shut & active, xp.where(lifting, genes.lift,
                                            xp.where(touched, genes.hold, genes.close)), 1.0)
    force_cap = frac * stall_caps(cfg)  # float64 under numpy (MuJoCo C), float32 in JAX
    slide_target = _slide_target(xp, t, t_lift, slide0, cfg)
    new = ScriptState(phase.astype(xp.int32), t_appear.astype(xp.float32),
                      t_touch.astype(xp.float32), t_lift.astype(xp.float32), touched,
                      t_ready.astype(xp.float32))
    return new, joint_target, force_cap, slide_target, appear
