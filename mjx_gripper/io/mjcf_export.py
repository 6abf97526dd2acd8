"""A hand as a standalone MJCF file (docs/design.md, 'Figures and files').

`scene.build_spec(cfg, hand)` builds the scene with only the genome's active blocks, at its
sizes: the same numbers `model.hand_fields` writes into the batched superset (geom half size
(h/2, w/2, l/2) at (-h/2, 0, -l/2) in the block's frame, a child block hinged at
(0, 0, -parent length)). The object is placed in training sample 0's pose, and a keyframe "start"
holds the script's start configuration (palm hinges open, slide at sample 0's start height).
The thesis profile's world damping (`physics.linear_damping`, `angular_damping`) is put on the
compiled model's dofs (`scene.with_world_damping`: the object's free joint needs one value per
dof, which MJCF cannot say) and is not in the file; its contact parameters are.

An evolved hand (`genome.controller`, `controller.kind = "evolved"`) carries its controller in
the file, since MJCF has no place for a reactive controller itself (`_add_controller`):

- each block's servo `forcerange` is its close-phase cap (the `close` gene x the block's stall
  cap, world.torque / depth), the cap it closes with until it touches the object;
- `<custom>` holds, per block, `<numeric name="controller_<slot>_<depth>">` = [closing speed
  rad/s, torque cap N m while closing, once it touched, from the lift on, on touch: 1 press /
  0 stop], `<numeric name="controller_lift">` = [lift delay s, blocks that must have touched],
  and `<text name="controller">`, the same in words.

Whoever drives the file runs the rule (controller.py, `reactive_step`); the script's export is
as it always was (the servos at their stall caps, no `<custom>`).
"""

from __future__ import annotations

import mujoco
import numpy as np

from mjx_gripper import controller_genes as cg
from mjx_gripper import objects
from mjx_gripper.config import Config
from mjx_gripper.controller import stall_caps
from mjx_gripper.genome import Genome, canonicalize
from mjx_gripper.samples import training_samples
from mjx_gripper.scene import build_spec
from mjx_gripper.types import MAX_DEPTH, N_SLOTS


def hand_spec(cfg: Config, genome: Genome) -> mujoco.MjSpec:
    """The scene with only `genome`'s blocks, sized by it, object (configured size) in sample
    0's pose."""
    g = canonicalize(genome)
    active = np.asarray(g.active, bool)
    if active.shape != (N_SLOTS, MAX_DEPTH):
        raise ValueError(f"hand_spec takes one genome [{N_SLOTS}, {MAX_DEPTH}], got "
                         f"{active.shape}")
    hand = (active, np.asarray(g.length, np.float64), np.asarray(g.height, np.float64))
    spec = build_spec(cfg, hand)
    spec.modelname = f"mjx_gripper_hand_{cfg.object.shape}_{cfg.object.size}"
    _place_object(spec, cfg)
    if g.controller is not None:
        _add_controller(spec, cfg, g.controller, active)
    return spec


def controller_numbers(cfg: Config, genes: cg.ControllerGenes, active) -> dict[str, list[float]]:
    """The evolved controller as the file's numerics (module doc), by name: per active block
    `controller_<slot>_<depth>` [speed rad/s, close, hold, lift caps N m, press 1 / stop 0],
    and `controller_lift` [lift delay s, lift blocks]."""
    active = np.asarray(active, bool)
    stall = stall_caps(cfg).reshape(N_SLOTS, MAX_DEPTH)
    field = {name: np.asarray(getattr(genes, name), np.float64)
             for name in (*cg.BLOCK_GENES, "press")}
    numbers = {}
    for s, d in zip(*np.nonzero(active), strict=True):
        numbers[f"controller_{s}_{d}"] = [
            float(field["speed"][s, d]),
            *(float(field[p][s, d] * stall[s, d]) for p in cg.PHASES),
            float(field["press"][s, d] != 0)]
    numbers["controller_lift"] = [float(np.asarray(genes.lift_delay)),
                                  float(np.asarray(genes.lift_blocks))]
    return numbers


def controller_text(cfg: Config, genes: cg.ControllerGenes, active) -> str:
    """The evolved controller in words (the file's `<text name="controller">`)."""
    numbers = controller_numbers(cfg, genes, active)
    blocks = "; ".join(
        f"{name.removeprefix('controller_')}: {v[0]:.3g} rad/s, caps {v[1]:.3g} / {v[2]:.3g} / "
        f"{v[3]:.3g} N m, {'press' if v[4] else 'stop'}"
        for name, v in numbers.items() if name != "controller_lift")
    return ("mjx_gripper evolved controller (controller.kind = evolved). Each block closes at "
            "its speed with its torque cap while closing, once it touched the object, and from "
            "the lift on (the servo forcerange here is the closing cap; while the hand opens "
            "the full stall cap), then on touch keeps pushing (press) or holds its angle "
            f"(stop). Lift: {cg.describe(genes, active)}. Numerics controller_<slot>_<depth> = "
            "[speed rad/s, close N m, hold N m, lift N m, press 1 / stop 0], controller_lift = "
            f"[lift delay s, lift blocks (the gene; at most the hand's active blocks count)]. "
            f"Blocks (slot_depth): {blocks}.")


def _add_controller(spec: mujoco.MjSpec, cfg: Config, genes: cg.ControllerGenes,
                    active: np.ndarray) -> None:
    """Writes the evolved controller into `spec` (module doc): servo force ranges at the
    close-phase caps, and the genes as `<custom>` numerics and text."""
    numbers = controller_numbers(cfg, genes, active)
    for s, d in zip(*np.nonzero(active), strict=True):
        cap = numbers[f"controller_{s}_{d}"][1]
        spec.actuator(f"servo_{s}_{d}").forcerange = [-cap, cap]
    for name, data in numbers.items():
        spec.add_numeric(name=name, data=data)
    spec.add_text(name="controller", data=controller_text(cfg, genes, active))


def _sample0(cfg: Config):
    """(object qpos[7], slide start) of training sample 0, for the configured size."""
    samples = training_samples(cfg)
    angle = np.float64(samples.angle[0])
    shape = cfg.object.shape
    half = objects.half_sizes(shape, cfg.object.size) * float(samples.scale[0])
    pose = objects.start_pose(np, shape, angle, np.asarray(samples.offset[0], np.float64), half)
    slide0 = objects.slide_start(np, shape, angle, half, objects.palm_start_height(cfg),
                                  objects.palm_gap(cfg))
    return pose, float(slide0)


def _place_object(spec: mujoco.MjSpec, cfg: Config) -> None:
    pose, _ = _sample0(cfg)
    body = spec.body("object")
    body.pos = pose[:3]
    body.quat = pose[3:]


def _add_start_key(spec: mujoco.MjSpec, cfg: Config) -> None:
    """Keyframe 'start': palm hinges at their open limit, deeper hinges straight, slide at
    sample 0's start, object in its pose (the script's first state, as `rollout.initial_qpos`)."""
    m = spec.compile()
    _, slide0 = _sample0(cfg)
    q = np.array(m.qpos0)
    open_angle = np.deg2rad(cfg.world.palm_joint_range[0])
    for s in range(N_SLOTS):
        j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"hinge_{s}_0")
        if j >= 0:
            q[m.jnt_qposadr[j]] = open_angle
    q[m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "slide")]] = slide0
    spec.add_key(name="start", qpos=q.tolist())


def hand_mjcf(cfg: Config, genome: Genome) -> str:
    """A standalone MJCF string of one hand, object in sample 0's pose, keyframe 'start'."""
    spec = hand_spec(cfg, genome)
    _add_start_key(spec, cfg)
    return spec.to_xml()

