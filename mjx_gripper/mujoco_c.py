"""The same evaluation on classic MuJoCo C: `mujoco.rollout` over threads (the CPU backend).

Same scene (`scene.py`), same genome fields (`model.hand_fields`, then `mj_setConst`), same
script (`controller.py`) and fitness (`fitness.py`) as the MJX rollout. The script decides once
per control period, so the closed loop is exact here: each `mujoco.rollout` call advances every
world by one control period with constant controls; between calls numpy applies the script
(object appearance, servo and slide targets) to the returned states.

Block-object contact is read from `contact` sensors (object geom vs each block geom, 'found'),
which `mujoco.rollout` records per step; the MJX side reads its contact array. Heights and ground
contact come from the object's pose each physics step, as in MJX.

MuJoCo C runs in float64, MJX in float32: trajectories of this chaotic task differ between the
two, outcomes over many trials agree (tests/test_backends.py).
"""

from __future__ import annotations

import functools
import os

import mujoco
import numpy as np
from mujoco import rollout as mj_rollout

from . import controller as ctl
from .config import Config
from .fitness import Outcome, lowest_point, step_fitness
from .model import apply_genome_c
from .rollout import MAX_SPEED, initial_qpos
from .scene import SceneIndex, build_spec
from .scene import build_model as build_superset
from .types import MAX_DEPTH, N_SLOTS


def _add_touch_sensors(spec: mujoco.MjSpec, present) -> None:
    for s in range(N_SLOTS):
        for d in range(MAX_DEPTH):
            if not present[s, d]:
                continue
            sn = spec.add_sensor(name=f"touch_{s}_{d}", type=mujoco.mjtSensor.mjSENS_CONTACT,
                                 objtype=mujoco.mjtObj.mjOBJ_GEOM, objname="object",
                                 reftype=mujoco.mjtObj.mjOBJ_GEOM, refname=f"block_{s}_{d}")
            sn.intprm[0] = 1  # dataspec: 'found' only
            sn.intprm[1] = 0  # reduce: none
            sn.intprm[2] = 1  # one slot


def touch_sensors(m: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
    """The touch sensors of a model built with `_add_touch_sensors`: their sensordata
    addresses and the flat block index (slot x MAX_DEPTH + depth) each one watches."""
    adr, block = [], []
    for i in range(m.nsensor):
        _, s, d = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_SENSOR, i).split("_")
        adr.append(m.sensor_adr[i])
        block.append(int(s) * MAX_DEPTH + int(d))
    return np.asarray(adr, int), np.asarray(block, int)


def build_spec_c(cfg: Config) -> mujoco.MjSpec:
    """The superset's spec with one contact sensor per block (object vs block, 'found')."""
    spec = build_spec(cfg)
    _add_touch_sensors(spec, np.ones((N_SLOTS, MAX_DEPTH), bool))
    return spec


@functools.lru_cache(maxsize=16)
def build_model_c(cfg: Config) -> tuple[mujoco.MjModel, SceneIndex]:
    """The superset MjModel with one contact sensor per block (`build_spec_c`)."""
    _, idx = build_superset(cfg)
    return build_spec_c(cfg).compile(), idx


def build_hand_model_c(cfg: Config, active, length, height) -> tuple[mujoco.MjModel, SceneIndex]:
    """A model of only the hand's active blocks, with touch sensors (the inertness reference)."""
    from .scene import _index, with_world_damping

    spec = build_spec(cfg, (active, length, height))
    _add_touch_sensors(spec, np.asarray(active, bool))
    m = spec.compile()
    idx = _index(m, cfg, cfg.object.size)
    return with_world_damping(m, cfg, idx, active, length, height), idx


def restore_period(m: mujoco.MjModel, d: mujoco.MjData, record: list, period: int,
                   world: int) -> None:
    """Sets `d` to `world`'s state and controls at the start of control `period` of a
    `MujocoRollout.simulate(record=...)` list, with the cold warm start the rollout gives every
    period: `control_substeps` mj_steps from here replay that period's steps."""
    state, ctrl = record[period]
    mujoco.mj_setState(m, d, state[world], mujoco.mjtState.mjSTATE_FULLPHYSICS)
    d.ctrl[:] = ctrl[world]
    d.qacc_warmstart[:] = 0.0


class MujocoRollout:
    """Callable with the MJX rollout's signature, returning a numpy Outcome."""

    def __init__(self, cfg: Config, num_threads: int = 0):
        self.cfg = cfg
        self.m, self.idx = build_model_c(cfg)
        self.num_threads = num_threads or os.cpu_count() or 1
        self._pool = mj_rollout.Rollout(nthread=self.num_threads)
        self._datas = {}
        self._cache: dict[bytes, mujoco.MjModel] = {}

    def close(self):
        self._pool.close()

    def hand_model(self, active, length, height, scale) -> mujoco.MjModel:
        key = (np.asarray(active, bool).tobytes() + np.asarray(length, np.float32).tobytes()
               + np.asarray(height, np.float32).tobytes() + np.float32(scale).tobytes())
        hand = self._cache.get(key)
        if hand is None:
            if len(self._cache) > 4096:
                self._cache.clear()
            hand = apply_genome_c(self.m, active, length, height, scale, self.cfg, self.idx)
            self._cache[key] = hand
        return hand

    def __call__(self, active, length, height, angle, offset, scale, gap=None) -> Outcome:
        """W worlds of the superset with each world's genome applied (rollout's signature;
        gap defaults to the config's)."""
        active = np.asarray(active, bool)
        models = [self.hand_model(active[i], length[i], height[i], scale[i])
                  for i in range(active.shape[0])]
        return self.simulate(models, self.idx, active, angle, offset, scale, gap)

    def simulate(self, models, idx: SceneIndex, active, angle, offset, scale, gap=None,
                 record: list | None = None) -> Outcome:
        """Runs the script on given per-world models (all of one size signature).

        `idx` may mark absent blocks with -1 (a model built with only the active blocks).
        `record`, if a list, receives (state [W, nstate], ctrl [W, nu]) at the start of every
        control period, after the script acted (full-physics state layout).
        """
        cfg, m = self.cfg, models[0]
        c, w, f = cfg.controller, cfg.world, cfg.fitness
        active = np.asarray(active, bool)
        n_world = active.shape[0]
        n_sub = c.control_substeps
        n_ctrl = w.num_steps // n_sub
        dt_ctrl = n_sub * w.timestep
        oq, od = idx.object_qpos, idx.object_dof
        half = idx.half_sizes[None, :] * np.asarray(scale, np.float64)[:, None]
        pose = ctl.object_pose(np, idx.shape, np.asarray(angle, np.float64),
                               np.asarray(offset, np.float64), half)

        gap = np.full(n_world, idx.gap) if gap is None else np.asarray(gap, np.float64)
        slide0 = ctl.slide_start(np, idx.shape, np.asarray(angle, np.float64), half,
                                 idx.palm_height, gap)
        spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        nstate = mujoco.mj_stateSize(m, spec)
        q0 = initial_qpos(m, cfg, idx)
        state = np.empty((n_world, nstate))
        datas = self._datas.get(m.nbody)
        if datas is None:
            datas = self._datas[m.nbody] = [mujoco.MjData(m) for _ in range(self.num_threads)]
        d = datas[0]
        for i, hm in enumerate(models):
            mujoco.mj_resetData(hm, d)
            d.qpos[:] = q0
            d.qpos[idx.slide_qpos] = slide0[i]
            mujoco.mj_forward(hm, d)
            mujoco.mj_getState(hm, d, state[i], spec)
        init_state = state.copy()
        qadr = 1  # FULLPHYSICS: time, qpos, qvel, act, ...
        vadr = qadr + m.nq

        script = ctl.initial_state(np, (n_world,))
        fitness = np.zeros(n_world)
        init_h = np.zeros(n_world)
        prev_h = np.zeros(n_world)
        max_h = np.zeros(n_world)
        unstable = np.zeros(n_world, bool)
        max_speed = np.zeros(n_world)
        touching = np.zeros(n_world, bool)
        block_act = idx.block_actuator.reshape(-1)
        block_act = block_act[block_act >= 0]
        palm_qpos = np.maximum(idx.block_qpos[:, 0], 0)  # absent slots are masked by `active`
        sensor_adr, sensor_block = touch_sensors(m)
        flat_active = active.reshape(n_world, -1)
        control = np.zeros((n_world, n_sub, m.nu))
        warm = np.zeros((n_world, m.nv))
        out_state = np.empty((n_world, n_sub, nstate))
        out_sensor = np.empty((n_world, n_sub, m.nsensordata))

        def measure(q):
            z = q[..., oq + 2]
            low = lowest_point(np, idx.shape, z, ctl.quat_zrow(np, q[..., oq + 3:oq + 7]),
                               half if q.ndim == 2 else half[:, None, :])
            return z, np.linalg.norm(q[..., oq:oq + 2], axis=-1), low <= f.ground_tolerance

        for k in range(n_ctrl):
            t = k * dt_ctrl
            qpos = state[:, qadr:qadr + m.nq]
            qvel = state[:, vadr:vadr + m.nv]
            with np.errstate(invalid="ignore"):
                bad = ~(np.isfinite(state).all(1) & (np.abs(qvel).max(1) < MAX_SPEED))
            unstable |= bad
            state[unstable] = init_state[unstable]
            speed = np.linalg.norm(qvel[:, od:od + 3], axis=1)
            live0 = (script.phase == ctl.CLOSE) & ~unstable
            max_speed = np.where(live0, np.fmax(max_speed, speed), max_speed)
            script, joint_target, slide_target, appear = ctl.script_step(
                np, script, np.full(n_world, t), qpos[:, palm_qpos], active[:, :, 0], touching,
                slide0, cfg)
            state[appear, qadr + oq:qadr + oq + 7] = pose[appear]
            state[appear, vadr + od:vadr + od + 6] = 0.0
            init_h = np.where(appear, pose[:, 2], init_h)
            prev_h = np.where(appear, pose[:, 2], prev_h)
            max_h = np.where(appear, pose[:, 2], max_h)
            control[:, :, block_act] = joint_target[:, None, None]
            control[:, :, idx.slide_actuator] = slide_target[:, None]
            if record is not None:
                record.append((state.copy(), control[:, 0].copy()))
            # An explicit (cold) warm start per world: otherwise each world would start its
            # solver from whatever world its thread ran last, and results would depend on the
            # batch's make-up and the thread schedule.
            self._pool.rollout(models, datas, state, control, nstep=n_sub,
                               initial_warmstart=warm, state=out_state, sensordata=out_sensor,
                               skip_checks=True)
            q = out_state[:, :, qadr:qadr + m.nq]
            z, dist, on_ground = measure(q)
            live = (script.phase == ctl.CLOSE)
            for j in range(n_sub):
                term = step_fitness(np, z[:, j], prev_h, init_h, dist[:, j], on_ground[:, j],
                                    w.palm_radius, f.ground_free_bonus)
                fitness += np.where(live, np.nan_to_num(term), 0.0)
                prev_h = np.where(live, z[:, j], prev_h)
                max_h = np.where(live, np.fmax(max_h, z[:, j]), max_h)
            if m.nsensor:  # a hand-only model of an empty hand has no touch sensors
                touching = ((out_sensor[:, -1, sensor_adr] > 0)
                            & flat_active[:, sensor_block]).any(1)
            state = out_state[:, -1].copy()

        q = state[:, qadr:qadr + m.nq]
        z, dist, on_ground = measure(q)
        unstable |= ~np.isfinite(state).all(1)
        appeared = script.phase == ctl.CLOSE
        return Outcome(
            fitness=np.where(unstable, f.unstable_fitness, fitness).astype(np.float32),
            max_height=np.where(appeared, max_h - init_h, 0.0).astype(np.float32),
            final_height=np.where(appeared, z - init_h, 0.0).astype(np.float32),
            touched=script.t_touch >= 0,
            touch_time=script.t_touch.astype(np.float32),
            lift_time=script.t_lift.astype(np.float32),
            ground_contact_end=on_ground,
            final_distance=dist.astype(np.float32),
            unstable=unstable,
            max_speed=max_speed.astype(np.float32),
        )
