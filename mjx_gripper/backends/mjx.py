"""The `mjx` backend: MJX's JAX implementation on the default JAX device(s).

Every contact slot of the scene's explicit pairs is computed every step. Worlds are sharded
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
from ..scene import build_model, initial_qpos
from ..worlds import Worlds, pad
from .jax_rollout import JaxBackend, contact_touch, make_rollout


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
        m, self.idx = build_model(cfg)
        mx = mjx.put_model(m)
        super().__init__(cfg, make_rollout(cfg, mx, self.idx, initial_qpos(m, cfg, self.idx),
                                           contact_touch(mx, self.idx), unroll=unroll))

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
