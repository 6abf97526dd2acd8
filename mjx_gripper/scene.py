"""The superset scene (docs/design.md, 'The world'), built with MuJoCo's model-editing API
(`mujoco.MjSpec`).

One model holds everything any hand can be: ground, a static support, the palm on a vertical
slide, all 5 slots x 3 depths = 15 hinged box blocks, and the object of one shape. A genome is
applied later by setting batchable model fields (`model.py`); nothing here depends on a genome.

Axes and signs (see `types.py`): z up, ground z = 0, palm axis x = y = 0. Slot s's frame is the
world frame turned by 72 deg x s about z, so its local x points radially outward; hinges turn
about local +y, positive = inward (closing). At hinge angle 0 a block hangs straight down: it
spans local z in [-length, 0] and local x in [-height, 0] (inside the palm rim), width along y.
A deeper block hinges at the end of its parent.

Collisions: every geom has contype = conaffinity = 0 and MuJoCo tests only the explicit `<pair>`s
listed in `SceneIndex` (object-ground, object-palm, object-block, block-ground, and the hand's
own pairs ODE collided: block-palm and block-block, `self_contacts.py`), so MJX's fixed contact
count holds only pairs that can meet (docs/physics.md). Under
`physics.contact_model = "ode_slip"` (the thesis profile) every pair's impedance and friction
reference, and the impratio, are derived from ODE's slip and soft CFM (`ode.py`).

The cylinder object is a convex 16-gon prism mesh: MJX's JAX backend has no cylinder-box
collision (docs/physics.md, "Prototype measurements"). The palm's collision proxy is a 12-gon
prism mesh for the same reason; its visual is a true cylinder.
"""

from __future__ import annotations

import dataclasses
import functools

import mujoco
import numpy as np

from . import objects
from . import self_contacts as sc
from .config import Config, ConfigError
from .types import MAX_DEPTH, N_SLOTS

PARK_XY = (3.0, 0.0)  # m, where the object waits (on the ground, far away) until it appears
MESH_SIDES_CYLINDER = 16  # MJX warns above 20 vertices on a face
MESH_SIDES_PALM = 12

@dataclasses.dataclass(frozen=True)
class SceneIndex:
    """Static indices into the superset model (numpy ints; -1 where absent)."""

    shape: str
    palm_body: int
    palm_geom: int  # collision proxy
    slide_qpos: int
    slide_dof: int
    slide_actuator: int
    object_body: int
    object_geom: int
    object_qpos: int  # 7 entries: xyz + quaternion
    object_dof: int  # 6 entries
    block_body: np.ndarray  # int[5, 3]
    block_geom: np.ndarray  # int[5, 3]
    tip_geom: np.ndarray  # int[5, 3], the fingertip sphere (block-ground contact); -1 if none
    block_qpos: np.ndarray  # int[5, 3]
    block_dof: np.ndarray  # int[5, 3]
    block_actuator: np.ndarray  # int[5, 3]
    slot_pos: np.ndarray  # float[5, 3], m, depth-0 hinge positions in the palm frame
    pair_object_ground: int
    pair_object_palm: int
    pair_object_block: np.ndarray  # int[5, 3]
    pair_block_ground: np.ndarray  # int[5, 3], -1 if block-ground contacts are off
    pair_self: np.ndarray  # int[n], the hand's own pairs (self_contacts.py); empty if off
    pair_self_blocks: np.ndarray  # int[n, 2], each one's blocks, flat (slot x 3 + depth); -1
    # for the palm
    palm_height: float  # m, palm underside with the slide at 0 (same for all sizes)
    gap: float  # m, palm underside above the object top at the start (configured size)
    half_sizes: np.ndarray  # float[3], m, the model's object half extents: scale 1 in a world
    # means this object (objects.half_sizes)


def _prism(sides: int, radius: float, half_height: float) -> np.ndarray:
    a = 2 * np.pi * (np.arange(sides) + 0.5) / sides
    ring = np.stack([radius * np.cos(a), radius * np.sin(a)], -1)
    top = np.concatenate([ring, np.full((sides, 1), half_height)], -1)
    bot = np.concatenate([ring, np.full((sides, 1), -half_height)], -1)
    return np.concatenate([top, bot]).astype(np.float64)


def _slot_quat(s: int) -> np.ndarray:
    phi = 2 * np.pi * s / N_SLOTS
    return np.array([np.cos(phi / 2), 0.0, 0.0, np.sin(phi / 2)])


def _add_object(spec: mujoco.MjSpec, cfg: Config, size: str) -> mujoco.MjsBody:
    shape = cfg.object.shape
    h = objects.half_sizes(shape, size)
    z0 = -float(objects.lowest_point(np, shape, 0.0, np.array([0.0, 0.0, 1.0]), h))
    body = spec.worldbody.add_body(name="object", pos=[PARK_XY[0], PARK_XY[1], z0])
    body.add_freejoint(name="object")
    kw = dict(name="object", mass=cfg.world.object_mass, contype=0, conaffinity=0,
              rgba=[0.85, 0.35, 0.2, 1])
    if shape == "sphere":
        body.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[h[0], 0, 0], **kw)
    elif shape == "capsule":
        body.add_geom(type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[h[0], h[1], 0], **kw)
    elif shape == "box":
        body.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=list(h), **kw)
    else:
        spec.add_mesh(name="cylinder", uservert=_prism(MESH_SIDES_CYLINDER, h[0], h[1]).ravel())
        body.add_geom(type=mujoco.mjtGeom.mjGEOM_MESH, meshname="cylinder", **kw)
    return body


def build_spec(cfg: Config, hand=None) -> mujoco.MjSpec:
    """The scene as an MjSpec.

    Args:
      hand: None for the superset (all 15 blocks, at their largest size; a genome is applied
        later through model fields), or (active, length, height) arrays [5, 3] for a model that
        holds only the active blocks at the genome's sizes: the reference against which the
        superset's inert blocks are tested, and the standalone MJCF of an evolved hand.
    """
    w, p, c = cfg.world, cfg.physics, cfg.controller
    spec = mujoco.MjSpec()
    spec.modelname = f"mjx_gripper_{cfg.object.shape}_{cfg.object.size}"
    spec.compiler.degree = False
    opt = spec.option
    opt.timestep = w.timestep
    opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    opt.cone = (mujoco.mjtCone.mjCONE_ELLIPTIC if p.cone == "elliptic"
                else mujoco.mjtCone.mjCONE_PYRAMIDAL)
    opt.solver = (mujoco.mjtSolver.mjSOL_NEWTON if p.solver == "Newton"
                  else mujoco.mjtSolver.mjSOL_CG)
    opt.iterations = p.iterations
    opt.ls_iterations = p.ls_iterations
    opt.tolerance = p.tolerance
    opt.impratio = p.impratio
    # Euler damping is implicit under implicitfast; no energy or warmstart tricks needed.
    spec.visual.global_.offwidth = 640
    spec.visual.global_.offheight = 480

    wb = spec.worldbody
    wb.add_light(pos=[0, -0.6, 1.0], dir=[0, 0.5, -1], diffuse=[0.8, 0.8, 0.8])
    wb.add_geom(name="ground", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[5, 5, 0.05],
                contype=0, conaffinity=0, rgba=[0.55, 0.6, 0.65, 1])

    palm_h = objects.palm_start_height(cfg)
    half_t = w.palm_thickness / 2
    top = palm_h + 2 * half_t + 0.3
    wb.add_geom(name="support", type=mujoco.mjtGeom.mjGEOM_BOX, pos=[0, 0, top + 0.01],
                size=[0.02, 0.02, 0.01], contype=0, conaffinity=0, rgba=[0.3, 0.3, 0.3, 1])
    palm = wb.add_body(name="palm", pos=[0, 0, palm_h + half_t])
    palm.add_joint(name="slide", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0, 0, 1],
                   range=[-1.0, 1.0], damping=0.0)
    palm.add_geom(name="palm_visual", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                  size=[w.palm_radius, half_t, 0], mass=w.palm_mass, contype=0, conaffinity=0,
                  group=1, rgba=[0.2, 0.4, 0.8, 1])
    spec.add_mesh(name="palm", uservert=_prism(MESH_SIDES_PALM, w.palm_radius, half_t).ravel())
    palm.add_geom(name="palm", type=mujoco.mjtGeom.mjGEOM_MESH, meshname="palm", mass=0,
                  contype=0, conaffinity=0, group=3, rgba=[0.2, 0.4, 0.8, 0.0])

    lo_p, hi_p = np.deg2rad(w.palm_joint_range)
    lo_b, hi_b = np.deg2rad(w.block_joint_range)
    hmax, lmax, half_w = w.height_max / 2, w.length_max / 2, w.block_width / 2
    present = np.ones((N_SLOTS, MAX_DEPTH), bool)
    if hand is not None:
        present = np.asarray(hand[0], bool)
        sizes_l, sizes_h = np.asarray(hand[1], float), np.asarray(hand[2], float)
    for s in range(N_SLOTS):
        phi = 2 * np.pi * s / N_SLOTS
        parent = palm
        pos = [w.palm_radius * np.cos(phi), w.palm_radius * np.sin(phi), -half_t]
        quat = _slot_quat(s)
        for d in range(MAX_DEPTH):
            if not present[s, d]:
                break
            if hand is not None:
                hmax, lmax = sizes_h[s, d] / 2, sizes_l[s, d] / 2
            body = parent.add_body(name=f"block_{s}_{d}", pos=pos, quat=quat)
            lo, hi = (lo_p, hi_p) if d == 0 else (lo_b, hi_b)
            body.add_joint(name=f"hinge_{s}_{d}", type=mujoco.mjtJoint.mjJNT_HINGE,
                           axis=[0, 1, 0], range=[lo, hi], damping=p.joint_damping,
                           armature=p.armature)
            body.add_geom(name=f"block_{s}_{d}", type=mujoco.mjtGeom.mjGEOM_BOX,
                          pos=[-hmax, 0, -lmax], size=[hmax, half_w, lmax], mass=w.block_mass,
                          contype=0, conaffinity=0, rgba=[0.9, 0.75, 0.3, 1])
            if p.block_ground_contacts and p.tip_proxy:
                body.add_geom(name=f"tip_{s}_{d}", type=mujoco.mjtGeom.mjGEOM_SPHERE,
                              pos=[-hmax, 0, -2 * lmax + half_w], size=[half_w, 0, 0], mass=0,
                              contype=0, conaffinity=0, group=3, rgba=[0.9, 0.75, 0.3, 0.0])
            act = spec.add_actuator(name=f"servo_{s}_{d}", target=f"hinge_{s}_{d}",
                                    trntype=mujoco.mjtTrn.mjTRN_JOINT)
            act.set_to_velocity(kv=p.servo_kv)
            act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
            t = w.torque / (d + 1)
            act.forcerange = [-t, t]
            act.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
            parent, pos, quat = body, [0, 0, -2 * lmax], [1, 0, 0, 0]

    act = spec.add_actuator(name="lift", target="slide", trntype=mujoco.mjtTrn.mjTRN_JOINT)
    act.set_to_position(kp=c.slide_kp, kv=c.slide_kv)
    act.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE

    _add_object(spec, cfg, object_size(cfg, hand))

    def pair(name, g1, g2, solref=p.solref):
        spec.add_pair(name=name, geomname1=g1, geomname2=g2, condim=p.condim,
                      friction=[p.friction, p.friction, p.torsional_friction,
                                p.rolling_friction, p.rolling_friction],
                      solref=list(solref), solimp=list(p.solimp))

    pair("object_ground", "object", "ground")
    pair("object_palm", "object", "palm")
    blocks = [(s, d) for s in range(N_SLOTS) for d in range(MAX_DEPTH) if present[s, d]]
    for s, d in blocks:
        pair(f"object_block_{s}_{d}", "object", f"block_{s}_{d}")
    if p.block_ground_contacts:
        for s, d in blocks:
            geom = f"tip_{s}_{d}" if p.tip_proxy else f"block_{s}_{d}"
            pair(f"block_ground_{s}_{d}", geom, "ground")
    for a, b in sc.pairs(cfg, present):
        pair(sc.pair_name(a, b), *sc.geom_names(a, b), solref=p.self_solref)
    if p.contact_model == "ode_slip":
        _ode_slip_pairs(spec, cfg)
    return spec


def _ode_slip_pairs(spec: mujoco.MjSpec, cfg: Config) -> None:
    """Sets every pair's impedance and friction reference, and the impratio, so that its
    contacts behave as ODE's soft-CFM, force-dependent-slip contacts (ode.py). A pair's
    approximate inverse mass comes from this spec compiled as it is (the superset's blocks at
    their largest size, a hand model's at the hand's sizes)."""
    from .ode import effective_cfm, pair_inv_weight, slip_pair_params

    m = spec.compile()
    ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_PAIR, pair.name) for pair in spec.pairs]
    weights = np.array([pair_inv_weight(m, i) for i in ids])
    of_object = np.array([pair.name.startswith("object_") for pair in spec.pairs])
    cfm = effective_cfm(weights[of_object], cfg)
    if cfm > cfg.physics.soft_cfm * (1 + 1e-6):
        raise ConfigError(
            f"world.timestep = {cfg.world.timestep:g}: under physics.contact_model = "
            f"\"ode_slip\" MuJoCo's impedance cap (d <= {mujoco.mjMAXIMP:g}) would make the "
            f"soft CFM {cfm:.3g}, not physics.soft_cfm = {cfg.physics.soft_cfm:g}; use the "
            f"thesis's 0.0009 s")
    d, impratio, solreffriction = slip_pair_params(weights, cfg, of_object)
    _, _, width, mid, power = cfg.physics.solimp
    for pair, di, ref in zip(spec.pairs, d, solreffriction, strict=True):
        pair.solimp = [di, di, width, mid, power]
        pair.solreffriction = list(ref)
    spec.option.impratio = impratio


def object_size(cfg: Config, hand=None) -> str:
    """Size the object is built at: the compiled size for the superset, the configured size
    for a hand-only model (a standalone hand: what you see is what it grasps)."""
    return objects.compiled_size(cfg) if hand is None else cfg.object.size


@functools.lru_cache(maxsize=16)
def build_model(cfg: Config) -> tuple[mujoco.MjModel, SceneIndex]:
    """Compiles the superset scene; returns the MjModel and its static indices (cached)."""
    m = build_spec(cfg).compile()
    return m, index(m, cfg, objects.compiled_size(cfg))


def build_hand_model(cfg: Config, active, length, height) -> tuple[mujoco.MjModel, SceneIndex]:
    """A model holding only the hand's active blocks (no parked ones); indices of absent
    blocks are -1."""
    m = build_spec(cfg, (active, length, height)).compile()
    idx = index(m, cfg, cfg.object.size)
    return with_world_damping(m, cfg, idx, active, length, height), idx


def with_world_damping(m: mujoco.MjModel, cfg: Config, idx: SceneIndex, active, length,
                       height) -> mujoco.MjModel:
    """A hand-only model `m` with `physics.linear_damping` / `angular_damping` put on its
    joints (ode.py; the superset gets the same numbers per genome in `model.py`)."""
    from .ode import dof_damping

    present = np.asarray(active, bool)
    m.dof_damping[:] = dof_damping(
        np, np.array(m.dof_damping), cfg, object_dof=idx.object_dof,
        object_inertia=m.body_inertia[idx.object_body], slide_dof=idx.slide_dof,
        block_dof=idx.block_dof[present], active=np.ones(int(present.sum())),
        length=np.asarray(length, np.float64)[present],
        height=np.asarray(height, np.float64)[present])
    return m


def index(m: mujoco.MjModel, cfg: Config, size: str) -> SceneIndex:
    """The static indices of a compiled scene whose object is built at `size`."""

    def mid(kind, name):
        return mujoco.mj_name2id(m, kind, name)

    obj = mujoco.mjtObj
    blocks = np.array([[f"{s}_{d}" for d in range(MAX_DEPTH)] for s in range(N_SLOTS)])
    per_block = np.vectorize(lambda kind, prefix, sd: mid(kind, f"{prefix}{sd}"), otypes=[int])
    jnt = per_block(obj.mjOBJ_JOINT, "hinge_", blocks)
    jnt_ok = jnt >= 0
    slide = mid(obj.mjOBJ_JOINT, "slide")
    objbody = mid(obj.mjOBJ_BODY, "object")
    objjnt = m.body_jntadr[objbody]
    pairs = {mujoco.mj_id2name(m, obj.mjOBJ_PAIR, i): i for i in range(m.npair)}
    self_pairs = [(a, b) for a, b in sc.candidate_pairs() if sc.pair_name(a, b) in pairs]
    half_t = cfg.world.palm_thickness / 2
    slot_pos = np.array([[cfg.world.palm_radius * np.cos(2 * np.pi * s / N_SLOTS),
                          cfg.world.palm_radius * np.sin(2 * np.pi * s / N_SLOTS), -half_t]
                         for s in range(N_SLOTS)])
    return SceneIndex(
        shape=cfg.object.shape,
        palm_body=mid(obj.mjOBJ_BODY, "palm"),
        palm_geom=mid(obj.mjOBJ_GEOM, "palm"),
        slide_qpos=int(m.jnt_qposadr[slide]),
        slide_dof=int(m.jnt_dofadr[slide]),
        slide_actuator=mid(obj.mjOBJ_ACTUATOR, "lift"),
        object_body=objbody,
        object_geom=mid(obj.mjOBJ_GEOM, "object"),
        object_qpos=int(m.jnt_qposadr[objjnt]),
        object_dof=int(m.jnt_dofadr[objjnt]),
        block_body=per_block(obj.mjOBJ_BODY, "block_", blocks),
        block_geom=per_block(obj.mjOBJ_GEOM, "block_", blocks),
        tip_geom=per_block(obj.mjOBJ_GEOM, "tip_", blocks),
        block_qpos=np.where(jnt_ok, m.jnt_qposadr[jnt], -1),
        block_dof=np.where(jnt_ok, m.jnt_dofadr[jnt], -1),
        block_actuator=per_block(obj.mjOBJ_ACTUATOR, "servo_", blocks),
        slot_pos=slot_pos,
        pair_object_ground=pairs["object_ground"],
        pair_object_palm=pairs["object_palm"],
        pair_object_block=np.vectorize(lambda sd: pairs.get(f"object_block_{sd}", -1))(blocks),
        pair_block_ground=np.vectorize(lambda sd: pairs.get(f"block_ground_{sd}", -1))(blocks),
        pair_self=np.array([pairs[sc.pair_name(a, b)] for a, b in self_pairs], int),
        pair_self_blocks=np.array(
            [[a[0] * MAX_DEPTH + a[1], -1 if b is sc.PALM else b[0] * MAX_DEPTH + b[1]]
             for a, b in self_pairs], int).reshape(-1, 2),
        palm_height=objects.palm_start_height(cfg),
        gap=objects.palm_gap(cfg),
        half_sizes=objects.half_sizes(cfg.object.shape, size),
    )


# ------------------------------------------------------------- touch sensors, start pose


def add_touch_sensors(spec: mujoco.MjSpec, present) -> None:
    """One `contact` sensor per present block (object geom vs block geom, 'found' only): how
    MuJoCo C and MuJoCo Warp see block-object touch (MJX's JAX backend reads its contacts)."""
    for s in range(N_SLOTS):
        for d in range(MAX_DEPTH):
            if not present[s, d]:
                continue
            sn = spec.add_sensor(name=f"touch_{s}_{d}", type=mujoco.mjtSensor.mjSENS_CONTACT,
                                 objtype=mujoco.mjtObj.mjOBJ_GEOM, objname="object",
                                 reftype=mujoco.mjtObj.mjOBJ_GEOM, refname=f"block_{s}_{d}")
            sn.intprm[0] = 1  # dataspec: 'found' only
            sn.intprm[1] = 0  # reduce: none
            sn.intprm[2] = 1  # one slot


def touch_sensors(m: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
    """The touch sensors of a model built with `add_touch_sensors`: their sensordata
    addresses and the flat block index (slot x MAX_DEPTH + depth) each one watches."""
    adr, block = [], []
    for i in range(m.nsensor):
        _, s, d = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_SENSOR, i).split("_")
        adr.append(m.sensor_adr[i])
        block.append(int(s) * MAX_DEPTH + int(d))
    return np.asarray(adr, int), np.asarray(block, int)


def build_sensor_spec(cfg: Config) -> mujoco.MjSpec:
    """The superset's spec with one touch sensor per block."""
    spec = build_spec(cfg)
    add_touch_sensors(spec, np.ones((N_SLOTS, MAX_DEPTH), bool))
    return spec


@functools.lru_cache(maxsize=16)
def build_sensor_model(cfg: Config) -> tuple[mujoco.MjModel, SceneIndex]:
    """The superset MjModel with one touch sensor per block (`build_sensor_spec`)."""
    _, idx = build_model(cfg)
    return build_sensor_spec(cfg).compile(), idx


def build_hand_sensor_model(cfg: Config, active, length, height
                            ) -> tuple[mujoco.MjModel, SceneIndex]:
    """A model of only the hand's active blocks, with touch sensors (the inertness reference)."""
    spec = build_spec(cfg, (active, length, height))
    add_touch_sensors(spec, np.asarray(active, bool))
    m = spec.compile()
    idx = index(m, cfg, cfg.object.size)
    return with_world_damping(m, cfg, idx, active, length, height), idx


def initial_qpos(m, cfg: Config, idx: SceneIndex) -> np.ndarray:
    """Start configuration: palm hinges at their open limit, deeper hinges straight, the slide
    at 0, the object parked (its compiled position)."""
    q = np.array(m.qpos0, copy=True)
    q[idx.block_qpos[:, 0]] = np.deg2rad(cfg.world.palm_joint_range[0])
    return q
