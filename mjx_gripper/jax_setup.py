"""JAX process settings: the persistent compilation cache.

Compiling the rollout takes tens of seconds (minutes on a 2-core CPU); JAX's persistent cache
keeps the compiled executable on disk, keyed by the program and the device, so a second process
(the next test, a resumed run) loads it instead. Set MJX_GRIPPER_CACHE to move it.
"""

from __future__ import annotations

import os
from pathlib import Path

import jax

_done = False


def cache_dir() -> Path:
    default = Path.home() / ".cache" / "mjx_gripper" / "jax"
    return Path(os.environ.get("MJX_GRIPPER_CACHE", default))


def enable_compilation_cache() -> None:
    """Turns on JAX's persistent compilation cache once per process."""
    global _done
    if _done:
        return
    path = cache_dir()
    path.mkdir(parents=True, exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", str(path))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    _done = True
