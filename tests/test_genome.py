"""Tests of the genome (docs/design.md, 'The genetic algorithm', generation 0)."""

from __future__ import annotations

import dataclasses
import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from strategies import f32, valid_genomes

from mjx_gripper import genome as gn
from mjx_gripper.config import Config
from mjx_gripper.types import MAX_DEPTH, N_SLOTS

CFG = Config()
W = CFG.world
N_STAT = 20_000  # hands per statistical test, one vmapped call
SETTINGS = settings(max_examples=30, deadline=None)


def with_ga(cfg: Config, **changes) -> Config:
    return dataclasses.replace(cfg, ga=dataclasses.replace(cfg.ga, **changes))


def assert_same(a: gn.Genome, b: gn.Genome) -> None:
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
        assert x.dtype == y.dtype and x.shape == y.shape
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


IS_VALID = jax.jit(lambda g: gn.is_valid(g, CFG))


def population(initial_blocks: int, n: int = N_STAT, seed: int = 0) -> gn.Genome:
    cfg = with_ga(CFG, initial_blocks=initial_blocks)
    return jax.jit(lambda k: gn.random_population(k, cfg, n))(jax.random.key(seed))


# ---------------------------------------------------------------- structure


def test_empty_genome_shapes_and_dtypes():
    for batch in [(), (4,), (2, 3)]:
        g = gn.empty_genome(batch)
        assert g.active.shape == g.length.shape == g.height.shape == (*batch, N_SLOTS, MAX_DEPTH)
        assert g.active.dtype == jnp.bool_ and g.length.dtype == g.height.dtype == jnp.float32
        assert g.batch_shape == batch
        assert gn.is_valid(g, CFG).shape == batch and bool(gn.is_valid(g, CFG).all())
        assert (gn.num_blocks(g) == 0).all()


def test_genome_is_a_pytree():
    g = gn.empty_genome((3,))
    leaves, treedef = jax.tree.flatten(g)
    assert len(leaves) == 3
    assert_same(jax.tree.unflatten(treedef, leaves), g)
    assert_same(jax.jit(lambda x: x)(g), g)


def test_from_fingers_places_blocks():
    g = gn.from_fingers([[(0.07, 0.025), (0.08, 0.03)], [], [(0.09, 0.023)]])
    assert gn.describe(g) == "3 blocks, fingers [2, 0, 1, 0, 0]"
    np.testing.assert_array_equal(gn.finger_depths(g), [2, 0, 1, 0, 0])
    assert gn.num_blocks(g).dtype == jnp.int32 and int(gn.num_blocks(g)) == 3
    assert float(g.length[0, 1]) == f32(0.08) and float(g.height[2, 0]) == f32(0.023)
    assert float(g.length[0, 2]) == 0.0 and float(g.height[1, 0]) == 0.0
    assert bool(gn.is_valid(g, CFG))


def test_from_fingers_rejects_too_many():
    with pytest.raises(ValueError, match="at most 3"):
        gn.from_fingers([[(0.07, 0.025)] * 4])
    with pytest.raises(ValueError, match="5 slots"):
        gn.from_fingers([[]] * 6)


def test_counts_on_a_batch():
    a = gn.from_fingers([[(0.07, 0.025)] * 3] * 5)
    b = gn.from_fingers([[], [(0.07, 0.025)]])
    g = gn.stack([a, b, gn.empty_genome()])
    np.testing.assert_array_equal(gn.num_blocks(g), [15, 1, 0])
    np.testing.assert_array_equal(gn.finger_depths(g)[1], [0, 1, 0, 0, 0])
    assert_same(gn.index(g, 1), b)
    assert gn.index(g, slice(0, 2)).batch_shape == (2,)
    assert gn.describe(a) == "15 blocks, fingers [3, 3, 3, 3, 3]"
    assert gn.describe(b) == "1 block, fingers [0, 1, 0, 0, 0]"
    with pytest.raises(ValueError, match="one genome"):
        gn.describe(g)


@SETTINGS
@given(valid_genomes())
def test_strategy_gives_valid_genomes(g):
    assert bool(IS_VALID(g))


@SETTINGS
@given(valid_genomes())
def test_canonicalize_keeps_valid_genomes(g):
    assert_same(gn.canonicalize(g), g)


def test_canonicalize_zeros_inactive_and_drops_orphans():
    active = np.zeros((N_SLOTS, MAX_DEPTH), bool)
    active[0, :2] = True
    active[1, 1] = True  # orphan: its parent is inactive
    g = gn.Genome(
        active=jnp.asarray(active),
        length=jnp.full((N_SLOTS, MAX_DEPTH), 0.07, jnp.float32),
        height=jnp.full((N_SLOTS, MAX_DEPTH), 0.025, jnp.float32),
    )
    assert not bool(gn.is_valid(g, CFG))
    c = gn.canonicalize(g)
    np.testing.assert_array_equal(gn.finger_depths(c), [2, 0, 0, 0, 0])
    assert float(c.length.sum()) == pytest.approx(0.14) and float(c.length[1, 1]) == 0.0
    assert bool(gn.is_valid(c, CFG))
    assert_same(gn.canonicalize(c), c)


# ---------------------------------------------------------------- is_valid catches each fault

BASE = gn.from_fingers([[(0.07, 0.025), (0.08, 0.03)], [(0.09, 0.023)]])


def _edit(field: str, idx: tuple[int, int], value) -> gn.Genome:
    arr = np.asarray(getattr(BASE, field)).copy()
    arr[idx] = value
    return dataclasses.replace(BASE, **{field: jnp.asarray(arr)})


def _gap() -> gn.Genome:  # slot 0 gets a block at depth 2 over an empty depth 1
    g = _edit("active", (1, 2), True)
    g = dataclasses.replace(g, length=g.length.at[1, 2].set(0.07))
    return dataclasses.replace(g, height=g.height.at[1, 2].set(0.025))


def _missing_root() -> gn.Genome:  # slot 2: depth 1 without depth 0
    g = _edit("active", (2, 1), True)
    g = dataclasses.replace(g, length=g.length.at[2, 1].set(0.07))
    return dataclasses.replace(g, height=g.height.at[2, 1].set(0.025))


INVALID = {
    "gap in finger": _gap,
    "block without root": _missing_root,
    "length too short": lambda: _edit("length", (0, 1), 0.065),
    "length too long": lambda: _edit("length", (0, 0), 0.0995),
    "height too small": lambda: _edit("height", (1, 0), 0.02),
    "height too large": lambda: _edit("height", (0, 1), 0.034),
    "nan size": lambda: _edit("length", (0, 0), np.nan),
    "nonzero inactive length": lambda: _edit("length", (3, 0), 0.07),
    "nonzero inactive height": lambda: _edit("height", (0, 2), 1e-9),
    "float mask": lambda: dataclasses.replace(BASE, active=BASE.active.astype(jnp.float32)),
    "float64 sizes": lambda: dataclasses.replace(BASE, length=np.asarray(BASE.length, np.float64)),
    "wrong shape": lambda: jax.tree.map(lambda x: x[:4], BASE),
}


def test_base_genome_is_valid():
    assert bool(gn.is_valid(BASE, CFG))


@pytest.mark.parametrize("fault", INVALID)
def test_is_valid_catches(fault):
    assert not bool(gn.is_valid(INVALID[fault](), CFG))


def test_is_valid_per_hand_in_a_batch():
    g = gn.stack([BASE, INVALID["gap in finger"](), BASE, INVALID["length too long"]()])
    np.testing.assert_array_equal(jax.jit(lambda x: gn.is_valid(x, CFG))(g), [1, 0, 1, 0])
    np.testing.assert_array_equal(jax.vmap(lambda x: gn.is_valid(x, CFG))(g), [1, 0, 1, 0])


def test_bounds_are_inclusive():
    g = gn.from_fingers([[(W.length_min, W.height_min), (W.length_max, W.height_max)]])
    assert bool(gn.is_valid(g, CFG))


# ---------------------------------------------------------------- generation 0


def test_random_genome_jits_and_is_deterministic():
    a = jax.jit(lambda k: gn.random_genome(k, CFG))(jax.random.key(3))
    assert_same(a, gn.random_genome(jax.random.key(3), CFG))
    b = gn.random_genome(jax.random.key(4), CFG)
    assert not np.array_equal(np.asarray(a.length), np.asarray(b.length))
    assert bool(gn.is_valid(a, CFG)) and int(gn.num_blocks(a)) == CFG.ga.initial_blocks


def test_generation_0_statistics():
    pop = population(3)
    n_blocks = 3 * N_STAT
    assert bool(IS_VALID(pop).all())
    assert (np.asarray(gn.num_blocks(pop)) == 3).all()
    depths = np.asarray(gn.finger_depths(pop))
    # Each block goes to a uniformly random slot: per-slot share of all blocks = 1/5.
    share = depths.sum(0) / n_blocks
    se = math.sqrt(0.2 * 0.8 / n_blocks)
    assert np.all(np.abs(share - 0.2) < 5 * se), share
    # A taken slot gets the block appended: all 3 in one finger with prob 5 / 5^3.
    p_stack = 5 / 125
    frac = (depths.max(-1) == 3).mean()
    assert abs(frac - p_stack) < 5 * math.sqrt(p_stack * (1 - p_stack) / N_STAT), frac
    # Sizes: min * (1 + 0.5 r), r uniform in [0, 1): in [min, 1.5 min), r has mean 1/2.
    active = np.asarray(pop.active)
    for values, lo, hi in [(pop.length, W.length_min, W.length_max),
                           (pop.height, W.height_min, W.height_max)]:
        v = np.asarray(values)[active]
        assert v.size == n_blocks
        assert (v >= np.float32(lo)).all() and (v <= np.float32(hi)).all()
        r = (v / lo - 1.0) / 0.5
        assert abs(r.mean() - 0.5) < 5 * math.sqrt(1 / 12 / n_blocks)
        assert r.min() < 0.01 and r.max() > 0.99


def test_generation_0_full_chains_redirect_blocks():
    full = population(15, n=200)
    np.testing.assert_array_equal(gn.num_blocks(full), 15)
    assert bool(IS_VALID(full).all())
    pop = population(13, n=2000, seed=1)
    np.testing.assert_array_equal(gn.num_blocks(pop), 13)
    assert bool(IS_VALID(pop).all())
    # Two blocks are missing; by symmetry each slot misses 2/5 of a block on average.
    missing = 3 - np.asarray(gn.finger_depths(pop))
    se = missing.std(0) / math.sqrt(2000)
    assert np.all(np.abs(missing.mean(0) - 0.4) < 5 * se), missing.mean(0)


def test_random_population_shape_and_keys():
    pop = gn.random_population(jax.random.key(0), CFG, 7)
    assert pop.batch_shape == (7,)
    assert len({gn.describe(gn.index(pop, i)) + str(float(pop.length.sum())) for i in range(7)}) > 1
    assert_same(pop, gn.random_population(jax.random.key(0), CFG, 7))


# ---------------------------------------------------------------- JSON


def test_to_dict_form():
    d = gn.to_dict(gn.from_fingers([[], [(0.066, 0.0225), (0.099, 0.03375)]]))
    assert d["num_blocks"] == 2
    assert [f["slot"] for f in d["fingers"]] == [0, 1, 2, 3, 4]
    assert d["fingers"][0]["blocks"] == [] and d["fingers"][4]["blocks"] == []
    assert d["fingers"][1]["blocks"] == [
        {"length_cm": 6.6, "height_cm": 2.25},
        {"length_cm": 9.9, "height_cm": 3.375},
    ]
    json.dumps(d)


@SETTINGS
@given(valid_genomes())
def test_dict_round_trip_is_exact(g):
    assert_same(gn.from_dict(json.loads(json.dumps(gn.to_dict(g)))), g)


@SETTINGS
@given(st.lists(st.floats(f32(1e-6), 10.0, width=32), min_size=2, max_size=2))
def test_dict_round_trip_any_float32(sizes):
    g = gn.from_fingers([[], [], [(sizes[0], sizes[1])]])
    assert_same(gn.from_dict(json.loads(json.dumps(gn.to_dict(g)))), g)


def test_json_file_round_trip(tmp_path):
    g = gn.random_genome(jax.random.key(11), with_ga(CFG, initial_blocks=12))
    path = tmp_path / "hand.json"
    gn.save_json(path, g)
    assert json.loads(path.read_text())["num_blocks"] == 12
    assert_same(gn.load_json(path), g)
    assert gn.describe(gn.load_json(str(path))) == gn.describe(g)


def test_from_dict_rejects_bad_input():
    d = gn.to_dict(BASE)
    with pytest.raises(ValueError, match="num_blocks"):
        gn.from_dict({**d, "num_blocks": 4})
    with pytest.raises(ValueError, match="slot"):
        gn.from_dict({"fingers": [{"slot": 1, "blocks": []}, {"slot": 1, "blocks": []}]})
    with pytest.raises(ValueError, match="slot"):
        gn.from_dict({"fingers": [{"slot": 5, "blocks": []}]})
    block = {"length_cm": 7, "height_cm": 2.5}
    sparse = gn.from_dict({"fingers": [{"slot": 3, "blocks": [block]}]})
    assert gn.describe(sparse) == "1 block, fingers [0, 0, 0, 1, 0]"
    with pytest.raises(ValueError, match="one genome"):
        gn.to_dict(gn.stack([BASE, BASE]))
