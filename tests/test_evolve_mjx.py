"""The evolution on the MJX backend (JAX's CPU device): later generations reuse the compiled
rollout. It shares the slower tier's large-sphere MJX rollout (conftest.mjx_large_sphere: 4
worlds, 4000 steps) with tests/test_physics_mjx.py."""

import numpy as np
import pytest

from mjx_gripper import runner
from mjx_gripper.config import load_config


@pytest.mark.slow  # the MJX compile (~55 s cold on 2 cores): the slower tier
def test_a_second_generation_does_not_recompile_the_rollout(tmp_path, mjx_large_sphere):
    cfg = load_config(overrides={
        "object.shape": "sphere", "object.size": "large", "ga.population_size": 4,
        "ga.elite_fraction": 0.5, "ga.num_generations": 2, "run.reuse_fitness": False,
        "run.out_dir": str(tmp_path)})
    backend = mjx_large_sphere.backend
    traced = backend.num_traces  # 1 if another test sent these 4 worlds already, else 0
    lines = []
    state, _ = runner.run(cfg, progress=lines.append, evaluator=mjx_large_sphere)
    # 4 worlds in both generations: at most the first generation traced the rollout
    assert backend.num_traces == max(traced, 1)
    assert state.generation == 1 and len([x for x in lines if x.startswith("gen ")]) == 2
    assert np.isfinite(state.fitness).all() and not state.outcome.unstable.any()
