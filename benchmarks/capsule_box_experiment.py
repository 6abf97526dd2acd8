"""An experiment (benchmarks/NOTES.md section 15): MuJoCo C's capsule-box contacts for MJX's
JAX backend, in place of MJX 3.17's `capsule_convex`.

MJX 3.17 collides a capsule with a box through its generic `capsule_convex`, which at some
poses reports a capsule touching a box as 13-15 mm away (`tests/test_mjx_capsule_box.py`).
`capsule_box_c` is a JAX port of MuJoCo C's routine, after MuJoCo Warp's port of it
(`mujoco_warp/_src/collision_primitive_core.py`: `capsule_box`, `sphere_box`): the segment
point closest to the box (both capsule ends against the faces, the segment against the 12
edges), then a second point along the segment by C's rules, each collided as a sphere. On 300
random poses it gives C's two contacts to 1e-5 mm. `install()` puts it into MJX's collision
table for (capsule, box) pairs, 2 contacts a pair as before.

It makes the JAX backend's contacts MuJoCo C's, but not its tilted-capsule grasp (it still
drops it), and over 34 capsule worlds it agreed with C's classes no better than MJX as it is
(82% against 88%). So the package does not use it.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

_MINVAL = 1e-15
_MAXVAL = 1e10


def _safe_div(x, y):
    return x / jnp.where(y != 0.0, y, _MINVAL)


def sphere_box(center, radius, box_half):
    """C's sphere-box, box frame: (dist, pos, normal from the sphere to the box)."""
    clamped = jnp.clip(center, -box_half, box_half)
    diff = clamped - center
    dist = jnp.linalg.norm(diff)
    cdir = diff / jnp.where(dist > _MINVAL, dist, 1.0)
    face = jnp.abs(jnp.stack([-box_half, box_half], 1).reshape(-1) - jnp.repeat(center, 2))
    k = jnp.argmin(face)  # faces -x, +x, -y, +y, -z, +z; first minimum, as C
    closest = face[k]
    nearest = jnp.zeros(3).at[k // 2].set(jnp.where(k % 2 == 1, -1.0, 1.0))
    inside = dist <= _MINVAL
    pos = jnp.where(inside, center + nearest * (radius - closest) / 2.0,
                    0.5 * (clamped + center + cdir * radius))
    normal = jnp.where(inside, nearest, cdir)
    d = jnp.where(inside, -closest - radius, dist - radius)
    return d, pos, normal


def capsule_box_c(cap_pos, cap_mat, cap_size, box_pos, box_mat, box_half):
    """(dist [2], pos [2, 3], normal [2, 3]), world frame, normal from the capsule to the box,
    by C's algorithm: the closest point of the segment, then a second point along it."""
    radius, hl = cap_size[0], cap_size[1]
    pos = box_mat.T @ (cap_pos - box_pos)
    axis = box_mat.T @ cap_mat[:, 2]
    half = axis * hl
    bits = (half > 0.0).astype(jnp.int32)
    axisdir = bits[0] + 2 * bits[1] + 4 * bits[2]
    best = jnp.float32(1e32)
    segpos = jnp.float32(-12.0)
    boxpos = jnp.float32(0.0)
    cltype = jnp.int32(-4)
    clface = jnp.int32(-12)
    clcorner = jnp.int32(-123)
    cledge = jnp.int32(-123)
    # faces: one capsule end closest to a face of the box
    for i in (-1, 1):
        tip = pos + i * half
        out = (tip < -box_half) | (tip > box_half)
        n_out = jnp.sum(out)
        ax_out = jnp.where(jnp.any(out), 2 - jnp.argmax(out[::-1]), -1)  # last axis out
        d = jnp.sum((jnp.clip(tip, -box_half, box_half) - tip) ** 2)
        take = (n_out <= 1) & (d < best)
        best = jnp.where(take, d, best)
        segpos = jnp.where(take, float(i), segpos)
        cltype = jnp.where(take, -2 + i, cltype)
        clface = jnp.where(take, ax_out, clface)
    # edges: the segment closest to an edge of the box
    for i in range(8):
        for j in range(3):
            if i & (1 << j):
                continue
            corner = jnp.array([1.0 if i & 1 else -1.0, 1.0 if i & 2 else -1.0,
                                1.0 if i & 4 else -1.0]) * box_half
            corner = corner.at[j].set(0.0)
            dif = corner - pos
            u = -box_half[j] * dif[j]
            v = jnp.dot(half, dif)
            ma = box_half[j] * box_half[j]
            mb = -box_half[j] * half[j]
            mc = hl * hl
            det = ma * mc - mb * mb
            ok = jnp.abs(det) >= _MINVAL
            idet = 1.0 / jnp.where(ok, det, 1.0)
            x1 = (mc * u - mb * v) * idet
            x2 = (ma * v - mb * u) * idet
            s1, s2 = jnp.int32(1), jnp.int32(1)
            hi1, lo1 = x1 > 1, x1 < -1
            x2 = jnp.where(hi1, _safe_div(v - mb, mc), jnp.where(lo1, _safe_div(v + mb, mc), x2))
            s1 = jnp.where(hi1, 2, jnp.where(lo1, 0, s1))
            x1 = jnp.where(hi1, 1.0, jnp.where(lo1, -1.0, x1))
            hi2, lo2 = x2 > 1.0, x2 < -1.0
            over2 = hi2 | lo2
            x1b = jnp.where(hi2, _safe_div(u - mb, ma), _safe_div(u + mb, ma))
            s2 = jnp.where(hi2, 2, jnp.where(lo2, 0, s2))
            x2 = jnp.where(hi2, 1.0, jnp.where(lo2, -1.0, x2))
            s1 = jnp.where(over2, jnp.where(x1b > 1, 2, jnp.where(x1b < -1, 0, s1)), s1)
            x1 = jnp.where(over2, jnp.clip(x1b, -1.0, 1.0), x1)
            dif = dif - half * x2
            dif = dif.at[j].add(box_half[j] * x1)
            ct = s1 * 3 + s2
            dsq = jnp.sum(dif * dif)
            take = ok & (dsq < best - _MINVAL)
            best = jnp.where(take, dsq, best)
            segpos = jnp.where(take, x2, segpos)
            boxpos = jnp.where(take, x1, boxpos)
            clcorner = jnp.where(take, i + (1 << j) * (ct // 6), clcorner)
            cledge = jnp.where(take, j, cledge)
            cltype = jnp.where(take, ct, cltype)
    absh = jnp.abs(half)
    second = jnp.float32(-4.0)
    # the closest point is at a corner of the box
    c1 = jnp.bitwise_xor(axisdir, clcorner)
    flip = ~((c1 == 1) | (c1 == 2) | (c1 == 4))
    mul = jnp.where(flip, -1.0, 1.0)
    c1f = jnp.where(flip, 7 - c1, c1)
    ax = jnp.where(c1f == 1, 0, jnp.where(c1f == 2, 1, 2))
    ax1, ax2 = (ax + 1) % 3, (ax + 2) % 3
    along_edge = axis[ax] ** 2 > 0.5
    m_edge = 2.0 * _safe_div(box_half[ax], absh[ax])
    m_face = 2.0 * jnp.minimum(_safe_div(box_half[ax1], absh[ax1]),
                               _safe_div(box_half[ax2], absh[ax2]))
    sec_corner = mul * jnp.where(along_edge, jnp.minimum(1.0 - mul * segpos, m_edge),
                                 -jnp.minimum(1.0 + mul * segpos, m_face))
    corner_case = (cltype >= 0) & (cltype // 3 != 1) & (c1 != 0) & (c1 != 7)
    second = jnp.where(corner_case, sec_corner, second)
    # the closest point is along an edge of the box
    c1e = jnp.bitwise_and(jnp.bitwise_xor(axisdir, clcorner),
                          7 - jnp.left_shift(1, jnp.maximum(cledge, 0)))
    axe = jnp.maximum(cledge, 0)
    e_ax1, e_ax2 = (axe + 1) % 3, (axe + 2) % 3
    e_ax1 = jnp.where(jnp.abs(axis[e_ax1]) > jnp.abs(axis[e_ax2]), e_ax2, e_ax1)
    e_ax2 = 3 - axe - e_ax1
    up = jnp.bitwise_and(c1e, jnp.left_shift(1, e_ax2)) != 0
    mul_e = jnp.where(up, 1.0, -1.0)
    sec_e = jnp.where(up, 1.0 - segpos, 1.0 + segpos)
    sec_e = jnp.minimum(2.0 * _safe_div(box_half[e_ax2], absh[e_ax2]), sec_e)
    same = (jnp.bitwise_and(axisdir, jnp.left_shift(1, axe)) != 0) == up
    e2 = jnp.where(same, 1.0 - boxpos, 1.0 + boxpos)
    sec_e = mul_e * jnp.minimum(box_half[axe] * _safe_div(e2, absh[axe]), sec_e)
    edge_case = (cltype >= 0) & (cltype // 3 == 1) & ((c1e == 1) | (c1e == 2) | (c1e == 4))
    second = jnp.where(edge_case, sec_e, second)
    # a capsule end is closest to a face of the box
    mul_f = jnp.where(cltype == -3, 1.0, -1.0)
    tmp1 = pos - half * mul_f
    sec_f = jnp.float32(2.0)
    for i in range(3):
        ha_r = _safe_div(mul_f, half[i])
        for bound in (box_half[i], -box_half[i]):
            e1 = (bound - tmp1[i]) * ha_r
            sec_f = jnp.where((i != clface) & (e1 > 0) & (e1 < sec_f), e1, sec_f)
    face_case = (cltype < 0) & (cltype > -4) & (clface != -1)
    second = jnp.where(face_case, sec_f * mul_f, second)
    valid = cltype != -4
    d1, p1, n1 = sphere_box(pos + half * segpos, radius, box_half)
    d2, p2, n2 = sphere_box(pos + half * (second + segpos), radius, box_half)
    d2 = jnp.where(second > -3, d2, _MAXVAL)
    dist = jnp.where(valid, jnp.stack([d1, d2]), _MAXVAL)
    pos_w = jnp.stack([p1, p2]) @ box_mat.T + box_pos
    normal = jnp.stack([n1, n2]) @ box_mat.T
    return dist, pos_w, normal


def install() -> None:
    """Use capsule_box_c for MJX's (capsule, box) pairs, from now on in this process."""
    from mujoco.mjx._src import collision_driver, math
    from mujoco.mjx._src.collision_primitive import collider
    from mujoco.mjx._src.types import GeomType

    @collider(ncon=2)
    def capsule_box(cap, box):
        dist, pos, n = capsule_box_c(cap.pos, cap.mat, cap.size, box.pos, box.mat, box.size)
        return dist, pos, jax.vmap(math.make_frame)(n)

    collision_driver._COLLISION_FUNC[(GeomType.CAPSULE, GeomType.BOX)] = capsule_box


if __name__ == "__main__":
    # python benchmarks/capsule_box_experiment.py [N]: capsule_box_c against MuJoCo C on N
    # random capsule-box poses (contacts within a 5 cm margin)
    import sys

    import mujoco
    import numpy as np

    n = int(sys.argv[1]) if len(sys.argv) > 1 else 300
    rng = np.random.default_rng(1)
    fn = jax.jit(capsule_box_c)
    worst = np.zeros(4)  # first dist, first pos, second dist, second pos (m)
    counts = {1: 0, 2: 0}
    for _ in range(n):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        p = rng.normal(size=3)
        p *= 0.055 / np.linalg.norm(p)
        xml = f"""<mujoco><worldbody>
<geom name="c" type="capsule" size="0.033 0.028" pos="{' '.join(f'{v:.6f}' for v in p)}"
      quat="{' '.join(f'{v:.6f}' for v in q)}"/>
<body><joint type="slide"/><geom name="b" type="box" size="0.014 0.0075 0.041"/></body>
</worldbody><contact><pair geom1="c" geom2="b" margin="0.05"/></contact></mujoco>"""
        m = mujoco.MjModel.from_xml_string(xml)
        d = mujoco.MjData(m)
        mujoco.mj_forward(m, d)
        if d.ncon == 0:
            continue
        counts[d.ncon] += 1
        dist, pos, _ = fn(*(jnp.asarray(x, jnp.float32) for x in (
            d.geom_xpos[0], d.geom_xmat[0].reshape(3, 3), m.geom_size[0], d.geom_xpos[1],
            d.geom_xmat[1].reshape(3, 3), m.geom_size[1])))
        for k in range(d.ncon):
            worst[2 * k] = max(worst[2 * k], abs(float(dist[k]) - d.contact[k].dist))
            worst[2 * k + 1] = max(worst[2 * k + 1],
                                   float(np.linalg.norm(np.asarray(pos[k]) - d.contact[k].pos)))
        if d.ncon == 1 and float(dist[1]) < 0.05:
            print("C has one contact where the port has two within the margin")
    print(f"{n} poses, C gave one contact in {counts[1]}, two in {counts[2]}; largest "
          f"differences: first contact {1e3 * worst[0]:.1e} mm in distance, "
          f"{1e3 * worst[1]:.1e} mm in position; second {1e3 * worst[2]:.1e} mm, "
          f"{1e3 * worst[3]:.1e} mm")
