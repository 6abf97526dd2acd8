"""Printable parts of a hand (docs/design.md, 'Printing the best hand'; thesis section 3.3).

The thesis joined each evolved block to two pre-made pieces (its figures 3.4-3.6): a "fin" at
one end, the hinge that joins it to the palm or to the previous block, centred on the block by a
width offset, and a "servo block" with a pocket for an HXT900 micro servo at the other end. Here
the same pieces are solids built with manifold3d's booleans (exported through trimesh), sized
by the genome and by `[print]` in the config. Every length below is in mm (the files' unit);
the model's metres are converted once, in `Dims` and `hand_poses`.

A block piece, in its MuJoCo body frame (scene.py: the hinge on the body's origin, about +y;
the block spans x in [-height, 0], y in [-width/2, width/2], z in [-length, 0]):

- the body: the genome's box;
- the fin at the top end: a knuckle, a cylinder of `knuckle_radius` about the hinge axis over
  the middle `knuckle_width` of the width, with room cut for the two lugs of the part above it
  (palm or parent) on either side (`hinge_clearance` radially and along the axis);
- the servo end at the bottom: two lugs about the next block's hinge axis (x = 0, z = -length,
  where scene.py hinges a child) with the slot its fin turns in, and above them the servo pocket:
  the servo's thickness across the block's width, its length along the block's length, its
  height along the block's height; the pocket is a slot through the block's height (the
  smallest block is exactly as tall as the servo, so no floor fits), `servo_clearance` around
  the body on the other four sides, at least `wall` from the hinge cuts;
- a pin hole (`pin_diameter` + 2 x `pin_clearance`) along each hinge axis.

The palm is the model's disc (diameter and thickness of `[world]`) with, at each of the five
slots, the same two lugs and slot about the depth-0 hinge axis (the slot's rim point on the
palm's underside, tangent to the rim). A piece's top end always has its fin and its bottom end
always its lugs (a fingertip block too), so that every block piece is the same kind of part.

The assembly places every piece at its body's pose in the hand's MJCF (io/mjcf_export.py) at the
open pose of keyframe "start" (palm hinges at their open limit, deeper hinges straight), so its
hinge axes are the model's joint axes. The servo's drive to the hinge (horn, linkage) is not
modelled, nor are its mounting tabs; the pieces do not check collisions between a parent and a
child turned away from straight (the simulation does not either: it has no block-block contacts).
"""

from __future__ import annotations

import csv
import dataclasses
import io
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from mjx_gripper.config import Config
from mjx_gripper.io import atomic
from mjx_gripper.types import MAX_DEPTH, N_SLOTS

MM = 1000.0  # mm per m
PART_FIELDS = ("part", "slot", "depth", "length_mm", "height_mm", "width_mm", "volume_cm3",
               "mass_g", "density_g_cm3", "servo_fit")
FIT_OK = "ok"
FLUSH_TOLERANCE = 1e-3  # mm: a servo this much prouder of a block's faces still counts as flush
INSTALL_HINT = "pip install -e '.[print]' (trimesh and manifold3d)"


class PrintError(ValueError):
    """A hand cannot be made into printable parts (one line saying which part and why)."""


def require_libraries() -> None:
    """PrintError naming the install command unless trimesh and manifold3d import."""
    try:
        import manifold3d  # noqa: F401
        import trimesh  # noqa: F401
    except ImportError as e:
        raise PrintError(f"printing needs trimesh and manifold3d ({e.name} is missing): "
                         f"{INSTALL_HINT}") from None


@dataclasses.dataclass(frozen=True)
class Dims:
    """The parts' dimensions in mm (from `[world]` and `[print]`)."""

    width: float  # block width, along the hinge axis
    palm_radius: float
    palm_thickness: float
    servo: tuple[float, float, float]  # length (along z), width (y), height (x)
    servo_clearance: float
    hole_radius: float  # the pin hole
    knuckle_radius: float
    knuckle_half: float  # half the fin's knuckle width
    gap: float  # hinge clearance
    wall: float
    density: float  # g/cm^3
    segments: int

    @property
    def end_room(self) -> float:
        """mm from a hinge axis to the servo pocket: the hinge's cut, then a wall."""
        return self.knuckle_radius + self.gap + self.wall


def dims(cfg: Config) -> Dims:
    """The config's numbers in mm."""
    w, p = cfg.world, cfg.print
    return Dims(
        width=w.block_width * MM, palm_radius=w.palm_radius * MM,
        palm_thickness=w.palm_thickness * MM,
        servo=(p.servo_length * MM, p.servo_width * MM, p.servo_height * MM),
        servo_clearance=p.servo_clearance * MM,
        hole_radius=(p.pin_diameter / 2 + p.pin_clearance) * MM,
        knuckle_radius=p.knuckle_radius * MM, knuckle_half=p.knuckle_width / 2 * MM,
        gap=p.hinge_clearance * MM, wall=p.wall * MM, density=p.density / 1000.0,
        segments=p.circular_segments)


# ------------------------------------------------------------------------ solids


def _box(lo, hi):
    from manifold3d import Manifold

    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    return Manifold.cube(tuple(hi - lo)).translate(tuple(lo))


def _y_cylinder(radius: float, y0: float, y1: float, x: float, z: float, segments: int):
    """A cylinder about the line (x, *, z), over y in [y0, y1]."""
    from manifold3d import Manifold

    # rotating by -90 deg about x takes the cylinder's +z axis to +y; a multiple of 4 facets
    # puts vertices at +-x and +-z, so the extent is exactly the radius
    return (Manifold.cylinder(y1 - y0, radius, -1.0, segments)
            .rotate((-90.0, 0.0, 0.0)).translate((x, y0, z)))


def _lugs(d: Dims, x: float, z: float):
    """The two lugs about the hinge line (x, *, z) that a fin turns between."""
    inner, outer = d.knuckle_half + d.gap, d.width / 2
    r, n = d.knuckle_radius, d.segments
    return _y_cylinder(r, inner, outer, x, z, n) + _y_cylinder(r, -outer, -inner, x, z, n)


def _fin_slot(d: Dims, x: float, z: float):
    """Room for a fin turning about (x, *, z) between lugs."""
    a = d.knuckle_half + d.gap
    return _y_cylinder(d.knuckle_radius + d.gap, -a, a, x, z, d.segments)


def _pin_hole(d: Dims, x: float, z: float):
    return _y_cylinder(d.hole_radius, -d.width, d.width, x, z, d.segments)


def servo_box(d: Dims, length: float, height: float):
    """The servo's body where it sits in a block piece (block frame, mm): centred across the
    width and the height, `servo_clearance` above the pocket's bottom end."""
    sl, sw, sh = d.servo
    z0 = -length + d.end_room + d.servo_clearance
    return _box((-height / 2 - sh / 2, -sw / 2, z0), (-height / 2 + sh / 2, sw / 2, z0 + sl))


def pocket_box(d: Dims, length: float, height: float):
    """The servo pocket cut from a block piece: the servo body grown by the clearance across
    the width and along the length, through the block's height."""
    sl, sw, _ = d.servo
    c = d.servo_clearance
    z0 = -length + d.end_room
    return _box((-height - 1.0, -sw / 2 - c, z0), (1.0, sw / 2 + c, z0 + sl + 2 * c))


def check_block(d: Dims, length: float, height: float, name: str) -> str:
    """PrintError if the servo pocket and the hinges cannot fit a block of this size; returns
    the servo's fit: FIT_OK, or how far the servo stands proud of the block's faces."""
    sl, sw, sh = d.servo
    need_w = sw + 2 * d.servo_clearance + 2 * d.wall
    if d.width < need_w - 1e-9:
        raise PrintError(f"{name}: the block is {d.width:.2f} mm wide; the servo pocket needs "
                         f"{need_w:.2f} mm (print.servo_width + 2 x print.servo_clearance + 2 x "
                         "print.wall)")
    lug = (d.width / 2 - d.knuckle_half - d.gap)
    if lug < d.wall - 1e-9:
        raise PrintError(f"{name}: a hinge lug would be {lug:.2f} mm thick, under print.wall "
                         f"({d.wall:.2f} mm): narrow print.knuckle_width")
    need_l = 2 * d.end_room + sl + 2 * d.servo_clearance
    if length < need_l - 1e-9:
        raise PrintError(f"{name}: the block is {length:.2f} mm long; the servo pocket and its "
                         f"hinges need {need_l:.2f} mm")
    proud = (sh - height) / 2
    return FIT_OK if proud <= FLUSH_TOLERANCE else f"servo {proud:.2f} mm proud of each face"


def block_piece(d: Dims, length: float, height: float):
    """One block piece (module doc) in its body frame, mm."""
    w, r, a, n = d.width, d.knuckle_radius, d.knuckle_half, d.segments
    body = _box((-height, -w / 2, -length), (0.0, w / 2, 0.0))
    room_top = (_y_cylinder(r + d.gap, a, w, 0.0, 0.0, n)
                + _y_cylinder(r + d.gap, -w, -a, 0.0, 0.0, n))  # the lugs above
    fin = _y_cylinder(r, -a, a, 0.0, 0.0, n)
    piece = (body - room_top - _fin_slot(d, 0.0, -length)) + fin + _lugs(d, 0.0, -length)
    return (piece - _pin_hole(d, 0.0, 0.0) - _pin_hole(d, 0.0, -length)
            - pocket_box(d, length, height))


def _slot_transform(s: int) -> np.ndarray:
    """float[3, 4]: slot s's frame (the palm frame turned by 72 deg x s about z)."""
    phi = 2 * np.pi * s / N_SLOTS
    c, si = np.cos(phi), np.sin(phi)
    return np.array([[c, -si, 0, 0], [si, c, 0, 0], [0, 0, 1, 0]], float)


def palm_piece(d: Dims):
    """The palm with its five mounts, in the palm's body frame (centred on its disc), mm."""
    from manifold3d import Manifold

    t, rad = d.palm_thickness, d.palm_radius
    disc = Manifold.cylinder(t, rad, -1.0, 4 * d.segments).translate((0.0, 0.0, -t / 2))
    lugs, room, holes = [], [], []
    for s in range(N_SLOTS):
        m = _slot_transform(s)
        lugs.append(_lugs(d, rad, -t / 2).transform(m))
        room.append(_fin_slot(d, rad, -t / 2).transform(m))
        holes.append(_pin_hole(d, rad, -t / 2).transform(m))
    palm = disc
    for part in room:
        palm = palm - part
    for part in lugs:
        palm = palm + part
    for part in holes:
        palm = palm - part
    return palm


# ------------------------------------------------------------------------ the hand


@dataclasses.dataclass(frozen=True)
class Part:
    """One printable part: its solid (mm, own frame) and its row of parts.csv."""

    name: str
    slot: int | None
    depth: int | None
    length: float  # mm (the palm: its diameter)
    height: float  # mm (the palm: its thickness)
    width: float  # mm (the palm: its diameter)
    solid: object  # manifold3d.Manifold
    servo_fit: str = ""

    def row(self, d: Dims) -> dict:
        """parts.csv's row."""
        volume = self.solid.volume() / 1000.0  # mm^3 -> cm^3
        return {"part": self.name, "slot": "" if self.slot is None else self.slot,
                "depth": "" if self.depth is None else self.depth,
                "length_mm": round(self.length, 3), "height_mm": round(self.height, 3),
                "width_mm": round(self.width, 3), "volume_cm3": round(volume, 4),
                "mass_g": round(volume * d.density, 3), "density_g_cm3": d.density,
                "servo_fit": self.servo_fit}


def hand_blocks(genome) -> list[tuple[int, int, float, float]]:
    """(slot, depth, length mm, height mm) of every active block, slot by slot."""
    from mjx_gripper.genome import canonicalize

    g = canonicalize(genome)
    active = np.asarray(g.active, bool)
    if active.shape != (N_SLOTS, MAX_DEPTH):
        raise PrintError(f"expected one hand [{N_SLOTS}, {MAX_DEPTH}], got {active.shape}")
    length, height = np.asarray(g.length, np.float64), np.asarray(g.height, np.float64)
    return [(s, d, float(length[s, d]) * MM, float(height[s, d]) * MM)
            for s in range(N_SLOTS) for d in range(MAX_DEPTH) if active[s, d]]


def hand_parts(cfg: Config, genome) -> list[Part]:
    """The palm and one piece per active block (PrintError if one cannot be made)."""
    require_libraries()
    d = dims(cfg)
    parts = [Part("palm", None, None, 2 * d.palm_radius, d.palm_thickness, 2 * d.palm_radius,
                  palm_piece(d))]
    for s, k, length, height in hand_blocks(genome):
        name = f"block_{s}_{k}"
        fit = check_block(d, length, height, name)
        parts.append(Part(name, s, k, length, height, d.width, block_piece(d, length, height),
                          fit))
    return parts


def open_pose_model(xml: str):
    """(MjModel, MjData) of a hand's MJCF at keyframe 'start' (the open pose), forwarded."""
    import mujoco

    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "start")
    if key >= 0:
        mujoco.mj_resetDataKeyframe(model, data, key)
    mujoco.mj_forward(model, data)
    return model, data


def hand_poses(model, data) -> dict[str, np.ndarray]:
    """float[3, 4] per body name ('palm', 'block_<s>_<d>'): the body's pose in the palm's
    frame, translation in mm (the assembly's frame: the palm's centre at the origin)."""
    import mujoco

    palm = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "palm")
    rot0, pos0 = data.xmat[palm].reshape(3, 3), data.xpos[palm]
    poses = {}
    for b in range(model.nbody):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) or ""
        if name == "palm" or name.startswith("block_"):
            rot = rot0.T @ data.xmat[b].reshape(3, 3)
            pos = rot0.T @ (data.xpos[b] - pos0) * MM
            poses[name] = np.concatenate([rot, pos[:, None]], 1)
    return poses


def joint_axes(model, data) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """(anchor mm, unit axis) per hinge 'hinge_<s>_<d>', from the MJCF (data.xanchor, xaxis),
    in the assembly's frame."""
    import mujoco

    palm = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "palm")
    rot0, pos0 = data.xmat[palm].reshape(3, 3), data.xpos[palm]
    axes = {}
    for j in range(model.njnt):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) or ""
        if name.startswith("hinge_"):
            axes[name] = (rot0.T @ (data.xanchor[j] - pos0) * MM, rot0.T @ data.xaxis[j])
    return axes


def part_axes(d: Dims, part: Part, pose: np.ndarray) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """(hinge name, anchor mm, unit axis) of the hinge a part's pin holes are for, at its
    assembly pose: a block piece's top hole is its own hinge, the palm's five mounts are the
    depth-0 hinges (the slot's rim point on the underside, tangent to the rim: scene.py)."""
    rot, pos = pose[:, :3], pose[:, 3]
    if part.slot is None:
        return [(f"hinge_{s}_0", rot @ palm_mount_anchor(d, s) + pos,
                 rot @ _slot_transform(s)[:, 1]) for s in range(N_SLOTS)]
    return [(f"hinge_{part.slot}_{part.depth}", pos.copy(), rot @ np.array([0.0, 1.0, 0.0]))]


def palm_mount_anchor(d: Dims, s: int) -> np.ndarray:
    """Slot s's mount axis point on the palm (palm frame, mm): its rim point on the underside."""
    phi = 2 * np.pi * s / N_SLOTS
    return np.array([d.palm_radius * np.cos(phi), d.palm_radius * np.sin(phi),
                     -d.palm_thickness / 2])


def place(solid, pose: np.ndarray):
    """A solid moved to its assembly pose (float[3, 4], mm)."""
    return solid.transform(np.asarray(pose, float))


def assembly(parts: list[Part], poses: dict[str, np.ndarray]):
    """The whole hand as one solid (the union of the placed parts), mm."""
    from manifold3d import Manifold, OpType

    placed = [place(p.solid, poses[p.name]) for p in parts]
    return Manifold.batch_boolean(placed, OpType.Add)


def to_trimesh(solid):
    """A manifold3d solid as a trimesh.Trimesh (mm)."""
    import trimesh

    mesh = solid.to_mesh()
    return trimesh.Trimesh(vertices=np.asarray(mesh.vert_properties, float)[:, :3],
                           faces=np.asarray(mesh.tri_verts, np.int64), process=True)


def draw_assembly(mesh, path: Path, title: str = "") -> None:
    """A shaded picture of a mesh (matplotlib mplot3d: no OpenGL needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    tris = mesh.vertices[mesh.faces]
    light = np.array([0.3, -0.5, 0.8])
    light /= np.linalg.norm(light)
    shade = 0.35 + 0.65 * np.clip(mesh.face_normals @ light, 0, 1)
    colours = np.clip(np.array([0.95, 0.72, 0.25])[None] * shade[:, None], 0, 1)
    fig = plt.figure(figsize=(6, 6), dpi=100)
    ax = fig.add_subplot(projection="3d")
    ax.add_collection3d(Poly3DCollection(tris, facecolors=colours, edgecolors="none"))
    lo, hi = mesh.bounds
    for setter, a, b in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), lo, hi, strict=True):
        setter(a, b)
    ax.set_box_aspect(tuple(hi - lo))  # true proportions
    ax.view_init(elev=-20, azim=-60)  # from below the palm, where the fingers are
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_zlabel("z (mm)")
    if title:
        ax.set_title(title)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", bbox_inches="tight")
    plt.close(fig)
    atomic.write_bytes(path, buf.getvalue())


def _stl_bytes(mesh) -> bytes:
    return mesh.export(file_type="stl")


def export_hand(cfg: Config, genome, xml: str, run_dir,
                progress: Callable[[str], None] = print, title: str = "") -> list[Path]:
    """Writes a hand's parts into `run_dir.print_dir` (RunDir): one STL per block piece, the
    palm, the assembly (STL, PNG) and parts.csv. Returns the paths written."""
    t0 = time.perf_counter()
    d = dims(cfg)
    parts = hand_parts(cfg, genome)
    model, data = open_pose_model(xml)
    poses = hand_poses(model, data)
    missing = [p.name for p in parts if p.name not in poses]
    if missing:
        raise PrintError(f"the hand's MJCF has no body {missing[0]}: it is not this hand's")
    run_dir.print_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for part in parts:
        path = (run_dir.print_palm_path if part.slot is None
                else run_dir.print_block_path(part.slot, part.depth))
        atomic.write_bytes(path, _stl_bytes(to_trimesh(part.solid)))
        written.append(path)
        progress(f"wrote {path}")
    whole = to_trimesh(assembly(parts, poses))
    atomic.write_bytes(run_dir.print_assembly_path, _stl_bytes(whole))
    written.append(run_dir.print_assembly_path)
    progress(f"wrote {run_dir.print_assembly_path}")
    draw_assembly(whole, run_dir.print_picture_path, title)
    written.append(run_dir.print_picture_path)
    progress(f"wrote {run_dir.print_picture_path}")
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=PART_FIELDS, lineterminator="\n")
    writer.writeheader()
    for part in parts:
        writer.writerow(part.row(d))
    atomic.write_text(run_dir.print_parts_path, buf.getvalue())
    written.append(run_dir.print_parts_path)
    progress(f"wrote {run_dir.print_parts_path}")
    progress(f"{len(parts)} parts in {time.perf_counter() - t0:.1f} s (mm; masses at "
             f"{d.density:g} g/cm^3)")
    return written


def export_run(run_dir, progress: Callable[[str], None] = print) -> list[Path]:
    """`mjx-gripper export --run DIR`: the run's best hand into DIR/print/ (export_hand)."""
    from mjx_gripper.io.mjcf_export import hand_mjcf
    from mjx_gripper.io.run_dir import RunDir
    from mjx_gripper.scenarios import load_run

    require_libraries()
    rd = RunDir(run_dir)
    cfg, genome, record = load_run(rd.path)
    fitness = record.get("fitness")
    title = f"{cfg.object.shape} {cfg.object.size}" + (
        f", fitness {float(fitness):.1f}" if isinstance(fitness, int | float) else "")
    return export_hand(cfg, genome, hand_mjcf(cfg, genome), rd, progress, title)
