"""Sweeps on Ray (sweep_ray.py): the same run directories as the one-process sweep on MuJoCo C,
also when a task's worker is killed mid-run and Ray retries it from the checkpoints."""

import os
import sys

import numpy as np
import pytest

from mjx_gripper.cli import main
from mjx_gripper.config import load_config
from mjx_gripper.sweep import SweepError, run_sweep
from mjx_gripper.sweep_ray import KILL_ONCE_ENV, RayOptions, import_ray, task_resources
from mjx_gripper.tables import read_csv

BUDGET = {"ga.population_size": 10, "ga.elite_fraction": 0.2, "ga.num_generations": 2,
          "world.num_steps": 400}
GRID = {"objects": ["sphere", "capsule"], "sizes": ["medium"], "seeds": 2}


def run_files(run_dir):
    """What must match between engines: metrics (timing aside), the best hands, the final
    population and the checkpoint arrays."""
    out = {"best_genome.json": (run_dir / "best_genome.json").read_text(),
           "metrics.csv": [{k: v for k, v in row.items() if k != "seconds"}
                           for row in read_csv(run_dir / "metrics.csv")]}
    for path in sorted(run_dir.rglob("*.npz")):
        with np.load(path) as data:
            out[str(path.relative_to(run_dir))] = {k: data[k].tolist() for k in data.files}
    for path in sorted((run_dir / "best").glob("*.json")):
        out[str(path.relative_to(run_dir))] = path.read_text()
    return out


def assert_same_runs(ours, reference):
    assert [(r.shape, r.size, r.seed) for r in ours.runs] == [
        (r.shape, r.size, r.seed) for r in reference.runs]
    for a, b in zip(ours.runs, reference.runs, strict=True):
        assert a.best_fitness == b.best_fitness
        fa, fb = run_files(a.run_dir), run_files(b.run_dir)
        assert fa.keys() == fb.keys() and len(fa) > 3
        for name in fa:
            assert fa[name] == fb[name], (a.run_dir, name)


def test_without_ray_one_line_names_the_install(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    with pytest.raises(SweepError, match=r"pip install -e '\.\[ray\]'"):
        import_ray()
    assert main(["sweep", "--engine", "ray", "--out", str(tmp_path / "s")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "pip install -e '.[ray]'" in err[0]


def test_cli_rejects_ray_options_that_do_not_fit(tmp_path, capsys):
    out = str(tmp_path / "s")
    assert main(["sweep", "--engine", "ray", "--workers", "2", "--out", out]) == 2
    assert "--workers 2 is for --engine local" in capsys.readouterr().err
    assert main(["sweep", "--address", "auto", "--out", out]) == 2
    assert "need --engine ray" in capsys.readouterr().err
    with pytest.raises(ValueError, match="engine"):
        run_sweep(engine="dask", out_dir=tmp_path, progress=lambda _: None)


def test_task_resources_gpu_where_there_is_one_else_cpus(monkeypatch):
    monkeypatch.delenv("XLA_PYTHON_CLIENT_MEM_FRACTION", raising=False)
    mujoco = load_config(overrides={"run.backend": "mujoco"})
    mjx = load_config(overrides={"run.backend": "mjx"})
    opts = RayOptions()
    assert task_resources(mjx, 4, opts, {}) == ({"num_gpus": 1, "num_cpus": 1}, {})
    # no GPU in the cluster, or MuJoCo C: CPU tasks, MuJoCo C's threads = the task's CPUs
    assert task_resources(mjx, 0, opts, {}) == ({"num_gpus": 0, "num_cpus": 1},
                                               {"run.num_threads": 1})
    assert task_resources(mujoco, 4, RayOptions(cpus_per_task=3), {}) == (
        {"num_gpus": 0, "num_cpus": 3}, {"run.num_threads": 3})
    assert task_resources(mujoco, 0, opts, {"run.num_threads": 2})[1] == {}
    half, _ = task_resources(mujoco, 0, RayOptions(gpus_per_task=0.5), {})
    assert half["num_gpus"] == 0.5  # two tasks a GPU: each gets 45% of its memory
    assert half["runtime_env"] == {"env_vars": {"XLA_PYTHON_CLIENT_MEM_FRACTION": "0.45"}}


@pytest.fixture(scope="module")
def local_sweep(tmp_path_factory):
    """The grid evolved in this process (the local engine)."""
    return run_sweep(**GRID, overrides=BUDGET, out_dir=tmp_path_factory.mktemp("local"),
                     backend="mujoco", report=False, progress=lambda _: None)


@pytest.fixture(scope="module")
def ray_instance(tmp_path_factory):
    """A local Ray instance of 2 CPUs for the module; the kill hook armed by creating the
    returned file."""
    ray = pytest.importorskip("ray")
    kill_file = tmp_path_factory.mktemp("hook") / "kill"
    old = os.environ.get(KILL_ONCE_ENV)
    os.environ[KILL_ONCE_ENV] = str(kill_file)  # workers inherit it from the raylet
    ray.init(num_cpus=2, include_dashboard=False, logging_level="warning")
    try:
        yield kill_file
    finally:
        ray.shutdown()
        if old is None:
            os.environ.pop(KILL_ONCE_ENV, None)
        else:
            os.environ[KILL_ONCE_ENV] = old


@pytest.mark.slow  # a Ray instance and two sweeps: the slower tier
@pytest.mark.filterwarnings("ignore:os.fork:RuntimeWarning")  # Ray's fork + exec of its daemons
def test_ray_sweep_equals_the_local_sweep(ray_instance, local_sweep, tmp_path, capsys):
    lines = []
    result = run_sweep(**GRID, overrides=BUDGET, out_dir=tmp_path, backend="mujoco",
                       report=False, progress=lines.append, engine="ray")
    assert_same_runs(result, local_sweep)
    assert [r.status for r in result.runs] == ["new"] * 4
    assert result.retries == {}
    # split as 2 local workers would be (sweep.partition): one per CPU of the instance
    assert lines[0] == "ray: 2 task(s) of 1 CPU each, on a cluster of 2 CPU(s) and 0 GPU(s)"
    assert lines[1:3] == [
        "task-0: 3 run(s), 60 worlds: medium sphere seed 0, medium sphere seed 1, medium "
        "capsule seed 0", "task-1: 1 run(s), 40 worlds: medium capsule seed 1"]
    assert any(line.startswith("[medium capsule seed 1] gen 1/2") for line in lines)
    assert lines[-1] == "ray: 2 task(s), no retries"
    # the CLI on the same directory: every run finished already
    assert main(["sweep", "--engine", "ray", "--objects", "sphere", "capsule", "--seeds", "2",
                 "--population", "10", "--generations", "2", "--steps", "400", "--set",
                 "ga.elite_fraction=0.2", "--backend", "mujoco", "--out", str(tmp_path),
                 "--no-report"]) == 0
    out = capsys.readouterr().out
    assert out.count("finished already") == 4 and "ray: " not in out  # nothing sent to Ray


@pytest.mark.slow  # a Ray instance, a killed worker, a retry: the slower tier
@pytest.mark.filterwarnings("ignore:os.fork:RuntimeWarning")
def test_killed_worker_is_retried_from_its_checkpoints(ray_instance, local_sweep, tmp_path):
    ray_instance.write_text("")  # the first task to finish a generation kills its worker
    lines = []
    result = run_sweep(**GRID, overrides=BUDGET, out_dir=tmp_path, backend="mujoco",
                       report=False, progress=lines.append, engine="ray",
                       ray_options=RayOptions(max_retries=2))
    assert not ray_instance.exists()
    assert list(result.retries.values()) == [1]
    name = next(iter(result.retries))
    assert any(line.startswith(f"{name}: attempt 2 (pid ") for line in lines)
    assert any(line.startswith("[medium") and "resuming" in line for line in lines)
    assert lines[-1] == f"ray: 2 task(s), 1 retried attempt(s): {name} 1"
    assert_same_runs(result, local_sweep)
