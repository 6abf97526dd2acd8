"""Shared test set-up (docs/design.md, 'Code layout and conventions').

JAX runs on the CPU in tests, with the persistent compilation cache on (jax_setup.py), so each
jitted function compiles once per machine, not once per test process.
"""

from __future__ import annotations

import os

os.environ.setdefault("JAX_PLATFORMS", "cpu")

import pytest  # noqa: E402

from mjx_gripper.config import Config, load_config  # noqa: E402
from mjx_gripper.jax_setup import enable_compilation_cache  # noqa: E402

enable_compilation_cache()


# --------------------------------------------------------------- evolution / run fixtures
# A budget of seconds on the MuJoCo C backend: 10 hands (2 elites x 5 clones), the medium
# sphere (1 sample), 200 physics steps (0.18 s: the hand opens and closes; no lift yet).
# Every evolution test uses these GA settings, so next_population compiles once.

TINY_OVERRIDES = {
    "object.shape": "sphere",
    "object.size": "medium",
    "world.num_steps": 200,
    "ga.population_size": 10,
    "ga.elite_fraction": 0.2,
    "ga.num_generations": 3,
    "run.backend": "mujoco",
}


@pytest.fixture
def tiny_cfg(tmp_path) -> Config:
    """A seconds-long evolution config on MuJoCo C; runs go under tmp_path/runs."""
    return load_config(overrides={**TINY_OVERRIDES, "run.out_dir": str(tmp_path / "runs")})


@pytest.fixture(scope="session")
def tiny_evaluator():
    """One MuJoCo C Evaluator for the tiny config, shared by the session."""
    from mjx_gripper.evaluation import Evaluator

    evaluator = Evaluator(load_config(overrides=TINY_OVERRIDES), backend="mujoco")
    yield evaluator
    evaluator.close()


@pytest.fixture(scope="session")
def mjx_large_sphere():
    """One MJX rollout of the slower tier: the large sphere at the full 4000 steps on the JAX
    backend, shared by every test that sends it 4 worlds (one trace and compile per session)."""
    from mjx_gripper.config import ObjectConfig
    from mjx_gripper.evaluation import Evaluator

    evaluator = Evaluator(Config(object=ObjectConfig(shape="sphere", size="large")),
                          backend="mjx")
    yield evaluator
    evaluator.close()


# ------------------------------------------------------------ test tiers (README, "More commands")
# `make test` runs the core tier: everything not marked slow (the core, the MuJoCo C backend, the
# MJX servo step). `pytest --all` adds the tests marked slow: every MJX rollout compile (the
# reference hands, an evolution, agreement with MuJoCo C, the evolved controller), MuJoCo Warp,
# sharding over two devices, MJX inertness, the notebook and the pictures (`make test-all` runs
# the slow ones only; `.ci/run` runs both tiers).
def pytest_addoption(parser):
    parser.addoption("--all", action="store_true",
                     help="also run the tests marked slow (the slower tier)")


def pytest_collection_modifyitems(config, items):
    if config.getoption("--all"):
        return
    skip = pytest.mark.skip(reason="slow: run with pytest --all")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)
