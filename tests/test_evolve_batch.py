"""Several runs in one batched evaluation (runner.run_many) equal each run alone, bit for bit."""

import numpy as np
import pytest

from mjx_gripper import runner
from mjx_gripper.config import load_config
from mjx_gripper.evaluation import Evaluator
from mjx_gripper.io.run_dir import RunDir

BASE = {"object.shape": "sphere", "world.num_steps": 800, "ga.population_size": 10,
        "ga.elite_fraction": 0.2, "ga.num_generations": 3, "run.backend": "mujoco"}


def cfg(size, seed, tmp_path, **kw):
    return load_config(overrides={**BASE, "object.size": size, "run.seed": seed,
                                  "run.out_dir": str(tmp_path), **kw})


def strip(rows):
    return [{k: v for k, v in r.items() if k != "seconds"} for r in rows]


def test_run_many_equals_each_run_alone(tmp_path):
    cfgs = [cfg("medium", 0, tmp_path / "batch"), cfg("medium", 1, tmp_path / "batch"),
            cfg("large", 0, tmp_path / "batch")]
    shared = Evaluator(cfgs[0], backend="mujoco")
    lines = []
    batch = runner.run_many(cfgs, progress=lines.append, evaluator=shared)
    assert any(line.startswith("[large sphere seed 0]") for line in lines)
    for c, (state, path) in zip(cfgs, batch, strict=True):
        alone_cfg = cfg(c.object.size, c.run.seed, tmp_path / "alone")
        ev = Evaluator(alone_cfg, backend="mujoco")
        state1, path1 = runner.run(alone_cfg, progress=lambda _: None, evaluator=ev)
        ev.close()
        assert strip(RunDir(path).read_metrics()) == strip(RunDir(path1).read_metrics())
        np.testing.assert_array_equal(state.fitness, state1.fitness)
        np.testing.assert_array_equal(state.population.length, state1.population.length)
        np.testing.assert_array_equal(state.best.active, state1.best.active)
    # the batch really mixed sizes: the large run's numbers differ from the medium seed 0 run
    assert strip(RunDir(batch[0][1]).read_metrics()) != strip(RunDir(batch[2][1]).read_metrics())
    shared.close()


def test_incompatible_runs_are_refused(tmp_path):
    with pytest.raises(ValueError, match="shapes"):
        runner.batch_compatible([cfg("medium", 0, tmp_path),
                                 cfg("medium", 0, tmp_path, **{"object.shape": "box"})])
    with pytest.raises(ValueError, match="cylinder"):
        runner.batch_compatible([cfg("medium", 0, tmp_path, **{"object.shape": "cylinder"}),
                                 cfg("large", 0, tmp_path, **{"object.shape": "cylinder"})])
    with pytest.raises(ValueError, match="world"):
        runner.batch_compatible([cfg("medium", 0, tmp_path),
                                 cfg("medium", 1, tmp_path, **{"world.num_steps": 400})])
