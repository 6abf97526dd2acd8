"""The `mjx` backend: MJX's JAX implementation on the default JAX device(s).

Every contact slot of the scene's explicit pairs is computed every step, and MJX's constraint
solver works on every slot whether it touches or not. With the hand's own pairs (95 more, most
of them box-box with up to 8 slots each) that made a step 20x dearer on a CPU, so the model keeps
only the `MAX_CONTACTS` deepest contacts each step (MJX's `max_contact_points`): exact while
fewer touch at once (at most 15 did on MuJoCo C in 240 random worlds over both profiles and the
four shapes; benchmarks/NOTES.md section 31), and a step where as many penetrate as are kept
flags its world as overflowed (`episode.py`, 'Overflow'), so a truncated world is never scored.
Worlds are sharded
over all local devices (padded by copies of the last world to a multiple of the device count;
jit partitions the vmapped rollout, which has no cross-world communication). Before building
the rollout, `mjx_fixes` are installed: MJX 3.17's `implicitfast` damps a servo saturated at its
force cap, which MuJoCo C and Warp do not, and its capsule-box routine misplaces contacts at
tilted poses (benchmarks/NOTES.md sections 20, 21).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from mujoco import mjx

from .. import mjx_fixes
from ..config import Config
from ..scene import build_model, build_spec, initial_qpos
from ..worlds import Worlds, pad
from .jax_rollout import JaxBackend, contact_touch, make_rollout

MAX_CONTACTS = 64  # contacts MJX keeps a step, the deepest (module doc)


def capped_model(cfg: Config):
    """The superset MjModel with MJX's `max_contact_points` at MAX_CONTACTS where the hand's own
    pairs are on (otherwise every slot stays, as before), and its indices."""
    m, idx = build_model(cfg)
    if not len(idx.pair_self):
        return m, idx
    spec = build_spec(cfg)
    spec.add_numeric(name="max_contact_points", data=[MAX_CONTACTS])
    return spec.compile(), idx


def contact_cap_flags(d):
    """A step's engine flags under the contact cap: overflowed where every kept contact
    penetrates (more may have been left out); MJX's solver reports no iteration cap."""
    full = jnp.sum(d._impl.contact.dist < 0) >= MAX_CONTACTS
    return d, full, jnp.zeros((), bool)


def shard_worlds(worlds: Worlds) -> Worlds:
    """Worlds on the local devices, split along the world axis (a plain transfer with one
    device; with several, padded to a multiple of the device count, a contiguous block each).
    Callers drop the padded worlds from the result."""
    devices = jax.local_devices()
    if len(devices) == 1:
        return jax.tree_util.tree_map(jnp.asarray, worlds)
    from jax.sharding import Mesh, NamedSharding, PartitionSpec

    n = worlds.num_worlds
    worlds = pad(worlds, n + (-n) % len(devices))
    sharding = NamedSharding(Mesh(np.array(devices), ("worlds",)), PartitionSpec("worlds"))
    return jax.tree_util.tree_map(lambda a: jax.device_put(a, sharding), worlds)


class MjxBackend(JaxBackend):
    name = "mjx"

    def __init__(self, cfg: Config, unroll: int = 1):
        mjx_fixes.install()
        m, self.idx = capped_model(cfg)
        mx = mjx.put_model(m)
        flags = contact_cap_flags if len(self.idx.pair_self) else None
        super().__init__(cfg, make_rollout(cfg, mx, self.idx, initial_qpos(m, cfg, self.idx),
                                           contact_touch(mx, self.idx), unroll=unroll,
                                           engine_flags=flags))

    def device_args(self, worlds: Worlds) -> tuple:
        return (shard_worlds(worlds),)

    @property
    def bit_reproducible(self) -> bool | None:
        """On a CPU yes (tested); on a GPU no: XLA's GPU reductions are not run-to-run
        deterministic (seen on an H100, benchmarks/NOTES.md section 16)."""
        return self._jax_device().platform == "cpu"

    @property
    def reproducibility_note(self) -> str | None:
        if self.bit_reproducible:
            return None
        return ("XLA's GPU reductions are not run-to-run deterministic: a rerun of this seed "
                "agrees in outcome, not bit for bit (--backend mujoco for bit-identical reruns)")
