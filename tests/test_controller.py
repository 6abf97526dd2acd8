"""The evolved controller (controller_genes.py, controller.reactive_step) and the script's
bit-identity with the code before controllers existed, on MuJoCo C.

- `tests/data/script_golden.json` holds sha256 digests of every Outcome field of a short
  evolution (10 hands, 3 generations, 1500 steps) and of six reference worlds at the full
  episode, on MuJoCo C, twice:
  - `before_self_contacts`: recorded with the code before the controller genome was added
    (8c9950e), the world without the hand's own collisions and with eq. 3 paying above the palm
    (`physics.self_contacts = false`, `fitness.score_above_palm = true`): the script must
    reproduce them bit for bit there, so nothing else moved. A new MuJoCo release changes the
    bits: the digests are then recorded again by running 8c9950e's code under it (for MuJoCo
    4.1.0 they were, and equal the current code's);
  - `current`: the same worlds in today's default world, recorded when the hand's collisions
    came (`python tests/test_controller.py record`), so that any later change of the bits shows.
- An evolved controller whose genes are the script's (`script_genes`) runs the script's
  physics bit for bit; genes of inactive blocks are inert; the operators carry the genes with
  the blocks and keep every genome valid (hypothesis).
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from strategies import valid_genomes

from mjx_gripper import controller_genes as cg
from mjx_gripper import evolve
from mjx_gripper import genome as gn
from mjx_gripper import operators as ops
from mjx_gripper.config import Config, load_config
from mjx_gripper.evaluation import Evaluator
from mjx_gripper.fitness import Outcome
from mjx_gripper.reference import reference_worlds
from mjx_gripper.samples import fitness_samples

GOLDEN = json.loads((Path(__file__).parent / "data" / "script_golden.json").read_text())
MEDIUM = {"object.shape": "sphere", "object.size": "medium", "run.backend": "mujoco"}
SHORT_EVOLUTION = {**MEDIUM, "world.num_steps": 1500, "ga.population_size": 10,
                   "ga.elite_fraction": 0.2, "ga.num_generations": 3}
REFERENCE = ["medium_sphere", "short_fingers", "full"]
EVOLVED = load_config(overrides={"controller.kind": "evolved"})
EVOLVED_HIGH = EVOLVED.with_overrides({"ga.mutation_rate": 0.5, "ga.removal_rate": 0.3,
                                       "ga.addition_rate": 0.5, "ga.copy_rate": 0.5,
                                       "ga.controller_mutation_rate": 0.5})
SETTINGS = settings(max_examples=15, deadline=None)
keys = st.integers(0, 2**32 - 1).map(jax.random.key)


# The Outcome fields the digests were recorded over (8c9950e); fields added since (the grasp
# test's slip) are checked to be at their no-test value where the digests are compared.
GOLDEN_FIELDS = ("fitness", "max_height", "final_height", "touched", "touch_time", "lift_time",
                 "ground_contact_end", "final_distance", "unstable", "max_speed", "overflow")


def digest(outcome: Outcome) -> str:
    assert not np.any(np.asarray(outcome.slip)), "no grasp test ran: slip must be 0"
    h = hashlib.sha256()
    for name in GOLDEN_FIELDS:
        h.update(np.ascontiguousarray(np.asarray(getattr(outcome, name))).tobytes())
    return h.hexdigest()


def same_outcome(a: Outcome, b: Outcome) -> bool:
    return all(np.array_equal(np.asarray(x), np.asarray(y), equal_nan=True)
               for x, y in zip(a, b, strict=True))


@pytest.fixture(scope="module")
def medium():
    cfg = load_config(overrides=MEDIUM)
    evaluator = Evaluator(cfg, backend="mujoco")
    evolved = Evaluator(cfg.with_overrides({"controller.kind": "evolved"}), backend="mujoco")
    yield cfg, evaluator, evolved
    evaluator.close()
    evolved.close()


# The world the `before_self_contacts` digests were recorded in.
BEFORE_SELF_CONTACTS = {"physics.self_contacts": False, "fitness.score_above_palm": True}
WORLDS = {"before_self_contacts": BEFORE_SELF_CONTACTS, "current": {}}


def golden_record(world: dict) -> dict:
    """The digests of the reference worlds and of the short evolution in `world`'s world."""
    cfg = load_config(overrides={**MEDIUM, **world})
    evaluator = Evaluator(cfg, backend="mujoco")
    out = evaluator.simulate(reference_worlds(cfg, REFERENCE, n_random=3))
    evaluator.close()
    short = load_config(overrides={**SHORT_EVOLUTION, **world})
    ev = Evaluator(short, backend="mujoco")
    samples = fitness_samples(short)
    state, digests = None, []
    for _ in range(3):
        state = evolve.step(short, jax.random.key(short.run.seed), state,
                            lambda hands: ev.evaluate(hands, samples))
        digests.append(digest(state.outcome))
    ev.close()
    return {"evolution": digests, "evolution_best_fitness": float(state.best_fitness),
            "reference_worlds": digest(out), "reference_fitness": [float(x) for x in out.fitness]}


@pytest.mark.parametrize("world", list(WORLDS))
def test_script_is_bit_identical_to_the_recorded_digests(world):
    """The script's reference worlds and a short evolution reproduce the recorded digests: in
    the world before the hand's own collisions (so nothing else changed them) and in today's."""
    got = golden_record(WORLDS[world])
    want = GOLDEN[world]
    assert got["reference_fitness"] == want["reference_fitness"]
    assert got["reference_worlds"] == want["reference_worlds"]
    assert got["evolution"] == want["evolution"]
    assert got["evolution_best_fitness"] == want["evolution_best_fitness"]


def test_script_genes_run_the_script_bit_for_bit(medium):
    """The script is one point of the controller space: evolved with its genes, every outcome
    field of every reference world equals the script's."""
    cfg, evaluator, evolved = medium
    worlds = reference_worlds(cfg, REFERENCE, n_random=3)
    script = evaluator.simulate(worlds)
    genes = jax.tree.map(np.asarray, cg.script_genes(evolved.cfg, worlds.active))
    assert same_outcome(evolved.simulate(worlds._replace(controller=genes)), script)


def test_controller_genes_change_the_grasp(medium):
    """Weak caps or stopping on touch change what happens: a hand that holds under the script
    with its full caps (it cradles the sphere: it still holds at 10%, the range's floor) cannot
    hold it at 1%; with every block stopping on touch it touches at the script's time and then
    grips differently (the genes act on the physics, not only on paper)."""
    cfg, evaluator, evolved = medium
    worlds = reference_worlds(cfg, ["medium_sphere"])
    script = evaluator.simulate(worlds)
    genes = cg.script_genes(evolved.cfg, worlds.active)
    weak = dataclasses.replace(genes, close=genes.close * 0.01, hold=genes.hold * 0.01,
                               lift=genes.lift * 0.01)
    stop = dataclasses.replace(genes, press=jnp.zeros_like(genes.press))
    out_weak = evolved.simulate(worlds._replace(controller=jax.tree.map(np.asarray, weak)))
    out_stop = evolved.simulate(worlds._replace(controller=jax.tree.map(np.asarray, stop)))
    assert script.final_height[0] > cfg.fitness.held_height
    assert out_weak.final_height[0] < cfg.fitness.held_height
    assert out_stop.touch_time[0] == script.touch_time[0]
    assert out_stop.fitness[0] != script.fitness[0]


def test_inactive_blocks_genes_are_inert(medium):
    """Genes written into inactive blocks (not canonical) change nothing (1500 steps: the
    hands close, touch and start lifting)."""
    cfg, _, _ = medium
    evolved = Evaluator(load_config(overrides={**MEDIUM, "controller.kind": "evolved",
                                               "world.num_steps": 1500}), backend="mujoco")
    worlds = reference_worlds(cfg, ["short_fingers"], n_random=2)
    keys_ = jax.random.split(jax.random.key(5), worlds.num_worlds)
    genes = jax.vmap(lambda k, a: cg.random_genes(k, a, evolved.cfg))(keys_, worlds.active)
    noisy = dataclasses.replace(genes, **{
        name: jnp.where(worlds.active, getattr(genes, name), 0.77) for name in cg.BLOCK_GENES})
    a = evolved.simulate(worlds._replace(controller=jax.tree.map(np.asarray, genes)))
    b = evolved.simulate(worlds._replace(controller=jax.tree.map(np.asarray, noisy)))
    assert same_outcome(a, b)


def test_lift_waits_for_lift_blocks(medium):
    """lift_blocks = 1 lifts at the first contact + delay (the script's time); asking for more
    blocks than ever touch waits for the lift timeout."""
    cfg, _, evolved = medium
    worlds = reference_worlds(cfg, ["medium_sphere"])
    genes = cg.script_genes(evolved.cfg, worlds.active)
    many = dataclasses.replace(genes, lift_blocks=jnp.full_like(genes.lift_blocks, 15))
    one = evolved.simulate(worlds._replace(controller=jax.tree.map(np.asarray, genes)))
    out = evolved.simulate(worlds._replace(controller=jax.tree.map(np.asarray, many)))
    assert one.lift_time[0] == pytest.approx(one.touch_time[0] + cfg.controller.lift_delay,
                                             abs=0.01)
    assert out.lift_time[0] > one.lift_time[0]


# ------------------------------------------------------------------ genome and operators

def evolved_genome(g: gn.Genome, key) -> gn.Genome:
    return dataclasses.replace(g, controller=cg.random_genes(key, g.active, EVOLVED))


IS_VALID = jax.jit(lambda g: gn.is_valid(g, EVOLVED))
VARY = jax.jit(lambda k, g: ops.vary(k, g, EVOLVED_HIGH))
ADD = jax.jit(lambda k, g: ops.add_block(k, g, EVOLVED_HIGH))
COPY = jax.jit(lambda k, g: ops.copy_finger(k, g, EVOLVED_HIGH))
MUTATE = jax.jit(lambda k, g: ops.mutate_controller(k, g, EVOLVED_HIGH))


@SETTINGS
@given(keys, keys, valid_genomes())
def test_vary_keeps_evolved_genomes_valid(key, gene_key, g):
    g = evolved_genome(g, gene_key)
    assert bool(IS_VALID(g))
    assert bool(IS_VALID(VARY(key, g)))


@SETTINGS
@given(keys, keys, valid_genomes())
def test_added_blocks_get_genes_and_old_blocks_keep_theirs(key, gene_key, g):
    g = evolved_genome(g, gene_key)
    out = ADD(key, g)
    old, new = np.asarray(g.active), np.asarray(out.active) & ~np.asarray(g.active)
    for name in cg.BLOCK_GENES:
        before, after = np.asarray(getattr(g.controller, name)), np.asarray(
            getattr(out.controller, name))
        np.testing.assert_array_equal(after[old], before[old])
        lo, hi = cg.ranges(EVOLVED)[name]
        assert np.all((after[new] >= np.float32(lo)) & (after[new] <= np.float32(hi)))
    assert bool(IS_VALID(out))


@SETTINGS
@given(keys, keys, valid_genomes())
def test_copied_finger_copies_its_genes(key, gene_key, g):
    g = evolved_genome(g, gene_key)
    out = COPY(key, g)
    filled = np.flatnonzero(np.asarray(out.active)[:, 0] & ~np.asarray(g.active)[:, 0])
    for slot in filled:  # the new finger equals some existing finger, genes included
        rows = [s for s in range(5) if np.asarray(g.active)[s, 0] and all(
            np.array_equal(np.asarray(getattr(out, f))[slot], np.asarray(getattr(g, f))[s])
            for f in ("active", "length", "height"))]
        assert any(all(np.array_equal(np.asarray(getattr(out.controller, n))[slot],
                                      np.asarray(getattr(g.controller, n))[s])
                       for n in (*cg.BLOCK_GENES, "press")) for s in rows)


def test_controller_mutation_rate():
    """Per active block, a gene changes with prob controller_mutation_rate (0.5 here)."""
    g = evolved_genome(gn.from_fingers([[(0.08, 0.025)] * 3] * 5), jax.random.key(1))
    out = jax.vmap(MUTATE, in_axes=(0, None))(jax.random.split(jax.random.key(2), 1000), g)
    changed = np.zeros((1000, 5, 3), bool)
    for name in (*cg.BLOCK_GENES, "press"):
        changed |= np.asarray(getattr(out.controller, name)) != np.asarray(
            getattr(g.controller, name))[None]
    assert abs(changed.mean() - 0.5) < 0.02
    np.testing.assert_array_equal(np.asarray(out.active),
                                  np.broadcast_to(g.active, out.active.shape))
    delay = np.asarray(out.controller.lift_delay) != np.asarray(g.controller.lift_delay)
    assert abs(delay.mean() - 0.5) < 0.08


def test_removed_blocks_lose_their_genes():
    g = evolved_genome(gn.from_fingers([[(0.08, 0.025)] * 3] * 5), jax.random.key(1))
    cfg = EVOLVED.with_overrides({"ga.removal_rate": 1.0})
    out = ops.remove_blocks(jax.random.key(0), g, cfg)
    assert not np.asarray(out.active).any()
    for name in cg.BLOCK_GENES:
        assert not np.asarray(getattr(out.controller, name)).any()
    assert bool(gn.is_valid(out, cfg))


def test_script_population_has_no_controller_and_evolved_has_one():
    def population(cfg):
        return jax.jit(functools.partial(gn.random_population, cfg=cfg, n=4))(jax.random.key(0))

    script, evolved = population(Config()), population(EVOLVED)
    assert script.controller is None and evolved.controller is not None
    # the bodies are drawn from the same keys: the controller genes come from a key of their own
    for f in ("active", "length", "height"):
        np.testing.assert_array_equal(np.asarray(getattr(script, f)),
                                      np.asarray(getattr(evolved, f)))
    assert bool(np.all(gn.is_valid(evolved, EVOLVED)))


def test_json_and_repeated_hands_keep_the_genes():
    g = evolved_genome(gn.from_fingers([[(0.08, 0.025)] * 2, [], [(0.07, 0.03)]]),
                       jax.random.key(4))
    back = gn.from_dict(json.loads(json.dumps(gn.to_dict(g))))
    for x, y in zip(jax.tree.leaves(g), jax.tree.leaves(back), strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    other = dataclasses.replace(g, controller=dataclasses.replace(
        g.controller, lift_delay=g.controller.lift_delay + 0.01))
    pop = gn.stack([g, other])
    np.testing.assert_array_equal(evolve.repeated_hands(pop, gn.stack([other, g])), [1, 0])
    assert "stop on touch" in gn.describe(g)


def test_bad_controller_config_is_one_line():
    from mjx_gripper.config import ConfigError

    for key, value, words in [("controller.kind", "neural", "expected one of script, evolved"),
                              ("controller.torque_range", [0.1, 1.5], "(0, 1]"),
                              ("controller.speed_range", [2.0, 1.0], "low <= high")]:
        with pytest.raises(ConfigError, match=None) as e:
            load_config(overrides={key: value})
        assert words in str(e.value) and "\n" not in str(e.value)


if __name__ == "__main__":  # python tests/test_controller.py record: today's digests
    import sys

    if sys.argv[1:] == ["record"]:
        path = Path(__file__).parent / "data" / "script_golden.json"
        data = json.loads(path.read_text())
        data["current"] = golden_record(WORLDS["current"])
        path.write_text(json.dumps(data, indent=1) + "\n")
        print(f"wrote {path}")
