"""MuJoCo Warp: a whole control period (all its physics steps) in one XLA custom call.

MJX's `mjx.step` with `impl="warp"` is one custom call per physics step: each call goes from
XLA through Warp's FFI into Python, launches one CUDA graph and comes back, and between calls the
rollout's own per-step work (the thesis fitness) runs as XLA kernels. At one population (400
worlds) a step's few hundred small kernels are latency-bound, so the calls themselves are a large
share of the time (benchmarks/NOTES.md, the Warp profile). `period_step(n)` is MJX's own step
custom call with `mujoco_warp.step` run n times inside it, and after each step a Warp kernel that
adds that step's fitness term (fitness.step_fitness, the same float32 arithmetic) per world.

The per-world fitness state travels in `Data.act`: the Warp model gets SCRATCH actuators,
integrators driven by a control that is never set (so their activation never changes) with zero
gain, zero bias and zero gear (so they exert nothing). Their activations are read and written
only by the kernel here. The Warp model has them with and without fusing, so the physics is
the per-step path's, bit for bit (tests/test_warp.py); in float32 they change Warp's rounding
against a model without them, not what happens (rollout.WarpModel).
"""

from __future__ import annotations

import copy
import functools
import types

import mujoco
import numpy as np

from .fitness import CM

# per-world fitness state, in this order, in the SCRATCH actuators' activations
SCRATCH = ("fitness", "prev_h", "max_h", "init_h", "live", "half_x", "half_y", "half_z")
SHAPES = ("sphere", "box", "capsule", "cylinder")  # the kernel's shape codes


def add_scratch_actuators(spec: mujoco.MjSpec, joint: str) -> None:
    """Appends the SCRATCH actuators (after every other actuator) on `joint`; inert."""
    for name in SCRATCH:
        a = spec.add_actuator(name=f"scratch_{name}", target=joint,
                              trntype=mujoco.mjtTrn.mjTRN_JOINT)
        a.dyntype = mujoco.mjtDyn.mjDYN_INTEGRATOR
        a.gaintype = mujoco.mjtGain.mjGAIN_FIXED
        a.biastype = mujoco.mjtBias.mjBIAS_NONE
        a.gainprm = np.zeros_like(a.gainprm)
        a.biasprm = np.zeros_like(a.biasprm)
        a.gear = np.zeros(6)
        a.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
        a.actlimited = mujoco.mjtLimited.mjLIMITED_FALSE


def scratch_adr(m: mujoco.MjModel) -> int:
    """Activation address of the first SCRATCH actuator (they are consecutive)."""
    i = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, f"scratch_{SCRATCH[0]}")
    if i < 0:
        raise ValueError("model has no scratch actuators (warp_period.add_scratch_actuators)")
    adr = int(m.actuator_actadr[i])
    assert m.na >= adr + len(SCRATCH)
    return adr


@functools.lru_cache(maxsize=1)
def _kernel():
    """The fitness kernel, defined once (warp is imported only when it is used)."""
    import warp as wp

    @wp.kernel
    def period_fitness(qpos: wp.array2d[float], oq: int, adr: int, shape: int, cm: float,
                       palm_radius: float, bonus: float, ground_tolerance: float,
                       act: wp.array2d[float]):
        w = wp.tid()
        if act[w, adr + 4] == 0.0:  # not live: the object has not appeared yet
            return
        z = qpos[w, oq + 2]
        x = qpos[w, oq + 0]
        y = qpos[w, oq + 1]
        dist = wp.sqrt(x * x + y * y)
        qw = qpos[w, oq + 3]
        qx = qpos[w, oq + 4]
        qy = qpos[w, oq + 5]
        qz = qpos[w, oq + 6]
        hx = act[w, adr + 5]
        hy = act[w, adr + 6]
        hz = act[w, adr + 7]
        low = z - hx  # sphere
        if shape == 1:  # box: the world-z extent of its three half axes
            low = z - (wp.abs(2.0 * (qx * qz - qw * qy)) * hx
                       + wp.abs(2.0 * (qy * qz + qw * qx)) * hy
                       + wp.abs(1.0 - 2.0 * (qx * qx + qy * qy)) * hz)
        elif shape >= 2:
            c = wp.abs(1.0 - 2.0 * (qx * qx + qy * qy))  # |cos| of the long axis to vertical
            if shape == 2:
                low = z - hy * c - hx
            else:
                low = z - hy * c - hx * wp.sqrt(wp.max(1.0 - c * c, 0.0))
        j = z * cm  # fitness.step_fitness works in cm
        p = act[w, adr + 1] * cm
        i = act[w, adr + 3] * cm
        moved = float(0.0)  # noqa: UP018 - Warp: a mutable local, not a constant
        if j > p:
            moved = j - i
        elif j < p:
            moved = j - p
        term = moved
        if not (low <= ground_tolerance):
            term = moved + bonus
        if dist > palm_radius:
            term = 0.0
        act[w, adr + 0] = act[w, adr + 0] + term
        act[w, adr + 1] = z
        act[w, adr + 2] = wp.max(act[w, adr + 2], z)

    return period_fitness


def without_sensors(m):
    """A shallow copy of the mujoco_warp Model `m` with sensors disabled (same arrays)."""
    from mujoco.mjx.third_party.mujoco_warp._src.types import DisableBit

    opt = copy.copy(m.opt)
    opt.disableflags = int(opt.disableflags) | int(DisableBit.SENSOR)
    quiet = copy.copy(m)
    quiet.opt = opt
    return quiet


class _PeriodSteps:
    """Stands in for the mujoco_warp module inside a copy of MJX's step shim.

    Sensors are computed on the period's last step only: the script reads them (touch) once per
    period, from the state the period ends in, and they feed nothing in the physics. That leaves
    6 of a step's ~130 GPU operations out of the other steps (benchmarks/NOTES.md, section 11).
    """

    def __init__(self, mjwarp, n: int, after):
        self._mjwarp, self._n, self._after = mjwarp, n, after

    def step(self, m, d):
        quiet = without_sensors(m)
        for i in range(self._n):
            self._mjwarp.step(m if i == self._n - 1 else quiet, d)
            if self._after is not None:
                self._after(d)

    def __getattr__(self, name):
        return getattr(self._mjwarp, name)


def _clone(fn, **globals_):
    """`fn` with some of the module globals it reads replaced."""
    f = types.FunctionType(fn.__code__, dict(fn.__globals__, **globals_), fn.__name__,
                           fn.__defaults__, fn.__closure__)
    f.__annotations__, f.__kwdefaults__ = dict(fn.__annotations__), fn.__kwdefaults__
    return f


def steps_call(n: int, after=None):
    """mjx.step for `impl="warp"` models that runs `n` steps in one custom call, calling
    `after(d)` (Warp launches on the mujoco_warp Data) after each. Same signature and batching
    as mjx.step: a copy of MJX's step shim whose `mjwarp.step` is `_PeriodSteps.step`."""
    import jax
    from mujoco.mjx.third_party import mujoco_warp as mjwarp
    from mujoco.mjx.warp import ffi
    from mujoco.mjx.warp import forward as mjx_warp_forward

    shim = ffi.format_args_for_warp(_clone(mjx_warp_forward._step_shim.__wrapped__,
                                           mjwarp=_PeriodSteps(mjwarp, n, after)))
    impl = _clone(mjx_warp_forward._step_jax_impl, _step_shim=shim)

    @jax.custom_batching.custom_vmap
    @ffi.marshal_jax_warp_callable
    def step(m, d):
        return impl(m, d)

    @step.def_vmap
    @ffi.marshal_custom_vmap
    def _step_vmap(axis_size, is_batched, m, d):
        return step(m, d), is_batched[1]

    return step


def period_step(n: int, *, object_qpos: int, scratch: int, shape: str, palm_radius: float,
                bonus: float, ground_tolerance: float):
    """`steps_call(n)` accumulating the thesis fitness of every step into the SCRATCH
    activations (at `scratch`) of the worlds whose `live` slot is nonzero."""
    import warp as wp

    if shape not in SHAPES:
        raise ValueError(f"shape {shape!r}: expected one of {SHAPES}")
    kernel, code = _kernel(), SHAPES.index(shape)

    def after(d):
        wp.launch(kernel, dim=d.nworld,
                  inputs=[d.qpos, object_qpos, scratch, code, CM, float(palm_radius),
                          float(bonus), float(ground_tolerance)],
                  outputs=[d.act])

    return steps_call(n, after)
