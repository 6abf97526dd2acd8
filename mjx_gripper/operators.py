"""GA operators (docs/design.md, 'The genetic algorithm': selection and variation).

Variation operators take ONE genome, `(key, genome, cfg) -> genome`, and the caller vmaps them over
`jax.random.split(key, P)`. They are branch-free (masks, cumsum, one_hot), so they jit and vmap, and
every output is canonical and valid when the input is:

- `mutate_size`: per active block, with prob mutation_rate, its length or its height (50/50) is
  redrawn as min * (1 + mutation_scale * r), r uniform in [0, 1), clipped to the bounds;
- `remove_blocks`: per active block, with prob removal_rate, it goes, with the blocks below it;
- `add_block`: per slot, with prob addition_rate, a finger shorter than 3 gets a new random block
  (sized as in generation 0) at its end; an empty slot may so get a first block;
- `copy_finger`: per empty slot, with prob copy_rate, a copy of an existing finger (chosen uniformly
  among the non-empty slots of the same hand) is put there;
- `crossover_fingers`: optional extension (off by default): each slot's whole finger from a or b.

With an evolved controller (`controller.kind = "evolved"`, `Genome.controller`) the controller
genes travel with the blocks: a block added gets fresh genes (uniform in their ranges), a finger
copied or crossed copies its blocks' genes, a block removed loses them (canonical zeros), and
`mutate_controller` varies them (per active block with prob controller_mutation_rate, one of its
genes redrawn or its press flag flipped; per hand, the lift delay and the lift block count each
redrawn with that prob). Under the script (`controller` None) every operator draws exactly the
keys it drew before controllers existed, so script runs are bit-identical to earlier ones.

Selection is elitist (`next_population`): the num_elites best (NaN ranks last) are each cloned
clones_per_elite times; every clone is varied, except (keep_elite, *ours*) the first clone of each
elite, which stays as it is so that the best hand is never lost.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from mjx_gripper import controller_genes as cg
from mjx_gripper.config import Config
from mjx_gripper.genome import Genome, canonicalize, random_block_sizes
from mjx_gripper.types import MAX_DEPTH, N_SLOTS, Fitness, Key

BLOCK_SHAPE = (N_SLOTS, MAX_DEPTH)


def mutate_size(key: Key, genome: Genome, cfg: Config) -> Genome:
    """Per active block with prob mutation_rate: redraw its length or its height (50/50)."""
    w, ga = cfg.world, cfg.ga
    key_which_block, key_which_size, key_value = jax.random.split(key, 3)
    chosen = jax.random.bernoulli(key_which_block, ga.mutation_rate, BLOCK_SHAPE) & genome.active
    is_length = jax.random.bernoulli(key_which_size, 0.5, BLOCK_SHAPE)
    r_length, r_height = jax.random.uniform(key_value, (2, *BLOCK_SHAPE), jnp.float32)
    l_min, l_max = jnp.float32(w.length_min), jnp.float32(w.length_max)
    h_min, h_max = jnp.float32(w.height_min), jnp.float32(w.height_max)
    new_length = jnp.clip(l_min * (1.0 + ga.mutation_scale * r_length), l_min, l_max)
    new_height = jnp.clip(h_min * (1.0 + ga.mutation_scale * r_height), h_min, h_max)
    return dataclasses.replace(
        genome,
        length=jnp.where(chosen & is_length, new_length, genome.length),
        height=jnp.where(chosen & ~is_length, new_height, genome.height),
    )


def remove_blocks(key: Key, genome: Genome, cfg: Config) -> Genome:
    """Per active block with prob removal_rate: remove it and the blocks below it in the chain."""
    remove = jax.random.bernoulli(key, cfg.ga.removal_rate, BLOCK_SHAPE) & genome.active
    active = genome.active & ~(jnp.cumsum(remove, axis=-1) > 0)
    return canonicalize(dataclasses.replace(genome, active=active))


def add_block(key: Key, genome: Genome, cfg: Config) -> Genome:
    """Per slot with prob addition_rate, if the finger has < 3 blocks: append a new random block."""
    key_slots, key_sizes = jax.random.split(key)
    depth = genome.active.sum(-1)  # int[5]
    grow = jax.random.bernoulli(key_slots, cfg.ga.addition_rate, (N_SLOTS,)) & (depth < MAX_DEPTH)
    new = grow[:, None] & jax.nn.one_hot(depth, MAX_DEPTH, dtype=bool)  # bool[5, 3]
    length, height = random_block_sizes(key_sizes, BLOCK_SHAPE, cfg)
    controller = genome.controller
    if controller is not None:  # static: the new blocks get fresh controller genes
        fresh = cg.random_block_genes(jax.random.fold_in(key, 1), BLOCK_SHAPE, cfg)
        controller = dataclasses.replace(controller, **{
            name: jnp.where(new, value, getattr(controller, name))
            for name, value in fresh.items()})
    return Genome(
        active=genome.active | new,
        length=jnp.where(new, length, genome.length),
        height=jnp.where(new, height, genome.height),
        controller=controller,
    )


def copy_finger(key: Key, genome: Genome, cfg: Config) -> Genome:
    """Per empty slot with prob copy_rate: copy a uniformly chosen existing finger into it."""
    key_slots, key_source = jax.random.split(key)
    has_finger = genome.active[:, 0]  # bool[5]
    any_finger = has_finger.any()
    # Uniform over the non-empty slots; all-zero logits when the hand is empty (nothing is copied).
    logits = jnp.where(has_finger | ~any_finger, 0.0, -jnp.inf)
    source = jax.random.categorical(key_source, logits, shape=(N_SLOTS,))  # int[5], one per slot
    copy = (
        jax.random.bernoulli(key_slots, cfg.ga.copy_rate, (N_SLOTS,)) & ~has_finger & any_finger
    )
    return map_blocks(lambda x: jnp.where(copy[:, None], x[source], x), genome)


def map_blocks(fn, genome: Genome) -> Genome:
    """`fn` applied to every per-block array of one genome ([5, 3]: the body's and the
    controller's); the controller's per-hand genes kept as they are."""
    controller = genome.controller
    if controller is not None:
        controller = dataclasses.replace(controller, **{
            name: fn(getattr(controller, name)) for name in (*cg.BLOCK_GENES, "press")})
    return Genome(active=fn(genome.active), length=fn(genome.length),
                  height=fn(genome.height), controller=controller)


def mutate_controller(key: Key, genome: Genome, cfg: Config) -> Genome:
    """With an evolved controller: per active block with prob controller_mutation_rate, one of
    its genes (speed, the three torque caps, press) chosen uniformly is redrawn in its range
    (press flipped); per hand, lift_delay and lift_blocks each redrawn with that prob."""
    c = genome.controller
    if c is None:
        return genome
    rate = cfg.ga.controller_mutation_rate
    k_block, k_which, k_value, k_delay, k_blocks, k_hand = jax.random.split(key, 6)
    chosen = jax.random.bernoulli(k_block, rate, BLOCK_SHAPE) & genome.active
    which = jax.random.randint(k_which, BLOCK_SHAPE, 0, len(cg.BLOCK_GENES) + 1)
    fresh = cg.random_block_genes(k_value, BLOCK_SHAPE, cfg)
    block = {name: jnp.where(chosen & (which == i), fresh[name], getattr(c, name))
             for i, name in enumerate(cg.BLOCK_GENES)}
    flip = chosen & (which == len(cg.BLOCK_GENES))
    hand = cg.random_hand_genes(k_hand, cfg)
    new_delay = jax.random.bernoulli(k_delay, rate)
    new_blocks = jax.random.bernoulli(k_blocks, rate)
    controller = cg.ControllerGenes(
        **block, press=c.press ^ flip,
        lift_delay=jnp.where(new_delay, hand["lift_delay"], c.lift_delay),
        lift_blocks=jnp.where(new_blocks, hand["lift_blocks"], c.lift_blocks))
    return dataclasses.replace(genome, controller=controller)


def vary(key: Key, genome: Genome, cfg: Config) -> Genome:
    """mutate_size, remove_blocks, add_block, copy_finger in that order, independent subkeys;
    then, with an evolved controller, mutate_controller."""
    key_mutate, key_remove, key_add, key_copy = jax.random.split(key, 4)
    genome = mutate_size(key_mutate, genome, cfg)
    genome = remove_blocks(key_remove, genome, cfg)
    genome = add_block(key_add, genome, cfg)
    genome = copy_finger(key_copy, genome, cfg)
    if genome.controller is not None:  # static; the script's keys stay as they were
        genome = mutate_controller(jax.random.fold_in(key, 1), genome, cfg)
    return genome


def crossover_fingers(key: Key, a: Genome, b: Genome, cfg: Config) -> Genome:
    """Uniform slot-wise crossover: each slot's whole finger from a or b with prob 0.5."""
    del cfg  # same signature as the other operators
    from_a = jax.random.bernoulli(key, 0.5, (N_SLOTS,))
    if a.controller is None:
        return jax.tree.map(lambda x, y: jnp.where(from_a[:, None], x, y), a, b)
    # the blocks' genes go with their finger; the lift rule is a's
    def pick(x, y):
        return jnp.where(from_a[:, None], x, y)

    ca, cb = a.controller, b.controller
    controller = dataclasses.replace(ca, **{name: pick(getattr(ca, name), getattr(cb, name))
                                            for name in (*cg.BLOCK_GENES, "press")})
    return Genome(active=pick(a.active, b.active), length=pick(a.length, b.length),
                  height=pick(a.height, b.height), controller=controller)


def select_elites(fitness: Fitness, num_elites: int) -> jax.Array:
    """int32[num_elites]: indices of the best hands, best first; NaN counts as -inf."""
    fitness = jnp.where(jnp.isnan(fitness), -jnp.inf, fitness)
    _, idx = jax.lax.top_k(fitness, num_elites)
    return idx.astype(jnp.int32)


def clone(population: Genome, elite_idx: jax.Array, clones_per_elite: int) -> Genome:
    """Genome[len(elite_idx) * clones_per_elite]: each elite repeated, elite-major."""
    parent_idx = jnp.repeat(elite_idx, clones_per_elite)
    return jax.tree.map(lambda x: x[parent_idx], population)


def next_population(key: Key, population: Genome, fitness: Fitness, cfg: Config) -> Genome:
    """The next Genome[P]: elites cloned and varied; clone 0 of each elite kept if keep_elite.

    Ordered elite-major: the clones of the best hand first, its unmutated copy at position 0.
    With cfg.ga.crossover, each varied clone first crosses with a uniformly random other elite.
    """
    ga = cfg.ga
    num_elites, clones_per_elite = ga.num_elites, ga.clones_per_elite
    pop_size = population.active.shape[0]
    if pop_size != ga.population_size:
        raise ValueError(
            f"population has {pop_size} hands but ga.population_size = {ga.population_size}"
        )
    n = num_elites * clones_per_elite
    key_partner, key_cross, key_vary = jax.random.split(key, 3)
    elite_idx = select_elites(fitness, num_elites)
    elites = jax.tree.map(lambda x: x[elite_idx], population)
    parents = clone(population, elite_idx, clones_per_elite)
    rank = jnp.arange(n) // clones_per_elite  # which elite each clone comes from
    keep = (jnp.arange(n) % clones_per_elite == 0) & ga.keep_elite  # bool[n]
    children = parents
    if ga.crossover and num_elites > 1:  # static config switch
        offset = jax.random.randint(key_partner, (n,), 1, num_elites)
        partners = jax.tree.map(lambda x: x[(rank + offset) % num_elites], elites)
        cross = jax.vmap(crossover_fingers, in_axes=(0, 0, 0, None))
        children = cross(jax.random.split(key_cross, n), children, partners, cfg)
    children = jax.vmap(vary, in_axes=(0, 0, None))(jax.random.split(key_vary, n), children, cfg)
    return jax.tree.map(lambda x, y: jnp.where(keep.reshape((n,) + (1,) * (x.ndim - 1)), x, y),
                        parents, children)
