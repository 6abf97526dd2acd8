"""An experiment (NOTES section 15): capsule-box contacts for MJX's JAX backend in place of
MJX 3.17's `capsule_convex`. It matches MuJoCo C's contacts but did not make the JAX backend
hold the tilted capsule, so the package does not use it.

MJX 3.17 collides a capsule with a box through its generic `capsule_convex`, which at some
poses reports a capsule touching a box as 13-15 mm away (`tests/test_mjx_capsule_box.py`,
benchmarks/NOTES.md section 15): the finger blocks then slip off a tilted capsule that MuJoCo C
and MuJoCo Warp hold. This module computes the pair from the box's signed distance instead:

- The signed distance of a box is convex, so along the capsule's segment it has one minimum,
  found by a golden-section search (`SEARCH_STEPS` steps, fixed, so it vmaps and jits).
- Contact 1 is at that minimum. Contact 2 is the point farthest from it towards the far end
  that is still over the box (outside its extent along one axis at most), of `SECOND_SAMPLES`
  tried, as MuJoCo C picks its second point ("the farthest point of the capsule above the
  box"); contact 1 again where there is none.
- Distance is the box's signed distance at the point less the capsule's radius; the normal
  (from the capsule to the box, MuJoCo's geom1 -> geom2) is minus the signed distance's
  gradient; the position is midway between the two surfaces.

`install()` puts it into MJX's collision table for (capsule, box) pairs, with the same number
of contacts (2) per pair. MuJoCo Warp has its own capsule-box routine (a port of C's).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

SEARCH_STEPS = 32  # golden-section steps: the bracket shrinks to 0.618^32 ~ 2e-7 of the segment
SECOND_SAMPLES = 33  # points tried along the segment for the second contact
_GOLD = 0.6180339887498949


def box_sdf(p: jax.Array, half: jax.Array) -> jax.Array:
    """Signed distance from point p (box frame) to a box of half sizes `half`."""
    q = jnp.abs(p) - half
    return jnp.linalg.norm(jnp.maximum(q, 0.0)) + jnp.minimum(jnp.max(q), 0.0)


def box_sdf_normal(p: jax.Array, half: jax.Array) -> jax.Array:
    """Unit outward normal of the box's signed distance at p (box frame)."""
    sign = jnp.where(p >= 0.0, 1.0, -1.0)
    q = jnp.abs(p) - half
    outside = jnp.maximum(q, 0.0) * sign
    inside = jnp.zeros(3).at[jnp.argmax(q)].set(1.0) * sign
    n = jnp.where(jnp.max(q) > 0.0, outside, inside)
    return n / jnp.maximum(jnp.linalg.norm(n), 1e-12)


def _min_along_segment(a: jax.Array, b: jax.Array, half: jax.Array) -> jax.Array:
    """The t in [0, 1] where box_sdf(a + t (b - a)) is smallest (golden-section search)."""
    f = lambda t: box_sdf(a + t * (b - a), half)  # noqa: E731

    def step(_, lo_hi):
        lo, hi = lo_hi
        x1 = hi - _GOLD * (hi - lo)
        x2 = lo + _GOLD * (hi - lo)
        left = f(x1) < f(x2)
        return jnp.where(left, lo, x1), jnp.where(left, x2, hi)

    lo, hi = jax.lax.fori_loop(0, SEARCH_STEPS, step, (jnp.float32(0.0), jnp.float32(1.0)))
    return 0.5 * (lo + hi)


def capsule_box_contacts(cap_pos, cap_mat, cap_size, box_pos, box_mat, box_half):
    """(dist [2], pos [2, 3], normal [2, 3]) for a capsule (radius, half-length) and a box,
    world frame; the normal points from the capsule to the box."""
    axis = cap_mat[:, 2] * cap_size[1]
    a = box_mat.T @ (cap_pos - axis - box_pos)  # segment ends in the box frame
    b = box_mat.T @ (cap_pos + axis - box_pos)
    t = _min_along_segment(a, b, box_half)
    far = jnp.where(t < 0.5, 1.0, 0.0)
    # contact 2: the point farthest from contact 1 towards the far end that is still over the
    # box (outside it along one axis at most), as MuJoCo C's capsule-box picks its second point
    cand = t + (far - t) * jnp.linspace(1.0, 0.0, SECOND_SAMPLES)
    pc = a[None] + cand[:, None] * (b - a)[None]
    over = jnp.sum(jnp.abs(pc) > box_half[None], axis=1) <= 1
    t2 = cand[jnp.argmax(over)]
    ts = jnp.stack([t, jnp.where(jnp.any(over[:-1]), t2, t)])
    pts = a[None] + ts[:, None] * (b - a)[None]
    sdf = jax.vmap(box_sdf, in_axes=(0, None))(pts, box_half)
    n_box = jax.vmap(box_sdf_normal, in_axes=(0, None))(pts, box_half)
    radius = cap_size[0]
    dist = sdf - radius
    pos_box = pts - n_box * (radius + 0.5 * dist)[:, None]
    pos = pos_box @ box_mat.T + box_pos
    normal = -(n_box @ box_mat.T)
    return dist, pos, normal


def install() -> None:
    """Use capsule_box_contacts for MJX's (capsule, box) pairs (idempotent)."""
    from mujoco.mjx._src import collision_driver, math
    from mujoco.mjx._src.collision_primitive import collider
    from mujoco.mjx._src.types import GeomType

    key = (GeomType.CAPSULE, GeomType.BOX)
    if getattr(collision_driver._COLLISION_FUNC[key], "_mjx_gripper", False):
        return

    @collider(ncon=2)
    def capsule_box(cap, box):
        dist, pos, n = capsule_box_contacts(cap.pos, cap.mat, cap.size, box.pos, box.mat,
                                            box.size)
        return dist, pos, jax.vmap(math.make_frame)(n)

    capsule_box._mjx_gripper = True
    collision_driver._COLLISION_FUNC[key] = capsule_box
