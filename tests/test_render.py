"""Rendering the best hand (render.py): offscreen PNGs of a real (tiny) run, key frames, and
the video of its grasp through a pull test (MP4, GIF fallback)."""

import dataclasses

import imageio.v2 as iio2
import imageio.v3 as iio
import numpy as np
import pytest
from matplotlib.image import imread

from mjx_gripper import controller_genes as cg
from mjx_gripper import grasp_tests as gt
from mjx_gripper import render, runner
from mjx_gripper.config import load_config, to_toml
from mjx_gripper.genome import Genome, describe, save_json
from mjx_gripper.io import atomic
from mjx_gripper.io.run_dir import RunDir
from mjx_gripper.reference import load_reference_hands
from mjx_gripper.render import (
    CAPTION_HEIGHT,
    HEIGHT,
    STOPPED_RGBA,
    WIDTH,
    VideoOptions,
    block_geoms,
    drawing_spec,
    filmstrip_path,
    key_frames,
    paint_stopped,
    pull_forces,
    pull_vector,
    render_run,
    simulate_hand,
    stopped_blocks,
    video_captions,
    video_frames,
    video_path,
    with_caption,
    write_video,
)

# 1200 steps (1.08 s): the lift starts within the episode, so 'mid-lift' is a lift frame
TINY = {"object.shape": "sphere", "object.size": "medium", "world.num_steps": 1200,
        "ga.population_size": 10, "ga.elite_fraction": 0.2, "ga.num_generations": 2,
        "run.backend": "mujoco"}


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    cfg = load_config(overrides={**TINY, "run.out_dir": str(tmp_path_factory.mktemp("runs"))})
    return runner.run(cfg, progress=lambda _line: None)[1]


def colour_shares(img: np.ndarray) -> tuple[float, float]:
    """Shares of pixels that look like the object (orange-red) and the blocks (yellow)."""
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    red = (r > 0.4) & (g < 0.6 * r) & (b < 0.5 * r)
    yellow = (r > 0.4) & (g > 0.7 * r) & (b < 0.55 * g)
    return float(red.mean()), float(yellow.mean())


@pytest.mark.slow  # a GL process: the slower tier
def test_render_run_writes_nontrivial_pngs(run_dir):
    written = render_run(run_dir)
    out = run_dir / "plots" / "hand.png"
    assert written == [out, filmstrip_path(out)]
    img = imread(out)[..., :3]
    assert img.shape[:2] == (480, 640)
    assert img.std() > 0.05  # not a single colour
    assert len(np.unique((img * 255).astype(np.uint8).reshape(-1, 3), axis=0)) > 500
    red, yellow = colour_shares(img)
    assert red > 0.005, "the object is not visible"
    assert yellow > 0.005, "the hand's blocks are not visible"
    strip = imread(filmstrip_path(out))
    assert strip.shape[1] > 3 * strip.shape[0]  # four panels side by side


@pytest.mark.slow  # a second GL process: the slower tier
def test_render_run_to_a_given_path_without_filmstrip(run_dir, tmp_path):
    out = tmp_path / "pics" / "best.png"
    assert render_run(run_dir, out, filmstrip=False, angle_deg=0.0) == [out]
    assert out.read_bytes()[:4] == b"\x89PNG" and not filmstrip_path(out).exists()


def test_key_frames_follow_the_script():
    """The full hand on the large sphere: appear < contact < mid-lift < end, the mid-lift
    frame during the lift with the sphere lifted."""
    cfg = load_config(overrides={"object.shape": "sphere", "object.size": "large",
                                 "world.num_steps": 2500})
    h = load_reference_hands()["full"]
    sim = simulate_hand(cfg, Genome(h.active, h.length, h.height), 0.0)
    f = key_frames(sim, cfg)
    assert f["appear"] < f["contact"] < f["mid_lift"] < f["end"] == len(sim["states"]) - 1
    t = sim["times"]
    assert t[f["mid_lift"]] > sim["outcome"].lift_time[0]
    oz = 1 + sim["idx"].object_qpos + 2  # FULLPHYSICS state: time, then qpos
    z = sim["states"][:, oz]
    assert z[f["mid_lift"]] > z[f["contact"]] + 0.01  # the sphere is up by more than 1 cm


@pytest.mark.slow  # a second GL process: the slower tier
def test_cli_render(run_dir, tmp_path, capsys):
    """The picture and (by default) a short video: what `make render ARGS="--max-frames 3"`
    writes."""
    from mjx_gripper.cli import main

    out, video = tmp_path / "hand.png", tmp_path / "hand.mp4"
    assert main(["render", "--run", str(run_dir), "--out", str(out), "--no-filmstrip",
                 "--video-out", str(video), "--max-frames", "3"]) == 0
    printed = capsys.readouterr().out
    assert out.exists() and f"wrote {out}" in printed and f"wrote {video}" in printed
    assert iio.imread(video, index=None, plugin="FFMPEG").shape[0] == 3
    assert main(["render", "--run", str(tmp_path / "missing")]) == 2


# ------------------------------------------------------------ the video

PULL_TINY = {**TINY, "world.num_steps": 2000}  # 1.8 s: the reference hand holds the sphere


@pytest.fixture(scope="module")
def pulled():
    """The reference hand 'medium_sphere' on the medium sphere with a pull test: 5 x the
    weight down (held), 100 x (slips out)."""
    cfg = load_config(overrides=PULL_TINY)
    h = load_reference_hands()["medium_sphere"]
    genome = Genome(h.active, h.length, h.height)
    sims = {k: simulate_hand(cfg, genome, 0.0, pull=pull_vector("down", k)) for k in (5.0, 100.0)}
    return cfg, genome, sims


@pytest.fixture(scope="module")
def video_run(tmp_path_factory):
    """A run directory holding the reference hand 'medium_sphere' (nothing evolved)."""
    cfg = load_config(overrides=TINY)
    rd = RunDir(tmp_path_factory.mktemp("video") / "run")
    rd.path.mkdir()
    atomic.write_text(rd.config_path, to_toml(cfg))
    h = load_reference_hands()["medium_sphere"]
    save_json(rd.best_genome_path, Genome(h.active, h.length, h.height))
    return rd


def test_the_pull_test_is_recorded_and_its_force_read_back(pulled):
    """The record runs on through the test; the force is 0 in the episode, ramps to 5 x the
    weight (straight down) and stays there while the hand holds; at 100 x it stops once the
    sphere has slipped out."""
    cfg, _, sims = pulled
    sim = sims[5.0]
    n0 = sim["episode_periods"]
    assert n0 == cfg.world.num_steps // cfg.controller.control_substeps
    assert len(sim["states"]) == n0 + gt.num_periods(cfg, True, False)
    assert bool(gt.survived(sim["outcome"], cfg)[0])
    f = pull_forces(sim, cfg)
    assert not f[:n0 + 1].any()  # none in the episode, 0 at the test's start
    np.testing.assert_allclose(f[:, :2], 0.0)
    tau = sim["times"][n0:] - sim["test_start"]
    want = np.clip(tau / cfg.grasp_test.pull_ramp, 0, 1) * 5.0 * gt.weight(cfg)
    np.testing.assert_allclose(-f[n0:, 2], want, rtol=1e-12)
    lost = sims[100.0]
    assert not gt.survived(lost["outcome"], cfg)[0]
    f = np.linalg.norm(pull_forces(lost, cfg), axis=-1)
    assert f[n0 + 1] > 0 and f[-1] == 0.0  # on, then off once the sphere slipped out


def test_video_frames_run_from_lift_off_to_the_tests_end(pulled):
    """One frame per 1/30 s of simulated time from the lift's start; with max_frames, that
    many spread from the first to the last recorded period."""
    _, _, sims = pulled
    sim = sims[5.0]
    times, last = sim["times"], len(sim["times"]) - 1
    dt = times[1] - times[0]
    frames = video_frames(sim)
    assert frames[0] == round(sim["outcome"].lift_time[0] / dt)
    assert np.all(np.abs(np.diff(times[frames]) - 1 / 30) <= dt + 1e-12)  # each within dt/2
    assert times[last] - times[frames[-1]] < 1 / 30
    few = video_frames(sim, max_frames=4)
    assert len(few) == 4 and few[0] == frames[0] and few[-1] == last
    assert np.all(np.diff(few) > 0)
    assert abs(len(video_frames(sim, fps=10.0)) - len(frames) / 3) <= 1


def test_video_captions_say_hand_object_outcome_time_and_force(pulled):
    cfg, genome, sims = pulled
    sim = sims[5.0]
    n0 = sim["episode_periods"]
    frames = [int(video_frames(sim)[0]), n0 + 30]
    lift, test = video_captions(cfg, genome, sim, frames, 0.0, "hold")
    assert lift[0] == test[0] == describe(genome)
    assert lift[1] == test[1]
    assert lift[1].startswith("medium sphere, sample at 0 deg: hold; pull 5 x weight down: "
                              "survived (slip ")
    assert lift[2].startswith("t = 0.4") and lift[2].endswith("lifting")
    f = 5.0 * gt.weight(cfg)  # past the ramp: the full force
    t = sim["times"][n0 + 30]
    assert test[2] == f"t = {t:.2f} s   pull test: {f:.2f} N = 5.0 x weight down"
    lost = video_captions(cfg, genome, sims[100.0], [len(sims[100.0]["times"]) - 1], 0.0, "hold")
    assert "not survived" in lost[0][1] and lost[0][2].endswith("slipped out, the force is off")
    img = with_caption(np.zeros((HEIGHT, WIDTH, 3), np.uint8), test)
    assert img.shape == (HEIGHT + CAPTION_HEIGHT, WIDTH, 3) and (img[HEIGHT:] < 128).mean() > 0.01


def test_the_video_options_are_checked():
    for bad, words in (({"pull": "sideways"}, "expected one of up, down"),
                       ({"pull_level": 0.0}, "pull level 0.0"), ({"fps": float("nan")}, "fps"),
                       ({"max_frames": 0}, "max frames 0"), ({"out": "v.avi"}, ".mp4 or .gif")):
        with pytest.raises(ValueError, match=words):
            VideoOptions(**bad)
    assert pull_vector("none", 5.0) is None
    np.testing.assert_array_equal(pull_vector("-y", 2.0), [0.0, -2.0, 0.0])


def test_cli_render_checks_the_video_options_first(video_run, capsys):
    """A bad video option is one line and status 2, before any rendering."""
    from mjx_gripper.cli import main

    run = ["render", "--run", str(video_run.path)]
    for extra, words in ((["--no-picture", "--no-video"], "nothing to render"),
                         (["--pull-level", "0"], "pull level 0.0"),
                         (["--fps", "-1"], "fps -1.0"),
                         (["--video-out", "v.avi"], ".mp4 or .gif")):
        assert main(run + extra) == 2
        assert words in capsys.readouterr().err
    for extra in (["--pull", "sideways"], ["--max-frames", "0"]):
        with pytest.raises(SystemExit) as e:
            main(run + extra)
        assert e.value.code == 2


def test_a_gif_where_no_h264_encoder_is_found(tmp_path, monkeypatch):
    """The fallback: with no ffmpeg an .mp4 name becomes .gif (with a note), and the GIF holds
    every frame; a .gif name is written as a GIF anyway."""
    frames = [with_caption(np.full((48, 64, 3), 40 * i, np.uint8), [f"frame {i}"])
              for i in range(5)]
    assert video_path(tmp_path / "v.mp4") == (tmp_path / "v.mp4", None)
    monkeypatch.setattr(render, "h264_encoder", lambda: None)
    path, note = video_path(tmp_path / "v.mp4")
    assert path == tmp_path / "v.gif" and "GIF" in note
    assert write_video(path, frames, 30.0) == path
    got = iio.imread(path, index=None)
    assert got.shape[:3] == (5, 48 + CAPTION_HEIGHT, 64)
    with pytest.raises(ValueError, match="expected a .mp4 or .gif"):
        write_video(tmp_path / "v.avi", frames, 30.0)


@pytest.mark.slow  # a GL process (12 s, most of it importing the backends): the slower tier
def test_render_run_writes_a_short_mp4(video_run):
    """What `make render` adds on a CPU with a few frames: RUN/plots/hand.mp4, H.264 (yuv420p)
    at 30 fps, exactly the frames asked for, each the picture's size with the caption under
    it, showing the scene (not one colour) and the caption (dark text on white)."""
    written = render_run(video_run.path, picture=False, video=VideoOptions(max_frames=4))
    out = video_run.hand_video_path
    assert written == [out] and not video_run.hand_picture_path.exists()
    assert out.stat().st_size > 10_000
    frames = iio.imread(out, index=None, plugin="FFMPEG")
    assert frames.shape == (4, HEIGHT + CAPTION_HEIGHT, WIDTH, 3)
    meta = iio2.get_reader(out, format="FFMPEG").get_meta_data()
    assert meta["codec"] == "h264" and meta["pix_fmt"].startswith("yuv420p")
    assert meta["fps"] == 30.0
    scene, caption = frames[:, :HEIGHT] / 255.0, frames[:, HEIGHT:] / 255.0
    assert scene.std() > 0.05 and colour_shares(scene[0])[0] > 0.005  # the sphere is there
    assert np.median(caption) > 0.9 and (caption < 0.5).mean() > 0.01
    assert not np.array_equal(frames[0], frames[-1])


# ------------------------------------------------------------ the evolved controller


def stopping_hand(cfg) -> Genome:
    """The reference hand 'medium_sphere' with the script's genes, except that every block
    stops once it has touched the object (press False)."""
    h = load_reference_hands()["medium_sphere"]
    genes = dataclasses.replace(cg.script_genes(cfg, h.active), press=np.zeros((5, 3), bool))
    return Genome(h.active, h.length, h.height, cg.canonical(genes, h.active))


def green_share(img: np.ndarray) -> float:
    """Share of pixels that look like a stopped block (STOPPED_RGBA, green)."""
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return float(((g > 0.35) & (g > 1.5 * r) & (g > 1.5 * b)).mean())


def test_stopped_blocks_come_from_the_recorded_controls():
    """On the medium sphere the hand touches it: some blocks stop (a servo target of 0) and
    stay stopped; they are blocks of the hand; under the script none ever stops."""
    cfg = load_config(overrides={**TINY, "world.num_steps": 600, "controller.kind": "evolved"})
    genome = stopping_hand(cfg)
    sim = simulate_hand(cfg, genome, 0.0)
    stopped = sim["stopped"]
    assert sim["outcome"].touched[0]
    assert stopped.shape == (len(sim["states"]), 5, 3) and sim["ctrls"].shape[0] == len(stopped)
    assert stopped[-1].any() and not stopped[0].any()
    assert not (stopped & ~np.asarray(genome.active)).any()
    assert np.all(stopped[1:] >= stopped[:-1])  # a block that stopped stays stopped
    act = sim["idx"].block_actuator
    s, d = np.nonzero(stopped[-1])
    assert np.all(sim["ctrls"][-1, act[s, d]] == 0.0)
    script = load_config(overrides={**TINY, "world.num_steps": 600})
    h = load_reference_hands()["medium_sphere"]
    plain = simulate_hand(script, Genome(h.active, h.length, h.height), 0.0)
    assert plain["outcome"].touched[0] and not plain["stopped"].any()


def test_stopped_blocks_read_only_a_closing_hands_blocks():
    """Opening (ctrl < 0) is not stopping; a 0 of a block the model lacks is not either."""
    cfg = load_config(overrides={**TINY, "world.num_steps": 100})
    h = load_reference_hands()["medium_sphere"]
    sim = simulate_hand(cfg, Genome(h.active, h.length, h.height), 0.0)
    idx, active = sim["idx"], np.asarray(h.active)
    ctrls = np.repeat(sim["ctrls"][-1:], 3, axis=0)
    act = idx.block_actuator
    ctrls[0, act[active]] = -cfg.controller.joint_speed  # opening
    ctrls[0, act[1, 1]] = 0.0
    ctrls[1, act[1, 1]] = 0.0  # closing, one block stopped
    got = stopped_blocks(ctrls, idx, active)
    assert not got[0].any() and not got[2].any()
    assert np.argwhere(got[1]).tolist() == [[1, 1]]
    with pytest.raises(ValueError, match="stopped_blocks takes"):
        stopped_blocks(ctrls[0], idx, active)


def test_paint_stopped_colours_the_stopped_blocks_only():
    """The drawing model's block colours for one frame, reset for the next (no GL needed)."""
    cfg = load_config(overrides=TINY)
    genome = stopping_hand(cfg)
    model = drawing_spec(cfg, genome).compile()
    geoms, base = block_geoms(model), model.geom_rgba.copy()
    assert np.array_equal(geoms >= 0, np.asarray(genome.active))
    stopped = np.zeros((5, 3), bool)
    stopped[1, 1] = stopped[3, 0] = True
    paint_stopped(model, geoms, base, stopped)
    np.testing.assert_allclose(model.geom_rgba[geoms[stopped]], [STOPPED_RGBA] * 2)
    others = np.ones(model.ngeom, bool)
    others[geoms[stopped]] = False
    np.testing.assert_array_equal(model.geom_rgba[others], base[others])
    paint_stopped(model, geoms, base, np.zeros((5, 3), bool))
    np.testing.assert_array_equal(model.geom_rgba, base)


@pytest.mark.slow  # two GL processes: the slower tier
def test_an_evolved_hand_renders_its_stopped_blocks(tmp_path):
    """A run directory holding the stopping hand: its picture shows stopped (green) blocks
    and its filmstrip is written; the same body under the script shows none."""
    pictures = {}
    for kind in ("evolved", "script"):
        cfg = load_config(overrides={**TINY, "controller.kind": kind})
        rd = RunDir(tmp_path / kind)
        rd.path.mkdir()
        atomic.write_text(rd.config_path, to_toml(cfg))
        genome = stopping_hand(cfg)
        save_json(rd.best_genome_path, genome if kind == "evolved"
                  else dataclasses.replace(genome, controller=None))
        out = tmp_path / f"{kind}.png"
        assert render_run(rd.path, out) == [out, filmstrip_path(out)]
        pictures[kind] = imread(out)[..., :3]
    assert green_share(pictures["evolved"]) > 0.002, "no stopped block drawn"
    assert green_share(pictures["script"]) < 1e-4
    assert colour_shares(pictures["evolved"])[1] > 0.002  # the other blocks stay yellow
