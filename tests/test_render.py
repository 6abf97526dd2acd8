"""Rendering the best hand (render.py): offscreen PNGs of a real (tiny) run, key frames."""

import dataclasses

import numpy as np
import pytest
from matplotlib.image import imread

from mjx_gripper import controller_genes as cg
from mjx_gripper import runner
from mjx_gripper.config import load_config, to_toml
from mjx_gripper.genome import Genome, save_json
from mjx_gripper.io import atomic
from mjx_gripper.io.run_dir import RunDir
from mjx_gripper.reference import load_reference_hands
from mjx_gripper.render import (
    STOPPED_RGBA,
    block_geoms,
    drawing_spec,
    filmstrip_path,
    key_frames,
    paint_stopped,
    render_run,
    simulate_hand,
    stopped_blocks,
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
    from mjx_gripper.cli import main

    out = tmp_path / "hand.png"
    assert main(["render", "--run", str(run_dir), "--out", str(out), "--no-filmstrip"]) == 0
    assert out.exists() and f"wrote {out}" in capsys.readouterr().out
    assert main(["render", "--run", str(tmp_path / "missing")]) == 2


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
