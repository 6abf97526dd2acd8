"""The `warp` backend: the JAX rollout on MJX's MuJoCo Warp implementation (`impl="warp"`).

Contacts are made dynamically into one buffer shared by all worlds, not one slot per pair per
step. The genome and derived fields are computed in JAX on the JAX-backend model (`model.py`)
and written into the Warp model's batched fields. Block-object touch comes from per-block contact
sensors (`scene.add_touch_sensors`), as on MuJoCo C. Runs on the first JAX device; needs the
warp-lang package (`pip install -e '.[warp]'`) and a CUDA GPU (Warp's CPU device works too,
slowly).

Overflow (`episode.py`, 'Overflow'). The contact buffer (naconmax, shared by all worlds of a call)
and each world's constraint rows (njmax) are preallocated. MuJoCo Warp drops what does not fit
and records it in the per-world bitmask `Data.overflow` (`mujoco_warp` `types.OverflowType`; set
in `forward._next_time`: NEFC when nefc > njmax, BROADPHASE / NARROWPHASE when the batch's
collisions or contacts exceed naconmax, the latter in every world, since which world's contacts
were dropped is arbitrary), and the solver sets ITERATIONS when it stops at `opt.iterations`
unconverged (`solver._solve_done`). The bits are sticky until `reset_data`, which the rollout
never calls. `engine_flags` reads them after every step: any capacity bit is an overflow, and
the ITERATIONS bit is cleared after each read, so that it counts the steps at the cap.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
from mujoco import mjx

from ..config import Config
from ..model import DERIVED_FIELDS, GENOME_FIELDS, batch_in_axes
from ..scene import build_model, build_sensor_spec, initial_qpos, touch_sensors
from ..worlds import Worlds
from .jax_rollout import EngineFlagsFn, JaxBackend, make_rollout, sensor_touch

MAX_DATA_SIZES = 4  # Warp data templates kept on the device (the last used world counts)


@dataclass(frozen=True)
class WarpModel:
    """The superset with one contact sensor per block, as an MjModel and as an MJX Warp model,
    and the contact and constraint capacity each world gets."""

    mj_model: object  # mujoco.MjModel
    model: mjx.Model  # mjx.put_model(mj_model, impl="warp")
    contacts_per_world: int
    constraints_per_world: int


def _refcount_external_streams(warp) -> None:
    """Work around a Warp 1.18 race seen on an H100: every FFI call wraps XLA's CUDA stream in a
    new `warp.Stream`, which registers the raw stream natively, and each wrapper unregisters it
    when collected, with no count. An old wrapper collected by the cyclic GC between a new
    wrapper's registration and its graph capture leaves the stream unknown ("Warp error: unknown
    stream", a run after a batched run). Here a stream stays registered while any wrapper of it
    is alive."""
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


def warp_model(cfg: Config, contacts_per_world: int,
               constraints_per_world: int | None = None) -> WarpModel:
    """The Warp-side model for `cfg` (imports warp; raises ImportError without it); constraint
    rows per world by default `constraint_rows`."""
    import warp  # a clear ImportError here rather than deep inside MJX

    warp.config.quiet = True  # no per-kernel load messages
    _refcount_external_streams(warp)
    mc = build_sensor_spec(cfg).compile()
    if constraints_per_world is None:
        constraints_per_world = constraint_rows(mc.njnt, contacts_per_world)
    return WarpModel(mc, mjx.put_model(mc, impl="warp"), contacts_per_world,
                     constraints_per_world)


def engine_flags() -> EngineFlagsFn:
    """The rollout's per-step overflow and iteration-cap flags from MuJoCo Warp's bitmask
    (module doc, 'Overflow'): every bit of `OverflowType.ALL` but the solver's and line
    search's iteration caps is a capacity overflow; ITERATIONS is read, then cleared."""
    from mujoco.mjx.third_party.mujoco_warp import OverflowType as Bit

    at_cap = int(Bit.ITERATIONS)
    capacity = int(Bit.ALL & ~(Bit.ITERATIONS | Bit.LS_ITERATIONS))

    def flags(d: mjx.Data):
        bits = d._impl.overflow
        d = d.tree_replace({"_impl.overflow": bits & ~at_cap})
        return d, (bits & capacity) != 0, (bits & at_cap) != 0

    return flags


def warp_data(warp: WarpModel, num_worlds: int) -> mjx.Data:
    """The Warp data template for `num_worlds` worlds (one world's state; contact and
    constraint buffers sized for all of them). Made on the host, outside jit."""
    return mjx.make_data(warp.mj_model, impl="warp",
                         naconmax=num_worlds * warp.contacts_per_world,
                         njmax=warp.constraints_per_world)


class WarpBackend(JaxBackend):
    name = "warp"
    first_run_compiles = True

    def __init__(self, cfg: Config, unroll: int = 1, contacts_per_world: int | None = None,
                 constraints_per_world: int | None = None):
        """`contacts_per_world` / `constraints_per_world` override the capacity the Warp data
        gets (default: MJX's contact slots, `constraint_rows`); tests force an overflow so."""
        m, self.idx = build_model(cfg)
        mx = mjx.put_model(m)
        try:
            if contacts_per_world is None:
                contacts_per_world = contact_slots(mx)
            self.warp = warp_model(cfg, contacts_per_world, constraints_per_world)
        except ImportError as e:
            raise RuntimeError("the warp backend needs the warp-lang package "
                               "(pip install -e '.[warp]')") from e
        mw = self.warp.model
        self._data: dict[int, mjx.Data] = {}  # world count -> Warp data template

        def models_of(models, n):
            fields = {f: getattr(models, f).reshape((n,) + getattr(mw, f).shape)
                      for f in GENOME_FIELDS + DERIVED_FIELDS}
            return mw.replace(**fields), batch_in_axes(mw)

        sensor_adr, sensor_block = touch_sensors(self.warp.mj_model)
        super().__init__(cfg, make_rollout(
            cfg, mx, self.idx, initial_qpos(m, cfg, self.idx),
            sensor_touch(sensor_adr, sensor_block), models_of=models_of,
            reset_fields=("qpos", "qvel", "act", "ctrl", "qacc_warmstart"), unroll=unroll,
            engine_flags=engine_flags()))

    def device_args(self, worlds: Worlds) -> tuple:
        """The worlds on the first device and the Warp data template sized for them."""
        n = worlds.num_worlds
        if n in self._data:
            self._data[n] = self._data.pop(n)  # now the most recently used
        else:
            if len(self._data) >= MAX_DATA_SIZES:
                del self._data[next(iter(self._data))]
            self._data[n] = warp_data(self.warp, n)
        return jax.tree_util.tree_map(jnp.asarray, worlds), self._data[n]

    @property
    def device(self) -> str:
        d = self._jax_device()
        return f"{d.platform}:{d.id} ({d.device_kind}, MuJoCo Warp)"

    @property
    def bit_reproducible(self) -> bool | None:
        """On a GPU no: MuJoCo Warp orders contacts by GPU atomics (seen on an H100); on
        Warp's CPU device not measured."""
        return None if self._jax_device().platform == "cpu" else False

    @property
    def reproducibility_note(self) -> str | None:
        if self.bit_reproducible is not False:
            return None
        return ("MuJoCo Warp orders contacts by GPU atomics: a rerun of this seed agrees in "
                "outcome, not bit for bit (--backend mujoco for bit-identical reruns)")
