"""The JAX rollout shared by the `mjx` and `warp` backends: one jit/vmap call simulates every
world (docs/design.md, 'Time and steps').

`make_rollout` returns a pure function of a `Worlds` batch. Each world gets its own model (the
superset with its genome and object scale applied, `model.py`) through vmap over batched model
fields, so the whole population compiles once per world count W, never per genome.

Inside a world: an outer `lax.scan` over control periods takes the script's decision, an inner
`lax.scan` runs `control_substeps` physics steps and scores the thesis fitness after each
(`episode.py`, the same code the MuJoCo C backend runs on numpy). No Python control flow depends
on traced values. A world whose state goes non-finite or runs away is flagged `unstable`, reset
to its start so the solver stays cheap, and scored `fitness.unstable_fitness`. So is a world that
overflowed (`episode.py`, 'Overflow'): where the backend reports it (`EngineFlagsFn`: Warp's
overflow bitmask; MJX's cap on kept contacts, backends/mjx.py), after every physics step.

An evolved controller (`controller.kind = "evolved"`) comes with each world's genes
(`Worlds.controller`) and sets, each control period, every hinge servo's velocity target and its
force range (`Action.force_cap`) in that world's model; under the script the compiled ranges stay.

Worlds with a grasp test (`Worlds.pull`, `Worlds.shake`; grasp_tests.py) run a second scan of
`grasp_tests.num_periods` control periods after the episode: the pull's force is written into
the object's `xfrc_applied` before every physics step, the shake's offset onto the slide target
every period, and the object's slip in the hand is measured instead of the fitness.

Block-object touch comes from the JAX backend's contact array, or from per-block contact sensors
under Warp (`scene.add_touch_sensors`, as MuJoCo C).
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np
from mujoco import mjx

from .. import controller_genes as cg
from .. import episode
from .. import grasp_tests as gt
from ..config import Config
from ..fitness import Outcome
from ..model import apply_genome, batch_in_axes
from ..scene import SceneIndex
from ..types import MAX_DEPTH, N_SLOTS
from ..worlds import Worlds
from .base import Backend

# touching(data, flat_active) -> bool[15]: which active blocks touch the object (flat_active:
# bool[15], the hand's blocks, slot-major)
TouchFn = Callable[[mjx.Data, jax.Array], jax.Array]
# engine_flags(data after a step) -> (data, overflow, capped): whether a contact or constraint
# buffer has overflowed, whether this step's solver stopped at its iteration cap unconverged,
# and the data with any per-step flag cleared (bool scalars per world, traced)
EngineFlagsFn = Callable[[mjx.Data], tuple[mjx.Data, jax.Array, jax.Array]]


def contact_touch(m: mjx.Model, idx: SceneIndex) -> TouchFn:
    """Block-object touch from MJX's JAX-backend contact array (one slot per pair)."""
    geom_block = np.full(m.ngeom, -1, np.int32)
    geom_block[idx.block_geom.reshape(-1)] = np.arange(N_SLOTS * MAX_DEPTH)
    geom_block = jnp.asarray(geom_block)

    def touching(d, flat_active):
        con = d._impl.contact
        g1, g2 = con.geom[:, 0], con.geom[:, 1]
        blk = jnp.where(g1 == idx.object_geom, geom_block[g2],
                        jnp.where(g2 == idx.object_geom, geom_block[g1], -1))
        hit = (blk >= 0) & (con.dist < 0)
        hits = jnp.zeros(N_SLOTS * MAX_DEPTH, jnp.int32).at[jnp.maximum(blk, 0)].add(
            hit.astype(jnp.int32))
        return (hits > 0) & flat_active

    return touching


def sensor_touch(sensor_adr: np.ndarray, sensor_block: np.ndarray) -> TouchFn:
    """Block-object touch from per-block contact sensors (`scene.touch_sensors`)."""
    def touching(d, flat_active):
        hit = d.sensordata[sensor_adr] > 0
        per_block = jnp.zeros(N_SLOTS * MAX_DEPTH, bool).at[sensor_block].set(hit)
        return per_block & flat_active

    return touching


def make_rollout(cfg: Config, m: mjx.Model, idx: SceneIndex, qpos_init: np.ndarray,
                 touching: TouchFn, models_of: Callable | None = None,
                 reset_fields: tuple[str, ...] | None = None, unroll: int = 1,
                 engine_flags: EngineFlagsFn | None = None):
    """Returns rollout(worlds, d_init=None) -> Outcome (jax arrays [W]).

    Args:
      m: the JAX-backend superset; genomes are applied to it (`model.apply_genome`).
      touching: how a world sees block-object touch.
      models_of: turns the vmapped JAX-backend models ([W] batched fields) into the models the
        physics steps on, with their vmap axes (the Warp backend copies the fields into its
        model); None: step the JAX-backend models.
      reset_fields: the Data fields an unstable world's reset restores (None: all of them;
        Warp's contact and constraint buffers are shared by all worlds, so only the state).
      unroll: physics steps per iteration of the inner loop over a control period's steps
        (`lax.scan`'s unroll; benchmarks/NOTES.md section 14).
      engine_flags: what the engine reports after each physics step (overflow, iteration cap;
        `episode.engine_flags`); None where it reports nothing (MJX's JAX backend without a cap
        on kept contacts: fixed contact slots, nothing to overflow; its solver keeps no
        iteration count).
    The returned function's `d_init` is the Data template each world starts from (None:
    `mjx.make_data` of its model).
    """
    c, w = cfg.controller, cfg.world
    n_sub = c.control_substeps
    n_ctrl = w.num_steps // n_sub
    dt_ctrl = n_sub * w.timestep
    block_act = np.asarray(idx.block_actuator.reshape(-1))

    def reset_where(unstable, d0, d):
        if reset_fields is None:
            return jax.tree_util.tree_map(lambda a, b: jnp.where(unstable, a, b), d0, d)
        return d.replace(**{k: jnp.where(unstable, getattr(d0, k), getattr(d, k))
                            for k in reset_fields})

    def one_world(model, d_init, world: Worlds) -> Outcome:
        sv = episode.start_values(jnp, world.angle, world.offset, world.scale, world.gap, idx)
        q0 = jnp.asarray(qpos_init, jnp.float32).at[idx.slide_qpos].set(sv.slide0)
        d0 = (mjx.make_data(model) if d_init is None else d_init).replace(qpos=q0)
        d0 = mjx.forward(model, d0)
        flat_active = world.active.reshape(-1)
        genes = None if world.controller is None else cg.flat_blocks(world.controller)
        # the grasp test after the episode (grasp_tests.py): static choices of the batch
        has_pull, has_shake = world.pull is not None, world.shake is not None
        n_test = gt.num_periods(cfg, has_pull, has_shake)
        t_test = n_ctrl * dt_ctrl

        def substep(model, testing, slip0, carry, j):
            d, ep = carry
            if testing and has_pull:  # the pull's force at the start of this step
                tau = (j - n_ctrl * n_sub) * w.timestep
                f = gt.pull_force(jnp, tau, world.pull, slip0, cfg).astype(
                    d.xfrc_applied.dtype)
                d = d.replace(xfrc_applied=d.xfrc_applied.at[idx.object_body, :3].set(f))
            d = mjx.step(model, d)
            if testing:
                ep = episode.test_step(jnp, ep, d.qpos, idx)
            else:
                ep = episode.score_step(jnp, ep, *episode.measure(jnp, d.qpos, sv.half, cfg,
                                                                  idx), cfg)
            if engine_flags is not None:  # a static choice of the backend, not a traced value
                d, overflow, capped = engine_flags(d)
                ep = episode.engine_flags(jnp, ep, overflow, capped)
            return (d, ep), None

        def period(testing, carry, k):
            d, ep = carry
            ep = episode.check(jnp, ep, d.qpos, d.qvel)
            d = reset_where(ep.unstable, d0, d)
            ep, act = episode.control(jnp, ep, k * dt_ctrl, d.qpos, d.qvel, flat_active,
                                      touching(d, flat_active), sv, cfg, idx, genes)
            qpos, qvel = episode.place_object(jnp, d.qpos, d.qvel, act.appear, sv.pose, idx)
            slide_target = act.slide_target
            if testing and has_shake:
                slide_target = slide_target + gt.shake_offset(jnp, k * dt_ctrl - t_test,
                                                              world.shake, cfg)
            ctrl = d.ctrl.at[block_act].set(act.joint_target).at[idx.slide_actuator].set(
                slide_target)
            d = d.replace(qpos=qpos, qvel=qvel, ctrl=ctrl)
            m_k = model
            if act.force_cap is not None:  # the evolved controller: this period's caps
                cap = act.force_cap.astype(model.actuator_forcerange.dtype)
                m_k = model.replace(actuator_forcerange=model.actuator_forcerange.at[
                    block_act].set(jnp.stack([-cap, cap], -1)))
            step = functools.partial(substep, m_k, testing, ep.slip)
            return jax.lax.scan(step, (d, ep), k * n_sub + jnp.arange(n_sub),
                                unroll=unroll)[0], None

        carry = (d0, episode.start(jnp))
        carry, _ = jax.lax.scan(functools.partial(period, False), carry, jnp.arange(n_ctrl))
        if n_test:
            d, ep = carry
            carry = (d, episode.begin_test(jnp, ep, d.qpos, idx))
            carry, _ = jax.lax.scan(functools.partial(period, True), carry,
                                    n_ctrl + jnp.arange(n_test))
        d, ep = carry
        return episode.outcome(jnp, ep, d.qpos, d.qvel, sv.half, cfg, idx)

    def rollout(worlds: Worlds, d_init=None) -> Outcome:
        axes = batch_in_axes(m)
        models = jax.vmap(lambda a, ln, h, s: apply_genome(m, a, ln, h, s, cfg, idx),
                          out_axes=axes)(worlds.active, worlds.length, worlds.height,
                                         worlds.scale)
        if models_of is not None:
            models, axes = models_of(models, worlds.num_worlds)
        return jax.vmap(one_world, in_axes=(axes, None, 0))(models, d_init, worlds)

    return rollout


class JaxBackend(Backend):
    """A backend whose worlds run in one jitted JAX rollout (`mjx`, `warp`).

    `rollout` is the jitted function, `device_args(worlds)` its arguments on the device(s);
    `num_traces` counts how often the rollout was traced in this process: once per world count
    (a later call of a size seen before reuses the compiled program)."""

    compiles_per_size = True

    def __init__(self, cfg: Config, rollout):
        super().__init__(cfg)
        from ..jax_setup import enable_compilation_cache

        enable_compilation_cache()
        self.num_traces = 0

        def traced(*args):
            self.num_traces += 1  # runs when jit traces, not when the compiled program runs
            return rollout(*args)

        self.rollout = jax.jit(traced)

    def device_args(self, worlds: Worlds) -> tuple:
        """The rollout's arguments for these worlds, on the device(s)."""
        return (jax.tree_util.tree_map(jnp.asarray, worlds),)

    def _simulate(self, worlds: Worlds) -> Outcome:
        n = worlds.num_worlds
        out = jax.device_get(self.rollout(*self.device_args(worlds)))
        return Outcome(*(np.asarray(x)[:n] for x in out))

    def _jax_device(self):
        return jax.devices()[0]

    @property
    def device(self) -> str:
        d = self._jax_device()
        return f"{d.platform}:{d.id} ({d.device_kind})"
