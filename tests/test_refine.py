"""The memetic refinement (refine.py): the antithetic gradient estimate, the optax step and the
rows it takes in a generation, without simulation (a known fitness function stands in)."""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_gripper import controller_genes as cg
from mjx_gripper import genome as gn
from mjx_gripper import refine
from mjx_gripper.config import ConfigError, load_config
from mjx_gripper.operators import next_population

CFG = load_config(overrides={"controller.kind": "evolved", "ga.population_size": 20,
                             "ga.elite_fraction": 0.1, "refine.elites": 2, "refine.pairs": 4})
CENTRE = dataclasses.replace(
    gn.from_fingers([[(0.07, 0.025), (0.08, 0.03)], [], [(0.09, 0.024)]]),
    controller=None)
CENTRE = dataclasses.replace(CENTRE, controller=cg.random_genes(jax.random.key(3), CENTRE.active,
                                                                CFG))
TARGET = {"length": 0.3, "height": 0.7, "speed": 0.5, "close": 0.9, "hold": 0.2, "lift": 0.6,
          "lift_delay": 0.4}


def synthetic_fitness(g: gn.Genome) -> jax.Array:
    """A smooth stand-in for the episode: minus the squared distance of the live unit genes
    from TARGET (batched over a leading axis)."""
    u = refine.unit_genes(g, CFG)
    total = 0.0
    for name, x in u.items():
        d = (x - TARGET[name]) ** 2
        if name != "lift_delay":
            d = jnp.where(g.active, d, 0.0).sum((-2, -1))
        total = total + d
    return -total


def test_the_estimate_points_uphill_and_the_step_has_the_set_length():
    n = 64

    @jax.jit
    def refined(key, centre):
        eps = refine.noise(key, centre, n, CFG)
        f = synthetic_fitness(refine.perturbed(centre, eps, CFG))
        return refine.step(centre, refine.gradient(eps, f[:n], f[n:], CFG.refine.sigma), CFG)

    moved = refined(jax.random.key(0), CENTRE)
    assert float(synthetic_fitness(moved)) > float(synthetic_fitness(CENTRE))
    u0, u1 = refine.unit_genes(CENTRE, CFG), refine.unit_genes(moved, CFG)
    length = np.sqrt(sum(float(jnp.sum((u1[k] - u0[k]) ** 2)) for k in u0))
    assert length == pytest.approx(CFG.refine.learning_rate, rel=1e-4)  # nothing clipped here
    assert bool(gn.is_valid(moved, CFG))


def test_perturbations_move_only_live_continuous_genes():
    hands = jax.jit(lambda key, c: refine.perturbed(c, refine.noise(key, c, 4, CFG), CFG))(
        jax.random.key(1), CENTRE)
    assert bool(jnp.all(gn.is_valid(hands, CFG)))
    np.testing.assert_array_equal(np.asarray(hands.active), np.broadcast_to(
        CENTRE.active, hands.active.shape))
    np.testing.assert_array_equal(np.asarray(hands.controller.press), np.broadcast_to(
        CENTRE.controller.press, hands.controller.press.shape))
    np.testing.assert_array_equal(np.asarray(hands.controller.lift_blocks),
                                  np.full(8, CENTRE.controller.lift_blocks))
    # antithetic: plus and minus are mirror images about the centre (where nothing clipped)
    u, uc = refine.unit_genes(hands, CFG), refine.unit_genes(CENTRE, CFG)
    live = np.asarray(CENTRE.active)
    for k in ("length", "speed"):
        plus, minus = np.asarray(u[k][:4]), np.asarray(u[k][4:])
        inside = (plus > 0) & (plus < 1) & (minus > 0) & (minus < 1)
        mid = (plus + minus) / 2
        np.testing.assert_allclose(mid[inside & live], np.broadcast_to(
            np.asarray(uc[k]), mid.shape)[inside & live], atol=1e-6)
        raw = np.asarray(refine._field(hands, k))
        assert np.all(raw[:, ~live] == 0)  # inactive blocks stay canonical


@pytest.mark.slow  # compiles the evolved variation and refinement (~35 s cold on 2 cores)
def test_a_generation_gives_the_refinement_its_rows():
    pop = gn.random_population(jax.random.key(0), CFG, 20)
    fit = jnp.arange(20, dtype=jnp.float32)
    key = jax.random.key(7)
    vary = jax.jit(functools.partial(next_population, cfg=CFG))
    refine_rows = jax.jit(functools.partial(refine.refine_population, cfg=CFG))
    children = vary(key, pop, fit)
    first = refine_rows(key, children)  # generation 1: no gradient yet
    c, n = CFG.ga.clones_per_elite, CFG.refine.pairs
    for e in range(CFG.refine.elites):
        base = e * c
        for row in range(base + 2, base + 2 + 2 * n):  # perturbations of the kept clone
            np.testing.assert_array_equal(np.asarray(first.active[row]),
                                          np.asarray(children.active[base]))
        np.testing.assert_array_equal(np.asarray(first.length[base + 1]),
                                      np.asarray(children.length[base + 1]))
    # the next generation refines the last one's centres from their perturbations' fitness
    f1 = synthetic_fitness(first)
    key2 = jax.random.key(8)
    children2 = vary(key2, first, f1)
    second = refine_rows(key2, children2, prev_key=key, previous=first, previous_fitness=f1)
    for e in range(CFG.refine.elites):
        base = e * c
        centre = gn.index(first, base)
        refined = gn.index(second, base + 1)
        assert float(synthetic_fitness(refined)) > float(synthetic_fitness(centre))
    assert bool(jnp.all(gn.is_valid(second, CFG)))
    again = refine_rows(key2, children2, prev_key=key, previous=first, previous_fitness=f1)
    for x, y in zip(jax.tree.leaves(second), jax.tree.leaves(again), strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))  # pure: resumes exactly


def test_the_script_body_alone_is_refined_too():
    cfg = load_config(overrides={"ga.population_size": 20, "ga.elite_fraction": 0.1,
                                 "refine.elites": 1, "refine.pairs": 2})
    body = gn.from_fingers([[(0.07, 0.025)], [(0.08, 0.03)]])
    assert set(refine.gene_ranges(cfg, body.controller is not None)) == {"length", "height"}
    hands = jax.jit(lambda key, c: refine.perturbed(c, refine.noise(key, c, 2, cfg), cfg))(
        jax.random.key(0), body)
    assert hands.controller is None and bool(jnp.all(gn.is_valid(hands, cfg)))


def test_refine_settings_are_checked_before_anything_runs():
    with pytest.raises(ConfigError, match="refine.pairs = 5") as e:
        load_config(overrides={"ga.population_size": 20, "ga.elite_fraction": 0.1,
                               "refine.elites": 1, "refine.pairs": 5})
    assert "\n" not in str(e.value)
    with pytest.raises(ConfigError, match="keep_elite"):
        load_config(overrides={"refine.elites": 1, "ga.keep_elite": False})
    with pytest.raises(ConfigError, match="refine.elites = 11"):
        load_config(overrides={"refine.elites": 11})


@pytest.mark.slow  # compiles the evolved operators for the tiny GA (~20 s cold on 2 cores)
def test_an_evolved_refined_run_resumes_bit_for_bit(tiny_cfg, tmp_path):
    """Co-evolution with the refinement on MuJoCo C: killed after 2 generations and resumed,
    the run equals an uninterrupted one (the refinement's eps come from the generation keys and
    its centres from the checkpointed population)."""
    from mjx_gripper import runner
    from mjx_gripper.evaluation import Evaluator

    cfg = tiny_cfg.with_overrides({"controller.kind": "evolved", "refine.elites": 1,
                                   "refine.pairs": 1, "ga.num_generations": 4})
    evaluator = Evaluator(cfg, backend="mujoco")
    full, _ = runner.run(cfg, tmp_path / "full", progress=lambda line: None,
                         evaluator=evaluator)
    short = cfg.with_overrides({"ga.num_generations": 2})
    runner.run(short, tmp_path / "resumed", progress=lambda line: None, evaluator=evaluator)
    resumed, _ = runner.run(cfg, tmp_path / "resumed", resume=True,
                            progress=lambda line: None, evaluator=evaluator)
    evaluator.close()
    for x, y in zip(jax.tree.leaves(full.population), jax.tree.leaves(resumed.population),
                    strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    np.testing.assert_array_equal(full.fitness, resumed.fitness)
    # the refinement's rows: perturbations of elite 0's kept clone, a refined hand at row 1
    centre = gn.index(full.population, 0)
    for row in (2, 3):
        np.testing.assert_array_equal(np.asarray(full.population.active[row]),
                                      np.asarray(centre.active))
