"""Is MJX's JAX backend bit-reproducible on this device? (one process; results to OUTDIR)

Usage: python benchmarks/gpu_determinism.py OUTDIR TAG [STEPS]

One random population of 100 hands (the large capsule, 4 samples, STEPS physics steps, default
300) is evaluated twice alone (400 worlds) and once as the first half of a batch with a second
population (800 worlds). Reports, per comparison, how many worlds' fitness differ and by how
much: run to run (alone twice) and alone against batched (evolve.run_many's bit-identity, which
tests/test_evolve_batch.py checks on the CPU). XLA_FLAGS of the process are recorded with TAG.
"""
import json
import os
import sys
import time
from pathlib import Path

import jax
import numpy as np

from mjx_gripper.config import load_config
from mjx_gripper.evaluation import Evaluator
from mjx_gripper.genome import random_population, stack
from mjx_gripper.samples import training_samples

out, tag = Path(sys.argv[1]), sys.argv[2]
steps = int(sys.argv[3]) if len(sys.argv) > 3 else 300
cfg = load_config(overrides={"object.shape": "capsule", "object.size": "large",
                             "world.num_steps": steps, "run.backend": "mjx"})
ev = Evaluator(cfg, backend="mjx")
samples = training_samples(cfg)
pop = random_population(jax.random.key(0), cfg, 100)
other = random_population(jax.random.key(1), cfg, 100)


def fit(genomes):
    t0 = time.perf_counter()
    e = ev.evaluate(genomes, samples)
    return np.asarray(e.outcome.fitness).reshape(-1, samples.num_samples), time.perf_counter() - t0


def compare(a, b):
    diff = a != b
    return {"worlds_differing": int(diff.sum()), "of": int(diff.size),
            "max_abs_diff": float(np.max(np.abs(a - b)))}


a1, t1 = fit(pop)
a2, t2 = fit(pop)
b, t3 = fit(stack([pop, other]))
b = b[:a1.shape[0]]
r = {"device": jax.devices()[0].device_kind, "tag": tag, "xla_flags": os.environ.get("XLA_FLAGS"),
     "steps": steps, "seconds": [t1, t2, t3],
     "alone_twice": compare(a1, a2), "alone_vs_batched": compare(a1, b)}
print(json.dumps(r))
(out / f"determinism-{tag}.json").write_text(json.dumps(r, indent=1))
