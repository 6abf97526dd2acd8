"""The simulation backends: one interface, `Backend.simulate(worlds) -> Outcome` (`base.py`).

- `mjx`: MJX's JAX implementation, jit/vmap over the worlds on the default JAX device (a GPU,
  or JAX's CPU backend in CI), sharded over all local devices (`mjx.py`).
- `warp`: the same JAX rollout on MJX's MuJoCo Warp implementation (contacts made dynamically
  into one buffer shared by the worlds); needs `pip install -e '.[warp]'` and an NVIDIA GPU
  (Warp's CPU device works too, slowly) (`warp.py`).
- `mujoco`: classic MuJoCo C through `mujoco.rollout` on all CPU cores (`mujoco_c.py`).
- `auto`: `warp` on an NVIDIA GPU with warp-lang installed, `mjx` on another accelerator,
  `mujoco` on a CPU (`registry.resolve`).

Every backend runs the same scene (`scene.py`), genome fields (`model.py`) and episode (the
script and the thesis fitness, `episode.py`). `registry.make_backend(cfg, name)` builds one. This
module holds only the names, so that the config can validate them without loading a backend.
"""

NAMES = ("mjx", "warp", "mujoco")
CHOICES = ("auto",) + NAMES
CPU_ONLY = ("mujoco",)  # backends that never use a GPU
MESH_SCALING = "mujoco"  # the backend that runs mesh objects at any size (Backend.scales_meshes)
