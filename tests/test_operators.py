"""Tests of the GA operators (docs/design.md, 'The genetic algorithm').

Property tests (hypothesis) run each jitted operator on arbitrary valid genomes; statistical tests
vmap an operator over N_STAT keys in one call and compare observed rates with the configured ones
within 5 standard errors, on genomes chosen so that the expected value is exact.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from strategies import valid_genomes

from mjx_gripper import genome as gn
from mjx_gripper import operators as ops
from mjx_gripper.config import Config
from mjx_gripper.types import MAX_DEPTH, N_SLOTS

CFG = Config()
W = CFG.world
N_STAT = 20_000
SETTINGS = settings(max_examples=30, deadline=None)


def with_ga(cfg: Config, **changes) -> Config:
    return dataclasses.replace(cfg, ga=dataclasses.replace(cfg.ga, **changes))


# High rates so that the property tests see every operator act.
CFG_HIGH = with_ga(CFG, mutation_rate=0.5, removal_rate=0.3, addition_rate=0.5, copy_rate=0.5)
CFG_ZERO = with_ga(CFG, mutation_rate=0.0, removal_rate=0.0, addition_rate=0.0, copy_rate=0.0)


keys = st.integers(0, 2**32 - 1).map(jax.random.key)

# Jitted once at module level, so hypothesis examples reuse one compile each.
IS_VALID = jax.jit(lambda g: gn.is_valid(g, CFG))
MUTATE = jax.jit(lambda k, g: ops.mutate_size(k, g, CFG_HIGH))
REMOVE = jax.jit(lambda k, g: ops.remove_blocks(k, g, CFG_HIGH))
ADD = jax.jit(lambda k, g: ops.add_block(k, g, CFG_HIGH))
COPY = jax.jit(lambda k, g: ops.copy_finger(k, g, CFG_HIGH))
VARY = jax.jit(lambda k, g: ops.vary(k, g, CFG_HIGH))
CROSS = jax.jit(lambda k, a, b: ops.crossover_fingers(k, a, b, CFG_HIGH))


def np_genome(g: gn.Genome) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return np.asarray(g.active), np.asarray(g.length), np.asarray(g.height)


def assert_same(a: gn.Genome, b: gn.Genome) -> None:
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
        assert x.dtype == y.dtype and x.shape == y.shape
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def equal(a: gn.Genome, b: gn.Genome) -> bool:
    return all(np.array_equal(np.asarray(x), np.asarray(y))
               for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True))


def vmapped(op, cfg: Config, genome: gn.Genome, n: int = N_STAT, seed: int = 0) -> gn.Genome:
    """op applied to one genome under n independent keys, in one jitted vmapped call."""
    fn = jax.jit(jax.vmap(lambda k: op(k, genome, cfg)))
    return fn(jax.random.split(jax.random.key(seed), n))


def within(observed: float, p: float, n: int, sigmas: float = 5.0) -> bool:
    return abs(observed - p) < sigmas * math.sqrt(p * (1 - p) / n)


FULL = gn.from_fingers([[(0.08, 0.028)] * 3] * 5)  # 15 blocks
ONE_BLOCK_FINGERS = gn.from_fingers([[(0.08, 0.028)]] * 5)


# ---------------------------------------------------------------- properties


@SETTINGS
@given(keys, valid_genomes())
def test_mutate_changes_only_sizes_of_active_blocks(key, g):
    out = MUTATE(key, g)
    assert bool(IS_VALID(out))
    a0, l0, h0 = np_genome(g)
    a1, l1, h1 = np_genome(out)
    np.testing.assert_array_equal(a1, a0)
    changed_l, changed_h = l1 != l0, h1 != h0
    assert not (changed_l & ~a0).any() and not (changed_h & ~a0).any()
    assert not (changed_l & changed_h).any()  # length OR height


@SETTINGS
@given(keys, valid_genomes())
def test_remove_never_adds(key, g):
    out = REMOVE(key, g)
    assert bool(IS_VALID(out))
    a0, l0, h0 = np_genome(g)
    a1, l1, h1 = np_genome(out)
    assert not (a1 & ~a0).any()
    np.testing.assert_array_equal(l1[a1], l0[a1])
    np.testing.assert_array_equal(h1[a1], h0[a1])


@SETTINGS
@given(keys, valid_genomes())
def test_add_never_removes(key, g):
    out = ADD(key, g)
    assert bool(IS_VALID(out))
    a0, l0, h0 = np_genome(g)
    a1, l1, h1 = np_genome(out)
    assert not (a0 & ~a1).any()
    np.testing.assert_array_equal(l1[a0], l0[a0])
    np.testing.assert_array_equal(h1[a0], h0[a0])
    grown = a1.sum(-1) - a0.sum(-1)
    assert set(grown.tolist()) <= {0, 1}


@SETTINGS
@given(keys, valid_genomes())
def test_copy_fills_only_empty_slots_with_existing_fingers(key, g):
    out = COPY(key, g)
    assert bool(IS_VALID(out))
    a0, l0, h0 = np_genome(g)
    a1, l1, h1 = np_genome(out)
    sources = [s for s in range(N_SLOTS) if a0[s, 0]]
    for s in range(N_SLOTS):
        same = (a1[s] == a0[s]).all() and (l1[s] == l0[s]).all() and (h1[s] == h0[s]).all()
        if a0[s, 0] or not sources:
            assert same  # an existing finger is never touched; an empty hand stays empty
        elif not same:
            assert any(
                (a1[s] == a0[t]).all() and (l1[s] == l0[t]).all() and (h1[s] == h0[t]).all()
                for t in sources
            )


@SETTINGS
@given(keys, valid_genomes())
def test_vary_keeps_valid(key, g):
    out = VARY(key, g)
    assert bool(IS_VALID(out))
    assert int(gn.num_blocks(out)) <= N_SLOTS * MAX_DEPTH


@SETTINGS
@given(keys, valid_genomes(), valid_genomes())
def test_crossover_takes_whole_fingers(key, a, b):
    out = CROSS(key, a, b)
    assert bool(IS_VALID(out))
    for s in range(N_SLOTS):
        assert any(
            all((np.asarray(x)[s] == np.asarray(y)[s]).all()
                for x, y in zip(jax.tree.leaves(out), jax.tree.leaves(p), strict=True))
            for p in (a, b)
        )


def test_operators_jit_equals_eager():
    g = gn.random_genome(jax.random.key(1), with_ga(CFG, initial_blocks=8))
    key = jax.random.key(2)
    assert_same(VARY(key, g), ops.vary(key, g, CFG_HIGH))


def test_zero_rates_are_identity():
    g = gn.random_genome(jax.random.key(1), with_ga(CFG, initial_blocks=8))
    for op in (ops.mutate_size, ops.remove_blocks, ops.add_block, ops.copy_finger, ops.vary):
        assert_same(op(jax.random.key(5), g, CFG_ZERO), g)


# ---------------------------------------------------------------- rates


def test_mutation_rate():
    out = vmapped(ops.mutate_size, CFG, FULL)
    _, l0, h0 = np_genome(FULL)
    _, l1, h1 = np_genome(out)
    changed_l, changed_h = l1 != l0, h1 != h0
    n_blocks = N_STAT * 15
    frac = (changed_l | changed_h).mean()
    assert within(frac, CFG.ga.mutation_rate, n_blocks), frac
    n_changed = int((changed_l | changed_h).sum())
    assert within(changed_l.sum() / n_changed, 0.5, n_changed)  # length or height, 50/50
    # Redrawn sizes: min * (1 + scale * r), within bounds.
    new_l = l1[changed_l]
    assert (new_l >= np.float32(W.length_min)).all() and (new_l <= np.float32(W.length_max)).all()
    new_h = h1[changed_h]
    assert (new_h >= np.float32(W.height_min)).all() and (new_h <= np.float32(W.height_max)).all()
    r = (new_l / W.length_min - 1.0) / CFG.ga.mutation_scale
    assert abs(r.mean() - 0.5) < 5 * math.sqrt(1 / 12 / r.size)


def test_mutation_scale_is_clipped_to_bounds():
    cfg = with_ga(CFG, mutation_rate=1.0, mutation_scale=2.0)
    out = vmapped(ops.mutate_size, cfg, FULL, n=500)
    assert bool(IS_VALID(out).all())
    assert (np.asarray(out.length) == np.float32(W.length_max)).any()


def test_removal_rate_single_blocks():
    out = vmapped(ops.remove_blocks, CFG, ONE_BLOCK_FINGERS)
    removed = 1.0 - np.asarray(out.active)[..., 0].mean()
    assert within(removed, CFG.ga.removal_rate, N_STAT * N_SLOTS), removed


def test_removal_takes_the_blocks_below():
    # On a full finger, depth >= d survives iff none of its first d blocks was chosen: (1-p)^d.
    out = vmapped(ops.remove_blocks, CFG, FULL)
    depths = np.asarray(gn.finger_depths(out))
    q = 1.0 - CFG.ga.removal_rate
    for d in (1, 2, 3):
        assert within((depths >= d).mean(), q**d, N_STAT * N_SLOTS), d


def test_addition_rate():
    g = gn.from_fingers([[], [(0.07, 0.025)], [(0.07, 0.025)] * 2, [(0.07, 0.025)] * 3,
                        [(0.07, 0.025)]])
    out = vmapped(ops.add_block, CFG, g)
    grew = np.asarray(gn.finger_depths(out)) - np.asarray(gn.finger_depths(g))
    assert (grew[:, 3] == 0).all()  # a full finger never grows
    frac = grew[:, [0, 1, 2, 4]].mean()
    assert within(frac, CFG.ga.addition_rate, N_STAT * 4), frac
    # New blocks are sized as in generation 0.
    new = np.asarray(out.active) & ~np.asarray(g.active)
    h = np.asarray(out.height)[new]
    assert (h >= np.float32(W.height_min)).all() and (h <= np.float32(W.height_max)).all()


def test_copy_rate_and_source():
    finger = [(0.07, 0.025), (0.09, 0.031)]
    g = gn.from_fingers([[], [], finger])
    out = vmapped(ops.copy_finger, CFG, g)
    a, length, _ = np_genome(out)
    empty = [0, 1, 3, 4]
    filled = a[:, empty, 0]
    assert within(filled.mean(), CFG.ga.copy_rate, N_STAT * 4), filled.mean()
    copies = length[:, empty][filled]
    np.testing.assert_array_equal(copies, np.broadcast_to(np.asarray(g.length)[2], copies.shape))


def test_copy_source_is_uniform_among_fingers():
    g = gn.from_fingers([[(0.07, 0.025)], [], [], [(0.09, 0.031)] * 2])
    out = vmapped(ops.copy_finger, with_ga(CFG, copy_rate=0.5), g)
    depths = np.asarray(gn.finger_depths(out))[:, [1, 2, 4]]
    n_copies = int((depths > 0).sum())
    assert within((depths == 1).sum() / n_copies, 0.5, n_copies)
    assert set(np.unique(depths).tolist()) == {0, 1, 2}


def test_copy_on_empty_hand_does_nothing():
    out = vmapped(ops.copy_finger, with_ga(CFG, copy_rate=1.0), gn.empty_genome(), n=100)
    assert int(gn.num_blocks(out).sum()) == 0


# ---------------------------------------------------------------- selection


def test_select_elites_best_first_nan_last():
    fitness = jnp.array([1.0, jnp.nan, 3.0, 2.0, jnp.nan, -jnp.inf])
    idx = ops.select_elites(fitness, 3)
    assert idx.dtype == jnp.int32
    np.testing.assert_array_equal(idx, [2, 3, 0])
    idx = ops.select_elites(jnp.full(4, jnp.nan), 2)
    assert len(set(np.asarray(idx).tolist())) == 2


CFG20 = with_ga(CFG, population_size=20)


def next_pop(cfg: Config):
    return jax.jit(lambda k, p, f: ops.next_population(k, p, f, cfg))


def test_population_20_keeps_2_elites():
    assert CFG20.ga.num_elites == 2 and CFG20.ga.clones_per_elite == 10
    assert CFG.ga.num_elites == 10 and CFG.ga.clones_per_elite == 10


@pytest.fixture(scope="module")
def parents():
    pop = gn.random_population(jax.random.key(7), CFG20, 20)
    fitness = jax.random.normal(jax.random.key(8), (20,)).at[4].set(jnp.nan)
    return pop, fitness


def test_next_population_elite_clones(parents):
    pop, fitness = parents
    out = next_pop(CFG20)(jax.random.key(0), pop, fitness)
    assert out.batch_shape == (20,)
    assert bool(IS_VALID(out).all())
    elites = np.asarray(ops.select_elites(fitness, 2))
    assert elites[0] == int(np.nanargmax(np.asarray(fitness)))
    assert_same(gn.index(out, 0), gn.index(pop, elites[0]))  # unmutated copies
    assert_same(gn.index(out, 10), gn.index(pop, elites[1]))
    # With no variation, every clone is its elite, elite-major.
    same = next_pop(with_ga(CFG20, mutation_rate=0.0, removal_rate=0.0, addition_rate=0.0,
                            copy_rate=0.0))(jax.random.key(0), pop, fitness)
    assert_same(same, gn.index(pop, np.repeat(elites, 10)))


@pytest.mark.slow  # two more compiles of next_population (keep_elite = false is no default)
def test_next_population_varies_every_clone_without_keep_elite(parents):
    pop, fitness = parents
    elites = np.asarray(ops.select_elites(fitness, 2))
    mutate_all = with_ga(CFG20, mutation_rate=1.0)
    out = next_pop(dataclasses.replace(mutate_all, ga=dataclasses.replace(
        mutate_all.ga, keep_elite=False)))(jax.random.key(0), pop, fitness)
    assert bool(IS_VALID(out).all())
    for i in (0, 10):
        assert not equal(gn.index(out, i), gn.index(pop, elites[i // 10]))
    kept = next_pop(mutate_all)(jax.random.key(0), pop, fitness)
    assert_same(gn.index(kept, 0), gn.index(pop, elites[0]))
    for i in range(1, 10):
        assert not equal(gn.index(kept, i), gn.index(pop, elites[0]))


def test_next_population_is_deterministic(parents):
    pop, fitness = parents
    step = next_pop(CFG20)
    a = step(jax.random.key(1), pop, fitness)
    assert_same(a, step(jax.random.key(1), pop, fitness))
    assert not equal(a, step(jax.random.key(2), pop, fitness))


def test_next_population_crossover(parents):
    pop, fitness = parents
    cfg = with_ga(CFG20, crossover=True, mutation_rate=0.0, removal_rate=0.0,
                  addition_rate=0.0, copy_rate=0.0)
    out = next_pop(cfg)(jax.random.key(3), pop, fitness)
    assert bool(IS_VALID(out).all())
    elites = np.asarray(ops.select_elites(fitness, 2))
    a, b = (gn.index(pop, e) for e in elites)
    assert_same(gn.index(out, 0), a)
    assert_same(gn.index(out, 10), b)
    for i in range(20):
        child = gn.index(out, i)
        for s in range(N_SLOTS):
            assert any(equal(gn.index(child, s), gn.index(p, s)) for p in (a, b))
    mixed = [i for i in range(20) if not equal(gn.index(out, i), gn.index(pop, elites[i // 10]))]
    assert mixed  # some clones took fingers from the other elite


def test_next_population_checks_size(parents):
    pop, fitness = parents
    with pytest.raises(ValueError, match="population_size"):
        ops.next_population(jax.random.key(0), pop, fitness, CFG)
