"""Newton iterations per step in MuJoCo Warp (float32) against MuJoCo C (float64), same states.

Usage: python benchmarks/niter_warp.py OUTDIR [WORLDS] [PERIODS] [TOL ...]

Runs `bench_worlds` hands through the script with MuJoCo C, recording the state at every control
period. From PERIODS periods spread over the grasp it steps each world's substeps again, in
MuJoCo C and in MuJoCo Warp on Warp's CPU device (one world at a time, cold warm start, as the
rollout's periods start), and reads `solver_niter`, for each solver tolerance TOL (default 1e-8
and 1e-6). A batched solver iterates until its slowest world converges, so the question is how
often a float32 world runs to the cap.
"""
import json
import sys
import time
from pathlib import Path

import mujoco
import numpy as np
import warp as wp
from mujoco.mjx.third_party import mujoco_warp as mjw

from mjx_gripper.bench import bench_worlds
from mjx_gripper.config import load_config
from mjx_gripper.mujoco_c import MujocoRollout, restore_period

out = Path(sys.argv[1])
n = int(sys.argv[2]) if len(sys.argv) > 2 else 8
n_periods = int(sys.argv[3]) if len(sys.argv) > 3 else 10
tols = [float(t) for t in sys.argv[4:]] or [1e-8, 1e-6]
wp.config.quiet = True
cfg = load_config(overrides={"object.shape": "capsule", "object.size": "large"})
roll = MujocoRollout(cfg, 1)
active, length, height, angle, offset, scale, gap = bench_worlds(cfg, n)
models = [roll.hand_model(active[i], length[i], height[i], scale[i]) for i in range(n)]
record = []
roll.simulate(models, roll.idx, active, angle, offset, scale, gap, record=record)
# periods from the object's appearance (~0.5 s) to the end, where contacts happen
first = int(0.4 / (cfg.controller.control_substeps * cfg.world.timestep))
periods = np.linspace(first, len(record) - 1, n_periods).astype(int)
sub, cap = cfg.controller.control_substeps, cfg.physics.iterations
result = {"worlds": n, "periods": periods.tolist(), "cap": cap}
t0 = time.perf_counter()
with wp.ScopedDevice("cpu"):
    for tol in tols:
        c_iters, w_iters = [], []
        for i, m in enumerate(models):
            m.opt.tolerance = tol
            mw = mjw.put_model(m)
            d = mujoco.MjData(m)
            for k in periods:
                restore_period(m, d, record, k, i)
                dw = mjw.put_data(m, d, nconmax=64, njmax=400)
                for _ in range(sub):
                    mujoco.mj_step(m, d)
                    c_iters.append(int(d.solver_niter[0]))
                    mjw.step(mw, dw)
                    w_iters.append(int(dw.solver_niter.numpy()[0]))
        c, w = np.array(c_iters), np.array(w_iters)
        result[f"tol={tol:g}"] = {
            "c_mean": float(c.mean()), "c_max": int(c.max()),
            "warp_mean": float(w.mean()), "warp_max": int(w.max()),
            "warp_steps_at_cap": float((w >= cap).mean()),
            "c_steps_at_cap": float((c >= cap).mean()),
        }
        print(f"tol {tol:g}: C mean {c.mean():.2f} max {c.max()}, Warp mean {w.mean():.2f} "
              f"max {w.max()} at cap {(w >= cap).mean():.3f}", flush=True)
result["seconds"] = time.perf_counter() - t0
print(json.dumps(result, indent=1))
out.mkdir(parents=True, exist_ok=True)
(out / f"niter-warp-{n}.json").write_text(json.dumps(result, indent=1))
