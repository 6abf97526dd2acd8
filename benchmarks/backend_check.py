"""Reference-hand agreement of MJX backends with MuJoCo C on the current device.

Usage: python benchmarks/backend_check.py OUTDIR BACKEND[,BACKEND..] [N_RANDOM]

The four reference hands of tests/test_physics_mjx.py (large sphere: full holds, short fingers,
one block and the empty hand fail) plus N_RANDOM bench hands (default 60), at the full 4000
steps, on each backend ("mjx", "warp") and on MuJoCo C; prints the classes per reference hand,
the class agreement on the random hands and the largest touch-time and final-height
differences; writes OUTDIR/check-<backends>.json.
"""
import json
import sys
import time
from pathlib import Path

import jax
import numpy as np

from mjx_gripper.config import Config, ObjectConfig
from mjx_gripper.evaluation import Evaluator
from mjx_gripper.fitness import CLASS_NAMES, HOLD, classify
from mjx_gripper.mujoco_c import MujocoRollout
from mjx_gripper.reference import reference_worlds

out = Path(sys.argv[1])
backends = sys.argv[2].split(",")
n_random = int(sys.argv[3]) if len(sys.argv) > 3 else 60
cfg = Config(object=ObjectConfig(shape="sphere", size="large"))
names = ["full", "short_fingers", "one_block", "empty"]
worlds = reference_worlds(cfg, names, n_random, seed=11)
w = len(worlds[0])
t0 = time.perf_counter()
ref = MujocoRollout(cfg)(*worlds)
res = {"device": jax.devices()[0].device_kind, "worlds": w,
       "mujoco": {"s": time.perf_counter() - t0,
                  "classes": [CLASS_NAMES[c] for c in classify(ref, cfg)]}}
for b in backends:
    t0 = time.perf_counter()
    o = Evaluator(cfg, backend=b).worlds(*worlds)
    dt = time.perf_counter() - t0
    cls, cref = classify(o, cfg), classify(ref, cfg)
    both = o.touched & ref.touched
    res[b] = {
        "s_with_compile": dt,
        "classes": [CLASS_NAMES[c] for c in cls],
        "reference_hands_equal": bool((cls[:4] == cref[:4]).all()),
        "random_class_agreement": float((cls[4:] == cref[4:]).mean()),
        "touched_equal": float((o.touched == ref.touched).mean()),
        "max_touch_time_diff_s": float(np.abs(o.touch_time - ref.touch_time)[both].max()),
        "max_final_height_diff_m": float(np.abs(o.final_height - ref.final_height).max()),
        "unstable": int(o.unstable.sum()),
        "hold_rate": float((cls[4:] == HOLD).mean()),
    }
    r = res[b]
    print(f"{b}: reference {r['classes'][:4]} (C {res['mujoco']['classes'][:4]}); random hands "
          f"agree {100 * r['random_class_agreement']:.0f}%, touch dt <= "
          f"{r['max_touch_time_diff_s']:.3f} s, unstable {r['unstable']}, {dt:.0f} s")
print(f"mujoco hold rate (random): "
      f"{np.mean(np.asarray(res['mujoco']['classes'][4:]) == 'hold'):.2f}")
(out / f"check-{'-'.join(backends)}.json").write_text(json.dumps(res, indent=1))
