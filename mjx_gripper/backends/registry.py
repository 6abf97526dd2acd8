"""Which backend runs: `resolve('auto')` and `make_backend(cfg, name)`."""

from __future__ import annotations

import importlib.util

from ..config import Config
from . import CHOICES
from .base import Backend


def _nvidia_gpu() -> bool:
    import jax

    device = jax.devices()[0]
    return device.platform in ("gpu", "cuda") and "nvidia" in device.device_kind.lower()


def preferred() -> list[str]:
    """The backends that suit this machine, best first: on an NVIDIA GPU with warp-lang
    installed warp (on an H100 it ran 40x the JAX backend's env-steps/s and 15x MuJoCo C on 16
    cores, benchmarks/NOTES.md), mjx, mujoco; on another accelerator mjx, mujoco; on a CPU
    mujoco (hundreds of times MJX's speed there), mjx."""
    import jax

    if jax.default_backend() not in ("gpu", "cuda", "rocm", "tpu"):
        return ["mujoco", "mjx"]
    if _nvidia_gpu() and importlib.util.find_spec("warp"):
        return ["warp", "mjx", "mujoco"]
    return ["mjx", "mujoco"]


def resolve(name: str) -> str:
    """'auto' -> the first of `preferred()`; other names are checked and returned as they
    are."""
    if name not in CHOICES:
        raise ValueError(f"backend {name!r}: expected one of {', '.join(CHOICES)}")
    return preferred()[0] if name == "auto" else name


def make_backend(cfg: Config, name: str | None = None) -> Backend:
    """The backend `name` (default `cfg.run.backend`; 'auto' resolved) built for `cfg`."""
    name = resolve(name or cfg.run.backend)
    if name == "mujoco":
        from .mujoco_c import MujocoC

        return MujocoC(cfg)
    if name == "warp":
        from .warp import WarpBackend

        return WarpBackend(cfg)
    from .mjx import MjxBackend

    return MjxBackend(cfg)
