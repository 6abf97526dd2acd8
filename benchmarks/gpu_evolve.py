"""Evolution timing on the GPU (one device call; results to OUTDIR/evolve-*.json).

Usage: python benchmarks/gpu_evolve.py OUTDIR SHAPE NUM_RUNS GENERATIONS [STEPS] [key=value ...]

Runs NUM_RUNS populations of 100 hands (seeds 0.., the three sizes in turn) with evolve.run_many
for GENERATIONS generations on the MJX backend and reports seconds per generation (the first
generation, which compiles, apart), the projected time of 250 generations, and whether seed 0
run alone for 2 generations gives bit-identical metrics to seed 0 inside the batch.
"""
import json
import sys
import time
from pathlib import Path

import jax

from mjx_gripper import evolve
from mjx_gripper.config import load_config
from mjx_gripper.evaluation import Evaluator
from mjx_gripper.io.run_dir import RunDir

out, shape, n_runs, gens = Path(sys.argv[1]), sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
out.mkdir(parents=True, exist_ok=True)
steps = int(sys.argv[5]) if len(sys.argv) > 5 else 4000
extra = dict(a.split("=", 1) for a in sys.argv[6:])
sizes = ["large", "medium", "small"] if shape != "cylinder" else ["large"]


def cfg(i, tag, g=gens):
    return load_config(overrides={"object.shape": shape, "object.size": sizes[i % len(sizes)],
                                  "run.seed": i // len(sizes), "ga.num_generations": g,
                                  "world.num_steps": steps, "run.backend": "mjx",
                                  "run.out_dir": f"/tmp/runs-{tag}", **extra})


cfgs = [cfg(i, "batch") for i in range(n_runs)]
ev = Evaluator(cfgs[0], backend=cfgs[0].run.backend)
stamps = []
t0 = time.perf_counter()
res = evolve.run_many(cfgs, progress=lambda line: stamps.append((time.perf_counter(), line)),
                      evaluator=ev)
total = time.perf_counter() - t0
rows = RunDir(res[0][1]).read_metrics()
secs = [r["seconds"] for r in rows]
steady = sum(secs[2:]) / max(1, len(secs) - 2)
samples = 1 if shape == "sphere" else 4
result = {
    "device": jax.devices()[0].device_kind, "backend": ev.backend, "shape": shape,
    "runs": n_runs,
    "worlds_per_call": n_runs * 100 * samples, "steps": steps, "generations": gens,
    "total_s": total, "gen_seconds": secs,
    "steady_s_per_gen": steady,
    "projected_250_generations_s": secs[0] + secs[1] + steady * 248,
    "best_fitness": [float(s.best_fitness) for s, _ in res],
}
# bit-identity of seed 0 alone (2 generations) vs inside the batch
(out / f"evolve-{shape}-{n_runs}-{int(t0)}.json").write_text(json.dumps(result, indent=1))
if n_runs > 1:
    c_alone = cfg(0, "alone", 2)
    c_batch = [cfg(i, "batch2", 2) for i in range(n_runs)]
    t1 = time.perf_counter()
    s_alone, p_alone = evolve.run(c_alone, progress=lambda _: None, evaluator=ev)
    result["alone_2_generations_s"] = time.perf_counter() - t1
    r2 = evolve.run_many(c_batch, progress=lambda _: None, evaluator=ev)

    def strip(rows):
        return [{k: v for k, v in r.items() if k != "seconds"} for r in rows]

    result["seed0_alone_equals_batch"] = (strip(RunDir(p_alone).read_metrics())
                                          == strip(RunDir(r2[0][1]).read_metrics()))
print(json.dumps(result, indent=1))
(out / f"evolve-{shape}-{n_runs}-{int(t0)}.json").write_text(json.dumps(result, indent=1))
