"""How many GPU operations one MuJoCo Warp step is made of, by stage (any Warp device).

Usage: python benchmarks/warp_launches.py OUTDIR [WORLDS] [SHAPE] [SIZE] [key=value ...]

A captured CUDA graph replays one node per kernel launch, memset and copy, so at small batch a
step's time is about (nodes) x (per-node cost): this counts them. The state is
warp_profile.profiled_state (the hand and control period with the most contacts). One step is
run eagerly with `warp.launch`, `warp.launch_tiled`, `warp.copy`, `array.zero_` and
`array.fill_` wrapped to count; each call is put to the innermost MuJoCo Warp stage on the
Python stack (collision, make_constraint, a solver iteration, ...). Solver iterations run as a
Python loop off the GPU (in a graph, a conditional node), so "per solver iteration" is the count
of one iteration's body.

key=value pairs set mujoco_warp Option fields on the Warp model (e.g. ls_iterations=10,
broadphase=1) to count a variant. Prints a table and writes OUTDIR/warp-launches-<...>.json.
"""
import json
import sys
from collections import Counter
from pathlib import Path

import numpy as np
import warp as wp
from mujoco import mjx
from mujoco.mjx.third_party import mujoco_warp as mjw
from warp_profile import profiled_state

from mjx_gripper.rollout import constraint_rows, contact_slots

# innermost match wins: fine stages first
STAGES = ("_solver_iteration", "_linesearch", "make_constraint", "collision", "sensor_pos",
          "sensor_vel", "sensor_acc", "_energy_pos", "_energy_vel", "solve", "fwd_position",
          "fwd_velocity", "fwd_actuation", "fwd_acceleration", "euler", "implicit",
          "rungekutta4", "forward", "step")


def stage() -> str:
    f = sys._getframe(2)
    while f is not None:
        if f.f_code.co_name in STAGES and "mujoco_warp" in f.f_code.co_filename:
            return f.f_code.co_name
        f = f.f_back
    return "other"


def census(mw, d) -> tuple[Counter, int, int]:
    """(operations by stage, solver iterations run, empty calls skipped) for one eager
    mujoco_warp.step. A launch over zero threads (a feature the model lacks: flex, tendons,
    equality constraints, ...) is skipped by Warp and puts no node in a graph: not counted."""
    counts: Counter = Counter()
    iters = [0]
    empty = [0]
    saved = {}

    def wrap(owner, name, tag):
        fn = getattr(owner, name)
        saved[(owner, name)] = fn

        def counted(*a, **k):
            if call_size(tag, a, k) > 0:  # Warp skips empty launches: no graph node
                counts[(stage(), tag)] += 1
            else:
                empty[0] += 1
            return fn(*a, **k)
        setattr(owner, name, counted)

    from mujoco.mjx.third_party.mujoco_warp._src import solver
    it = solver._solver_iteration

    def iteration(*a, **k):
        iters[0] += 1
        return it(*a, **k)
    try:
        wrap(wp, "launch", "kernel")
        wrap(wp, "launch_tiled", "kernel")
        wrap(wp, "copy", "copy")
        wrap(wp.array, "zero_", "memset")
        wrap(wp.array, "fill_", "memset")
        solver._solver_iteration = iteration
        mjw.step(mw, d)
        wp.synchronize()
    finally:
        for (owner, name), fn in saved.items():
            setattr(owner, name, fn)
        solver._solver_iteration = it
    return counts, iters[0], empty[0]


def call_size(tag: str, a: tuple, k: dict) -> int:
    """Threads (kernels) or elements (copies, memsets) of one wrapped call."""
    if tag == "kernel":
        dim = k["dim"] if "dim" in k else a[1]
        return int(np.prod(dim if isinstance(dim, (tuple, list)) else (dim,)))
    if tag == "copy":
        return int(k.get("count") or (a[1] if len(a) > 1 else k["src"]).size)
    return int(a[0].size)  # array.zero_ / fill_: a[0] is the array


def main():
    out = Path(sys.argv[1])
    out.mkdir(parents=True, exist_ok=True)
    w = int(sys.argv[2]) if len(sys.argv) > 2 else 4
    shape = sys.argv[3] if len(sys.argv) > 3 else "capsule"
    size = sys.argv[4] if len(sys.argv) > 4 else "large"
    opts = dict(a.split("=", 1) for a in sys.argv[5:])
    wp.config.quiet = True
    cfg, mjm, mjd, hand, period, ncon = profiled_state(shape, size)
    cpw = contact_slots(mjx.put_model(mjm))
    mw = mjw.put_model(mjm)
    for k, v in opts.items():
        setattr(mw.opt, k, type(getattr(mw.opt, k))(int(v)))
    d = mjw.put_data(mjm, mjd, nworld=w, naconmax=w * cpw, njmax=constraint_rows(mjm.njnt, cpw))
    mjw.step(mw, d)  # load the kernels
    wp.synchronize()
    counts, iters, empty = census(mw, d)
    by_stage = Counter()
    for (s, _), c in counts.items():
        by_stage[s] += c
    per_iter = by_stage.get("_solver_iteration", 0) + by_stage.get("_linesearch", 0)
    total = sum(by_stage.values())
    res = {"warp_device": str(wp.get_device()), "shape": shape, "size": size, "worlds": w,
           "hand": hand, "period": period, "contacts": int(ncon), "options": opts,
           "operations_per_step": total, "solver_iterations": iters,
           "operations_in_solver_iterations": per_iter,
           "operations_per_solver_iteration": per_iter / max(iters, 1),
           "operations_outside_iterations": total - per_iter,
           "empty_calls_skipped": empty,
           "by_stage": dict(by_stage.most_common()),
           "by_kind": dict(Counter(t for (_, t) in counts.elements()))}
    print(f"{shape}/{size}, {w} worlds, {ncon} contacts, options {opts or 'default'}: "
          f"{total} operations a step ({res['by_kind']}); {iters} solver iterations of "
          f"{res['operations_per_solver_iteration']:.1f} each; "
          f"{res['operations_outside_iterations']} outside them; {empty} empty calls skipped")
    for s, c in by_stage.most_common():
        print(f"  {s:20s} {c:5d}")
    tag = "-".join(f"{k}{v}" for k, v in opts.items())
    (out / f"warp-launches-{shape}-{size}{'-' + tag if tag else ''}.json").write_text(
        json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
