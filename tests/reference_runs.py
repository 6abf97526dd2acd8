"""Run directories holding a reference hand (reference.py) as their best hand, written without
evolving: what the grasp-test tests judge. At 2000 steps on MuJoCo C the medium_sphere hand has
lifted the medium sphere and holds it still (a shorter episode is still lifting it, so the
grasp test would measure the lift as slip); the one_block hand never lifts it."""

from __future__ import annotations

from pathlib import Path

from mjx_gripper.config import load_config
from mjx_gripper.genome import Genome, to_dict
from mjx_gripper.io.run_dir import RunDir, make_meta
from mjx_gripper.reference import load_reference_hands

GRASP_STEPS = 2000
# the pull ladder of the tests: two levels keep a pull trial at 12 worlds (the default has 8)
SHORT_LADDER = {"grasp_test.pull_levels": [1.0, 3.0]}


def reference_run(path: Path, hand: str = "medium_sphere", seed: int = 0,
                  overrides: dict | None = None) -> RunDir:
    """A finished-looking run of the medium sphere whose best hand is reference hand `hand`."""
    cfg = load_config(overrides={"object.shape": "sphere", "object.size": "medium",
                                 "world.num_steps": GRASP_STEPS, "run.backend": "mujoco",
                                 "ga.num_generations": 1, "run.seed": seed,
                                 **(overrides or {})})
    rd = RunDir(path)
    rd.start(cfg, make_meta(cfg, "mujoco", "cpu"))
    rd.append_metrics({"generation": 0, "best": 1.0, "mean": 0.5, "median": 0.5,
                       "best_ever": 1.0, "mean_blocks": 3.0, "best_blocks": 3, "seconds": 0.1,
                       "num_unstable": 0, "num_overflow": 0, "best_held": 0})
    h = load_reference_hands()[hand]
    rd.write_best_genome(0, to_dict(Genome(h.active, h.length, h.height)), 1.0)
    return rd
