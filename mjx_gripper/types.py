"""Shared constants and type aliases.

Axes (world frame): z is up, the ground is the plane z = 0, the palm axis is the vertical line
x = y = 0. Slot s sits on the palm rim at azimuth 72 deg x s; its depth-0 block hinges there, on a
horizontal axis tangent to the rim. Joint sign: a hinge angle > 0 turns the finger inward (closing,
towards the palm axis), < 0 outward (opening). At angle 0 a finger hangs straight down.
A *sample* is one object pose (a rotation about world x) that every hand is tested in.
"""

from typing import Any

N_SLOTS = 5  # attachment points on the palm rim, 72 deg apart
MAX_DEPTH = 3  # blocks per finger at most
N_BLOCKS = N_SLOTS * MAX_DEPTH

Metrics = dict[str, Any]
_JAX_ALIASES = ("Key", "Fitness")  # Key: a jax.random key; Fitness: float32[...], higher is better


def __getattr__(name: str):
    """Key and Fitness are `jax.Array`, imported on first use: the constants above stay
    importable without jax (the command line's early checks)."""
    if name in _JAX_ALIASES:
        import jax

        return jax.Array
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
