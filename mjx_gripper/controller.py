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
   as"), or `lift_timeout` after the object appeared without contact, the slide's position
   target rises at `lift_speed` up to `lift_height`. Fingers keep closing while lifting.

All functions take `xp` (numpy or jax.numpy) and work on any leading batch shape.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from .config import Config

OPEN, CLOSE = 0, 1


class ScriptState(NamedTuple):
    """Controller memory; every field has the batch shape [...]."""

    phase: Any  # int32, OPEN or CLOSE
    t_appear: Any  # float32, s, when the object appeared; -1 before
    t_touch: Any  # float32, s, first block-object contact; -1 before
    t_lift: Any  # float32, s, when the lift started; -1 before


def initial_state(xp, shape=()) -> ScriptState:
    neg = xp.full(shape, -1.0, dtype=xp.float32)
    return ScriptState(xp.full(shape, OPEN, dtype=xp.int32), neg, neg, neg)


def script_step(xp, state: ScriptState, t, palm_angle, palm_active, touching, slide0,
                cfg: Config):
    """One control decision.

    Args:
      state: the controller memory.
      t: float [...], s, time at the start of this control period.
      palm_angle: float [..., 5], rad, the palm (depth-0) hinge angles.
      palm_active: bool [..., 5], which slots hold a finger.
      touching: bool [...], an active block touches the object now.
      slide0: float [...], m, the slide's start position (`slide_start`).

    Returns:
      (state, joint_target, slide_target, appear): the new memory; the velocity target of every
      hinge servo, float [...], rad/s (inactive hinges have no gear); the slide's position
      target, float [...], m (slide0 + the lift so far); bool [...], the object appears now.
    """
    c, w = cfg.controller, cfg.world
    lo = np.deg2rad(w.palm_joint_range[0])
    tol = np.deg2rad(c.open_tolerance)
    at_limit = xp.where(palm_active, palm_angle <= lo + tol, True)
    is_open = xp.all(at_limit, axis=-1)
    opening = state.phase == OPEN
    appear = opening & (is_open | (t >= c.open_timeout))
    phase = xp.where(appear, CLOSE, state.phase)
    t_appear = xp.where(appear, t, state.t_appear)
    closing = (phase == CLOSE) & ~appear  # contacts count from the period after appearance
    t_touch = xp.where(closing & touching & (state.t_touch < 0), t, state.t_touch)
    lift_due = ((t_touch >= 0) & (t >= t_touch + c.lift_delay)) | (
        closing & (t >= t_appear + c.lift_timeout))
    t_lift = xp.where(closing & (state.t_lift < 0) & lift_due, t, state.t_lift)
    joint_target = xp.where(phase == CLOSE, c.joint_speed, -c.joint_speed).astype(xp.float32)
    slide_target = xp.where(t_lift >= 0, xp.minimum(c.lift_speed * (t - t_lift), c.lift_height),
                            0.0).astype(xp.float32) + slide0
    new = ScriptState(phase.astype(xp.int32), t_appear.astype(xp.float32),
                      t_touch.astype(xp.float32), t_lift.astype(xp.float32))
    return new, joint_target, slide_target, appear
