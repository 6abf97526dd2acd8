"""`evaluate(genomes, samples)`: P hands x S samples in one call, on MJX or MuJoCo C.

The backends (config `run.backend`):
- `mjx`: the jit/vmap rollout of `rollout.py` on the default JAX device (GPU, or the JAX CPU
  backend in CI). Compiles once per object shape and number of worlds, never per genome; the
  persistent compilation cache (`jax_setup.py`) keeps compiled rollouts across processes.
- `mujoco`: classic MuJoCo C through `mujoco.rollout` on all CPU cores (`mujoco_c.py`), the
  same scene, genome fields, script and fitness. Hundreds of times faster than MJX on a CPU.
- `auto`: MJX where JAX has a GPU/TPU, MuJoCo C otherwise.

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


def resolve_backend(name: str) -> str:
    """'auto' -> 'mjx' with an accelerator, else 'mujoco'."""
    if name != "auto":
        return name
    return "mjx" if jax.default_backend() in ("gpu", "cuda", "rocm", "tpu") else "mujoco"


class Evaluator:
    """Evaluates populations for one config (object shape, size, physics) on one backend."""

    def __init__(self, cfg: Config, backend: str | None = None):
        from .jax_setup import enable_compilation_cache

        enable_compilation_cache()
        self.cfg = cfg
        self.backend = resolve_backend(backend or cfg.run.backend)
        if self.backend == "mjx":
            from mujoco import mjx

            from .rollout import initial_qpos, make_rollout
            from .scene import build_model

            m, self.idx = build_model(cfg)
            self._mx = mjx.put_model(m)
            self._rollout = jax.jit(make_rollout(cfg, self._mx, self.idx,
                                                 initial_qpos(m, cfg, self.idx)))
        elif self.backend == "mujoco":
            from .mujoco_c import MujocoRollout

            self._c = MujocoRollout(cfg, cfg.run.num_threads)
            self.idx = self._c.idx
        else:
            raise ValueError(f"backend {self.backend!r}: expected one of auto, mjx, mujoco")

    def worlds(self, active, length, height, angle, offset, scale) -> Outcome:
        """Runs W independent worlds (flat arrays, see rollout.make_rollout); numpy Outcome."""
        if self.backend == "mjx":
            out = self._rollout(jnp.asarray(active, bool), jnp.asarray(length, jnp.float32),
                                jnp.asarray(height, jnp.float32), jnp.asarray(angle, jnp.float32),
                                jnp.asarray(offset, jnp.float32), jnp.asarray(scale, jnp.float32))
            return Outcome(*(np.asarray(x) for x in jax.device_get(out)))
        return self._c(np.asarray(active, bool), np.asarray(length), np.asarray(height),
                       np.asarray(angle), np.asarray(offset), np.asarray(scale))

    def lower(self, num_worlds: int):
        """The MJX rollout lowered for `num_worlds` worlds (for compile timing in benchmarks)."""
        w = num_worlds
        z3 = jnp.zeros((w, 5, 3), jnp.float32)
        return self._rollout.lower(jnp.zeros((w, 5, 3), bool), z3, z3, jnp.zeros(w),
                                   jnp.zeros((w, 2)), jnp.ones(w))

    def evaluate(self, genomes, samples: Samples) -> Evaluation:
        """Fitness (mean over samples) and per-sample outcomes of every hand in every sample."""
        active = np.asarray(genomes.active, bool)
        batch = active.shape[:-2]
        p = int(np.prod(batch)) if batch else 1
        s = samples.num_samples
        flat = lambda x: np.repeat(np.asarray(x).reshape(p, 5, 3), s, axis=0)  # noqa: E731
        tile = lambda x: np.tile(np.asarray(x), (p,) + (1,) * (np.ndim(x) - 1))  # noqa: E731
        out = self.worlds(flat(active), flat(genomes.length), flat(genomes.height),
                          tile(samples.angle), tile(samples.offset), tile(samples.scale))
        out = Outcome(*(np.asarray(x).reshape(batch + (s,)) for x in out))
        return Evaluation(np.asarray(out.fitness, np.float32).mean(-1), out)

    def close(self):
        if self.backend == "mujoco":
            self._c.close()
