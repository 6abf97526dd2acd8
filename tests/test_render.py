"""Rendering the best hand (render.py): offscreen PNGs of a real (tiny) run, key frames."""

import numpy as np
import pytest
from matplotlib.image import imread

from mjx_gripper import runner
from mjx_gripper.config import load_config
from mjx_gripper.genome import Genome
from mjx_gripper.reference import load_reference_hands
from mjx_gripper.render import filmstrip_path, key_frames, render_run, simulate_hand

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
    from mjx_gripper.cli import main

    out = tmp_path / "hand.png"
    assert main(["render", "--run", str(run_dir), "--out", str(out), "--no-filmstrip"]) == 0
    assert out.exists() and f"wrote {out}" in capsys.readouterr().out
    assert main(["render", "--run", str(tmp_path / "missing")]) == 2
