"""Two corrections to MJX's JAX backend (3.17, and 4.1.0 still) so that it simulates our grasps
as MuJoCo C does.

`install()` (called by the `mjx` backend, `backends/mjx.py`, only; MuJoCo C and MuJoCo Warp
are untouched) puts both into MJX, once per process.

**1. Saturated actuators in `implicitfast`.** MuJoCo C's `mjd_actuator_vel` (engine_derivative.c)
skips every actuator whose force is at its `forcerange` bound: a clamped force does not vary
with velocity, so its `-kv` does not belong in the implicit matrix `M - dt qDeriv`. MuJoCo Warp
does the same. MJX 3.17's JAX backend (`mjx/_src/derivative.py: deriv_smooth_vel`) adds every
actuator's velocity gain whatever its force.

Our finger servos are velocity servos (kv 0.5 N m s/rad) capped at 0.156 / depth N m, so they
are saturated whenever a finger is pushed to a hinge limit or presses on the object. There the
JAX backend gave each hinge an implicit damping of dt kv = 4.5e-4 kg m^2, about ten times the
block's own inertia (~4e-5 kg m^2 with armature): its fingers answered contact impulses as if
anchored by a damper the physics does not have, and threw the sphere on grasps MuJoCo C holds
(benchmarks/NOTES.md section 20: 56 of 64 C-stable medium-sphere worlds agreed with C, 64 of 64
with this). `deriv_smooth_vel` is MJX's function with the C rule.

**2. Capsule-box contacts.** MJX 3.17 collides a capsule with a box (our capsule object against
the finger blocks) through its generic `capsule_convex`, which at tilted poses puts a block
that C has touching the capsule 13-15 mm away (tests/test_mjx_capsule_box.py; NOTES section
15: in 28 and 42 of 77 sampled periods of the `medium_sphere` grasp at 45 and 135 deg).
`capsule_box_c` is a JAX port of MuJoCo C's capsule-box routine, after MuJoCo Warp's port of it
(`mujoco_warp/_src/collision_primitive_core.py`: `capsule_box`, `sphere_box`): the segment point
closest to the box (both capsule ends against the faces, the segment against the 12 edges), then
a second point along the segment by C's rules, each collided as a sphere. It gives C's two
contacts to 1e-5 mm on 300 random poses (NOTES 15; tests/test_mjx_capsule_box.py checks 1e-4 mm
on 200 and the grasp's pose), and replaces MJX's entry for (capsule, box) in
`collision_driver._COLLISION_FUNC`, 2 contacts a pair as before.

Each alone leaves a disagreement that both together remove. The large capsule with the
`medium_sphere` hand at 0, 45, 90 and 135 deg: MJX as it is held, failed, held, failed; with
correction 1 only, held at the first three and failed at 135; with correction 2 only, held,
dropped, held, failed; with both it holds at all four, as MuJoCo C and Warp do (NOTES sections
15, 20, 21; tests/test_physics_mjx.py). On 32 random hands with the large capsule at 135 deg,
30 of 30 C-stable worlds get C's outcome class with both, 27 of 30 with correction 1 only
(benchmarks/agreement.py; NOTES 21).

Both swap private MJX functions: `MJX_DERIV_SMOOTH_VEL` and `MJX_CAPSULE_BOX` keep MJX's own
(tests check that they still differ from C, so the corrections can go once MJX is fixed).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

ENABLED = True  # False before the first rollout is built: MJX as it is (the A/B baseline)
CAPSULE_BOX = True  # False before the first rollout is built: correction 1 only
_installed = False
MJX_DERIV_SMOOTH_VEL = None  # MJX's own function, once `install` replaced it
MJX_CAPSULE_BOX = None  # MJX's own (capsule, box) collider, once `install` replaced it

_MINVAL = 1e-15
_MAXVAL = 1e10


def _safe_div(x, y):
    """x / y, with y = 0 read as 1e-15 (as MuJoCo Warp's port)."""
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


def deriv_smooth_vel(m, d):
    """MJX's `deriv_smooth_vel` (d qfrc_smooth / d qvel for `implicitfast`), with MuJoCo C's rule
    that an actuator whose force is clamped by its forcerange contributes nothing."""
    from mujoco.mjx._src.types import BiasType, DisableBit, DynType, GainType

    qderiv = None
    if not m.opt.disableflags & DisableBit.ACTUATION:
        affine_bias = m.actuator_biastype == BiasType.AFFINE
        bias_vel = m.actuator_biasprm[:, 2] * affine_bias
        affine_gain = m.actuator_gaintype == GainType.AFFINE
        gain_vel = m.actuator_gainprm[:, 2] * affine_gain
        ctrl = d.ctrl.at[m.actuator_dyntype != DynType.NONE].set(d.act)
        vel = bias_vel + gain_vel * ctrl
        force = d.actuator_force
        lo, hi = m.actuator_forcerange[:, 0], m.actuator_forcerange[:, 1]
        clamped = m.actuator_forcelimited & ((force <= lo) | (force >= hi))
        vel = jnp.where(clamped, 0.0, vel)
        qderiv = d._impl.actuator_moment.T @ jax.vmap(jnp.multiply)(
            d._impl.actuator_moment, vel)
    if not m.opt.disableflags & DisableBit.DAMPER:
        damping = -jnp.diag(m.dof_damping)
        qderiv = damping if qderiv is None else qderiv + damping
        if m.ntendon:
            qderiv -= d._impl.ten_J.T @ jnp.diag(m.tendon_damping) @ d._impl.ten_J
    if (not m.opt.disableflags & (DisableBit.DAMPER | DisableBit.SPRING)
            and m.opt._impl.has_fluid_params):
        raise NotImplementedError("fluid drag not supported for implicitfast")
    return qderiv


@functools.cache
def capsule_box_collider():
    """`capsule_box_c` as an entry of MJX's collision table (`collision_driver._COLLISION_FUNC`):
    per pair of geoms, 2 contacts with their frames."""
    from mujoco.mjx._src import math
    from mujoco.mjx._src.collision_primitive import collider

    @collider(ncon=2)
    def capsule_box(cap, box):
        dist, pos, n = capsule_box_c(cap.pos, cap.mat, cap.size, box.pos, box.mat, box.size)
        return dist, pos, jax.vmap(math.make_frame)(n)

    return capsule_box


def install() -> None:
    """Makes MJX's JAX backend use `deriv_smooth_vel` and (unless `CAPSULE_BOX` is False)
    `capsule_box_c` from now on (once per process; a function traced before keeps what it
    traced)."""
    global _installed, MJX_DERIV_SMOOTH_VEL, MJX_CAPSULE_BOX
    if _installed or not ENABLED:
        return
    from mujoco.mjx._src import collision_driver, derivative
    from mujoco.mjx._src.types import GeomType

    MJX_DERIV_SMOOTH_VEL = derivative.deriv_smooth_vel
    derivative.deriv_smooth_vel = deriv_smooth_vel
    if CAPSULE_BOX:
        key = (GeomType.CAPSULE, GeomType.BOX)
        MJX_CAPSULE_BOX = collision_driver._COLLISION_FUNC[key]
        collision_driver._COLLISION_FUNC[key] = capsule_box_collider()
    _installed = True
