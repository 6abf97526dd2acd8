"""Genome -> model: one hand applied to the superset scene by setting batchable fields only.

Why this approach (MJX 3.17, JAX backend; checked in `mujoco/mjx/_src/types.py`): a model field
typed `jax.Array` may differ per world under `jax.vmap` without recompiling; `np.ndarray` fields
(geom types, contype/conaffinity, pair lists, joint limits on/off) are static and would force a
recompile. So the set of bodies, joints, actuators and contact pairs is fixed (the superset), and
a genome only changes:

- `body_pos` (a deeper block hinges at its parent's end), `geom_size`, `geom_pos`, `geom_rbound`,
  `geom_aabb` (MJX builds box vertices from `geom_size` at run time; MuJoCo C's bounding tests
  read rbound/aabb, so they are kept consistent);
- `body_mass`, `body_inertia`, `body_ipos` (solid-box inertia of the block);
- `actuator_gear` (0 for an inactive block: no torque, no implicit servo damping);
- `pair_margin` of the block's pairs (with the object, the ground, the palm and other blocks):
  -1 m for an inactive block, so its contacts are never active (a contact counts only where
  distance < margin);
- `dof_damping`: the thesis profile's world damping of the hinges, the slide and the object
  (`ode.dof_damping`; equal to the compiled model's where `physics.linear_damping` and
  `angular_damping` are 0);
- the derived fields MuJoCo computes at compile time from masses and geometry
  (`body_subtreemass`, `body_invweight0`, `dof_invweight0`), recomputed here in JAX
  (`set_const`): without them contact and limit softness would belong to the superset, not to
  the hand (docs/physics.md, "Prototype measurements": 18% to 100x errors in accelerations).

An inactive block is parked: 1 mm cube (its geom `PARK_DROP` below its hinge, its mass on
it), mass 1e-9 kg, inertia 1e-12, no actuator force, contacts disabled. With the hinge armature
it keeps, it neither touches anything nor changes the active blocks' dynamics
(tests/test_inertness.py measures it).

`hand_fields` is written against an array module `xp`, so the MuJoCo C backend builds its
per-hand `MjModel`s from exactly the same numbers.
"""

from __future__ import annotations

import copy
from typing import Any

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from . import objects
from .arrays import set_rows as _set
from .config import Config
from .ode import dof_damping
from .scene import SceneIndex
from .types import MAX_DEPTH, N_SLOTS

PARK_SIZE = 5e-4  # m, half size of a parked (inactive) block
PARK_MASS = 1e-9  # kg
PARK_INERTIA = 1e-12  # kg m^2
OFF_MARGIN = -1.0  # m, pair margin of an inactive block: never in contact
PARK_DROP = 0.5  # m, a parked block's geom hangs this far below its hinge: MuJoCo's convex
# collider (a block against the palm's mesh) reports a penetrating pair whatever its margin, and
# a parked block on the rim would be inside the palm

GENOME_FIELDS = (
    "body_pos", "body_mass", "body_inertia", "body_ipos", "geom_size", "geom_pos",
    "geom_rbound", "geom_aabb", "actuator_gear", "pair_margin", "dof_damping",
)
DERIVED_FIELDS = ("body_subtreemass", "body_invweight0", "dof_invweight0")
OBJECT_FIELDS = ("geom_size", "geom_rbound", "geom_aabb", "body_inertia")


def hand_fields(xp, base: dict[str, Any], active, length, height, cfg: Config,
                idx: SceneIndex) -> dict[str, Any]:
    """The genome-dependent model fields for one hand.

    Args:
      xp: numpy or jax.numpy.
      base: the superset model's fields named in GENOME_FIELDS (arrays of the model's shapes).
      active: bool[5, 3]; length, height: float[5, 3], m (any values where inactive).
      cfg, idx: the config and scene indices the superset was built from.

    Returns:
      dict field -> array, same shapes as `base`.
    """
    w = cfg.world
    a = xp.reshape(active, (-1,))
    act3 = a[:, None]
    ln = xp.reshape(length, (-1,))
    ht = xp.reshape(height, (-1,))
    hw = w.block_width / 2
    half = xp.stack([ht / 2, xp.full_like(ht, hw), ln / 2], -1)
    half = xp.where(act3, half, PARK_SIZE)
    gpos = xp.where(act3, xp.stack([-ht / 2, xp.zeros_like(ht), -ln / 2], -1), 0.0)
    full = 2 * half
    m_block = xp.where(a, w.block_mass, PARK_MASS)
    sq = full * full
    inertia = m_block[:, None] / 12.0 * xp.stack(
        [sq[:, 1] + sq[:, 2], sq[:, 0] + sq[:, 2], sq[:, 0] + sq[:, 1]], -1)
    inertia = xp.where(act3, inertia, PARK_INERTIA)

    # hinge positions: depth 0 on the rim (static), deeper at the parent's end (an inactive
    # parent has length 0 here, so a parked chain folds onto its first hinge)
    a2 = xp.reshape(a, (N_SLOTS, MAX_DEPTH))
    ln2 = xp.where(a2, xp.reshape(ln, (N_SLOTS, MAX_DEPTH)), 0.0)[:, :-1]
    child = xp.stack([xp.zeros_like(ln2), xp.zeros_like(ln2), -ln2], -1)
    rim = xp.broadcast_to(xp.asarray(idx.slot_pos, dtype=child.dtype)[:, None, :],
                          (N_SLOTS, 1, 3))
    bpos = xp.reshape(xp.concatenate([rim, child], 1), (-1, 3))

    bodies = idx.block_body.reshape(-1)
    geoms = idx.block_geom.reshape(-1)
    acts = idx.block_actuator.reshape(-1)
    out = {
        "body_pos": _set(xp, base["body_pos"], bodies, bpos),
        "body_mass": _set(xp, base["body_mass"], bodies, m_block),
        "body_inertia": _set(xp, base["body_inertia"], bodies, inertia),
        "body_ipos": _set(xp, base["body_ipos"], bodies, gpos),
        "geom_size": _set(xp, base["geom_size"], geoms, half),
        "geom_pos": _set(xp, base["geom_pos"], geoms,
                         xp.where(act3, gpos, xp.asarray([0.0, 0.0, -PARK_DROP], gpos.dtype))),
        "geom_rbound": _set(xp, base["geom_rbound"], geoms, xp.sqrt(xp.sum(half * half, -1))),
        "geom_aabb": _set(xp, base["geom_aabb"], geoms,
                          xp.concatenate([xp.zeros_like(half), half], -1)),
    }
    if (idx.tip_geom >= 0).all():  # fingertip sphere: radius width/2, at the block's far end
        tips = idx.tip_geom.reshape(-1)
        r = xp.where(a, hw, PARK_SIZE)
        tip_pos = xp.where(act3, xp.stack([-ht / 2, xp.zeros_like(ht), -ln + hw], -1), 0.0)
        rr = xp.stack([r, xp.zeros_like(r), xp.zeros_like(r)], -1)
        out["geom_size"] = _set(xp, out["geom_size"], tips, rr)
        out["geom_pos"] = _set(xp, out["geom_pos"], tips, tip_pos)
        out["geom_rbound"] = _set(xp, out["geom_rbound"], tips, r)
        out["geom_aabb"] = _set(xp, out["geom_aabb"], tips, xp.concatenate(
            [xp.zeros_like(rr), xp.stack([r, r, r], -1)], -1))
    gear = base["actuator_gear"]
    out["actuator_gear"] = _set(xp, gear, (acts, 0), xp.where(a, 1.0, 0.0).astype(gear.dtype))
    margin = xp.where(a, 0.0, OFF_MARGIN)
    pm = _set(xp, base["pair_margin"], idx.pair_object_block.reshape(-1), margin)
    if (idx.pair_block_ground >= 0).all():
        pm = _set(xp, pm, idx.pair_block_ground.reshape(-1), margin)
    if len(idx.pair_self):  # a self pair is on where both its blocks are (the palm always is)
        b1, b2 = idx.pair_self_blocks[:, 0], idx.pair_self_blocks[:, 1]
        both = a[b1] & xp.where(b2 >= 0, a[xp.maximum(b2, 0)], True)
        pm = _set(xp, pm, idx.pair_self, xp.where(both, 0.0, OFF_MARGIN))
    out["pair_margin"] = pm
    return out


def object_fields(xp, base: dict[str, Any], scale, idx: SceneIndex) -> dict[str, Any]:
    """Object size scaling (mass fixed): geom size, bounds and inertia (~ scale^2).

    Mesh objects (`objects.MESH_SHAPES`) keep their compiled size: mesh vertices are static.
    """
    g, b = idx.object_geom, idx.object_body
    out = dict(base)
    if objects.scales_at_run_time(idx.shape):
        out["geom_size"] = _set(xp, base["geom_size"], g, base["geom_size"][g] * scale)
        out["geom_rbound"] = _set(xp, base["geom_rbound"], g, base["geom_rbound"][g] * scale)
        out["geom_aabb"] = _set(xp, base["geom_aabb"], g, base["geom_aabb"][g] * scale)
        out["body_inertia"] = _set(xp, base["body_inertia"], b,
                                   base["body_inertia"][b] * scale * scale)
    return out


# --------------------------------------------------------------------------- MJX (JAX) side


def set_const(m: mjx.Model) -> mjx.Model:
    """Recomputes mass-dependent derived fields at qpos0 in JAX, as `mj_setConst` does.

    body_subtreemass (sum over the subtree), body_invweight0 (mean translational and
    rotational diagonal of J M^-1 J' at the body's centre of mass; a zero translational part
    takes the rotational one, as MuJoCo 3.17 does), dof_invweight0 (diagonal of M^-1,
    averaged over a free joint's 3 + 3 dofs).
    """
    d = mjx.make_data(m)
    d = d.replace(qpos=m.qpos0)
    d = mjx.kinematics(m, d)
    d = mjx.com_pos(m, d)
    d = mjx.crb(m, d)
    minv = jnp.linalg.inv(mjx.full_m(m, d))

    def body_w(b):
        jacp, jacr = mjx.jac(m, d, d.xipos[b], b)
        jac = jnp.concatenate([jacp, jacr], 1)  # [nv, 6]
        a = jac.T @ minv @ jac
        tran = jnp.trace(a[:3, :3]) / 3
        rot = jnp.trace(a[3:, 3:]) / 3
        tran2 = jnp.where((tran < mujoco.mjMINVAL) & (rot > mujoco.mjMINVAL), rot, tran)
        return jnp.stack([tran2, rot])

    moving = np.array([m.body_dofnum[m.body_weldid[b]] > 0 for b in range(m.nbody)])
    bw = jax.vmap(body_w)(jnp.arange(m.nbody))
    bw = jnp.where(moving[:, None], bw, 0.0)

    diag = jnp.diag(minv)
    dofw = diag
    for j in range(m.njnt):
        if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE:
            a = m.jnt_dofadr[j]
            dofw = dofw.at[a:a + 3].set(jnp.mean(diag[a:a + 3]))
            dofw = dofw.at[a + 3:a + 6].set(jnp.mean(diag[a + 3:a + 6]))

    sub = m.body_mass
    for b in range(m.nbody - 1, 0, -1):
        sub = sub.at[m.body_parentid[b]].add(sub[b])
    return m.replace(body_subtreemass=sub, body_invweight0=bw, dof_invweight0=dofw)


def damping_fields(xp, fields: dict[str, Any], active, length, height, cfg: Config,
                   idx: SceneIndex) -> dict[str, Any]:
    """`fields` with `dof_damping` holding the world damping (ode.py) of this hand and of the
    object at its scaled inertia (`physics.linear_damping`, `angular_damping`; 0 = none)."""
    out = dict(fields)
    out["dof_damping"] = dof_damping(
        xp, fields["dof_damping"], cfg, object_dof=idx.object_dof,
        object_inertia=fields["body_inertia"][idx.object_body], slide_dof=idx.slide_dof,
        block_dof=idx.block_dof.reshape(-1), active=xp.reshape(active, (-1,)),
        length=xp.reshape(length, (-1,)), height=xp.reshape(height, (-1,)))
    return out


def genome_model_fields(xp, base: dict[str, Any], active, length, height, scale, cfg: Config,
                        idx: SceneIndex) -> dict[str, Any]:
    """Every GENOME_FIELDS entry for one hand and object scale (the derived fields excepted)."""
    fields = {**base, **hand_fields(xp, base, active, length, height, cfg, idx)}
    fields = object_fields(xp, fields, scale, idx)
    return damping_fields(xp, fields, active, length, height, cfg, idx)


def apply_genome(m: mjx.Model, active, length, height, scale, cfg: Config,
                 idx: SceneIndex) -> mjx.Model:
    """The superset MJX model with one hand (and an object scale) applied; vmap-able."""
    base = {f: getattr(m, f) for f in GENOME_FIELDS}
    fields = genome_model_fields(jnp, base, active, length, height, scale, cfg, idx)
    return set_const(m.replace(**fields))


def batch_in_axes(m: mjx.Model) -> mjx.Model:
    """vmap in_axes for a model batched by `apply_genome` (genome and derived fields on 0)."""
    axes = jax.tree_util.tree_map(lambda _: None, m)
    return axes.replace(**{f: 0 for f in GENOME_FIELDS + DERIVED_FIELDS})


# ----------------------------------------------------------------------- MuJoCo C side


def apply_genome_c(m: mujoco.MjModel, active, length, height, scale, cfg: Config,
                   idx: SceneIndex) -> mujoco.MjModel:
    """A new MjModel for one hand: same fields as `apply_genome`, then `mj_setConst`."""
    hand = copy.copy(m)  # an independent MjModel (mj_copyModel)
    base = {f: np.array(getattr(m, f)) for f in GENOME_FIELDS}
    fields = genome_model_fields(np, base, np.asarray(active, bool),
                                 np.asarray(length, np.float64),
                                 np.asarray(height, np.float64), float(scale), cfg, idx)
    for name, value in fields.items():
        getattr(hand, name)[...] = value
    mujoco.mj_setConst(hand, mujoco.MjData(hand))
    return hand
