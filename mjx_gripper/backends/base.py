"""The backend interface: `simulate(worlds) -> Outcome` for W independent worlds."""

from __future__ import annotations

import abc
from typing import ClassVar

import numpy as np

from .. import objects
from ..config import Config
from ..fitness import Outcome
from ..worlds import Worlds


class Backend(abc.ABC):
    """Simulates batches of worlds of one config (object shape, physics, script, fitness).

    Class attributes describe what callers may rely on:
    - `name`: the registry name (`backends.NAMES`).
    - `compiles_per_size`: each new world count compiles a new program (MJX, Warp); callers that
      send batches of varying size pad them to a few sizes (`worlds.pad`).
    - `scales_meshes`: mesh objects (`objects.MESH_SHAPES`) may come at other sizes than the
      compiled one (scale != 1) in one batch (MuJoCo C compiles a model per size in
      milliseconds; on MJX each size would be a new XLA compile).
    - `first_run_compiles`: the first run of a compiled program also compiles kernels (Warp's
      CUDA kernels at their first launch), so a timing needs a second run.
    """

    name: ClassVar[str]
    compiles_per_size: ClassVar[bool] = False
    scales_meshes: ClassVar[bool] = False
    first_run_compiles: ClassVar[bool] = False

    def __init__(self, cfg: Config):
        self.cfg = cfg

    @property
    @abc.abstractmethod
    def device(self) -> str:
        """Where the worlds run, in words (the run directory's meta.json)."""

    @property
    def bit_reproducible(self) -> bool | None:
        """Whether a rerun of a seed gives the same bits here; None where not measured."""
        return True

    @property
    def reproducibility_note(self) -> str | None:
        """Why a rerun agrees in outcome but not in bits, where it does not (else None)."""
        return None

    def simulate(self, worlds: Worlds) -> Outcome:
        """Runs the W worlds from their start to the end of the episode; a numpy Outcome with
        fields [W]. `worlds.scale` is relative to the compiled object (`idx.half_sizes`)."""
        n = worlds.num_worlds
        if n == 0:
            raise ValueError("no worlds to run")
        if (not self.scales_meshes and not objects.scales_at_run_time(self.cfg.object.shape)
                and not np.allclose(worlds.scale, 1.0)):
            raise ValueError(f"the {self.cfg.object.shape} is a mesh whose size is fixed when "
                             "the model is compiled: evaluate its other sizes with a backend "
                             "built for that size (object.size), or on the mujoco backend")
        if worlds.pull is not None and worlds.shake is not None:
            raise ValueError("a batch runs one grasp test, a pull or a shake (grasp_tests.py): "
                             "give worlds with one of pull and shake, the other None")
        return self._simulate(worlds)

    @abc.abstractmethod
    def _simulate(self, worlds: Worlds) -> Outcome:
        ...

    def close(self) -> None:
        """Releases threads and device buffers."""
