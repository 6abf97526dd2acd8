"""Tests of the evolution loop (evolve.py) and its checkpoints (io/checkpoint.py).

Asserted: same seed -> identical metrics, different seed -> different; a killed then
resumed run equals an uninterrupted one; best-ever never decreases; unmutated elite clones keep
their fitness; no recompile after the first generation; a short real evolution improves.
All on the MuJoCo C backend with tiny budgets (conftest.tiny_cfg).
"""

from __future__ import annotations

import dataclasses
import logging
import os

import jax
import numpy as np
import pytest

from mjx_gripper import evolve, runner
from mjx_gripper.config import Config, load_config
from mjx_gripper.evaluation import Evaluator
from mjx_gripper.fitness import HOLD, Outcome, classify
from mjx_gripper.genome import Genome, index, is_valid, stack
from mjx_gripper.io import checkpoint
from mjx_gripper.io.run_dir import RunDir, RunDirError
from mjx_gripper.operators import select_elites
from mjx_gripper.samples import training_samples


def without_seconds(rows):
    return [{k: v for k, v in r.items() if k != "seconds"} for r in rows]


def with_ga(cfg: Config, **changes) -> Config:
    return dataclasses.replace(cfg, ga=dataclasses.replace(cfg.ga, **changes))


def with_run(cfg: Config, **changes) -> Config:
    return dataclasses.replace(cfg, run=dataclasses.replace(cfg.run, **changes))


class CountingEvaluator:
    """Wraps an Evaluator and counts the populations and hands it evaluates."""

    def __init__(self, inner: Evaluator):
        self.inner, self.cfg, self.backend = inner, inner.cfg, inner.backend
        self.calls, self.hands = 0, 0

    def evaluate_many(self, populations, cfgs, pad_to=None):
        self.calls += 1
        self.hands += sum(p.active.shape[0] for p in populations)
        return self.inner.evaluate_many(populations, cfgs, pad_to=pad_to)

    def close(self):
        pass


class KilledError(Exception):
    """Stands in for a kill after a generation was written."""


def kill_after(generation: int):
    def progress(line: str) -> None:
        if line.startswith("gen ") and int(line.split()[1].split("/")[0]) == generation:
            raise KilledError(line)

    return progress


def quiet(line: str) -> None:
    pass


def run(cfg, path, evaluator, progress=quiet, **kwargs):
    state, run_dir = runner.run(cfg, path, progress=progress, evaluator=evaluator, **kwargs)
    return state, RunDir(run_dir)


def assert_same_genome(a, b):
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


# ------------------------------------------------------------------------ determinism


def test_same_seed_gives_identical_metrics_and_hands(tiny_cfg, tiny_evaluator, tmp_path):
    state_a, rd_a = run(tiny_cfg, tmp_path / "a", tiny_evaluator)
    state_b, rd_b = run(tiny_cfg, tmp_path / "b", tiny_evaluator)
    rows = rd_a.read_metrics()
    assert [r["generation"] for r in rows] == list(range(tiny_cfg.ga.num_generations))
    assert without_seconds(rows) == without_seconds(rd_b.read_metrics())
    assert_same_genome(state_a.population, state_b.population)
    assert_same_genome(state_a.best, state_b.best)
    np.testing.assert_array_equal(state_a.fitness, state_b.fitness)
    assert state_a.generation == tiny_cfg.ga.num_generations - 1


def test_different_seed_gives_different_runs(tiny_cfg, tiny_evaluator, tmp_path):
    state_a, rd_a = run(tiny_cfg, tmp_path / "a", tiny_evaluator)
    state_b, rd_b = run(with_run(tiny_cfg, seed=1), tmp_path / "b", tiny_evaluator)
    assert without_seconds(rd_a.read_metrics()) != without_seconds(rd_b.read_metrics())
    assert not np.array_equal(np.asarray(state_a.population.length),
                              np.asarray(state_b.population.length))


# ------------------------------------------------------- repeated hands (run.reuse_fitness)


def test_reused_outcomes_are_what_simulating_again_gives(tiny_cfg, tiny_evaluator, tmp_path):
    cfg = with_ga(tiny_cfg, num_generations=4)
    on, off = CountingEvaluator(tiny_evaluator), CountingEvaluator(tiny_evaluator)
    lines = []
    state_on, rd_on = run(cfg, tmp_path / "on", on, progress=lines.append)
    state_off, rd_off = run(with_run(cfg, reuse_fitness=False), tmp_path / "off", off)
    assert without_seconds(rd_on.read_metrics()) == without_seconds(rd_off.read_metrics())
    assert_same_genome(state_on.population, state_off.population)
    assert_same_genome(state_on.best, state_off.best)
    for name in Outcome._fields:  # every per-sample outcome, bit for bit
        np.testing.assert_array_equal(getattr(state_on.outcome, name),
                                      getattr(state_off.outcome, name))
    p, g, elites = cfg.ga.population_size, cfg.ga.num_generations, cfg.ga.num_elites
    assert off.hands == p * g
    # at least each elite's unmutated clone (keep_elite) is not simulated again
    assert on.hands <= p * g - (g - 1) * elites
    assert any(line.endswith(f"/{p} simulated]") for line in lines)


def test_repeated_hands_finds_identical_hands_only(tiny_cfg):
    from mjx_gripper.genome import random_population

    prev = random_population(jax.random.key(0), tiny_cfg, 4)
    other = random_population(jax.random.key(1), tiny_cfg, 1)
    one = index(prev, 1)
    nudged = Genome(one.active, one.length.at[0, 0].add(1e-6), one.height)
    children = stack([index(prev, 2), index(other, 0), nudged, index(prev, 2), index(prev, 0)])
    np.testing.assert_array_equal(evolve.repeated_hands(children, prev), [2, -1, -1, 2, 0])


def test_padded_worlds_compiles_at_most_four_sizes():
    for full in (400, 10, 3):
        padded = [runner.padded_worlds(n, full) for n in range(1, full + 1)]
        assert all(n <= m <= full for n, m in zip(range(1, full + 1), padded, strict=True))
        assert len(set(padded)) <= 4 and padded[-1] == full
    assert sorted({runner.padded_worlds(n, 400) for n in range(1, 401)}) == [100, 200, 300, 400]
    assert runner.padded_worlds(0, 400) == 0


# ----------------------------------------------------------------------------- resume


def test_killed_then_resumed_equals_uninterrupted(tiny_cfg, tiny_evaluator, tmp_path):
    cfg = with_ga(tiny_cfg, num_generations=5)
    full_state, full = run(cfg, tmp_path / "full", tiny_evaluator)

    # First k = 2 generations as a run of its own, then resumed to all 5.
    counting = CountingEvaluator(tiny_evaluator)
    short_state, rd = run(with_ga(cfg, num_generations=2), tmp_path / "resumed", counting)
    assert short_state.generation == 1 and counting.calls == 2
    counting.calls = 0
    state, rd = run(cfg, rd.path, counting, resume=True)
    assert counting.calls == 3  # generations 2, 3, 4 only: a true resume from the checkpoint
    assert without_seconds(rd.read_metrics()) == without_seconds(full.read_metrics())
    assert_same_genome(state.best, full_state.best)
    assert_same_genome(state.population, full_state.population)
    assert float(state.best_fitness) == float(full_state.best_fitness)
    assert rd.read_config() == cfg
    assert len(rd.read_meta()["resumed"]) == 1


def test_resume_rolls_back_to_the_checkpoint(tiny_cfg, tiny_evaluator, tmp_path):
    """Killed after generation 2 with checkpoints every 2 generations (at 1, 3, 4): the resume
    starts after generation 1 and drops what generation 2 wrote."""
    cfg = with_run(with_ga(tiny_cfg, num_generations=5), checkpoint_every=2)
    _, full = run(cfg, tmp_path / "full", tiny_evaluator)

    path = tmp_path / "killed"
    with pytest.raises(KilledError):
        runner.run(cfg, path, progress=kill_after(2), evaluator=tiny_evaluator)
    rd = RunDir(path)
    assert [r["generation"] for r in rd.read_metrics()] == [0, 1, 2]
    assert rd.best_path(2).exists()
    assert checkpoint.read_info(rd.checkpoint_dir)["generation"] == 1
    with pytest.raises(RunDirError, match="unfinished run"):  # a fresh start would lose it
        runner.run(cfg, path, progress=quiet, evaluator=tiny_evaluator)

    counting = CountingEvaluator(tiny_evaluator)
    lines = []
    runner.run(cfg, path, resume=True, progress=lines.append, evaluator=counting)
    assert lines[0] == f"resuming {path} after generation 1"
    assert counting.calls == 3
    assert without_seconds(rd.read_metrics()) == without_seconds(full.read_metrics())
    assert sorted(p.name for p in rd.best_dir.iterdir()) == [
        f"gen_{g:04d}.json" for g in range(5)]
    assert rd.best_path(2).read_text() == full.best_path(2).read_text()


def test_resume_refuses_other_settings(tiny_cfg, tiny_evaluator, tmp_path):
    _, rd = run(tiny_cfg, tmp_path / "r", tiny_evaluator)
    changed = with_ga(tiny_cfg, mutation_rate=0.5)
    with pytest.raises(RunDirError, match=r"ga\.mutation_rate"):
        runner.run(changed, rd.path, resume=True, progress=quiet, evaluator=tiny_evaluator)
    with pytest.raises(RunDirError, match="at least"):
        runner.run(with_ga(tiny_cfg, num_generations=2), rd.path, resume=True,
                   progress=quiet, evaluator=tiny_evaluator)
    with pytest.raises(RunDirError, match="no checkpoint"):
        runner.run(tiny_cfg, tmp_path / "empty", resume=True, progress=quiet,
                   evaluator=tiny_evaluator)


def test_a_run_directory_has_one_writer(tiny_cfg, tiny_evaluator, tmp_path):
    """While another run holds the directory, a fresh run and a resume into it are refused
    (they would write their generations into its metrics); once it ends, it is free."""
    _, rd = run(tiny_cfg, tmp_path / "r", tiny_evaluator)
    rows = rd.read_metrics()
    with rd.lock():  # stands in for a run still writing it
        for resume, cfg in ((False, tiny_cfg), (True, with_ga(tiny_cfg, num_generations=4))):
            with pytest.raises(RunDirError, match=r"another run \(PID \d+\) is writing"):
                runner.run(cfg, rd.path, resume=resume, progress=quiet, evaluator=tiny_evaluator)
    assert without_seconds(rd.read_metrics()) == without_seconds(rows)  # nothing mixed in
    _, rd = run(with_ga(tiny_cfg, num_generations=4), rd.path, tiny_evaluator, resume=True)
    assert [r["generation"] for r in rd.read_metrics()] == [0, 1, 2, 3]


def test_a_finished_run_is_replaced_by_a_fresh_one(tiny_cfg, tiny_evaluator, tmp_path):
    _, rd = run(tiny_cfg, tmp_path / "r", tiny_evaluator)
    stray = rd.best_dir / "gen_0099.json"
    stray.write_text("{}")
    run(with_ga(tiny_cfg, num_generations=2), rd.path, tiny_evaluator)
    assert [r["generation"] for r in rd.read_metrics()] == [0, 1]
    assert not stray.exists()


def test_a_crash_while_saving_keeps_the_previous_checkpoint(tiny_cfg, tiny_evaluator, tmp_path,
                                                            monkeypatch):
    samples = training_samples(tiny_cfg)
    evaluate_fn = lambda g: tiny_evaluator.evaluate(g, samples)  # noqa: E731
    root = jax.random.key(tiny_cfg.run.seed)
    state0 = evolve.step(tiny_cfg, root, None, evaluate_fn)
    state1 = evolve.step(tiny_cfg, root, state0, evaluate_fn)
    state2 = evolve.step(tiny_cfg, root, state1, evaluate_fn)
    directory = tmp_path / "checkpoint"
    info = {"num_generations": 3, "seed": 0, "backend": "mujoco"}
    checkpoint.save(directory, state1, info)

    # KilledError mid-write of the npz: the temp file is half written, the rename never happens.
    real_replace = os.replace

    def killed_writing(src, dst):
        with open(src, "r+b") as fh:
            fh.truncate(os.path.getsize(src) // 2)
        raise KeyboardInterrupt

    monkeypatch.setattr(os, "replace", killed_writing)
    with pytest.raises(KeyboardInterrupt):
        checkpoint.save(directory, state2, info)
    monkeypatch.setattr(os, "replace", real_replace)
    loaded, sidecar = checkpoint.load(directory)
    assert loaded.generation == 1 and sidecar["generation"] == 1
    assert_same_genome(loaded.population, state1.population)
    assert sorted(p.name for p in directory.iterdir()) == ["state.json", "state.npz"]

    # KilledError between the npz's rename and the sidecar's: the npz (generation 2) wins.
    calls = []

    def killed_before_sidecar(src, dst):
        calls.append(dst)
        if str(dst).endswith(".json"):
            raise KeyboardInterrupt
        real_replace(src, dst)

    monkeypatch.setattr(os, "replace", killed_before_sidecar)
    with pytest.raises(KeyboardInterrupt):
        checkpoint.save(directory, state2, info)
    monkeypatch.setattr(os, "replace", real_replace)
    loaded, sidecar = checkpoint.load(directory)
    assert loaded.generation == 2 and sidecar["generation"] == 2
    np.testing.assert_array_equal(loaded.fitness, state2.fitness)
    for name in loaded.outcome._fields:
        np.testing.assert_array_equal(getattr(loaded.outcome, name),
                                      getattr(state2.outcome, name))
    assert_same_genome(loaded.best, state2.best)
    assert float(loaded.best_fitness) == float(state2.best_fitness)


def test_checkpoint_round_trip_keeps_dtypes(tiny_cfg, tiny_evaluator, tmp_path):
    samples = training_samples(tiny_cfg)
    state = evolve.step(tiny_cfg, jax.random.key(0), None,
                        lambda g: tiny_evaluator.evaluate(g, samples))
    checkpoint.save(tmp_path, state, {})
    loaded, _ = checkpoint.load(tmp_path)
    for a, b in zip(jax.tree.leaves(loaded), jax.tree.leaves(state), strict=True):
        assert np.asarray(a).dtype == np.asarray(b).dtype
        assert np.shape(a) == np.shape(b)
    assert loaded.fitness.dtype == np.float32 and loaded.fitness.shape == (10,)
    assert loaded.outcome.fitness.shape == (10, 1)
    assert bool(np.all(is_valid(loaded.population, tiny_cfg)))


# ------------------------------------------------------------------ the GA's guarantees


@pytest.mark.parametrize("keep_elite", [True, pytest.param(False, marks=pytest.mark.slow)])
def test_best_ever_never_decreases(tiny_cfg, tiny_evaluator, tmp_path, keep_elite):
    cfg = with_ga(tiny_cfg, num_generations=5, keep_elite=keep_elite)
    state, rd = run(cfg, tmp_path / "r", tiny_evaluator)
    rows = rd.read_metrics()
    best = np.array([r["best"] for r in rows])
    best_ever = np.array([r["best_ever"] for r in rows])
    np.testing.assert_array_equal(best_ever, np.maximum.accumulate(best))
    assert float(state.best_fitness) == best_ever[-1]
    if keep_elite:  # the unmutated elite clones carry the best into every generation
        np.testing.assert_array_equal(best, best_ever)


def test_unmutated_elite_clones_keep_their_fitness(tiny_cfg, tiny_evaluator):
    samples = training_samples(tiny_cfg)
    evaluate_fn = lambda g: tiny_evaluator.evaluate(g, samples)  # noqa: E731
    root = jax.random.key(5)
    cfg = with_run(tiny_cfg, reuse_fitness=False)  # every clone simulated again
    state = evolve.step(cfg, root, None, evaluate_fn)
    ga = cfg.ga
    assert ga.num_elites == 2 and ga.clones_per_elite == 5
    for g in (1, 2):
        elites = np.asarray(select_elites(state.fitness, ga.num_elites))
        new = evolve.step(cfg, root, state, evaluate_fn)
        metrics = evolve.generation_metrics(new, 0.0, cfg)
        for rank, parent in enumerate(elites):
            child = rank * ga.clones_per_elite
            assert_same_genome(index(new.population, child), index(state.population, parent))
            assert new.fitness[child] == state.fitness[parent]
        assert new.generation == g and metrics["generation"] == g
        assert metrics["best"] >= float(np.max(state.fitness))
        state = new


def test_no_recompile_after_the_first_step(tiny_cfg, tiny_evaluator, caplog):
    samples = training_samples(tiny_cfg)
    evaluate_fn = lambda g: tiny_evaluator.evaluate(g, samples)  # noqa: E731
    root = jax.random.key(0)
    state = evolve.step(tiny_cfg, root, None, evaluate_fn)
    state = evolve.step(tiny_cfg, root, state, evaluate_fn)
    with jax.log_compiles(True), caplog.at_level(logging.WARNING):
        caplog.clear()
        evolve.step(tiny_cfg, root, state, evaluate_fn)
    assert not [r for r in caplog.records if "next_population" in r.getMessage()]


def test_metrics_row(tiny_cfg, tiny_evaluator):
    samples = training_samples(tiny_cfg)
    state = evolve.step(tiny_cfg, jax.random.key(0), None,
                        lambda g: tiny_evaluator.evaluate(g, samples))
    m = evolve.generation_metrics(state, 1.5, tiny_cfg)
    assert m["generation"] == 0 and m["seconds"] == 1.5
    assert m["best"] == float(np.max(state.fitness)) == m["best_ever"]
    assert m["mean"] == pytest.approx(float(np.mean(state.fitness)))
    assert m["median"] == pytest.approx(float(np.median(state.fitness)))
    assert m["mean_blocks"] == tiny_cfg.ga.initial_blocks == m["best_blocks"]
    assert m["num_unstable"] == int(np.sum(state.outcome.unstable))
    best = int(np.argmax(evolve.ranked(state.fitness)))
    assert m["best_held"] == int(np.sum(classify(state.outcome, tiny_cfg)[best] == HOLD))
    line = runner.progress_line(m, 250, 420.0)
    assert line.startswith("gen   0/250  best ") and "held" not in line
    assert "blocks 3.0" in line and "1.5 s/gen" in line and line.endswith("(eta 7m)")
    samples = state.outcome.unstable.shape[-1]
    assert f"  held {m['best_held']}/{samples}  mean " in runner.progress_line(m, 250, None,
                                                                               samples)


def test_evaluator_for_another_world_is_refused(tiny_cfg, tiny_evaluator, tmp_path):
    other = tiny_cfg.with_overrides({"world.num_steps": 100})
    with pytest.raises(ValueError, match="another world"):
        runner.run(other, tmp_path / "r", progress=quiet, evaluator=tiny_evaluator)


# ------------------------------------------------------------------ a real evolution

# Measured while writing this test: seeds 0-5 at this budget (medium sphere, 4000 steps, 20 hands,
# 8 generations, MuJoCo C, configs/default.toml) all went from a generation-0 best of at most 28
# (nothing held) to a best of 7,285 (seed 0) or 27,000 to 29,400 (seeds 1-5), every final best hand
# lifting the sphere 8 to 16 cm and holding it. The test asks for far less than that: +1000.
@pytest.fixture(scope="module")
def medium_sphere():
    cfg = load_config(overrides={"ga.population_size": 20, "ga.num_generations": 8,
                                 "run.backend": "mujoco"})
    evaluator = Evaluator(cfg, backend="mujoco")
    yield cfg, evaluator
    evaluator.close()


@pytest.mark.slow  # 20 s on 2 cores with a cold compilation cache: the slower tier (.ci/run)
def test_a_short_evolution_improves_the_medium_sphere(medium_sphere, tmp_path):
    cfg, evaluator = medium_sphere
    state, rd = run(with_run(cfg, seed=1), tmp_path / "r", evaluator)
    rows = rd.read_metrics()
    first, last = rows[0], rows[-1]
    lifted = cfg.fitness.lifted_height
    assert last["best_ever"] > first["best"] + 1000.0, (first, last)
    i = int(np.argmax(state.fitness))
    assert state.outcome.max_height[i, 0] > lifted  # the best hand really lifts the sphere
    assert state.outcome.final_height[i, 0] > cfg.fitness.held_height  # and still holds it
    assert not bool(np.any(state.outcome.unstable))


def test_a_stopped_run_ends_at_that_generation_checkpointed(tiny_cfg, tiny_evaluator, tmp_path):
    """runner.run's `stop`: the run ends at the first generation the predicate accepts, with
    its checkpoint and final files, as if that were its last; resuming goes on from there."""
    cfg = tiny_cfg.with_overrides({"ga.num_generations": 5, "run.checkpoint_every": 10})
    seen = []

    def stop(row):
        seen.append(row["generation"])
        return row["generation"] == 1

    state, path = runner.run(cfg, tmp_path / "r", progress=quiet, evaluator=tiny_evaluator,
                             stop=stop)
    rd = RunDir(path)
    assert state.generation == 1 and [r["generation"] for r in rd.read_metrics()] == [0, 1]
    assert rd.population_path.exists() and rd.fitness_plot_path.exists()
    assert checkpoint.read_info(rd.checkpoint_dir)
    assert checkpoint.load(rd.checkpoint_dir)[0].generation == 1
    state, _ = runner.run(cfg, path, resume=True, progress=quiet, evaluator=tiny_evaluator)
    assert state.generation == 4 and len(rd.read_metrics()) == 5
