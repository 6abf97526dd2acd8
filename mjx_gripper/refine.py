"""The memetic refinement (`[refine]`, off when `refine.elites = 0`): the best elites' continuous
genes take a gradient step each generation, the gradient estimated from antithetic perturbations
that are simulated in the population's own batched call.

The continuous genes are the active blocks' length and height and, with an evolved controller,
their closing speed and three torque caps, and the hand's lift delay; each is scaled to [0, 1]
by its range (`unit_genes`). The discrete ones (which blocks exist, press or stop, the lift
block count) are not refined.

Layout. `next_population` orders the children elite-major: elite e's `C = clones_per_elite`
clones take rows e*C ... e*C + C - 1, the first of them its unmutated copy (`ga.keep_elite`,
required). For each refined elite e < E = `refine.elites` the refinement takes the next rows of
its clones (in place of varied clones, so a generation simulates as many hands as without):

- row e*C + 1: the refined hand, `centre + step`, where `centre` is the unmutated copy at row e*C
  of the last generation (whose perturbations were simulated with it) and `step` is one optax
  step along the estimated gradient (from generation 2 on; before, a varied clone stays);
- rows e*C + 2 ... e*C + 1 + 2n (n = `refine.pairs`): this generation's centre (row e*C) plus and
  minus `sigma` x eps_i, eps_i ~ N(0, 1) on its active genes, clipped to the ranges.

The estimate is the antithetic one of evolution strategies (Salimans et al. 2017, OpenES):
g = sum_i (f(u + sigma eps_i) - f(u - sigma eps_i)) eps_i / (2 n sigma), over the hands' fitness
(a hand with an unstable sample scores `fitness.unstable_fitness`, `evaluation.hand_fitness`).
Its scale follows the fitness, which spans 0 to ~27,000 (thesis eq. 3), so the step is
normalised: `optax.normalize_by_update_norm` then `optax.scale`, a step of `learning_rate` in
unit gene space along the estimate. Both transformations are stateless, so a resumed run, which
holds only the last generation, replays the same steps. Eps is drawn from the generation's key
(`fold_in(generation_key, EPS_STREAM)`), so it is recomputed, not stored.

Perturbations and refined hands are hands like any other: selection may pick them as elites.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import optax

from mjx_gripper import controller_genes as cg
from mjx_gripper.config import Config
from mjx_gripper.genome import Genome, index
from mjx_gripper.types import Key

EPS_STREAM = 0x5EF1  # fold_in tag of the perturbations' key (distinct from the operators')


def gene_ranges(cfg: Config, with_controller: bool) -> dict[str, tuple[float, float]]:
    """The refined genes and their ranges: the body's sizes, and the controller's continuous
    genes if the genome has them."""
    w = cfg.world
    r = {"length": (w.length_min, w.length_max), "height": (w.height_min, w.height_max)}
    if with_controller:
        r.update(cg.ranges(cfg))
    return r


def _field(g: Genome, name: str) -> jax.Array:
    return getattr(g, name) if name in ("length", "height") else getattr(g.controller, name)


def unit_genes(g: Genome, cfg: Config) -> dict[str, jax.Array]:
    """The refined genes of `g` scaled to [0, 1] by their ranges (a degenerate range gives 0)."""
    out = {}
    for name, (lo, hi) in gene_ranges(cfg, g.controller is not None).items():
        span = jnp.float32(hi - lo) if hi > lo else jnp.float32(1.0)
        out[name] = (jnp.asarray(_field(g, name), jnp.float32) - jnp.float32(lo)) / span
    return out


def with_unit_genes(g: Genome, units: dict[str, jax.Array], cfg: Config) -> Genome:
    """`g` with its refined genes set from unit values (clipped to [0, 1]); inactive blocks
    stay canonical (0)."""
    body, ctrl = {}, {}
    for name, (lo, hi) in gene_ranges(cfg, g.controller is not None).items():
        u = jnp.clip(units[name], 0.0, 1.0)
        x = jnp.float32(lo) + jnp.float32(hi - lo) * u
        if name != "lift_delay":
            x = jnp.where(g.active, x, jnp.float32(0.0))
        (body if name in ("length", "height") else ctrl)[name] = x.astype(jnp.float32)
    controller = g.controller if not ctrl else dataclasses.replace(g.controller, **ctrl)
    return dataclasses.replace(g, **body, controller=controller)


def _mask(g: Genome, name: str) -> jax.Array:
    """Which entries of a refined gene are live: the active blocks (the lift delay always)."""
    return jnp.ones(()) if name == "lift_delay" else g.active.astype(jnp.float32)


def noise(key: Key, centre: Genome, n: int, cfg: Config) -> dict[str, jax.Array]:
    """eps: per refined gene, float32[n, *shape], N(0, 1) on the live entries, 0 elsewhere."""
    ranges = gene_ranges(cfg, centre.controller is not None)
    keys = jax.random.split(key, len(ranges))
    out = {}
    for k, name in zip(keys, ranges, strict=True):
        shape = jnp.shape(_field(centre, name))
        out[name] = jax.random.normal(k, (n, *shape), jnp.float32) * _mask(centre, name)
    return out


def perturbed(centre: Genome, eps: dict[str, jax.Array], cfg: Config) -> Genome:
    """Genome[2n]: the centre plus sigma x eps_i (i < n), then minus (same order)."""
    sigma = jnp.float32(cfg.refine.sigma)
    u = unit_genes(centre, cfg)
    n = next(iter(eps.values())).shape[0]
    signs = jnp.concatenate([jnp.ones(n), -jnp.ones(n)])

    def one(sign, i):
        return with_unit_genes(centre, {k: u[k] + sign * sigma * eps[k][i] for k in u}, cfg)

    return jax.vmap(one)(signs, jnp.concatenate([jnp.arange(n), jnp.arange(n)]))


def gradient(eps: dict[str, jax.Array], f_plus: jax.Array, f_minus: jax.Array,
             sigma: float) -> dict[str, jax.Array]:
    """The antithetic estimate of the fitness gradient in unit gene space (module doc)."""
    n = f_plus.shape[0]
    diff = (f_plus - f_minus).astype(jnp.float32)
    diff = jnp.where(jnp.isfinite(diff), diff, 0.0)
    return {k: jnp.tensordot(diff, e, axes=1) / (2.0 * n * sigma) for k, e in eps.items()}


def optimizer(cfg: Config) -> optax.GradientTransformation:
    """A step of `learning_rate` in unit gene space along the gradient estimate (an ascent:
    optax descends the loss -fitness, hence the negative scale)."""
    return optax.chain(optax.normalize_by_update_norm(scale_factor=1.0),
                       optax.scale(-cfg.refine.learning_rate))


def step(centre: Genome, grad: dict[str, jax.Array], cfg: Config) -> Genome:
    """The centre moved by one optax step along `grad` (the fitness's ascent direction)."""
    tx = optimizer(cfg)
    u = unit_genes(centre, cfg)
    loss_grad = jax.tree.map(lambda g: -g, grad)
    updates, _ = tx.update(loss_grad, tx.init(u), u)
    return with_unit_genes(centre, optax.apply_updates(u, updates), cfg)


def _set_rows(population: Genome, rows: jax.Array, hands: Genome) -> Genome:
    return jax.tree.map(lambda x, y: x.at[rows].set(y), population, hands)


def _eps_key(generation_key: Key, elite: int) -> Key:
    """The key of elite `elite`'s perturbations in the generation of `generation_key`."""
    return jax.random.fold_in(jax.random.fold_in(generation_key, EPS_STREAM), elite)


def refine_population(key: Key, children: Genome, cfg: Config, prev_key: Key | None = None,
                      previous: Genome | None = None,
                      previous_fitness: jax.Array | None = None) -> Genome:
    """The children of a generation with the refinement's rows set (module doc, 'Layout').

    Args:
      key: this generation's key (`evolve.generation_key`).
      children: Genome[P] from `next_population`.
      cfg: the config; `refine.elites` > 0.
      prev_key, previous, previous_fitness: the last generation's key, population and fitness
        if it held perturbations (it was generation >= 1), else None: no refined hand yet.
    """
    rf, ga = cfg.refine, cfg.ga
    c, n = ga.clones_per_elite, rf.pairs
    for e in range(rf.elites):  # static: a few elites
        base = e * c
        if previous is not None:  # the last generation's perturbations give the gradient
            centre_prev = index(previous, base)
            eps_prev = noise(_eps_key(prev_key, e), centre_prev, n, cfg)
            f = previous_fitness
            g = gradient(eps_prev, f[base + 2:base + 2 + n], f[base + 2 + n:base + 2 + 2 * n],
                         rf.sigma)
            refined = step(centre_prev, g, cfg)
            children = _set_rows(children, jnp.array([base + 1]),
                                 jax.tree.map(lambda x: x[None], refined))
        centre = index(children, base)
        eps = noise(_eps_key(key, e), centre, n, cfg)
        children = _set_rows(children, jnp.arange(base + 2, base + 2 + 2 * n),
                             perturbed(centre, eps, cfg))
    return children
