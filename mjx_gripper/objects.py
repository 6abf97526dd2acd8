"""The solids the hands grab (docs/design.md, 'The object and its sizes'): every fact about
their geometry.

Sizes and half extents, the grasp width, the lowest and highest point in a pose, the start pose
of a sample, the palm's start gap above the object, and which shapes can change size at run
time. Pure numpy / jax.numpy (functions taking `xp`); imports neither jax nor mujoco, so the
CLI can list choices without loading them.

Half extents (`half_sizes`, m): sphere (r, 0, 0), capsule (r, half length of the straight part,
0), cylinder (r, half length, 0), box (hx, hy, hz) with z the long axis (vertical at 0 deg).
"""

from __future__ import annotations

import numpy as np

from .config import Config

# Large object dimensions, m (ours: can-like; docs/design.md, 'The object and its sizes').
LARGE = {
    "sphere": {"radius": 0.05},
    "capsule": {"radius": 0.033, "length": 0.122},  # total length, caps included
    "cylinder": {"radius": 0.033, "length": 0.122},
    "box": {"x": 0.066, "y": 0.044, "z": 0.122},  # z = long axis (vertical at 0 deg)
}
SIZE_FACTOR = {"large": 1.0, "medium": 0.75, "small": 0.5}

# Shapes modelled as a mesh (the cylinder: MJX's JAX backend has no cylinder-box collision).
# A mesh's vertices are fixed when the model compiles, so these shapes cannot be scaled through
# batched model fields: each size needs its own compiled model.
MESH_SHAPES = ("cylinder",)


def scales_at_run_time(shape: str) -> bool:
    """Whether one compiled model serves every size of `shape` (batched size fields): every
    shape but the meshes."""
    return shape not in MESH_SHAPES


def half_sizes(shape: str, size: str, scale: float = 1.0) -> np.ndarray:
    """Half extents of `shape` at `size` (times `scale`), m (module docstring)."""
    k = SIZE_FACTOR[size] * scale
    d = LARGE[shape]
    if shape == "sphere":
        return np.array([d["radius"] * k, 0.0, 0.0])
    if shape == "capsule":
        r = d["radius"] * k
        return np.array([r, d["length"] * k / 2 - r, 0.0])
    if shape == "cylinder":
        return np.array([d["radius"] * k, d["length"] * k / 2, 0.0])
    return np.array([d["x"] * k / 2, d["y"] * k / 2, d["z"] * k / 2])


def width(shape: str, size: str, scale: float = 1.0) -> float:
    """The object's grasp width, m: its diameter (sphere, capsule, cylinder) or the box's x side
    (6.6 cm at large, the can's diameter)."""
    return float(2 * half_sizes(shape, size, scale)[0])


def lowest_point(xp, shape: str, z, rot_zz, half):
    """Height of the object's lowest point from its centre height and orientation.

    Args:
      shape: object shape (static).
      z: centre height, m.
      rot_zz: the world-z components of the object's local axes, [..., 3] (row 2 of its
        rotation matrix, `quat_zrow`).
      half: [..., 3] the object's half extents.
    """
    if shape == "sphere":
        return z - half[..., 0]
    if shape == "box":
        return z - xp.sum(xp.abs(rot_zz) * half, axis=-1)
    c = xp.abs(rot_zz[..., 2])  # |cos| of the long axis against vertical
    r, h = half[..., 0], half[..., 1]
    if shape == "capsule":
        return z - h * c - r
    # cylinder: rim point
    return z - h * c - r * xp.sqrt(xp.maximum(1.0 - c * c, 0.0))


def quat_zrow(xp, quat):
    """Row 2 of the rotation matrix of unit quaternions [..., 4] (wxyz): the world-z
    components of the body's local x, y, z axes."""
    w, x, y, z = quat[..., 0], quat[..., 1], quat[..., 2], quat[..., 3]
    return xp.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)


def _rot_x_zrow(xp, angle):
    s, c = xp.sin(angle), xp.cos(angle)
    return xp.stack([xp.zeros_like(s), s, c], -1)  # row 2 of Rx(angle)


def top(xp, shape: str, half, angle):
    """Height of the object's highest point when it stands on the ground turned by `angle`
    about world x, m. The shapes are centrally symmetric, so the top is twice the centre
    height (angle [...], half [..., 3])."""
    zero = xp.zeros_like(xp.sin(angle))
    return -2.0 * lowest_point(xp, shape, zero, _rot_x_zrow(xp, angle), half)


def start_pose(xp, shape: str, angle, offset, half):
    """Start pose of the object in a sample: qpos[..., 7] (centre xyz, quaternion wxyz).

    Rotated by `angle` about world x, centred under the palm plus `offset` (x, y), lowest point
    on the ground.
    """
    s = xp.sin(angle)
    z = -lowest_point(xp, shape, xp.zeros_like(s), _rot_x_zrow(xp, angle), half)
    quat = xp.stack([xp.cos(angle / 2), xp.sin(angle / 2), xp.zeros_like(s), xp.zeros_like(s)],
                    -1)
    return xp.concatenate([offset, z[..., None], quat], -1)


def palm_gap(cfg: Config) -> float:
    """Gap between the palm's underside and the object's top at the start, m (ours).

    The same in every sample: the palm starts that far above the top of the object *in its
    sample pose*. Two rules (`world.gap_rule`, docs/physics.md):
    - "width": gap = max(gap_min, gap_factor x object width). With gap_factor 1.6, a large
      sphere is reachable only by three-block fingers, a medium one best by mixed two- and
      three-block fingers and a small one by shorter fingers, the morphologies the thesis
      evolved (15, 12 and 8 blocks): the rule was chosen with the thesis's answer in view.
    - "fixed": gap = gap_fixed for every shape and size, a rule that knows no answer.
    """
    return _gap(cfg, width(cfg.object.shape, cfg.object.size))


def _gap(cfg: Config, object_width: float) -> float:
    w = cfg.world
    if w.gap_rule == "fixed":
        return w.gap_fixed
    return max(w.gap_min, w.gap_factor * object_width)


def compiled_size(cfg: Config) -> str:
    """The object size a superset model is compiled with: 'large' for every shape that scales
    at run time, the configured size for a mesh. Other sizes are the compiled object scaled
    through batchable fields, so one compiled rollout serves all three sizes and a run's numbers
    do not depend on whether it was batched with other sizes."""
    return "large" if scales_at_run_time(cfg.object.shape) else cfg.object.size


def size_scale(cfg: Config) -> float:
    """Scale that turns the compiled object into the configured size."""
    return SIZE_FACTOR[cfg.object.size] / SIZE_FACTOR[compiled_size(cfg)]


def palm_start_height(cfg: Config) -> float:
    """Reference height of the palm's underside (slide at 0), the same for every size of a
    shape: the gap above the compiled object standing upright. A sample starts the slide at
    `slide_start`, so the palm is `palm_gap` above the object's top in its pose."""
    size = compiled_size(cfg)
    h = half_sizes(cfg.object.shape, size)
    return float(top(np, cfg.object.shape, h, np.float64(0.0))) + _gap(cfg, 2 * h[0])


def slide_start(xp, shape: str, angle, half, palm_height: float, gap):
    """Slide position at the start of a sample, m: the palm's underside `gap` above the top of
    the object in this pose (`palm_gap`), relative to the slide's zero (`palm_start_height`)."""
    return top(xp, shape, half, angle) + gap - palm_height
