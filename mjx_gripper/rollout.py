"""The MJX rollout: one jit/vmap call simulates every (hand, sample) world (SPEC 'time').

A *world* is one hand in one sample. `make_rollout` returns a pure function of flat world arrays
([W, ...]); `evaluation.py` lays P hands x S samples (x seeds) out as W = P x S worlds. Each world
gets its own model (the superset with its genome and object scale applied, `model.py`) through
vmap over batched model fields, so the whole population compiles once per W.

Inside a world: an outer `lax.scan` over control periods takes the script's decision
(`controller.py`), then an inner `lax.scan` runs `control_substeps` physics steps and accumulates
the thesis fitness every step (`fitness.py`); under Warp with `run.warp_fused` that inner loop is
one custom call and the fitness a Warp kernel (`warp_period.py`). No Python control flow
depends on traced values. A world whose state goes non-finite or runs away is flagged
`unstable`, reset to its start so the solver stays cheap, and scored `fitness.unstable_fitness`.

Two MJX implementations run the same rollout (`impl`): MJX's JAX backend (default; every contact
slot of the explicit pairs is computed every step) and MuJoCo Warp (`impl="warp"`, needs the
`warp-lang` package and a CUDA GPU or Warp's CPU device; contacts are made dynamically into one
buffer shared by all worlds). The genome and derived fields are computed the same way (in JAX,
on the JAX-backend model) and written into the Warp model's batched fields. Block-object touch
comes from the JAX backend's contact array, or from per-block contact sensors under Warp (the
MuJoCo C backend's sensors, `mujoco_c.build_model_c`). For the JAX backend, `make_rollout` first
installs `mjx_fixes`: MJX 3.17's `implicitfast` damps a servo saturated at its force cap, which
MuJoCo C and Warp do not, and its capsule-box routine misplaces contacts at tilted poses
(benchmarks/NOTES.md sections 20, 21).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from mujoco import mjx

from . import controller as ctl
from . import mjx_fixes
from .config import Config
from .fitness import Outcome, lowest_point, step_fitness
from .model import DERIVED_FIELDS, GENOME_FIELDS, apply_genome, batch_in_axes
from .scene import SceneIndex
from .types import MAX_DEPTH, N_SLOTS

MAX_SPEED = 1e3  # rad/s or m/s: a state moving faster than this has blown up


class Carry(NamedTuple):
    data: mjx.Data
    script: ctl.ScriptState
    fitness: jax.Array  # float32, thesis eq. 3 so far
    init_h: jax.Array  # float32, m, object height when it appeared
    prev_h: jax.Array  # float32, m
    max_h: jax.Array  # float32, m
    max_speed: jax.Array  # float32, m/s, object speed, sampled each control period
    unstable: jax.Array  # bool


def initial_qpos(m, cfg: Config, idx: SceneIndex) -> np.ndarray:
    """Start configuration: palm hinges at their open limit, deeper hinges straight, the slide
    at 0, the object parked (its compiled position)."""
    q = np.array(m.qpos0, copy=True)
    q[idx.block_qpos[:, 0]] = np.deg2rad(cfg.world.palm_joint_range[0])
    return q


@dataclass(frozen=True)
class WarpModel:
    """What the MuJoCo Warp rollout needs beside the JAX-backend model: the superset with one
    contact sensor per block (as `mujoco_c.build_model_c`) and the inert scratch actuators of
    `warp_period` appended, as an MjModel and as an MJX Warp model; the contact and constraint
    capacity per world; the scratch activations' address.

    The scratch actuators are there with and without `run.warp_fused`, so that the two paths
    simulate the same model: they exert nothing, but in float32 Warp a model with them rounds
    differently from one without (final heights ~2e-7 m apart on the reference hands), which a
    chaotic grasp and the thesis fitness then amplify."""

    mj_model: object  # mujoco.MjModel
    model: mjx.Model  # mjx.put_model(mj_model, impl="warp")
    contacts_per_world: int
    constraints_per_world: int
    scratch: int  # warp_period.scratch_adr(mj_model)


def _refcount_external_streams(warp) -> None:
    """Work around a Warp 1.18 race seen on an H100: every FFI call wraps XLA's CUDA stream in a
    new `warp.Stream`, which registers the raw stream natively, and each wrapper unregisters it
    when collected, with no count. An old wrapper collected by the cyclic GC between a new
    wrapper's registration and its graph capture leaves the stream unknown ("Warp error: unknown
    stream", `evolve.run` after `run_many`). Here a stream stays registered while any wrapper of
    it is alive."""
    stream_cls = warp._src.context.Stream
    if getattr(stream_cls, "_mjx_gripper_refcount", False):
        return
    live: dict[int, int] = {}
    init, delete = stream_cls.__init__, stream_cls.__del__

    def __init__(self, *args, **kwargs):  # noqa: N807 - replaces Stream.__init__
        init(self, *args, **kwargs)
        if kwargs.get("cuda_stream"):  # an external stream: registered, not owned
            self._mjx_gripper_key = int(self.cuda_stream)
            live[self._mjx_gripper_key] = live.get(self._mjx_gripper_key, 0) + 1

    def __del__(self):  # noqa: N807 - replaces Stream.__del__
        key = getattr(self, "_mjx_gripper_key", None)
        if key is not None:
            live[key] -= 1
            if live[key] > 0:
                return  # another wrapper of this stream is alive: keep it registered
            del live[key]
        delete(self)

    stream_cls.__init__, stream_cls.__del__ = __init__, __del__
    stream_cls._mjx_gripper_refcount = True


def contact_slots(mx: mjx.Model) -> int:
    """Contact slots per world that MJX's JAX backend allocates for `mx` (its explicit pairs);
    the Warp data gets as many contacts per world."""
    return int(mjx.make_data(mx)._impl.contact.dist.shape[0])


def constraint_rows(njnt: int, contacts_per_world: int) -> int:
    """Constraint rows per world the Warp data is given (njmax): condim-4 elliptic contacts take
    4 rows each; joint limits and the slide add a few."""
    return 4 * contacts_per_world + 2 * njnt + 8


def warp_model(cfg: Config, contacts_per_world: int) -> WarpModel:
    """The Warp-side model for `cfg` (imports warp; raises ImportError without it)."""
    import warp  # a clear ImportError here rather than deep inside MJX

    warp.config.quiet = True  # no per-kernel load messages
    _refcount_external_streams(warp)

    from .mujoco_c import build_spec_c
    from .warp_period import add_scratch_actuators, scratch_adr

    spec = build_spec_c(cfg)
    add_scratch_actuators(spec, "slide")
    mc = spec.compile()
    return WarpModel(mc, mjx.put_model(mc, impl="warp"), contacts_per_world,
                     constraint_rows(mc.njnt, contacts_per_world), scratch_adr(mc))


def warp_data(warp: WarpModel, num_worlds: int) -> mjx.Data:
    """The Warp data template for `num_worlds` worlds (one world's state; contact and
    constraint buffers sized for all of them). Made on the host, outside jit."""
    return mjx.make_data(warp.mj_model, impl="warp",
                         naconmax=num_worlds * warp.contacts_per_world,
                         njmax=warp.constraints_per_world)


def _fit_rows(a, n: int, like):
    """Batched JAX-model field a [n, rows, ...] in the shape of the Warp model's field `like`
    ([rows', ...]): the Warp model's extra rows (its scratch actuators' gear) are zero."""
    if a.size // n != like.size:
        extra = like.shape[0] - a.shape[1]
        a = jnp.concatenate([a, jnp.zeros((n, extra) + a.shape[2:], a.dtype)], axis=1)
    return a.reshape((n,) + like.shape)


def make_rollout(cfg: Config, m: mjx.Model, idx: SceneIndex, qpos_init: np.ndarray,
                 warp: WarpModel | None = None, unroll: int = 1):
    """Returns rollout(active, length, height, angle, offset, scale, gap[, d_init]) -> Outcome
    on W worlds (with `warp`, d_init = `warp_data(warp, W)` is required).

    Args of the returned function (W worlds): active bool[W, 5, 3]; length, height
    float32[W, 5, 3] m; angle float32[W] rad; offset float32[W, 2] m; scale float32[W] (object
    size relative to the compiled one); gap float32[W] m (palm underside above the object's top
    at the start: scene.palm_gap of the config a world belongs to).

    `unroll`: physics steps per iteration of the inner loop over a control period's steps
    (`lax.scan`'s unroll; benchmarks/NOTES.md section 14).
    """
    c, w, f = cfg.controller, cfg.world, cfg.fitness
    n_sub = c.control_substeps
    n_ctrl = w.num_steps // n_sub
    dt_ctrl = n_sub * w.timestep
    oq, od = idx.object_qpos, idx.object_dof
    half0 = jnp.asarray(idx.half_sizes, jnp.float32)
    geom_block = np.full(m.ngeom, -1, np.int32)
    geom_block[idx.block_geom.reshape(-1)] = np.arange(N_SLOTS * MAX_DEPTH)
    geom_block = jnp.asarray(geom_block)
    block_act = np.asarray(idx.block_actuator.reshape(-1))
    palm_qpos = np.asarray(idx.block_qpos[:, 0])
    fused = warp is not None and cfg.run.warp_fused
    if warp is None:  # the JAX backend: saturated servos and capsule-box contacts as in C
        mjx_fixes.install()
    if warp is not None:
        from .mujoco_c import touch_sensors
        from .warp_period import SCRATCH, period_step

        sensor_adr, sensor_block = touch_sensors(warp.mj_model)
    if fused:
        sa = warp.scratch
        step_period = period_step(n_sub, object_qpos=oq, scratch=sa, shape=idx.shape,
                                  palm_radius=w.palm_radius, bonus=f.ground_free_bonus,
                                  ground_tolerance=f.ground_tolerance)

    def reset_where(unstable, d0, d):
        if warp is None:
            return jax.tree_util.tree_map(lambda a, b: jnp.where(unstable, a, b), d0, d)
        # Warp's contact and constraint buffers are shared by all worlds: reset the state only
        return d.replace(**{k: jnp.where(unstable, getattr(d0, k), getattr(d, k))
                            for k in ("qpos", "qvel", "act", "ctrl", "qacc_warmstart")})

    def one_world(model, d_init, active, angle, offset, scale, gap):
        half = half0 * scale
        pose = ctl.object_pose(jnp, idx.shape, angle, offset, half)
        slide0 = ctl.slide_start(jnp, idx.shape, angle, half, idx.palm_height, gap)
        q0 = jnp.asarray(qpos_init, jnp.float32).at[idx.slide_qpos].set(slide0)
        d0 = (mjx.make_data(model) if d_init is None else d_init).replace(qpos=q0)
        d0 = mjx.forward(model, d0)
        flat_active = active.reshape(-1)

        def touching(d):
            if warp is not None:
                return jnp.any((d.sensordata[sensor_adr] > 0) & flat_active[sensor_block])
            con = d._impl.contact
            g1, g2 = con.geom[:, 0], con.geom[:, 1]
            blk = jnp.where(g1 == idx.object_geom, geom_block[g2],
                            jnp.where(g2 == idx.object_geom, geom_block[g1], -1))
            hit = (blk >= 0) & (con.dist < 0) & flat_active[jnp.maximum(blk, 0)]
            return jnp.any(hit)

        def measure(d):
            q = d.qpos
            z = q[oq + 2]
            low = lowest_point(jnp, idx.shape, z, ctl.quat_zrow(jnp, q[oq + 3:oq + 7]), half)
            return z, jnp.linalg.norm(q[oq:oq + 2]), low <= f.ground_tolerance

        def substep(carry: Carry, _):
            d = mjx.step(model, carry.data)
            z, dist, on_ground = measure(d)
            live = carry.script.phase == ctl.CLOSE
            term = step_fitness(jnp, z, carry.prev_h, carry.init_h, dist, on_ground,
                                w.palm_radius, f.ground_free_bonus)
            carry = carry._replace(
                data=d,
                fitness=carry.fitness + jnp.where(live, term, 0.0),
                prev_h=jnp.where(live, z, carry.prev_h),
                max_h=jnp.where(live, jnp.maximum(carry.max_h, z), carry.max_h),
            )
            return carry, None

        def period(carry: Carry, k):
            d = carry.data
            t = k * dt_ctrl
            bad = ~(jnp.all(jnp.isfinite(d.qpos)) & jnp.all(jnp.isfinite(d.qvel))
                    & (jnp.max(jnp.abs(d.qvel)) < MAX_SPEED))
            unstable = carry.unstable | bad
            speed = jnp.where(carry.script.phase == ctl.CLOSE,
                              jnp.linalg.norm(d.qvel[od:od + 3]), 0.0)
            d = reset_where(unstable, d0, d)
            script, joint_target, slide_target, appear = ctl.script_step(
                jnp, carry.script, t, d.qpos[palm_qpos], active[:, 0], touching(d), slide0, cfg)
            qpos = jnp.where(appear, d.qpos.at[oq:oq + 7].set(pose), d.qpos)
            qvel = jnp.where(appear, d.qvel.at[od:od + 6].set(0.0), d.qvel)
            ctrl = d.ctrl.at[block_act].set(joint_target).at[idx.slide_actuator].set(
                slide_target)
            d = d.replace(qpos=qpos, qvel=qvel, ctrl=ctrl)
            carry = carry._replace(
                data=d, script=script, unstable=unstable,
                max_speed=jnp.maximum(carry.max_speed, jnp.where(unstable, 0.0, speed)),
                init_h=jnp.where(appear, pose[2], carry.init_h),
                prev_h=jnp.where(appear, pose[2], carry.prev_h),
                max_h=jnp.where(appear, pose[2], carry.max_h),
            )
            if not fused:
                carry, _ = jax.lax.scan(substep, carry, None, length=n_sub, unroll=unroll)
                return carry, None
            # MuJoCo Warp, the period's n_sub steps in one call (warp_period.py): the fitness
            # state goes in and out through the scratch activations
            live = (carry.script.phase == ctl.CLOSE).astype(jnp.float32)
            state = jnp.stack([carry.fitness, carry.prev_h, carry.max_h, carry.init_h, live,
                               *half])
            d = step_period(model, d.replace(act=d.act.at[sa:sa + len(SCRATCH)].set(state)))
            carry = carry._replace(data=d, fitness=d.act[sa], prev_h=d.act[sa + 1],
                                   max_h=d.act[sa + 2])
            return carry, None

        zero = jnp.zeros((), jnp.float32)
        carry = Carry(d0, ctl.initial_state(jnp), zero, zero, zero, zero, zero,
                      jnp.zeros((), bool))
        carry, _ = jax.lax.scan(period, carry, jnp.arange(n_ctrl))
        d = carry.data
        z, dist, on_ground = measure(d)
        unstable = carry.unstable | ~(jnp.all(jnp.isfinite(d.qpos))
                                      & jnp.all(jnp.isfinite(d.qvel)))
        s = carry.script
        appeared = s.phase == ctl.CLOSE
        return Outcome(
            fitness=jnp.where(unstable, f.unstable_fitness, carry.fitness),
            max_height=jnp.where(appeared, carry.max_h - carry.init_h, 0.0),
            final_height=jnp.where(appeared, z - carry.init_h, 0.0),
            touched=s.t_touch >= 0,
            touch_time=s.t_touch,
            lift_time=s.t_lift,
            ground_contact_end=on_ground,
            final_distance=dist,
            unstable=unstable,
            max_speed=carry.max_speed,
        )

    def rollout(active, length, height, angle, offset, scale, gap, d_init=None):
        axes = batch_in_axes(m)
        models = jax.vmap(lambda a, ln, h, s: apply_genome(m, a, ln, h, s, cfg, idx),
                          out_axes=axes)(active, length, height, scale)
        if warp is not None:
            n = active.shape[0]
            mw = warp.model
            models = mw.replace(**{f: _fit_rows(getattr(models, f), n, getattr(mw, f))
                                   for f in GENOME_FIELDS + DERIVED_FIELDS})
            axes = batch_in_axes(mw)
        return jax.vmap(one_world, in_axes=(axes, None, 0, 0, 0, 0, 0))(
            models, d_init, active, angle, offset, scale, gap)

    return rollout
