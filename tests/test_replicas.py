"""Robust evaluation (`fitness.replicas`, samples.fitness_samples): K noisy replicas per
training sample, the fitness their mean; K = 1 is the thesis's noise-free path, bit for bit.

All on the MuJoCo C backend with budgets of seconds: 10 hands, the medium capsule tilted 45 and
135 deg (2 training samples; a tilted capsule's fitness moves with the noise), 600 steps.
"""

from __future__ import annotations

import dataclasses

import jax
import numpy as np
import pytest

from mjx_gripper import runner
from mjx_gripper.config import ConfigError, load_config
from mjx_gripper.evaluation import Evaluator
from mjx_gripper.genome import index, random_population
from mjx_gripper.io import checkpoint
from mjx_gripper.io.run_dir import RunDir
from mjx_gripper.report import Run, judge_runs
from mjx_gripper.samples import fitness_samples, training_samples
from mjx_gripper.scenarios import Evaluators

K = 3
BASE = {"object.shape": "capsule", "object.size": "medium", "object.angles": [45.0, 135.0],
        "world.num_steps": 600, "ga.population_size": 10, "ga.elite_fraction": 0.2,
        "ga.num_generations": 3, "run.backend": "mujoco"}
ONE_ANGLE = {"object.angles": [135.0]}  # the evolution-only tests: 1 training sample x K
MAX_ANGLE = np.deg2rad(1.0)  # thesis scenario 1: rotation U(0, 1 deg) about x
MAX_OFFSET = 0.001  # and offset U(0, 1 mm)
# The noisy angle is stored in float32 (angle + noise): its rounding, at most half an ulp of
# the ~2.4 rad angle (1.2e-7 rad), may put it that far past the bound.
ANGLE_ROUNDING = 2.5e-7
OFFSET_ROUNDING = 1e-10  # m, float32 rounding of a 1 mm offset


def config(tmp_path=None, **overrides):
    out = {"run.out_dir": str(tmp_path / "runs")} if tmp_path is not None else {}
    return load_config(overrides={**BASE, **out, **overrides})


hands = jax.jit(random_population, static_argnums=(1, 2))  # as evolve.py: compiled once


def quiet(line: str) -> None:
    pass


def strip(rows):
    return [{k: v for k, v in r.items() if k != "seconds"} for r in rows]


class CountingSimulate:
    """Stands in for an Evaluator's backend's simulate: counts the worlds really simulated."""

    def __init__(self, inner):
        self.inner, self.worlds, self.angles = inner, [], []

    def __call__(self, worlds):
        self.worlds.append(worlds.num_worlds)
        self.angles.append(np.array(worlds.angle))
        return self.inner(worlds)


@pytest.fixture(scope="module")
def evaluator():
    """One MuJoCo C Evaluator, built for K = 1: the replicas do not change the world."""
    ev = Evaluator(config(), backend="mujoco")
    yield ev
    ev.close()


@pytest.fixture(scope="module")
def one_angle_evaluator():
    """The same for the one-angle tests (an Evaluator is checked against the run's object)."""
    ev = Evaluator(config(**ONE_ANGLE), backend="mujoco")
    yield ev
    ev.close()


# ------------------------------------------------------------------------- the samples


def test_fitness_samples_are_k_noisy_replicas_within_the_thesis_bounds():
    cfg = config(**{"object.angles": [0.0, 45.0, 90.0, 135.0], "fitness.replicas": 8})
    samples = fitness_samples(cfg)
    assert samples.num_samples == 4 * 8
    nominal = np.repeat(np.deg2rad(np.float32([0, 45, 90, 135])), 8)  # sample-major
    d_angle = samples.angle.astype(np.float64) - nominal
    radius = np.linalg.norm(samples.offset.astype(np.float64), axis=-1)
    assert np.all(d_angle >= 0) and np.all(d_angle <= MAX_ANGLE + ANGLE_ROUNDING)
    assert np.all(radius <= MAX_OFFSET + OFFSET_ROUNDING)
    np.testing.assert_array_equal(samples.scale, 1.0)
    # real noise, spread over its range: every replica differs, and (for 32 uniform draws)
    # the largest rotation and offset are past half their bounds
    assert len({(float(a), *map(float, o)) for a, o in zip(samples.angle, samples.offset,
                                                           strict=True)}) == 32
    assert d_angle.max() > MAX_ANGLE / 2 and radius.max() > MAX_OFFSET / 2
    # drawn once per run from its seed: the same for the same seed, others for another
    again = fitness_samples(cfg)
    np.testing.assert_array_equal(again.angle, samples.angle)
    np.testing.assert_array_equal(again.offset, samples.offset)
    other = fitness_samples(cfg.with_overrides({"run.seed": 1}))
    assert not np.array_equal(other.offset, samples.offset)


def test_the_noise_bounds_are_the_configured_ones():
    cfg = config(**{"fitness.replicas": 16, "fitness.replica_angle_noise": 3.0,
                    "fitness.replica_offset_noise": 0.004})
    samples = fitness_samples(cfg)
    d_angle = samples.angle.astype(np.float64) - np.repeat(np.deg2rad(np.float32([45, 135])), 16)
    radius = np.linalg.norm(samples.offset.astype(np.float64), axis=-1)
    assert np.all(d_angle >= 0) and np.all(d_angle <= np.deg2rad(3.0) + ANGLE_ROUNDING)
    assert np.all(radius <= 0.004 + OFFSET_ROUNDING)
    assert d_angle.max() > np.deg2rad(1.5) and radius.max() > 0.002  # past the thesis's bounds


def test_sphere_replicas_get_offset_noise_only():
    cfg = config(**{"object.shape": "sphere", "fitness.replicas": 4})
    samples = fitness_samples(cfg)
    assert samples.num_samples == 4  # the sphere's one training sample x 4
    # no rotation, as robustness scenario 1's spheres: the first configured angle, exactly
    np.testing.assert_array_equal(samples.angle, np.deg2rad(np.float32(45.0)))
    radius = np.linalg.norm(samples.offset.astype(np.float64), axis=-1)
    assert np.all(radius <= MAX_OFFSET + OFFSET_ROUNDING) and np.all(radius > 0)


def test_one_replica_is_the_noise_free_training_samples():
    cfg = config(**{"fitness.replica_angle_noise": 5.0, "fitness.replica_offset_noise": 0.01,
                    "run.seed": 7})
    samples, training = fitness_samples(cfg), training_samples(cfg)
    for a, b in zip(samples, training, strict=True):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(samples.offset, 0.0)


# --------------------------------------------------------------------------- evolution


def test_a_run_simulates_k_replicas_per_sample_and_its_fitness_is_their_mean(
        evaluator, tmp_path):
    cfg = config(tmp_path, **{"fitness.replicas": K})
    p, s = cfg.ga.population_size, 2
    samples = fitness_samples(cfg)
    counting = CountingSimulate(evaluator.backend.simulate)
    evaluator.backend.simulate = counting
    try:
        state, path = runner.run(cfg, progress=quiet, evaluator=evaluator)
    finally:
        del evaluator.backend.simulate  # the class's method again
    # generation 0: every hand in all S x K worlds, in one call, the replicas sample-major
    assert counting.worlds[0] == p * s * K
    np.testing.assert_array_equal(counting.angles[0], np.tile(samples.angle, p))
    # later generations: the simulated hands (repeated ones reuse their outcomes), S x K each
    assert len(counting.worlds) == cfg.ga.num_generations
    assert all(w % (s * K) == 0 for w in counting.worlds)
    assert checkpoint.read_info(RunDir(path).checkpoint_dir)["num_samples"] == s * K

    assert np.shape(state.outcome.fitness) == (p, s * K)
    np.testing.assert_array_equal(state.fitness,
                                  np.asarray(state.outcome.fitness, np.float32).mean(-1))
    # hand 0 simulated alone in each of its S x K poses, one world per call: the mean of those
    # is its fitness, bit for bit (MuJoCo C's worlds do not depend on their batch)
    hand = index(state.population, np.array([0]))
    alone = [float(evaluator.evaluate(hand, samples._replace(
        angle=samples.angle[i:i + 1], offset=samples.offset[i:i + 1],
        scale=samples.scale[i:i + 1])).fitness[0]) for i in range(s * K)]
    assert float(np.float32(alone)[None].mean(-1)[0]) == float(state.fitness[0])
    assert len(set(alone)) > 1  # the replicas really differ in outcome


def test_replicas_change_the_fitness_of_the_same_hands(evaluator):
    cfg = config(**{"fitness.replicas": K})
    population = hands(jax.random.key(0), cfg, cfg.ga.population_size)
    one = evaluator.evaluate(population, training_samples(cfg))
    many = evaluator.evaluate(population, fitness_samples(cfg))
    assert np.shape(many.outcome.fitness) == (cfg.ga.population_size, 2 * K)
    assert not np.array_equal(one.fitness, many.fitness)


def test_one_replica_run_is_the_noise_free_run_bit_for_bit(evaluator, tmp_path):
    """K = 1 never draws noise: other noise bounds change nothing, and the final population's
    outcomes are its noise-free evaluation on the training samples."""
    a, path_a = runner.run(config(tmp_path / "a"), progress=quiet, evaluator=evaluator)
    cfg_b = config(tmp_path / "b", **{"fitness.replica_angle_noise": 5.0,
                                      "fitness.replica_offset_noise": 0.01})
    b, path_b = runner.run(cfg_b, progress=quiet, evaluator=evaluator)
    assert strip(RunDir(path_a).read_metrics()) == strip(RunDir(path_b).read_metrics())
    np.testing.assert_array_equal(a.fitness, b.fitness)
    noise_free = evaluator.evaluate(a.population, training_samples(config()))
    assert np.shape(a.outcome.fitness) == (10, 2)
    np.testing.assert_array_equal(a.fitness, noise_free.fitness)
    for x, y in zip(a.outcome, noise_free.outcome, strict=True):
        np.testing.assert_array_equal(x, y)


@pytest.mark.slow  # the same invariant without replicas is in the core tier (test_evolve*.py)
def test_resume_with_replicas_equals_uninterrupted(one_angle_evaluator, tmp_path):
    evaluator = one_angle_evaluator
    cfg = config(tmp_path, **ONE_ANGLE, **{"fitness.replicas": K})
    full, full_path = runner.run(cfg, tmp_path / "full", progress=quiet, evaluator=evaluator)
    short = dataclasses.replace(cfg, ga=dataclasses.replace(cfg.ga, num_generations=1))
    runner.run(short, tmp_path / "resumed", progress=quiet, evaluator=evaluator)
    lines = []
    state, path = runner.run(cfg, tmp_path / "resumed", resume=True, progress=lines.append,
                             evaluator=evaluator)
    assert lines[0].startswith("resuming") and len(lines) == 3  # generations 1 and 2 only
    assert strip(RunDir(path).read_metrics()) == strip(RunDir(full_path).read_metrics())
    np.testing.assert_array_equal(state.fitness, full.fitness)
    for x, y in zip(state.outcome, full.outcome, strict=True):
        np.testing.assert_array_equal(x, y)
    np.testing.assert_array_equal(state.population.length, full.population.length)
    assert float(state.best_fitness) == float(full.best_fitness)


@pytest.mark.slow  # the same invariant without replicas is in the core tier (test_evolve*.py)
def test_reused_outcomes_with_replicas_are_what_simulating_again_gives(one_angle_evaluator,
                                                                       tmp_path):
    evaluator = one_angle_evaluator
    cfg = config(tmp_path, **ONE_ANGLE, **{"fitness.replicas": K, "ga.num_generations": 2})
    lines = []
    on, path_on = runner.run(cfg, tmp_path / "on", progress=lines.append, evaluator=evaluator)
    off_cfg = cfg.with_overrides({"run.reuse_fitness": False})
    off, path_off = runner.run(off_cfg, tmp_path / "off", progress=quiet, evaluator=evaluator)
    assert any("simulated]" in line for line in lines)  # some hands really were reused
    assert strip(RunDir(path_on).read_metrics()) == strip(RunDir(path_off).read_metrics())
    np.testing.assert_array_equal(on.fitness, off.fitness)


@pytest.mark.slow  # the same invariant without replicas is in the core tier (test_evolve*.py)
def test_run_many_with_replicas_equals_each_run_alone(one_angle_evaluator, tmp_path):
    evaluator = one_angle_evaluator
    cfgs = [config(tmp_path / "batch", **ONE_ANGLE, **{"fitness.replicas": K, "run.seed": seed,
                                          "ga.num_generations": 2})
            for seed in (0, 1)]
    batch = runner.run_many(cfgs, progress=quiet, evaluator=evaluator)
    for c, (state, path) in zip(cfgs, batch, strict=True):
        alone = c.with_overrides({"run.out_dir": str(tmp_path / "alone")})
        state1, path1 = runner.run(alone, progress=quiet, evaluator=evaluator)
        assert strip(RunDir(path).read_metrics()) == strip(RunDir(path1).read_metrics())
        np.testing.assert_array_equal(state.fitness, state1.fitness)
    with pytest.raises(ValueError, match=r"\[fitness\]"):  # K differs: S x K differs
        runner.batch_compatible([cfgs[0], cfgs[0].with_overrides({"fitness.replicas": 2})])


def test_the_report_judges_the_noise_free_training_samples(tmp_path):
    cfg = config(tmp_path, **{"fitness.replicas": K})
    two = hands(jax.random.key(1), cfg, 2)
    run = Run(tmp_path, cfg, index(two, 0), float("nan"), [], True)
    evaluators = Evaluators("mujoco")
    try:
        (row,) = judge_runs([run], evaluators)
        judged = evaluators.get(cfg).evaluate(index(two, np.array([0])), training_samples(cfg))
    finally:
        evaluators.close()
    assert [r["angle_deg"] for r in row["samples"]] == [45.0, 135.0]  # S rows, not S x K
    assert row["judged_fitness"] == float(judged.fitness[0])


# --------------------------------------------------------------------------- validation


BAD = [("fitness.replicas", "0", ">= 1"), ("fitness.replicas", "2.5", "integer"),
       ("fitness.replica_angle_noise", "-1", ">= 0"),
       ("fitness.replica_offset_noise", "-0.001", ">= 0")]


@pytest.mark.parametrize(("field", "value", "allowed"), BAD, ids=[f"{f}={v}" for f, v, _ in BAD])
def test_a_bad_value_names_the_field(field, value, allowed):
    with pytest.raises(ConfigError) as err:
        load_config(overrides={field: value})
    message = str(err.value)
    assert message.startswith(field) and allowed in message and "\n" not in message
