"""How many Newton iterations a step needs, per world and per batch (MuJoCo C, CPU).

Usage: python benchmarks/niter_study.py OUTDIR [WORLDS] [SHAPE] [SIZE] [KEY=VALUE,...]

A batched GPU solver (MuJoCo Warp, MJX) iterates until the batch's slowest world converges, so a
batch step costs about max-over-worlds iterations while MuJoCo C pays each world's own. This
replays `bench_worlds` hands (the bench's random hands) through the script with MuJoCo C, steps
every control period's substeps in Python to read `solver_niter`, and reports the per-step mean
and max over the batch (also per 100 steps), and how often the max hits the cap. MuJoCo C's
counts stand in for Warp's (float64, the same Newton solver); they are not Warp's own.
"""
import json
import sys
import time
from pathlib import Path

import mujoco
import numpy as np

from mjx_gripper.bench import bench_worlds
from mjx_gripper.config import load_config, parse_sets
from mjx_gripper.mujoco_c import MujocoRollout, restore_period

out = Path(sys.argv[1])
n = int(sys.argv[2]) if len(sys.argv) > 2 else 100
shape = sys.argv[3] if len(sys.argv) > 3 else "capsule"
size = sys.argv[4] if len(sys.argv) > 4 else "large"
extra = parse_sets([kv for kv in (sys.argv[5] if len(sys.argv) > 5 else "").split(",") if kv])
cfg = load_config(overrides={**extra, "object.shape": shape, "object.size": size})
roll = MujocoRollout(cfg)
active, length, height, angle, offset, scale, gap = bench_worlds(cfg, n)
models = [roll.hand_model(active[i], length[i], height[i], scale[i]) for i in range(n)]
record = []
t0 = time.perf_counter()
outcome = roll.simulate(models, roll.idx, active, angle, offset, scale, gap, record=record)
sub, cap = cfg.controller.control_substeps, cfg.physics.iterations
d = mujoco.MjData(models[0])
niter = np.zeros((len(record) * sub, n), np.int32)
for k in range(len(record)):
    for i, m in enumerate(models):
        restore_period(m, d, record, k, i)
        for j in range(sub):
            mujoco.mj_step(m, d)
            niter[k * sub + j, i] = d.solver_niter[0]
mean, peak = niter.mean(1), niter.max(1)
result = {
    "shape": shape, "size": size, "overrides": extra, "worlds": n,
    "steps": int(niter.shape[0]), "cap": cap,
    "mean_niter": float(niter.mean()),
    "mean_of_batch_max": float(peak.mean()),
    "batch_max_over_mean": float(peak.mean() / max(niter.mean(), 1e-9)),
    "steps_where_batch_hits_cap": float((peak >= cap).mean()),
    "world_steps_at_cap": float((niter >= cap).mean()),
    "held": int((outcome.final_height > 0.05).sum()),
    "seconds": time.perf_counter() - t0,
}
# per 100 steps: the batch max and the mean, to set beside a GPU trace's per-step gaps
# (benchmarks/rollout_trace.py per_step, NOTES section 14)
result["by_100_steps"] = [[int(a), float(peak[a:a + 100].mean()), float(mean[a:a + 100].mean())]
                          for a in range(0, len(peak), 100)]
# what a lower cap would take off the batch's step: mean over steps of max(batch max - cap, 0)
result["batch_max_iterations_above"] = {str(c): float(np.maximum(peak - c, 0).mean())
                                        for c in (5, 8, 10, 15, 20)}
for cut in (10, 20):
    result[f"world_steps_over_{cut}"] = float((niter > cut).mean())
print(json.dumps(result, indent=1))
out.mkdir(parents=True, exist_ok=True)
tag = "".join(f"-{key.rsplit('.', 1)[-1]}{value}" for key, value in extra.items())
(out / f"niter-{shape}-{size}-{n}{tag}.json").write_text(json.dumps(result, indent=1))
