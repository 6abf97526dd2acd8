"""The grasp tests on a JAX backend against MuJoCo C, and the pull's throughput.

Agreement: the worlds of tests/test_grasp_tests_jax.py (the large sphere; the cradling `full`
and the pinching `long_pinch` reference hands pulled at 2 and 50 x the weight in the six
directions, and shaken): the outcome classes and the tests survived, per world, against MuJoCo
C. Throughput: the pull at 384 and 3,840 worlds (8 hands, 3 reference and 5 random, x 6
directions x the 8 levels of `grasp_test.pull_levels`, and 10 copies of that), each timed on a
second call after the compiling one; MuJoCo C on every core at 384 worlds, with the share of
worlds whose class and survival match.

  python benchmarks/grasp_tests_bench.py --backend warp --out RESULT.json
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from mjx_gripper import grasp_tests as gt
from mjx_gripper.backends.mujoco_c import MujocoC
from mjx_gripper.config import load_config
from mjx_gripper.evaluation import Evaluator
from mjx_gripper.fitness import classify
from mjx_gripper.reference import reference_worlds
from mjx_gripper.worlds import concat

CFG = load_config(overrides={"object.shape": "sphere", "object.size": "large"})


def test_worlds(names, levels, n_random=0):
    """(pulled, shaken): the hands pulled at every level in every direction, and shaken."""
    base = reference_worlds(CFG, names, n_random=n_random)
    n = base.num_worlds
    pulled = concat([base._replace(pull=np.tile(np.float32(k * d), (n, 1)))
                     for d in gt.direction_vectors() for k in levels])
    shaken = base._replace(shake=np.full(n, CFG.grasp_test.shake_amplitude, np.float32))
    return pulled, shaken


def same(a, b) -> dict:
    return {"classes": bool(np.array_equal(classify(a, CFG), classify(b, CFG))),
            "survived": bool(np.array_equal(gt.survived(a, CFG), gt.survived(b, CFG)))}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--backend", default="warp", help="mjx or warp")
    ap.add_argument("--out", required=True, help="the result's JSON file")
    args = ap.parse_args(argv)
    c = MujocoC(CFG)
    ev = Evaluator(CFG, args.backend)
    res = {"backend": args.backend, "device": ev.backend.device, "c_device": c.device}
    worlds = test_worlds(["full", "long_pinch"], (2.0, 50.0))
    ref = [c.simulate(w) for w in worlds]
    got = [ev.simulate(w) for w in worlds]
    res["agree"] = {k: same(o, r) for k, o, r in zip(("pull", "shake"), got, ref, strict=True)}
    res["survived_c"] = [gt.survived(r, CFG).tolist() for r in ref]
    res["survived_backend"] = [gt.survived(o, CFG).tolist() for o in got]
    print(json.dumps(res), flush=True)

    big, _ = test_worlds(["full", "long_pinch", "medium_sphere"], CFG.grasp_test.pull_levels,
                         n_random=5)
    steps = (CFG.world.num_steps
             + gt.num_periods(CFG, True, False) * CFG.controller.control_substeps)
    for copies in (1, 10):
        w = concat([big] * copies)
        n = w.num_worlds
        t = time.perf_counter()
        ev.simulate(w)
        first = time.perf_counter() - t
        t = time.perf_counter()
        out = ev.simulate(w)
        second = time.perf_counter() - t
        res[f"{args.backend}_{n}"] = {"first_s": first, "second_s": second,
                                      "env_steps_per_s": n * steps / second}
        if copies == 1:
            t = time.perf_counter()
            oc = c.simulate(w)
            tc = time.perf_counter() - t
            res[f"c_{n}"] = {
                "s": tc, "env_steps_per_s": n * steps / tc,
                "class_equal_share": float(np.mean(classify(out, CFG) == classify(oc, CFG))),
                "survived_equal_share": float(np.mean(gt.survived(out, CFG)
                                                      == gt.survived(oc, CFG)))}
        print(json.dumps(res), flush=True)
    with open(args.out, "w") as fh:
        json.dump(res, fh, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
