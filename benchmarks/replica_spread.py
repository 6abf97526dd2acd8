"""What fitness replicas (`fitness.replicas`) cost, and what they do to chaos (CPU, MuJoCo C).

Usage: python benchmarks/replica_spread.py [--out benchmarks/results] [--shape capsule]
           [--size medium] [--hands 30] [--ks 1,4,8] [--spread-hands 20] [--nudges 8]
           [--angles 45,135] [--replicas 8] [--lifting POOL] [--steps 4000] [--seed 0]
           [--tag TAG] [--skip-cost] [--skip-spread]

(a) cost: one evaluation of `--hands` random hands (`bench.random_hands`: 0-3 blocks a finger)
    in the object's training samples (the four configured angles) with `fitness.replicas` = K,
    for each K of `--ks`: wall time and env-steps/s, one call per K (S x K worlds a hand).
(b) spread: `--spread-hands` random hands (another draw) on the tilted `--angles`, each
    evaluated under `--nudges` independent 1 um nudges: every world of the evaluation has its
    object moved 1e-6 m horizontally in one random direction per nudge. Each nudge is one call
    holding both fitness definitions: K = 1 (the noise-free training samples, today's fitness)
    and K = `--replicas` (the run's fixed noisy replicas, `samples.fitness_samples`). Reports,
    per K: the spread of each hand's fitness over the nudges (std, std / |mean|), that spread
    against the spread between hands, and against nudge 0 the share of hands whose rank, credit
    (thesis class credit) or category changes, and how the top 20% (the elites) move.
    `--lifting POOL`: the hands are instead the first `--spread-hands` of POOL random hands
    that lift the object (class drop or hold) in some nominal training sample: random hands
    mostly fail, and an evolving population's elites are lifters.

Prints a summary; writes OUT/cpu-replica-spread-<shape>-<size>[-TAG].json (per-hand numbers
too).
The machine is shared: the load average before and after each timed call goes in the JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np


def _genomes(active, length, height):
    from mjx_gripper.genome import Genome

    return Genome(active=active, length=length, height=height)


def _with_offset(samples, d):
    """Samples with every object moved by d (m, [2])."""
    return samples._replace(offset=(samples.offset + np.float32(d)).astype(np.float32))


def _concat(a, b):
    from mjx_gripper.samples import Samples

    return Samples(*(np.concatenate([x, y]) for x, y in zip(a, b, strict=True)))


def cost(cfg, hands: int, ks: list[int], seed: int) -> list[dict]:
    """One evaluation of `hands` random hands per K; wall time, env-steps/s, load average."""
    from mjx_gripper.evaluation import Evaluator
    from mjx_gripper.reference import random_hands
    from mjx_gripper.samples import fitness_samples

    genomes = _genomes(*random_hands(cfg, hands, seed=seed))
    ev = Evaluator(cfg, backend="mujoco")
    rows = []
    try:
        for k in ks:
            c = cfg.with_overrides({"fitness.replicas": k})
            samples = fitness_samples(c)
            load = os.getloadavg()[0]
            t = time.perf_counter()
            out = ev.evaluate(genomes, samples)
            seconds = time.perf_counter() - t
            worlds = hands * samples.num_samples
            rows.append({"replicas": k, "hands": hands, "samples": samples.num_samples,
                         "worlds": worlds, "seconds": seconds,
                         "env_steps_per_s": worlds * cfg.world.num_steps / seconds,
                         "load_before": load, "load_after": os.getloadavg()[0],
                         "mean_fitness": float(np.mean(out.fitness))})
            print(f"K={k}: {worlds} worlds in {seconds:.1f} s "
                  f"({rows[-1]['env_steps_per_s'] / 1e3:.1f} k env-steps/s, load "
                  f"{load:.1f} -> {rows[-1]['load_after']:.1f})", flush=True)
    finally:
        ev.close()
    return rows


def _ranks(f):
    """Rank of each hand (0 = best) by fitness [.., H]."""
    return np.argsort(np.argsort(-f, axis=-1), axis=-1)


def _spearman(a, b):
    ra, rb = _ranks(a).astype(float), _ranks(b).astype(float)
    return float(np.corrcoef(ra, rb)[0, 1])


def summarise(fitness: np.ndarray, credit: np.ndarray, category: np.ndarray,
              elites: int) -> dict:
    """Spread statistics of one fitness definition: fitness, credit [N nudges, H hands]."""
    mean, sd = fitness.mean(0), fitness.std(0, ddof=1)
    rel = sd / np.maximum(np.abs(mean), 1e-9)
    ranks = _ranks(fitness)
    moved = ranks[1:] != ranks[0]
    top = [set(np.flatnonzero(r < elites)) for r in ranks]
    return {
        "hand_std_mean": float(sd.mean()), "hand_std_median": float(np.median(sd)),
        "hand_rel_spread_median": float(np.median(rel)),
        "hand_rel_spread_mean": float(rel.mean()),
        "hands_rel_spread_over_2pct": float(np.mean(rel > 0.02)),
        "between_hand_std": float(mean.std(ddof=1)),
        "noise_to_signal": float(sd.mean() / mean.std(ddof=1)),
        "hands_whose_rank_changes": float(np.mean(moved.any(0))),
        "rank_changes_per_nudge": float(moved.mean()),
        "mean_abs_rank_change": float(np.abs(ranks[1:] - ranks[0]).mean()),
        "spearman_vs_nudge0_mean": float(np.mean([_spearman(f, fitness[0])
                                                  for f in fitness[1:]])),
        "best_hand_same_as_nudge0": float(np.mean(ranks[1:].argmin(-1) == ranks[0].argmin())),
        "elite_overlap_vs_nudge0": float(np.mean([len(t & top[0]) / elites for t in top[1:]])),
        "hands_whose_credit_changes": float(np.mean((credit[1:] != credit[0]).any(0))),
        "hands_whose_category_changes": float(np.mean((category[1:] != category[0]).any(0))),
        "credit_std_mean": float(credit.std(0, ddof=1).mean()),
    }


def lifting_hands(cfg, pool: int, hands: int, seed: int):
    """The first `hands` of `pool` random hands that lift the object in a nominal sample."""
    from mjx_gripper.evaluation import Evaluator
    from mjx_gripper.fitness import classify
    from mjx_gripper.reference import random_hands
    from mjx_gripper.samples import training_samples

    arrays = random_hands(cfg, pool, seed=seed + 2)
    ev = Evaluator(cfg, backend="mujoco")
    try:
        t = time.perf_counter()
        out = ev.evaluate(_genomes(*arrays), training_samples(cfg)).outcome
        print(f"pool: {pool} hands in {time.perf_counter() - t:.1f} s", flush=True)
    finally:
        ev.close()
    keep = np.flatnonzero((classify(out, cfg) > 0).any(-1))[:hands]
    print(f"pool: {len(keep)} lifting hands kept", flush=True)
    if len(keep) < 2:
        raise SystemExit(f"only {len(keep)} of {pool} hands lift: take a larger --lifting pool")
    return tuple(a[keep] for a in arrays), keep


def spread(cfg, hands: int, nudges: int, replicas: int, seed: int,
           lifting: int = 0) -> dict:
    """Fitness of `hands` random hands under `nudges` 1 um nudges with K = 1 and K = replicas
    (`lifting`: from a pool of that many, the hands that lift)."""
    from mjx_gripper.evaluation import Evaluator
    from mjx_gripper.judging import judge
    from mjx_gripper.reference import random_hands
    from mjx_gripper.samples import fitness_samples, training_samples

    one = training_samples(cfg)
    many = fitness_samples(cfg.with_overrides({"fitness.replicas": replicas}))
    s = one.num_samples
    both = _concat(one, many)
    if lifting:
        arrays, kept = lifting_hands(cfg, lifting, hands, seed)
        hands = len(kept)
    else:
        arrays, kept = random_hands(cfg, hands, seed=seed + 1), None
    genomes = _genomes(*arrays)
    rng = np.random.default_rng(np.random.SeedSequence([seed, 1_000_000]))
    phi = rng.uniform(0, 2 * np.pi, nudges)
    ev = Evaluator(cfg, backend="mujoco")
    world_fitness, classes, seconds = [], [], []
    try:
        for n in range(nudges):
            d = 1e-6 * np.array([np.cos(phi[n]), np.sin(phi[n])])
            t = time.perf_counter()
            out = ev.evaluate(genomes, _with_offset(both, d)).outcome
            seconds.append(time.perf_counter() - t)
            world_fitness.append(np.asarray(out.fitness, np.float64))
            classes.append(judge(out, cfg).classes)
            print(f"nudge {n + 1}/{nudges}: {hands * both.num_samples} worlds in "
                  f"{seconds[-1]:.1f} s (load {os.getloadavg()[0]:.1f})", flush=True)
    finally:
        ev.close()
    wf, cl = np.stack(world_fitness), np.stack(classes)  # [N, H, S + S K]
    from mjx_gripper.judging import judge_classes

    elites = max(1, round(0.2 * hands))
    result = {"seconds_per_nudge": seconds, "worlds_per_nudge": hands * both.num_samples,
              "hands": hands, "pool_indices": None if kept is None else kept.tolist()}
    for name, cols in (("k1", slice(0, s)), (f"k{replicas}", slice(s, None))):
        f = wf[:, :, cols].mean(-1)
        j = judge_classes(cl[:, :, cols])
        result[name] = {"summary": summarise(f, j.credit, j.category, elites),
                        "fitness": f.tolist(), "credit": j.credit.tolist()}
    # world level (K = 1 worlds and replica worlds alike): changes against nudge 0
    base = wf[0]
    rel = np.abs(wf[1:] - base) / np.maximum(np.abs(base), 1e-9)
    result["worlds"] = {
        "share_fitness_change_over_2pct": float(np.mean(rel > 0.02)),
        "share_class_change": float(np.mean(cl[1:] != cl[0])),
        "k1_share_fitness_change_over_2pct": float(np.mean(rel[..., :s] > 0.02)),
        "k1_share_class_change": float(np.mean(cl[1:, :, :s] != cl[0, :, :s])),
    }
    k1, kk = wf[:, :, :s].mean((0, -1)), wf[:, :, s:].mean((0, -1))
    result["k1_vs_kK_mean_fitness_spearman"] = _spearman(kk, k1)
    return result


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--out", default="benchmarks/results")
    p.add_argument("--shape", default="capsule")
    p.add_argument("--size", default="medium")
    p.add_argument("--hands", type=int, default=30)
    p.add_argument("--ks", default="1,4,8")
    p.add_argument("--spread-hands", type=int, default=20)
    p.add_argument("--nudges", type=int, default=8)
    p.add_argument("--angles", default="45,135")
    p.add_argument("--replicas", type=int, default=8)
    p.add_argument("--lifting", type=int, default=0, metavar="POOL")
    p.add_argument("--tag", default="")
    p.add_argument("--steps", type=int, default=4000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--skip-cost", action="store_true")
    p.add_argument("--skip-spread", action="store_true")
    args = p.parse_args(argv)

    os.environ.setdefault("JAX_PLATFORMS", "cpu")
    from mjx_gripper.config import load_config
    from mjx_gripper.io.run_dir import git_sha

    base = {"object.shape": args.shape, "object.size": args.size,
            "world.num_steps": args.steps, "run.backend": "mujoco", "run.seed": args.seed}
    result = {"shape": args.shape, "size": args.size, "steps": args.steps, "seed": args.seed,
              "host_cores": os.cpu_count(), "host": platform.node(), "git_sha": git_sha(),
              "date": time.strftime("%Y-%m-%d %H:%M:%S"), "argv": vars(args)}
    if not args.skip_cost:
        result["cost"] = cost(load_config(overrides=base), args.hands,
                              [int(k) for k in args.ks.split(",")], args.seed)
    if not args.skip_spread:
        angles = [float(a) for a in args.angles.split(",")]
        cfg = load_config(overrides={**base, "object.angles": angles})
        result["spread"] = spread(cfg, args.spread_hands, args.nudges, args.replicas,
                                  args.seed, args.lifting)
        for name in ("k1", f"k{args.replicas}"):
            print(name, json.dumps(result["spread"][name]["summary"], indent=1))
        print("worlds", result["spread"]["worlds"])
    tag = f"-{args.tag}" if args.tag else ""
    out = Path(args.out) / f"cpu-replica-spread-{args.shape}-{args.size}{tag}.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=1) + "\n")
    print(f"wrote {out}")
    return result


if __name__ == "__main__":
    main()
