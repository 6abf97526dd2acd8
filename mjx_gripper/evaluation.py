"""`evaluate(genomes, samples)`: P hands x S samples in one call, on MJX or MuJoCo C.

The backends (config `run.backend`):
- `mjx`: the jit/vmap rollout of `rollout.py` on the default JAX device (GPU, or the JAX CPU
  backend in CI). Compiles once per object shape and number of worlds, never per genome; the
  persistent compilation cache (`jax_setup.py`) keeps compiled rollouts across processes.
- `warp`: the same rollout with MJX's MuJoCo Warp implementation (`impl="warp"`: contacts made
  dynamically, not one slot per pair per step); needs the `warp-lang` package (`pip install
  mjx-gripper[warp]`) and a CUDA GPU (Warp's CPU device works too, slowly).
- `mujoco`: classic MuJoCo C through `mujoco.rollout` on all CPU cores (`mujoco_c.py`), the
  same scene, genome fields, script and fitness. Hundreds of times faster than MJX on a CPU.
- `auto`: MuJoCo Warp on an NVIDIA GPU when `warp-lang` is installed (on an H100 it ran 40x
  the JAX backend's env-steps/s and 15x MuJoCo C on 16 cores, benchmarks/NOTES.md), MJX's JAX
  backend on another GPU/TPU, MuJoCo C on a CPU.

Genomes may carry any leading batch shape ([P], [seeds, P]); every hand sees every sample.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .config import Config
from .fitness import Outcome
from .samples import Samples


class Evaluation(NamedTuple):
    fitness: np.ndarray  # float32[..., P], mean of the samples' fitness
    outcome: Outcome  # fields [..., P, S]


def shard_worlds(arrays: list[np.ndarray]) -> list[jax.Array]:
    """Puts world arrays on the local devices, split along the world axis (axis 0).

    With one device this is a plain transfer. With several, the world count is padded (by
    repeating the last world) to a multiple of the device count and each device gets a
    contiguous block; jit then partitions the vmapped rollout, which has no cross-world
    communication. Callers drop the padded worlds from the result.
    """
    devices = jax.local_devices()
    if len(devices) == 1:
        return [jnp.asarray(a) for a in arrays]
    from jax.sharding import Mesh, NamedSharding, PartitionSpec

    n = arrays[0].shape[0]
    if n % len(devices):
        arrays = pad_worlds(arrays, n + (-n) % len(devices))
    mesh = Mesh(np.array(devices), ("worlds",))
    sharding = NamedSharding(mesh, PartitionSpec("worlds"))
    return [jax.device_put(a, sharding) for a in arrays]


def pad_worlds(arrays: list[np.ndarray], n: int) -> list[np.ndarray]:
    """The flat world arrays with copies of the last world appended up to n worlds."""
    have = np.shape(arrays[0])[0]
    return [np.concatenate([a, np.repeat(a[-1:], n - have, axis=0)]) for a in arrays]


def world_layout(genomes, samples: Samples, cfg: Config) -> tuple[np.ndarray, ...]:
    """The flat world arrays (rollout.make_rollout's arguments) for every hand of `genomes`
    (any leading batch shape, flattened to P) in every sample: world = hand x S + sample.

    The object scale is the samples' scale times the config's size against the compiled object;
    the palm gap is the config's.
    """
    from .scene import palm_gap, size_scale

    active = np.asarray(genomes.active, bool)
    p = int(np.prod(active.shape[:-2]))
    s = samples.num_samples

    def rep(x):
        return np.repeat(np.asarray(x).reshape(p, 5, 3), s, axis=0)

    def tile(x):
        return np.tile(np.asarray(x), (p,) + (1,) * (np.ndim(x) - 1))

    return (rep(active), rep(genomes.length), rep(genomes.height), tile(samples.angle),
            tile(samples.offset), tile(samples.scale) * size_scale(cfg),
            np.full(p * s, palm_gap(cfg), np.float32))


def _nvidia_gpu() -> bool:
    device = jax.devices()[0]
    return device.platform in ("gpu", "cuda") and "nvidia" in device.device_kind.lower()


def resolve_backend(name: str) -> str:
    """'auto' -> 'warp' on an NVIDIA GPU with warp-lang installed, 'mjx' on another
    accelerator, else 'mujoco'. Other names are returned as they are."""
    if name != "auto":
        return name
    if jax.default_backend() not in ("gpu", "cuda", "rocm", "tpu"):
        return "mujoco"
    import importlib.util

    return "warp" if _nvidia_gpu() and importlib.util.find_spec("warp") else "mjx"


class Evaluator:
    """Evaluates populations for one config (object shape, size, physics) on one backend."""

    def __init__(self, cfg: Config, backend: str | None = None):
        from .jax_setup import enable_compilation_cache

        enable_compilation_cache()
        self.cfg = cfg
        self.backend = resolve_backend(backend or cfg.run.backend)
        if self.backend in ("mjx", "warp"):
            from mujoco import mjx

            from .rollout import contact_slots, initial_qpos, make_rollout, warp_model
            from .scene import build_model

            m, self.idx = build_model(cfg)
            self._mx = mjx.put_model(m)
            self._warp = None
            self._warp_data: dict = {}  # world count -> Warp data template (warp_data)
            if self.backend == "warp":
                try:
                    self._warp = warp_model(cfg, contact_slots(self._mx))
                except ImportError as e:
                    raise RuntimeError("run.backend = 'warp' needs the warp-lang package "
                                       "(pip install 'warp-lang==1.18.0')") from e
            self._rollout = jax.jit(make_rollout(cfg, self._mx, self.idx,
                                                 initial_qpos(m, cfg, self.idx), self._warp))
        elif self.backend == "mujoco":
            from .mujoco_c import MujocoRollout

            self._c = MujocoRollout(cfg, cfg.run.num_threads)
            self.idx = self._c.idx
        else:
            raise ValueError(f"backend {self.backend!r}: expected one of auto, mjx, warp, mujoco")

    def worlds(self, active, length, height, angle, offset, scale, gap=None,
               pad_to: int | None = None) -> Outcome:
        """Runs W independent worlds (flat arrays, see rollout.make_rollout); numpy Outcome.

        `scale` is relative to the compiled object (`idx.half_sizes`: the large size for every
        shape but the cylinder); `evaluate` converts the config's size into it. `gap` (m, per
        world) defaults to this config's palm gap. On MJX with several local
        devices the worlds are sharded over them (padded to a multiple of the device count).
        `pad_to`: on MJX and Warp, which compile one rollout per world count, fewer worlds are
        padded up to this many (copies of the last, whose results are dropped), so that calls
        of varying size share a compiled rollout; MuJoCo C runs exactly the W worlds.
        """
        n = np.shape(active)[0]
        gap = np.full(n, self.idx.gap, np.float32) if gap is None else np.asarray(gap)
        if n == 0:
            raise ValueError("no worlds to run")
        if self.idx.shape == "cylinder" and not np.allclose(scale, 1.0):
            raise ValueError("the cylinder is a mesh whose size is fixed when the model is "
                             "compiled: evaluate other cylinder sizes with an Evaluator built "
                             "for that size (object.size)")
        if self.backend == "mujoco":
            return self._c(np.asarray(active, bool), np.asarray(length), np.asarray(height),
                           np.asarray(angle), np.asarray(offset), np.asarray(scale), gap)
        args = [np.asarray(active, bool)] + [np.asarray(x, np.float32) for x in
                                             (length, height, angle, offset, scale, gap)]
        if pad_to is not None and pad_to > n:
            args = pad_worlds(args, pad_to)
        args = self.device_args(args)
        out = jax.device_get(self._rollout(*args))
        return Outcome(*(np.asarray(x)[:n] for x in out))

    def device_args(self, arrays) -> list:
        """World arrays on the device(s), plus what the implementation needs beside them (the
        Warp data template sized for these worlds). MJX's JAX backend shards the worlds over
        all local devices; Warp runs on the first."""
        if self._warp is None:
            return shard_worlds(list(arrays))
        from .rollout import warp_data

        n = np.shape(arrays[0])[0]
        if n in self._warp_data:
            self._warp_data[n] = self._warp_data.pop(n)  # now the most recently used
        else:
            if len(self._warp_data) >= 4:  # keep the 4 last used sizes' buffers on the device
                del self._warp_data[next(iter(self._warp_data))]
            self._warp_data[n] = warp_data(self._warp, n)
        return [jnp.asarray(a) for a in arrays] + [self._warp_data[n]]

    def evaluate(self, genomes, samples: Samples, pad_to: int | None = None) -> Evaluation:
        """Fitness (mean over samples) and per-sample outcomes of every hand in every sample
        (`pad_to`: worlds, as in `worlds`)."""
        batch = np.shape(genomes.active)[:-2]
        s = samples.num_samples
        out = self.worlds(*world_layout(genomes, samples, self.cfg), pad_to=pad_to)
        out = Outcome(*(np.asarray(x).reshape(batch + (s,)) for x in out))
        return Evaluation(np.asarray(out.fitness, np.float32).mean(-1), out)

    def close(self):
        if self.backend == "mujoco":
            self._c.close()
