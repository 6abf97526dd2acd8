"""The `mujoco` backend: classic MuJoCo C through `mujoco.rollout` on all CPU cores.

Same scene (`scene.py`), genome fields (`model.hand_fields`, then `mj_setConst`) and episode
(`episode.py`: script, fitness, outcome) as the JAX rollout. The script decides once per control
period, so the closed loop is exact here: each `mujoco.rollout` call advances every world by one
control period with constant controls; between calls numpy runs the episode's decision on the
returned states. Block-object contact is read from per-block `contact` sensors
(`scene.add_touch_sensors`), which `mujoco.rollout` records per step.

An evolved controller (`controller.kind = "evolved"`) sets its torque caps as each world's hinge
servo force ranges: every world then runs on its own copy of its hand's MjModel, whose
`actuator_forcerange` is rewritten between control periods where the caps changed.

A grasp test (`Worlds.pull`, `Worlds.shake`; grasp_tests.py) runs `grasp_tests.num_periods`
more control periods after the episode: the pull's force is the object's `xfrc_applied`, given
per step among the rollout's controls (`control_spec` ctrl + xfrc_applied), the shake's offset
is added to the slide target.

Mesh objects (the cylinder, `objects.MESH_SHAPES`) may come at any size in one batch: each
distinct size gets its own compiled superset with the mesh's vertices scaled (milliseconds
here), so the robustness scenarios' size increments run on this backend.

MuJoCo C runs in float64, MJX in float32: trajectories of this chaotic task differ between the
two; outcomes over many worlds agree (tests/test_physics_mjx.py, benchmarks/agreement.py).

Warnings and overflow (`episode.py`, 'Overflow'). `mujoco.rollout` clears a world's warning
counters when it starts the world and stops stepping it at the first step after which any
counter is set: the rest of the call's outputs repeat that step's state (python/mujoco/
rollout.cc, `_unsafe_rollout`, "if any warnings, fill remaining outputs with current outputs";
seen in 3.17). So a world's `time` tells, per call, what `data.warning` cannot (the rollout's
MjData are per thread, not per world): it advanced less than `control_substeps` steps if a
warning fired before the period's last step (`warned_worlds`). MuJoCo's checks of a bad qpos,
qvel or qacc reset the data (`mj_resetData`: time 0) before the step ends, so a time that went
back is such a blow-up (unstable); any other warning is an overflow: in this scene the arena's
mjWARN_CONTACTFULL / mjWARN_CNSTRFULL (contacts or constraint rows that did not fit in the
model's `memory`; the others, mjWARN_INERTIA and mjWARN_BADCTRL, need a singular mass matrix or
a control beyond 1e10, which the hinges' armature and the script's targets never give). A
warning in a period's last step is seen only if it fires again later. The solver's iteration
cap is not observed here (the rollout returns states and sensor data, not `solver_niter`).
MuJoCo 3.17 does not enforce the legacy `nconmax` / `njmax` sizes, and an arena too small for
the solver's stack is a fatal error (mj_stackAlloc), not a warning: with this scene a smaller
`memory` runs out of stack before contacts or constraint rows can fill it.
"""

from __future__ import annotations

import copy
import os

import mujoco
import numpy as np
from mujoco import rollout as mj_rollout

from .. import controller_genes as cg
from .. import episode, objects
from .. import grasp_tests as gt
from ..config import Config
from ..fitness import Outcome
from ..model import apply_genome_c
from ..scene import SceneIndex, build_sensor_model, build_sensor_spec, initial_qpos, touch_sensors
from ..types import N_BLOCKS
from ..worlds import Worlds
from .base import Backend

MAX_HAND_MODELS = 4096  # hand models kept (a run's repeated hands reuse theirs)
STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS  # layout: time, qpos, qvel, act, ...
CTRL = int(mujoco.mjtState.mjSTATE_CTRL)  # the rollout's controls: ctrl
XFRC = int(mujoco.mjtState.mjSTATE_XFRC_APPLIED)  # and, after it, every body's applied wrench


def warned_worlds(start_time, end_time, n_sub: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(overflowed, reset): bool[W] of a `mujoco.rollout` call of `n_sub` steps of `dt` from
    `start_time` to `end_time` (the worlds' `time` before and after; module doc): a world that
    advanced by less than the call's steps stopped at a MuJoCo warning; one whose time went back
    was reset by MuJoCo's bad-state checks (a blow-up), any other stop is an overflow. A call
    from time 0 (the first period, or an unstable world restarted) cannot tell the two apart:
    its reset also reads as an overflow, which the backend ignores for unstable worlds."""
    advance = np.asarray(end_time, np.float64) - np.asarray(start_time, np.float64)
    stopped = advance < (n_sub - 0.5) * dt
    reset = advance < 0.0
    return stopped & ~reset, reset


def restore_period(m: mujoco.MjModel, d: mujoco.MjData, record: list, period: int,
                   world: int) -> None:
    """Sets `d` to `world`'s state and controls at the start of control `period` of a
    `MujocoC.simulate_models(record=...)` list, with the cold warm start the rollout gives every
    period: `control_substeps` mj_steps from here replay that period's steps."""
    state, ctrl = record[period]
    mujoco.mj_setState(m, d, state[world], STATE)
    d.ctrl[:] = ctrl[world]
    d.qacc_warmstart[:] = 0.0


class MujocoC(Backend):
    name = "mujoco"
    scales_meshes = True

    def __init__(self, cfg: Config, num_threads: int = 0):
        super().__init__(cfg)
        self.m, self.idx = build_sensor_model(cfg)
        self.num_threads = num_threads or cfg.run.num_threads or os.cpu_count() or 1
        self._pool = mj_rollout.Rollout(nthread=self.num_threads)
        self._datas: dict[int, list[mujoco.MjData]] = {}
        self._hands: dict[bytes, mujoco.MjModel] = {}
        self._mesh_supersets: dict[float, mujoco.MjModel] = {}

    @property
    def device(self) -> str:
        s = "s" if self.num_threads > 1 else ""
        return f"cpu (MuJoCo C, {self.num_threads} thread{s})"

    def close(self) -> None:
        self._pool.close()

    def superset(self, scale: float) -> mujoco.MjModel:
        """The superset MjModel whose object is `scale` x the compiled one: the superset
        itself, or for a mesh at another size one compiled with the vertices scaled."""
        if objects.scales_at_run_time(self.idx.shape) or float(np.float32(scale)) == 1.0:
            return self.m
        key = float(np.float32(scale))
        m = self._mesh_supersets.get(key)
        if m is None:
            spec = build_sensor_spec(self.cfg)
            mesh = spec.mesh(self.idx.shape)
            mesh.uservert = (np.asarray(mesh.uservert, np.float64) * key).tolist()
            m = spec.compile()
            if (m.nq, m.nv, m.nu, m.nsensor) != (self.m.nq, self.m.nv, self.m.nu,
                                                 self.m.nsensor):
                raise RuntimeError("scaled-mesh model differs in structure from the superset")
            self._mesh_supersets[key] = m
        return m

    def hand_model(self, active, length, height, scale) -> mujoco.MjModel:
        """The superset with one hand's genome and object scale applied (cached)."""
        scale = np.float32(scale)
        key = (np.asarray(active, bool).tobytes() + np.asarray(length, np.float32).tobytes()
               + np.asarray(height, np.float32).tobytes() + scale.tobytes())
        hand = self._hands.get(key)
        if hand is None:
            if len(self._hands) > MAX_HAND_MODELS:
                self._hands.clear()
            base = self.superset(scale)
            field_scale = scale if base is self.m else 1.0  # a scaled mesh is built at size
            hand = apply_genome_c(base, active, length, height, field_scale, self.cfg, self.idx)
            self._hands[key] = hand
        return hand

    def hand_models(self, worlds: Worlds) -> list[mujoco.MjModel]:
        """Each world's hand model (`hand_model`, cached)."""
        return [self.hand_model(worlds.active[i], worlds.length[i], worlds.height[i],
                                worlds.scale[i]) for i in range(worlds.num_worlds)]

    def _simulate(self, worlds: Worlds) -> Outcome:
        return self.simulate_models(self.hand_models(worlds), self.idx, worlds)

    def simulate_models(self, models, idx: SceneIndex, worlds: Worlds,
                        record: list | None = None) -> Outcome:
        """Runs the episode on given per-world models (all of one size signature).

        `idx` may mark absent blocks with -1 (a model built with only the active blocks).
        `record`, if a list, receives (state [W, nstate], ctrl [W, nu]) at the start of every
        control period, after the script acted (full-physics state layout).
        """
        cfg, m = self.cfg, models[0]
        n_sub = cfg.controller.control_substeps
        n_ctrl = cfg.world.num_steps // n_sub
        dt_ctrl = n_sub * cfg.world.timestep
        active = np.asarray(worlds.active, bool)
        n_world = active.shape[0]
        f64 = lambda x: np.asarray(x, np.float64)  # noqa: E731
        sv = episode.start_values(np, f64(worlds.angle), f64(worlds.offset), f64(worlds.scale),
                                  f64(worlds.gap), idx)
        nstate = mujoco.mj_stateSize(m, STATE)
        q0 = initial_qpos(m, cfg, idx)
        state = np.empty((n_world, nstate))
        datas = self._datas.get(m.nbody)
        if datas is None:
            datas = self._datas[m.nbody] = [mujoco.MjData(m) for _ in range(self.num_threads)]
        d = datas[0]
        for i, hm in enumerate(models):
            mujoco.mj_resetData(hm, d)
            d.qpos[:] = q0
            d.qpos[idx.slide_qpos] = sv.slide0[i]
            mujoco.mj_forward(hm, d)
            mujoco.mj_getState(hm, d, state[i], STATE)
        init_state = state.copy()
        qs, vs = slice(1, 1 + m.nq), slice(1 + m.nq, 1 + m.nq + m.nv)

        ep = episode.start(np, (n_world,), np.float64)
        block_touch = np.zeros((n_world, N_BLOCKS), bool)
        block_act = idx.block_actuator.reshape(-1)
        present = block_act >= 0  # a hand-only model lacks the absent blocks
        block_act = block_act[present]
        genes = None
        if worlds.controller is not None:  # the evolved controller sets each world's caps
            genes = cg.flat_blocks(worlds.controller)
            models = [copy.copy(hm) for hm in models]  # one MjModel per world
            caps = np.full((n_world, int(present.sum())), np.nan)
        sensor_adr, sensor_block = touch_sensors(m)
        flat_active = active.reshape(n_world, -1)
        control = np.zeros((n_world, n_sub, m.nu))
        warm = np.zeros((n_world, m.nv))
        out_state = np.empty((n_world, n_sub, nstate))
        out_sensor = np.empty((n_world, n_sub, m.nsensordata))

        # the grasp test after the episode (grasp_tests.py): the pull's force per step is part
        # of the rollout's controls (the object's xfrc_applied), the shake's offset is added to
        # the slide target
        has_pull, has_shake = worlds.pull is not None, worlds.shake is not None
        n_test = gt.num_periods(cfg, has_pull, has_shake)
        spec = CTRL
        if has_pull:
            spec = CTRL | XFRC
            force_at = m.nu + 6 * idx.object_body
            control = np.zeros((n_world, n_sub, m.nu + 6 * m.nbody))
            pull = np.asarray(worlds.pull, np.float64)
        t_test = n_ctrl * dt_ctrl
        try:
            for k in range(n_ctrl + n_test):
                testing = k >= n_ctrl
                if k == n_ctrl:
                    ep = episode.begin_test(np, ep, state[:, qs], idx)
                ep = episode.check(np, ep, state[:, qs], state[:, vs])
                state[ep.unstable] = init_state[ep.unstable]
                ep, act = episode.control(np, ep, np.full(n_world, k * dt_ctrl), state[:, qs],
                                          state[:, vs], flat_active, block_touch, sv, cfg, idx,
                                          genes)
                state[:, qs], state[:, vs] = episode.place_object(
                    np, state[:, qs], state[:, vs], act.appear, sv.pose, idx)
                control[:, :, block_act] = act.joint_target[:, None, present]
                if act.force_cap is not None:
                    cap = act.force_cap[:, present]
                    for i in np.flatnonzero(np.any(cap != caps, axis=1)):
                        models[i].actuator_forcerange[block_act] = np.stack([-cap[i], cap[i]],
                                                                            -1)
                    caps = cap
                slide_target = act.slide_target
                if testing and has_shake:
                    slide_target = slide_target + gt.shake_offset(
                        np, k * dt_ctrl - t_test, np.asarray(worlds.shake, np.float64), cfg)
                control[:, :, idx.slide_actuator] = slide_target[:, None]
                if testing and has_pull:
                    tau = (k * n_sub + np.arange(n_sub) - n_ctrl * n_sub) * cfg.world.timestep
                    control[:, :, force_at:force_at + 3] = gt.pull_force(
                        np, tau[None, :], pull[:, None, :], ep.slip[:, None], cfg)
                if record is not None:
                    record.append((state.copy(), control[:, 0, :m.nu].copy()))
                # An explicit (cold) warm start per world: otherwise each world would start its
                # solver from whatever world its thread ran last, and results would depend on
                # the batch's make-up and the thread schedule.
                self._pool.rollout(models, datas, state, control, control_spec=spec,
                                   nstep=n_sub, initial_warmstart=warm, state=out_state,
                                   sensordata=out_sensor, skip_checks=True)
                if testing:
                    for j in range(n_sub):
                        ep = episode.test_step(np, ep, out_state[:, j, qs], idx)
                else:
                    seen = episode.measure(np, out_state[:, :, qs], sv.half[:, None, :], cfg,
                                           idx)
                    for j in range(n_sub):
                        ep = episode.score_step(np, ep, *(x[:, j] for x in seen), cfg)
                overflow, reset = warned_worlds(state[:, 0], out_state[:, -1, 0], n_sub,
                                                m.opt.timestep)
                fresh = ~ep.unstable  # an unstable world restarts from its start, time 0
                ep = episode.engine_flags(np, ep._replace(unstable=ep.unstable
                                                          | (fresh & reset)),
                                          fresh & overflow, 0)
                if m.nsensor:  # a hand-only model of an empty hand has no touch sensors
                    block_touch[:, sensor_block] = ((out_sensor[:, -1, sensor_adr] > 0)
                                                    & flat_active[:, sensor_block])
                state = out_state[:, -1].copy()
        finally:
            if has_pull:  # the threads' MjData keep the last force: later calls start clean
                for data in datas:
                    data.xfrc_applied[:] = 0.0

        return episode.outcome(np, ep, state[:, qs], state[:, vs], sv.half, cfg, idx)
