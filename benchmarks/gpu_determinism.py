"""Is MJX's JAX backend bit-reproducible on this device? (one process; results to OUTDIR)

Usage: python benchmarks/gpu_determinism.py OUTDIR TAG [STEPS] [--hands N] [--set KEY=VALUE]

One random population of N hands (default 100; the large capsule in its S x K fitness samples,
4 without replicas; STEPS physics steps, default 300) is evaluated twice alone (N x S x K
worlds: 400) and once as the first half of a batch with a second population (twice as many).
Reports, per comparison, how many worlds' fitness differ and by how much: run to run (alone
twice) and alone against batched (runner.run_many's bit-identity, which
tests/test_evolve_batch.py checks on the CPU). XLA_FLAGS of the process are recorded with TAG.
Writes OUTDIR/determinism-TAG.json.
"""
import argparse
import json
import os
import time
from pathlib import Path

import jax
import numpy as np

from mjx_gripper.config import load_config
from mjx_gripper.evaluation import Evaluator
from mjx_gripper.genome import random_population, stack
from mjx_gripper.samples import fitness_samples


def compare(a, b):
    diff = a != b
    return {"worlds_differing": int(diff.sum()), "of": int(diff.size),
            "max_abs_diff": float(np.max(np.abs(a - b)))}


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("out", metavar="OUTDIR")
    p.add_argument("tag", metavar="TAG", help="names the run, e.g. the XLA_FLAGS it ran with")
    p.add_argument("steps", metavar="STEPS", type=int, nargs="?", default=300,
                   help="physics steps (default 300)")
    p.add_argument("--hands", type=int, default=100, help="hands a population (default 100)")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   help="config override, repeatable (e.g. fitness.replicas=4)")
    args = p.parse_args(argv)
    out, tag, steps = Path(args.out), args.tag, args.steps
    out.mkdir(parents=True, exist_ok=True)
    cfg = load_config(overrides={"object.shape": "capsule", "object.size": "large",
                                 "world.num_steps": steps, "run.backend": "mjx",
                                 **dict(kv.split("=", 1) for kv in args.sets)})
    ev = Evaluator(cfg, backend="mjx")
    samples = fitness_samples(cfg)  # S x K a hand
    pop = random_population(jax.random.key(0), cfg, args.hands)
    other = random_population(jax.random.key(1), cfg, args.hands)

    def fit(genomes):
        t0 = time.perf_counter()
        e = ev.evaluate(genomes, samples)
        return (np.asarray(e.outcome.fitness).reshape(-1, samples.num_samples),
                time.perf_counter() - t0)

    a1, t1 = fit(pop)
    a2, t2 = fit(pop)
    b, t3 = fit(stack([pop, other]))
    b = b[:a1.shape[0]]
    ev.close()
    r = {"device": jax.devices()[0].device_kind, "tag": tag,
         "xla_flags": os.environ.get("XLA_FLAGS"), "steps": steps, "hands": args.hands,
         "samples_per_hand": samples.num_samples,
         "worlds_alone": args.hands * samples.num_samples, "seconds": [t1, t2, t3],
         "alone_twice": compare(a1, a2), "alone_vs_batched": compare(a1, b)}
    print(json.dumps(r))
    (out / f"determinism-{tag}.json").write_text(json.dumps(r, indent=1))


if __name__ == "__main__":
    main()
