"""Time-limited slices (--time-limit; runner.TimeLimitError): a run, a sweep or a reproduction
stops at the last generation that fits, checkpointed, exits with the "not finished" status and
prints the command that continues it; slices and a move of the run directory give the
uninterrupted run's bits on MuJoCo C.

A time limit of a millisecond is a slice of exactly one generation (a command's first generation
always runs; the next would end past the deadline), so the slices are deterministic."""

from __future__ import annotations

import json
import shutil
import time

import numpy as np
import pytest
from test_cli import TINY, cli_here, without_seconds

from mjx_gripper import runner
from mjx_gripper.cli import EXIT_NOT_FINISHED
from mjx_gripper.io.run_dir import RunDir
from mjx_gripper.sweep import run_sweep


def files(run_dir):
    """A run directory's outcome: every array of its population and checkpoint, its best
    genome, and its metrics without the timing column."""
    rd = RunDir(run_dir)
    with np.load(rd.population_path) as pop:
        out = {f"population/{k}": np.array(pop[k]) for k in pop.files}
    for path in sorted((rd.path / "checkpoint").glob("*.npz")):
        with np.load(path) as ck:
            out.update({f"checkpoint/{k}": np.array(ck[k]) for k in ck.files})
    out["best_genome"] = json.loads(rd.best_genome_path.read_text())
    out["metrics"] = without_seconds(rd.read_metrics())
    return out


def same(a, b):
    assert a.keys() == b.keys()
    for k in a:
        if isinstance(a[k], np.ndarray):
            np.testing.assert_array_equal(a[k], b[k], err_msg=k)
        else:
            assert a[k] == b[k], k


def test_slices_and_a_moved_run_directory_give_the_uninterrupted_bits(tiny_cfg, tmp_path):
    whole = tmp_path / "whole"
    runner.run(tiny_cfg, whole, progress=lambda _: None)
    sliced = tmp_path / "sliced"
    with pytest.raises(runner.TimeLimitError) as e:
        runner.run(tiny_cfg, sliced, progress=lambda _: None,
                   deadline=runner.Deadline(time.monotonic()))
    assert e.value.unfinished == [(sliced, 1, 3)]
    assert not RunDir(sliced).population_path.exists()  # not finished: no final files
    moved = tmp_path / "elsewhere" / "run"
    moved.parent.mkdir()
    shutil.move(sliced, moved)  # another machine, another folder
    with pytest.raises(runner.TimeLimitError) as e:
        runner.run(tiny_cfg, moved, resume=True, progress=lambda _: None,
                   deadline=runner.Deadline(time.monotonic()))
    assert e.value.unfinished == [(moved, 2, 3)]
    runner.run(tiny_cfg, moved, resume=True, progress=lambda _: None,
               deadline=runner.Deadline(time.monotonic()))  # the last generation: done, no error
    same(files(whole), files(moved))


def test_evolve_exits_not_finished_with_the_command_that_continues(tmp_path):
    run_dir = tmp_path / "run"
    args = ["evolve", *TINY, "--generations", "2", "--run-dir", str(run_dir)]
    first = cli_here(*args, "--time-limit", "0.001")
    assert first.returncode == EXIT_NOT_FINISHED, first.stderr
    line = [ln for ln in first.stdout.splitlines() if "continue with:" in ln][-1]
    command = line.split("continue with: ", 1)[1].split()
    assert command[:2] == ["mjx-gripper", "evolve"] and "--resume" in command
    assert "time limit reached: 1 run(s) not finished" in first.stdout
    second = cli_here(*command[1:])
    assert second.returncode == 0, second.stderr
    assert len(RunDir(run_dir).read_metrics()) == 2
    assert RunDir(run_dir).population_path.exists()


def test_a_bad_time_limit_is_one_line(capsys):
    from mjx_gripper.cli import main

    for bad in ("0", "-5", "nan", "soon"):
        with pytest.raises(SystemExit) as e:
            main(["evolve", *TINY, "--time-limit", bad])
        err = capsys.readouterr().err
        assert e.value.code == 2 and err.count("\n") == 1, (bad, err)
        assert "--time-limit" in err


def test_a_sweep_sliced_finishes_as_one_sweep_does(tmp_path):
    """Two groups (sphere, capsule) of one seed, 2 generations: the first slice evolves the
    sphere's generation 0 and leaves the capsule unstarted; slices continue both to the end,
    equal to the sweep in one go."""
    over = {"world.num_steps": 200, "ga.population_size": 10, "ga.elite_fraction": 0.2,
            "ga.num_generations": 2}
    kw = dict(objects=["sphere", "capsule"], sizes=["medium"], seeds=1, overrides=over,
              backend="mujoco", report=False, progress=lambda _: None)
    run_sweep(out_dir=tmp_path / "one", **kw)
    out = tmp_path / "sliced"
    slices = 0
    while True:
        slices += 1
        try:
            run_sweep(out_dir=out, deadline=runner.Deadline(time.monotonic()), **kw)
            break
        except runner.TimeLimitError as e:
            if slices == 1:
                assert [(p.parent.name, done, total) for p, done, total in e.unfinished] == [
                    ("sphere-medium", 1, 2), ("capsule-medium", 0, 2)]
    assert slices == 4  # one generation of one group a slice
    for world in ("sphere-medium", "capsule-medium"):
        same(files(tmp_path / "one" / world / "seed-0"), files(out / world / "seed-0"))
