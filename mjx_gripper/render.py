"""A picture of the best hand (docs/design.md, 'Figures and files').

The hand is simulated alone in MuJoCo C (the model holding only its active blocks,
`scene.build_hand_sensor_model`, and the thesis's script, `MujocoC.simulate_models`, recording
the physics state every control period) and drawn with MuJoCo's offscreen renderer
(`mujoco.Renderer`) from a camera looking at the hand and the object:

- the picture (by default the run directory's `RunDir.hand_picture_path`): one frame
  mid-grasp, during the lift (60% of the way through it);
- its filmstrip beside it (`filmstrip_path`: `<name>_filmstrip.png`): four panels: the object
  appears under the open hand, first contact (or the lift's start if no block touches it),
  mid-lift, the end.
- the video (`render_run(..., video=VideoOptions())`, by default `RunDir.hand_video_path`,
  plots/hand.mp4): the grasp from lift-off (the lift's start, `Outcome.lift_time`; the object's
  appearance where the hand never lifts) through a pull test after the episode
  (grasp_tests.py; by default DEFAULT_PULL_LEVEL = 5 x the object's weight, straight down),
  one frame per 1/30 s of simulated time played at 30 fps (real time; `fps`), or at most
  `max_frames` frames spread evenly over the same span (then faster than real time). Under
  each frame a caption: the hand (`genome.describe`), the object, the sample's angle, the
  episode's outcome class (hold / drop / fail, simulated without the pull) and whether the
  pull was survived (`grasp_tests.survived`, with its slip), the simulated time, the phase, and
  while the test runs the pull's force in N and x the weight. The force is read from the
  recording (`pull_forces`: the time into the test, and the slip at each control period's
  start). Encoded with imageio's ffmpeg plugin (imageio-ffmpeg's own ffmpeg binary) as H.264
  in MP4, yuv420p, even frame sizes; where imageio-ffmpeg finds no ffmpeg the video is a GIF
  beside it (`hand.gif`, Pillow), and render_run says so. A `.gif` name asks for a GIF.

The drawing model is the same scene with a chequered floor and softer lights added; those
change no physics, so the recorded states apply to it unchanged.

An evolved controller (`controller.kind = "evolved"`, `genome.controller`) is simulated with the
hand's own genes. A block whose genes stop it once it has touched the object (`press` False)
is drawn in STOPPED_RGBA (green) in every frame where it has stopped, and the filmstrip says
so ("green: stopped on touch"; each panel counts them). "Stopped" is read from the recording,
not recomputed: its servo's velocity target (the recorded ctrl) is exactly 0 while the hand
closes (`stopped_blocks`). Under the script no block ever stops and the pictures are as before.

OpenGL: MuJoCo picks its GL back end (`MUJOCO_GL`) once, when `mujoco` is first imported, and a
process that has imported it cannot switch. `render_run` therefore draws in a fresh Python
process (`python -m mjx_gripper.render`), trying `MUJOCO_GL=egl` first (headless; Mesa's
software EGL works on a CPU-only machine) and then `osmesa` (needs the system's libOSMesa,
Debian package libosmesa6). A `MUJOCO_GL` already set in the environment is tried first.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import math
import os
import subprocess
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from . import grasp_tests as gt
from .io import atomic
from .io.run_dir import RunDir

GL_BACKENDS = ("egl", "osmesa")
EXIT_NO_GL = 3  # the child's exit status when it cannot make an OpenGL context
WIDTH, HEIGHT = 640, 480  # px, the scene's offscreen buffer (scene.build_spec)
MID_LIFT = 0.6  # the main frame: this far through the lift
STOPPED_RGBA = (0.2, 0.75, 0.3, 1.0)  # a block stopped on touch (blocks are yellow, palm blue)
STOPPED_NOTE = "green: stopped on touch"
NO_PULL = "none"  # VideoOptions.pull: film the episode only
DEFAULT_PULL = "down"  # the video's pull test: straight down, the way the weight pulls
# x the object's weight (0.75 N): the middle of grasp_test.pull_levels' ladder, which a firm
# grip holds and a loose one loses
DEFAULT_PULL_LEVEL = 5.0
VIDEO_FPS = 30.0  # frames per second of simulated time, played at the same rate: real time
CAPTION_HEIGHT = 64  # px, the caption band under each frame: 480 + 64 = 544, a multiple of 16
VIDEO_SUFFIXES = (".mp4", ".gif")


@dataclasses.dataclass(frozen=True)
class VideoOptions:
    """What `render_run` films (module doc); raises ValueError on a bad value."""

    out: str | Path | None = None  # default RunDir.hand_video_path; a .gif name writes a GIF
    pull: str = DEFAULT_PULL  # a grasp_tests.DIRECTIONS name, or NO_PULL
    pull_level: float = DEFAULT_PULL_LEVEL  # the pull's peak, x the object's weight
    fps: float = VIDEO_FPS  # frames per second of simulated time, and of the video
    max_frames: int | None = None  # at most this many frames, spread over the whole span

    def __post_init__(self):
        if self.pull != NO_PULL and self.pull not in gt.DIRECTIONS:
            raise ValueError(f"pull {self.pull!r}: expected one of "
                             f"{', '.join((*gt.DIRECTION_NAMES, NO_PULL))}")
        if not (math.isfinite(self.pull_level) and self.pull_level > 0):
            raise ValueError(f"pull level {self.pull_level}: expected a finite number > 0 "
                             "(x the object's weight)")
        if not (math.isfinite(self.fps) and self.fps > 0):
            raise ValueError(f"fps {self.fps}: expected a finite number > 0")
        if self.max_frames is not None and self.max_frames < 1:
            raise ValueError(f"max frames {self.max_frames}: expected 1 or more")
        if self.out is not None and Path(self.out).suffix.lower() not in VIDEO_SUFFIXES:
            raise ValueError(f"video {self.out}: expected a name ending in "
                             f"{' or '.join(VIDEO_SUFFIXES)}")


def render_run(run_dir: str | Path, out: str | Path | None = None, filmstrip: bool = True,
               angle_deg: float | None = None, timeout: float = 600.0, picture: bool = True,
               video: VideoOptions | None = None) -> list[Path]:
    """Renders a run's best hand mid-grasp (default RunDir.hand_picture_path, and its
    filmstrip beside it; not if `picture` is False) and, if `video` is given, the video of its
    grasp through the pull test (default RunDir.hand_video_path); returns the files written.

    Runs in a child process with MUJOCO_GL set (module doc); raises RuntimeError with each
    back end's error if none can draw. A GIF written in place of an MP4 (no ffmpeg) is said on
    stderr.
    """
    from .scenarios import load_run

    if not picture and video is None:
        raise ValueError("nothing to render: neither the picture nor the video")
    run_dir = Path(run_dir)
    load_run(run_dir)  # a missing or broken run directory fails here, not in the child
    out = Path(out) if out is not None else RunDir(run_dir).hand_picture_path
    if video is not None:
        video = dataclasses.replace(video, out=Path(video.out) if video.out is not None
                                    else RunDir(run_dir).hand_video_path)
    for folder in {*([out.parent] if picture else []), *([video.out.parent] if video else [])}:
        atomic.check_writable(folder)  # OSError naming the folder, not a renderer's failure
    with RunDir(run_dir).lock():  # one writer per run directory: not while the run evolves
        return _render_in_child(run_dir, out, filmstrip, angle_deg, timeout, picture, video)


def _render_in_child(run_dir: Path, out: Path, filmstrip: bool, angle_deg: float | None,
                     timeout: float, picture: bool = True,
                     video: VideoOptions | None = None) -> list[Path]:
    cmd = [sys.executable, "-m", "mjx_gripper.render", "--run", str(run_dir), "--out", str(out)]
    if not filmstrip:
        cmd.append("--no-filmstrip")
    if angle_deg is not None:
        cmd += ["--angle", repr(float(angle_deg))]
    if not picture:
        cmd.append("--no-picture")
    if video is not None:
        cmd += [f"--video={video.out}", f"--pull={video.pull}",
                f"--pull-level={float(video.pull_level)!r}", f"--fps={float(video.fps)!r}"]
        if video.max_frames is not None:
            cmd.append(f"--max-frames={int(video.max_frames)}")
    tried = []
    preset = os.environ.get("MUJOCO_GL", "").strip().lower()
    backends = ([preset] if preset else []) + [b for b in GL_BACKENDS if b != preset]
    for gl in backends:
        env = {**os.environ, "MUJOCO_GL": gl, "PYOPENGL_PLATFORM": gl}
        proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout)
        if proc.returncode == 0:
            for line in proc.stdout.splitlines():
                if line.startswith("note: "):
                    print(line, file=sys.stderr)
            return [Path(line.removeprefix("wrote ").strip())
                    for line in proc.stdout.splitlines() if line.startswith("wrote ")]
        tail = (proc.stderr.strip().splitlines() or ["(no error output)"])[-1]
        if proc.returncode != EXIT_NO_GL:  # not a GL problem: another back end won't help
            raise RuntimeError(f"rendering {run_dir} failed (MUJOCO_GL={gl}): {tail}")
        tried.append(f"MUJOCO_GL={gl}: {tail}")
    raise RuntimeError("could not render offscreen; " + "; ".join(tried) +
                       " (for osmesa install Debian's libosmesa6)")


def filmstrip_path(out: str | Path) -> Path:
    """<name>.png -> <name>_filmstrip.png."""
    out = Path(out)
    return out.with_name(out.stem + "_filmstrip" + out.suffix)


# ------------------------------------------------------------ in-process (GL already chosen)


def simulate_hand(cfg, genome, angle: float, offset=(0.0, 0.0), pull=None) -> dict[str, Any]:
    """One hand in one sample on MuJoCo C, recorded every control period; an evolved hand
    (`genome.controller` not None) runs its own controller genes, otherwise the script.
    `pull` (float[3], the peak in object weights; `pull_vector`), if given, adds the pull test
    after the episode (grasp_tests.py), recorded too.

    The model holds only the hand's active blocks (`scene.build_hand_sensor_model`); a hand
    with no block at all runs on the superset with every block parked (the model the
    evolution evaluated), since the reduced model of an empty hand has no contact sensors.

    Returns dict: model (the simulated MjModel), idx, reduced (bool, the hand-only model),
    states float64[K, nstate] (full physics), ctrls float64[K, nu] (the controls of each
    period), times float[K] s, outcome (Outcome, [1]; with a pull, at the test's end), stopped
    bool[K, 5, 3] (`stopped_blocks`), pull (float64[3] or None), episode_periods (int, the
    episode's control periods: the test's first is this index), test_start (s).
    """
    import jax

    from .backends.mujoco_c import MujocoC
    from .scene import build_hand_sensor_model
    from .worlds import as_worlds

    active = np.asarray(genome.active, bool)
    length = np.asarray(genome.length, np.float64)
    height = np.asarray(genome.height, np.float64)
    roll = MujocoC(cfg, num_threads=1)
    reduced = bool(active.any())
    if reduced:
        model, idx = build_hand_sensor_model(cfg, active, length, height)
    else:
        model, idx = roll.hand_model(active, length, height, np.float32(1.0)), roll.idx
    record: list = []
    genes = None if genome.controller is None else jax.tree.map(
        lambda x: np.asarray(x)[None], genome.controller)  # one world: a leading axis of 1
    if pull is not None:
        pull = np.asarray(pull, np.float64).reshape(3)
    world = as_worlds(active[None], length[None], height[None], [angle],
                      np.reshape(offset, (1, 2)), [1.0], [idx.gap], genes,
                      None if pull is None else pull[None])
    try:
        outcome = roll.simulate_models([model], idx, world, record=record)
    finally:
        roll.close()
    states = np.stack([s[0] for s, _ in record])
    ctrls = np.stack([c[0] for _, c in record])
    n_sub = cfg.controller.control_substeps
    dt = n_sub * cfg.world.timestep
    n_episode = cfg.world.num_steps // n_sub
    return {"model": model, "idx": idx, "reduced": reduced, "states": states, "ctrls": ctrls,
            "times": np.arange(len(record)) * dt, "outcome": outcome,
            "stopped": stopped_blocks(ctrls, idx, active), "pull": pull,
            "episode_periods": n_episode, "test_start": n_episode * dt}


def pull_vector(direction: str, level: float) -> np.ndarray | None:
    """float64[3]: a pull's peak in object weights, `level` x the unit vector of `direction`
    (grasp_tests.DIRECTIONS); None for NO_PULL."""
    if direction == NO_PULL:
        return None
    return float(level) * np.asarray(gt.DIRECTIONS[direction], np.float64)


def pull_forces(sim: dict[str, Any], cfg) -> np.ndarray:
    """float64[K, 3], N: the pull's force at the start of each recorded control period (0
    outside the test), read from the recording the way the backend sets it
    (`grasp_tests.pull_force`): the time into the test, and the slip so far, here the object's
    largest displacement in the hand over the recorded periods' starts (the backend's also
    sees the steps between them, so it may stop the force a period or so earlier)."""
    forces = np.zeros((len(sim["states"]), 3))
    n0 = sim["episode_periods"]
    if sim.get("pull") is None or n0 >= len(forces):
        return forces
    nq = sim["model"].nq
    place = gt.hand_place(np, sim["states"][n0:, 1:1 + nq], sim["idx"])
    slip = np.maximum.accumulate(np.linalg.norm(place - place[0], axis=-1))
    tau = sim["times"][n0:] - sim["test_start"]
    forces[n0:] = gt.pull_force(np, tau, sim["pull"][None, :], slip, cfg)
    return forces


def object_shown(sim: dict[str, Any]) -> np.ndarray:
    """bool[K]: the object has appeared (it waits far away, scene.PARK_XY, until then)."""
    oq = 1 + sim["idx"].object_qpos  # full-physics state: time, then qpos
    return np.linalg.norm(sim["states"][:, oq:oq + 2], axis=-1) < 1.0


def video_frames(sim: dict[str, Any], fps: float = VIDEO_FPS,
                 max_frames: int | None = None) -> np.ndarray:
    """int[N]: the recorded control periods to film, from the lift's start (the object's
    appearance where the hand did not lift within the episode) to the last one: the period
    nearest every 1/fps s of simulated time, or `max_frames` of them spread evenly from the
    first to the last."""
    times = sim["times"]
    last = len(times) - 1
    dt = float(times[1] - times[0]) if last > 0 else 1.0
    lift = float(sim["outcome"].lift_time[0])
    if 0 <= lift < sim["test_start"]:  # a script may lift only during a test: not lift-off
        first = int(np.clip(np.rint(lift / dt), 0, last))
    else:
        shown = np.flatnonzero(object_shown(sim))
        first = int(shown[0]) if len(shown) else 0
    span = float(times[last] - times[first])
    n = int(np.floor(span * fps + 1e-9)) + 1
    if max_frames is not None and n > max_frames:
        targets = np.linspace(times[first], times[last], max_frames)
    else:
        targets = times[first] + np.arange(n) / fps
    return np.clip(np.rint(targets / dt).astype(int), first, last)


def stopped_blocks(ctrls: np.ndarray, idx, active) -> np.ndarray:
    """bool[K, 5, 3]: the active blocks stopped on touch in each recorded control period.

    From the recorded controls `ctrls` [K, nu] alone: while the hand opens every active
    block's servo is driven outward (ctrl < 0); while it closes a block's ctrl is its closing
    speed (> 0: `controller.speed_range` starts above 0, the script's joint_speed too) unless
    it has stopped on touch, when the evolved controller sets it to exactly 0. So a block is
    stopped where the hand closes (no active block's ctrl is negative) and its ctrl is 0.
    """
    ctrls = np.asarray(ctrls, np.float64)
    active = np.asarray(active, bool)
    act = np.asarray(idx.block_actuator)
    if ctrls.ndim != 2 or active.shape != act.shape:
        raise ValueError(f"stopped_blocks takes ctrls [K, nu] and an active mask {act.shape}, "
                         f"got {ctrls.shape} and {active.shape}")
    present = active & (act >= 0)  # a block of the hand that the model holds
    block_ctrl = np.where(present, ctrls[:, np.where(present, act, 0)], 0.0)  # [K, 5, 3]
    closing = ~np.any(present & (block_ctrl < 0), axis=(1, 2))
    return present & closing[:, None, None] & (block_ctrl == 0.0)


def key_frames(sim: dict[str, Any], cfg) -> dict[str, int]:
    """Control periods to draw: appear, contact, mid_lift, end (indices into sim['states'])."""
    times, out = sim["times"], sim["outcome"]
    last = len(times) - 1
    end_t = times[-1]

    def at(t: float) -> int:
        return int(np.clip(np.searchsorted(times, t), 0, last))

    lift = float(out.lift_time[0])
    touch = float(out.touch_time[0])
    c = cfg.controller
    if lift < 0:  # never lifted within the episode
        lift = end_t
    lift_end = min(end_t, lift + c.lift_height / c.lift_speed)
    return {
        "appear": min(1, last),
        "contact": at(touch if touch >= 0 else lift),
        "mid_lift": at(lift + MID_LIFT * (lift_end - lift)),
        "end": last,
    }


def drawing_spec(cfg, genome=None):
    """The hand-only scene (the superset if genome is None) with a chequered floor, sky and
    extra light (no physics change)."""
    import mujoco

    from .scene import build_spec

    hand = None if genome is None else (np.asarray(genome.active, bool),
                                        np.asarray(genome.length, float),
                                        np.asarray(genome.height, float))
    spec = build_spec(cfg, hand)
    spec.add_texture(name="floor", type=mujoco.mjtTexture.mjTEXTURE_2D,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER, width=256, height=256,
                     rgb1=[0.66, 0.69, 0.72], rgb2=[0.58, 0.61, 0.64])
    spec.add_texture(name="sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT, width=256, height=256,
                     rgb1=[0.85, 0.9, 0.97], rgb2=[0.45, 0.55, 0.7])
    mat = spec.add_material(name="floor", texrepeat=[40, 40])
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "floor"
    ground = spec.geom("ground")
    ground.material = "floor"
    ground.rgba = [1, 1, 1, 1]
    spec.worldbody.add_light(pos=[0.6, 0.6, 1.2], dir=[-0.5, -0.5, -1], diffuse=[0.5, 0.5, 0.5],
                             castshadow=False)
    spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
    spec.visual.headlight.diffuse = [0.45, 0.45, 0.45]
    return spec


def _bounds(data, idx) -> tuple[np.ndarray, np.ndarray]:
    """The box (lo, hi), m, around the palm, the blocks and the object (if not parked)."""
    blocks = idx.block_geom[idx.block_geom >= 0]
    points = [data.xpos[idx.palm_body], *data.geom_xpos[blocks]]
    obj = np.array(data.xpos[idx.object_body])
    if np.linalg.norm(obj[:2]) < 1.0:  # not parked far away
        r = float(np.max(idx.half_sizes))
        points += [obj + [0, 0, r], obj - [0, 0, r]]
    points = np.array(points)
    margin = 0.5 * cfg_block_reach(idx)  # geom centres: add about half a block around them
    lo, hi = points.min(0) - margin, points.max(0) + margin
    lo[2] = max(lo[2], 0.0)
    return lo, hi


def cfg_block_reach(idx) -> float:
    """Half the largest object extent or 4 cm, whichever is larger, m (framing margin)."""
    return max(0.04, float(np.max(idx.half_sizes)))


def _camera(lo: np.ndarray, hi: np.ndarray):
    """A free camera looking at the middle of the box (lo, hi) from the side and a little
    above, far enough to see all of it."""
    import mujoco

    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = (lo + hi) / 2 + [0.0, 0.0, 0.1 * (hi[2] - lo[2])]
    cam.distance = 1.5 * float(np.max(hi - lo)) + 0.1
    cam.azimuth = 35.0
    cam.elevation = -16.0
    return cam


def block_geoms(model) -> np.ndarray:
    """int[5, 3]: the drawing model's block geoms by name (`block_<slot>_<depth>`), -1 where
    the model has no such block."""
    import mujoco

    from .types import MAX_DEPTH, N_SLOTS

    return np.array([[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"block_{s}_{d}")
                      for d in range(MAX_DEPTH)] for s in range(N_SLOTS)])


def paint_stopped(model, geoms: np.ndarray, base_rgba: np.ndarray, stopped) -> None:
    """Sets the block geoms' colours in `model` for one frame: STOPPED_RGBA for the blocks
    `stopped` (bool[5, 3]), their own colour (`base_rgba` [ngeom, 4]) for the others."""
    stopped = np.asarray(stopped, bool)
    ids = geoms[geoms >= 0]
    model.geom_rgba[ids] = base_rgba[ids]
    model.geom_rgba[geoms[stopped & (geoms >= 0)]] = STOPPED_RGBA


def render_frames(cfg, genome, sim: dict[str, Any], frames: Sequence[int],
                  width: int = WIDTH, height: int = HEIGHT) -> list[np.ndarray]:
    """RGB images uint8[H, W, 3] of the recorded states `frames`, all from one camera that
    sees the hand and the object in every one of them (needs a GL context). Blocks stopped on
    touch in a frame (`sim['stopped']`) are drawn in STOPPED_RGBA."""
    import mujoco

    if sim["reduced"]:
        model = drawing_spec(cfg, genome).compile()
    else:  # the superset, the hand's fields applied (parked blocks are 1 mm cubes)
        from .model import apply_genome_c

        model = apply_genome_c(drawing_spec(cfg).compile(), np.asarray(genome.active, bool),
                               np.asarray(genome.length), np.asarray(genome.height), 1.0, cfg,
                               sim["idx"])
    sim_model = sim["model"]
    if (model.nq, model.nv, model.na) != (sim_model.nq, sim_model.nv, sim_model.na):
        raise RuntimeError("drawing model and simulated model differ in their state layout")
    datas = []
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    for k in frames:
        data = mujoco.MjData(model)
        mujoco.mj_setState(model, data, sim["states"][k], spec)
        mujoco.mj_forward(model, data)
        datas.append(data)
    boxes = [_bounds(d, sim["idx"]) for d in datas]
    cam = _camera(np.min([b[0] for b in boxes], 0), np.max([b[1] for b in boxes], 0))
    renderer = mujoco.Renderer(model, height, width)
    geoms, base_rgba = block_geoms(model), model.geom_rgba.copy()
    stopped = sim.get("stopped")
    images = []
    try:
        for k, data in zip(frames, datas, strict=True):
            if stopped is not None:
                paint_stopped(model, geoms, base_rgba, stopped[k])
            renderer.update_scene(data, camera=cam)
            images.append(renderer.render().copy())
    finally:
        renderer.close()
    return images


def _save_png(path: Path, image: np.ndarray, note: str | None = None) -> Path:
    """The image as a PNG of its own size; `note`, if given, in its top left corner."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    h, w = image.shape[:2]
    fig = Figure(figsize=(w / 100, h / 100), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_axes((0, 0, 1, 1))
    ax.imshow(image)
    ax.set_axis_off()
    if note:
        ax.text(0.02, 0.97, note, transform=ax.transAxes, ha="left", va="top", fontsize=9,
                bbox={"facecolor": "white", "alpha": 0.8, "edgecolor": "none"})
    return atomic.write_with(path, lambda fh: fig.savefig(fh, format="png", dpi=100))


def _save_filmstrip(path: Path, images: Sequence[np.ndarray], titles: Sequence[str],
                    suptitle: str) -> Path:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    n = len(images)
    fig = Figure(figsize=(3.2 * n, 2.9), dpi=110)
    FigureCanvasAgg(fig)
    for i, (img, title) in enumerate(zip(images, titles, strict=True)):
        ax = fig.add_subplot(1, n, i + 1)
        ax.imshow(img)
        ax.set_title(title, fontsize=9)
        ax.set_axis_off()
    fig.suptitle(suptitle, fontsize=10)
    fig.tight_layout()
    return atomic.write_with(path, lambda fh: fig.savefig(fh, format="png"))


def render_hand(cfg, genome, out: str | Path, filmstrip: bool = True,
                angle_deg: float | None = None, picture: bool = True,
                video: VideoOptions | None = None,
                note_fn: Callable[[str], None] | None = None) -> list[Path]:
    """Simulates one hand in one sample (default training sample 0, no noise) and writes
    the mid-grasp PNG (and the filmstrip) unless `picture` is False, and the video if `video`
    is given (its `out` set; the pull test simulated apart, so the episode's outcome class is
    the one without it); in this process, so MUJOCO_GL must be usable."""
    from .fitness import CLASS_NAMES, classify

    if angle_deg is None:
        angle_deg = float(cfg.object.angles[0])
    sim = simulate_hand(cfg, genome, np.deg2rad(angle_deg))
    outcome = CLASS_NAMES[int(classify(sim["outcome"], cfg)[0])]
    written = _write_pictures(cfg, genome, sim, out, filmstrip, angle_deg,
                              outcome) if picture else []
    if video is not None:
        pull = pull_vector(video.pull, video.pull_level)
        filmed = sim if pull is None else simulate_hand(cfg, genome, np.deg2rad(angle_deg),
                                                        pull=pull)
        written.append(render_video(cfg, genome, filmed, video.out, angle_deg, outcome,
                                    video.fps, video.max_frames, note_fn))
    return written


def _write_pictures(cfg, genome, sim: dict[str, Any], out: str | Path, filmstrip: bool,
                    angle_deg: float, outcome: str) -> list[Path]:
    """The mid-grasp PNG and (if `filmstrip`) the filmstrip of a recorded episode."""
    from .genome import describe

    out = Path(out)
    frames = key_frames(sim, cfg)
    order = ("appear", "contact", "mid_lift", "end")
    images = render_frames(cfg, genome, sim, [frames[k] for k in order])
    evolved = genome.controller is not None
    written = [_save_png(out, images[2], stopped_note(sim, frames["mid_lift"], genome)
                         if evolved else None)]
    if filmstrip:
        t = sim["times"]
        names = {"appear": "object appears", "contact": "first contact",
                 "mid_lift": "lifting", "end": "end"}
        titles = [f"{names[k]} (t = {t[frames[k]]:.2f} s)" for k in order]
        head = (f"{describe(genome)}; {cfg.object.size} {cfg.object.shape} at "
                f"{angle_deg:g} deg: {outcome}")
        if evolved:  # the script never stops a block: its filmstrip stays as it was
            titles = [f"{title}, {int(sim['stopped'][frames[k]].sum())} stopped"
                      for title, k in zip(titles, order, strict=True)]
            head += f"\n{STOPPED_NOTE}"
        written.append(_save_filmstrip(filmstrip_path(out), images, titles, head))
    return written


# ------------------------------------------------------------ the video


def video_captions(cfg, genome, sim: dict[str, Any], frames: Sequence[int], angle_deg: float,
                   episode_class: str) -> list[list[str]]:
    """Three caption lines per filmed frame: the hand; the object, sample, outcome and pull
    result; the simulated time, phase and (during the test) the pull's force."""
    from .fitness import Outcome
    from .genome import describe

    evolved = genome.controller is not None
    head = describe(genome) + (f"; {STOPPED_NOTE}" if evolved else "")
    o = cfg.object
    result = f"{o.size} {o.shape}, sample at {angle_deg:g} deg: {episode_class}"
    pull = sim.get("pull")
    direction, level = gt.describe_pull(pull) if pull is not None else (NO_PULL, 0.0)
    if pull is not None:
        out = Outcome(*(np.asarray(x) for x in sim["outcome"]))
        held = bool(gt.survived(out, cfg)[0])
        result += (f"; pull {level:g} x weight {direction}: "
                   f"{'survived' if held else 'not survived'} "
                   f"(slip {1000 * float(out.slip[0]):.1f} mm)")
    forces = pull_forces(sim, cfg)
    w = gt.weight(cfg)
    c = cfg.controller
    lift = float(sim["outcome"].lift_time[0])
    lift_end = lift + c.lift_height / c.lift_speed
    captions = []
    for k in frames:
        t = float(sim["times"][k])
        if pull is not None and k >= sim["episode_periods"]:
            f = float(np.linalg.norm(forces[k]))
            phase = (f"pull test: {f:.2f} N = {f / w:.1f} x weight {direction}"
                     if f > 0 or k == sim["episode_periods"] else
                     "pull test: slipped out, the force is off")
        elif lift < 0 or t < lift:
            phase = "never lifted" if lift < 0 else "before the lift"
        else:
            phase = "lifting" if t < lift_end else "holding up"
        line = f"t = {t:.2f} s   {phase}"
        if evolved:
            line += f"   ({int(sim['stopped'][k].sum())} stopped)"
        captions.append([head, result, line])
    return captions


@functools.cache
def _font(size: int):
    """DejaVu Sans (matplotlib's own font) at `size` px; Pillow's default if it is missing."""
    from matplotlib import font_manager
    from PIL import ImageFont

    try:
        return ImageFont.truetype(font_manager.findfont("DejaVu Sans"), size)
    except OSError:
        return ImageFont.load_default()


def caption_band(lines: Sequence[str], width: int, height: int = CAPTION_HEIGHT,
                 size: int = 14) -> np.ndarray:
    """uint8[height, width, 3]: the lines in dark grey on white, each shrunk (to 8 px) until
    it fits the width."""
    from PIL import Image, ImageDraw

    band = Image.new("RGB", (width, height), (255, 255, 255))
    draw = ImageDraw.Draw(band)
    pad, step = 6, height // max(len(lines), 1)
    for i, line in enumerate(lines):
        px = size
        while px > 8 and draw.textlength(line, font=_font(px)) > width - 2 * pad:
            px -= 1
        draw.text((pad, 2 + i * step), line, fill=(30, 30, 30), font=_font(px))
    return np.asarray(band)


def with_caption(image: np.ndarray, lines: Sequence[str]) -> np.ndarray:
    """uint8[H + CAPTION_HEIGHT, W, 3]: the image with its caption band under it."""
    return np.concatenate([image, caption_band(lines, image.shape[1])], axis=0)


def h264_encoder() -> str | None:
    """The ffmpeg binary imageio-ffmpeg uses (its wheel's own, or IMAGEIO_FFMPEG_EXE), or None
    where it finds none (or is not installed)."""
    try:
        import imageio_ffmpeg

        return imageio_ffmpeg.get_ffmpeg_exe()
    except (ImportError, RuntimeError):
        return None


def video_path(out: str | Path) -> tuple[Path, str | None]:
    """(the path to write, a note or None): a `.mp4` name becomes `.gif` where no H.264
    encoder is found (`h264_encoder`)."""
    out = Path(out)
    if out.suffix.lower() == ".mp4" and h264_encoder() is None:
        gif = out.with_suffix(".gif")
        return gif, (f"no ffmpeg for an MP4 (pip install imageio-ffmpeg): the video is a GIF, "
                     f"{gif}")
    return out, None


def _even(frame: np.ndarray) -> np.ndarray:
    """The frame padded (edge pixels repeated) to an even height and width (yuv420p)."""
    h, w = frame.shape[:2]
    return np.pad(frame, ((0, h % 2), (0, w % 2), (0, 0)), mode="edge")


def write_video(path: str | Path, frames: Sequence[np.ndarray], fps: float) -> Path:
    """Writes RGB frames (uint8[H, W, 3], one size) as a video played at `fps`: H.264 in MP4
    (yuv420p, sizes made even) for a `.mp4` path, an endlessly looping GIF for `.gif`;
    atomically. Returns the path."""
    import imageio.v3 as iio

    path = Path(path)
    suffix = path.suffix.lower()
    frames = [np.ascontiguousarray(f[..., :3], dtype=np.uint8) for f in frames]
    if not frames:
        raise ValueError("write_video: no frames")
    if suffix == ".mp4":
        data = iio.imwrite("<bytes>", [_even(f) for f in frames], extension=".mp4",
                           plugin="FFMPEG", fps=fps, codec="libx264", pixelformat="yuv420p",
                           macro_block_size=2, ffmpeg_log_level="error",
                           output_params=["-movflags", "+faststart"])
    elif suffix == ".gif":  # Pillow: each frame's duration in ms, looping
        data = iio.imwrite("<bytes>", frames, extension=".gif", plugin="pillow",
                           duration=1000.0 / fps, loop=0)
    else:
        raise ValueError(f"write_video: {path.name}: expected a .mp4 or .gif name")
    return atomic.write_bytes(path, data)


def render_video(cfg, genome, sim: dict[str, Any], out: str | Path, angle_deg: float,
                 episode_class: str, fps: float = VIDEO_FPS, max_frames: int | None = None,
                 note_fn: Callable[[str], None] | None = None) -> Path:
    """Films a recorded simulation (`simulate_hand`, with or without a pull) from lift-off to
    its end (`video_frames`), captions every frame and writes the video (`video_path`: a GIF
    where no H.264 encoder is found, said through `note_fn`); returns the path written."""
    path, note = video_path(out)
    if note and note_fn is not None:
        note_fn(note)
    frames = [int(k) for k in video_frames(sim, fps, max_frames)]
    images = render_frames(cfg, genome, sim, frames)
    captions = video_captions(cfg, genome, sim, frames, angle_deg, episode_class)
    return write_video(path, [with_caption(img, lines)
                              for img, lines in zip(images, captions, strict=True)], fps)


def stopped_note(sim: dict[str, Any], frame: int, genome) -> str:
    """The single picture's legend: 'green: stopped on touch (3 of 12 blocks)'."""
    n = int(np.asarray(genome.active, bool).sum())
    return f"{STOPPED_NOTE} ({int(sim['stopped'][frame].sum())} of {n} blocks)"


def main(argv: Sequence[str] | None = None) -> int:
    """`python -m mjx_gripper.render --run DIR [--out PNG] [--video MP4 ...]` (what
    render_run runs)."""
    p = argparse.ArgumentParser(prog="python -m mjx_gripper.render",
                                description="render a run's best hand (MUJOCO_GL must be set)")
    p.add_argument("--run", required=True)
    p.add_argument("--out")
    p.add_argument("--angle", type=float)
    p.add_argument("--no-filmstrip", action="store_true")
    p.add_argument("--no-picture", action="store_true")
    p.add_argument("--video", help="the video to write (none without it)")
    p.add_argument("--pull", default=DEFAULT_PULL)
    p.add_argument("--pull-level", type=float, default=DEFAULT_PULL_LEVEL)
    p.add_argument("--fps", type=float, default=VIDEO_FPS)
    p.add_argument("--max-frames", type=int)
    args = p.parse_args(argv)
    from .scenarios import load_run

    cfg, genome, _ = load_run(args.run)
    out = Path(args.out) if args.out else RunDir(args.run).hand_picture_path
    video = None if args.video is None else VideoOptions(
        Path(args.video), args.pull, args.pull_level, args.fps, args.max_frames)
    try:
        import mujoco

        mujoco.Renderer(mujoco.MjModel.from_xml_string("<mujoco/>"), 8, 8).close()
    except Exception as e:  # noqa: BLE001 (any failure to make a context: try another GL)
        print(f"no OpenGL context with MUJOCO_GL={os.environ.get('MUJOCO_GL')}: "
              f"{type(e).__name__}: {e}", file=sys.stderr)
        return EXIT_NO_GL
    for path in render_hand(cfg, genome, out, not args.no_filmstrip, args.angle,
                            not args.no_picture, video,
                            lambda note: print(f"note: {note}", flush=True)):
        print(f"wrote {path}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
