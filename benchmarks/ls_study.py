"""Line-search iterations on MJX's JAX backend: do the grasps survive fewer? (CPU or GPU)

Under `vmap` every Newton iteration of MJX's JAX solver pays all `physics.ls_iterations`
line-search steps for every world (NOTES.md section 13), so fewer would make the JAX backend's
step cheaper. This runs, per shape, on the JAX backend (the full 4000 steps):
  - every reference-hand expectation that one compiled model can hold (all sizes of the
    sphere, capsule and box through the object scale and palm gap; the cylinder's large size),
  - N random bench hands at the four training angles (the sphere: angle 0),
for the default (50) and each LS given, and prints per variant: reference mismatches, unstable
worlds, hold rate, class agreement with the default, final-height difference, and wall time.
Usage: python benchmarks/ls_study.py OUTDIR [N_RANDOM=4] [LS ...=10]
(LS 50 alone: only the default.) Environment: BACKEND (default mjx; warp checks MuJoCo Warp's
reference outcomes the same way), SHAPES (default sphere,capsule,box,cylinder).
Writes OUTDIR/ls-study-<backend>-<platform>.json.
"""
import json
import os
import sys
import time
from pathlib import Path

import jax
import numpy as np

from mjx_gripper.bench import bench_worlds
from mjx_gripper.config import load_config
from mjx_gripper.evaluation import Evaluator
from mjx_gripper.fitness import CLASS_NAMES, classify
from mjx_gripper.reference import load_reference_hands
from mjx_gripper.scene import palm_gap, size_scale

out = Path(sys.argv[1])
out.mkdir(parents=True, exist_ok=True)
n_random = int(sys.argv[2]) if len(sys.argv) > 2 else 4
variants = list(dict.fromkeys([50] + ([int(x) for x in sys.argv[3:]] or [10])))
SHAPES = os.environ.get("SHAPES", "sphere,capsule,box,cylinder").split(",")
BACKEND = os.environ.get("BACKEND", "mjx")


def worlds(shape):
    """World arrays and, per world, the expected class name (None for random hands)."""
    cols = [[] for _ in range(7)]
    expect = []
    for h in load_reference_hands().values():
        for e in h.expect:
            if e.shape != shape or (shape == "cylinder" and e.size != "large"):
                continue
            cfg = load_config(overrides={"object.shape": shape, "object.size": e.size})
            for a in e.angles:
                for col, v in zip(cols, (h.active, h.length, h.height, np.deg2rad(a),
                                         np.zeros(2), size_scale(cfg), palm_gap(cfg)),
                                  strict=True):
                    col.append(np.asarray(v, np.float32))
                expect.append((f"{h.name}/{e.size}/{a:g}", e.outcome))
    cfg = load_config(overrides={"object.shape": shape, "object.size": "large"})
    k = 1 if shape == "sphere" else len(cfg.object.angles)
    rnd = bench_worlds(cfg, n_random * k, seed=5)
    for col, v in zip(cols, rnd, strict=True):
        col.extend(np.asarray(v, np.float32))
    expect += [(None, None)] * (n_random * k)
    arrays = [np.stack(c) for c in cols]
    arrays[0] = arrays[0].astype(bool)
    return arrays, expect, cfg


results = {"device": jax.devices()[0].device_kind, "backend": BACKEND, "n_random": n_random,
           "shapes": {}}
for shape in SHAPES:
    args, expect, cfg0 = worlds(shape)
    base = None
    rows = {}
    for ls in variants:
        cfg = load_config(overrides={"object.shape": shape, "object.size": "large",
                                     "physics.ls_iterations": ls})
        ev = Evaluator(cfg, backend=BACKEND)
        t0 = time.perf_counter()
        o = ev.worlds(*args[:6], gap=args[6])
        seconds = time.perf_counter() - t0
        classes = classify(o, cfg)
        names = [CLASS_NAMES[int(c)] for c in classes]
        bad = [f"{n}: {got}" for (n, want), got, c in zip(expect, names, classes, strict=True)
               if n is not None and not (got == want or (want == "lifts" and c > 0))]
        rnd = np.array([n is None for n, _ in expect])
        row = {"seconds_with_compile": round(seconds, 1), "reference_mismatches": bad,
               "unstable": int(np.sum(o.unstable)),
               "hold_rate_random": float(np.mean(classes[rnd] == 2)),
               "classes": names}
        if base is None:
            base = (classes, np.asarray(o.final_height))
        else:
            row["class_agreement_vs_50"] = float(np.mean(classes == base[0]))
            row["max_final_height_diff_m"] = float(np.max(np.abs(
                np.asarray(o.final_height) - base[1])))
        rows[ls] = row
        print(json.dumps({"backend": BACKEND, "shape": shape, "ls_iterations": ls,
                          **{k: v for k, v in row.items() if k != "classes"}}), flush=True)
    results["shapes"][shape] = rows
platform = jax.devices()[0].platform
(out / f"ls-study-{BACKEND}-{platform}.json").write_text(json.dumps(results, indent=1))
