"""Is carrying the solver's warm start across control periods worth it on the MuJoCo C backend?

Usage: python benchmarks/warmstart_study.py [--shapes sphere capsule box cylinder]
           [--size medium] [--steps N] [--random 5] [--set KEY=VALUE ...] [--out FILE]

Question. `MujocoC.simulate_models` (mjx_gripper/backends/mujoco_c.py) runs an episode as one
`mujoco.rollout` call per control period, each with `initial_warmstart` zero: a cold Newton
warm start every `control_substeps` steps, where a plain MuJoCo loop carries `qacc_warmstart`.
`mujoco.rollout` does not return the final warm start, so carrying it would need either (a) a
reconstruction from the returned states, (qvel_end - qvel_before_last_step) / timestep, or (b)
not using rollout. How many Newton iterations per step does each choice cost?

Method. Per shape (at SIZE): worlds of 3 reference hands (those that configs/reference_hands.toml
expects an outcome of on that shape and size, filled up with the file's first hands) and RANDOM
random hands (`reference.random_hands(cfg, RANDOM, seed=0)`), angle 0, no offset, the configured
size and gap (as `bench.check_worlds`). `MujocoC(cfg, 1).simulate_models(models, idx, worlds,
record=[])` on the models `_simulate` builds (`hand_model`) gives every period's starting state
and controls. Each world is then replayed with `mujoco.mj_step` on an MjData of its own model,
in three modes:

- cold: `restore_period` every period (warm start zeroed): what the backend does;
- reconstructed: the record's state and controls every period, `qacc_warmstart` set to
  (qvel after - qvel before the previous period's last step) / timestep from this mode's own
  replay (zero at period 0); the gap to the true `qacc_warmstart` is reported (the integrator
  is implicitfast: a velocity change is not dt x qacc where damping and velocity servos act);
- carried: one continuous MuJoCo loop from period 0's state, only `ctrl` set per period (the
  backend's controls, open loop) and the script's one state edit applied: the object put at its
  pose at rest in the period it appears (`episode.place_object`; read off the record). No grasp
  test runs, so no `xfrc_applied`.

Iterations per step are `solver_niter[0]` (the first island) and the sum over the step's
`nisland` islands (islands are on in MuJoCo 4.1: `solver_niter` has one entry per island).
Sanity check: the max |qpos| gap between the cold replay's state at each period's end and the
record's next start (the object's coordinates left out in its appearance period), and each
mode's final object height (`Outcome.final_height`: z at the end - z when it appeared) against
the backend's. Writes OUT (default benchmarks/results/cpu-warmstart-study-<date>.json). The full
default episode (4000 steps), 4 shapes x 8 worlds x 3 modes, took ~30 s on the shared 2-core
CPU under nice.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import time
from pathlib import Path

import mujoco
import numpy as np

from mjx_gripper.backends.mujoco_c import STATE, MujocoC, restore_period
from mjx_gripper.config import load_config
from mjx_gripper.objects import palm_gap, size_scale
from mjx_gripper.reference import load_reference_hands, random_hands
from mjx_gripper.scene import PARK_XY
from mjx_gripper.worlds import as_worlds

RESULTS = Path(__file__).resolve().parent / "results"
MODES = ("cold", "reconstructed", "carried")
N_REFERENCE = 3


def study_worlds(cfg, n_random: int):
    """(worlds, labels): N_REFERENCE reference hands (those expected on the configured shape
    and size first, then the file's first ones) and n_random random hands, angle 0."""
    hands = list(load_reference_hands().values())
    key = (cfg.object.shape, cfg.object.size)
    chosen = [h for h in hands if any((e.shape, e.size) == key for e in h.expect)]
    chosen += [h for h in hands if h not in chosen]
    chosen = chosen[:N_REFERENCE]
    a, ln, ht = random_hands(cfg, n_random, seed=0)
    active = np.concatenate([np.stack([h.active for h in chosen]), a])
    length = np.concatenate([np.stack([h.length for h in chosen]), ln])
    height = np.concatenate([np.stack([h.height for h in chosen]), ht])
    w = len(active)
    worlds = as_worlds(active, length, height, np.zeros(w), np.zeros((w, 2)),
                       np.full(w, size_scale(cfg)), np.full(w, palm_gap(cfg)))
    return worlds, [h.name for h in chosen] + [f"random{i}" for i in range(n_random)]


def _niter(d) -> tuple[int, int]:
    """(first island's, all islands') Newton iterations of the step just taken."""
    n = d.solver_niter
    return int(n[0]), int(n[:max(int(d.nisland), 1)].sum())


def replay_world(m, record, world: int, n_sub: int, idx) -> dict:
    """The three modes' iteration counts, final object z and checks for one world."""
    oq, od = idx.object_qpos, idx.object_dof
    nq, n_per = m.nq, len(record)
    qs = slice(1, 1 + nq)
    starts = np.stack([record[k][0][world] for k in range(n_per)])
    # the script's state edits: the object placed in the period it appears; an unstable world's
    # restart (time back to 0)
    parked = starts[:, 1 + oq] > PARK_XY[0] / 2
    appear = np.zeros(n_per, bool)
    appear[1:] = parked[:-1] & ~parked[1:]
    if not parked[0]:
        appear[0] = True
    reset = np.zeros(n_per, bool)
    reset[1:] = starts[1:, 0] < starts[:-1, 0]
    k_appear = int(np.argmax(appear)) if appear.any() else -1
    z_appear = starts[k_appear, 1 + oq + 2] if k_appear >= 0 else np.nan
    d = mujoco.MjData(m)
    dt = m.opt.timestep
    res = {}
    for mode in MODES:
        n0 = np.empty(n_per * n_sub, np.int64)
        ns = np.empty(n_per * n_sub, np.int64)
        gap = np.zeros(n_per)  # cold: |qpos| gap at each period's start to the record
        warm_err, warm_ref = 0.0, 0.0  # reconstructed: vs the true qacc_warmstart
        warm = np.zeros(m.nv)
        t0 = time.perf_counter()
        for k in range(n_per):
            if mode == "cold":
                if k:
                    diff = np.abs(d.qpos - starts[k, qs])
                    if appear[k]:
                        diff[oq:oq + 7] = 0.0
                    gap[k] = diff.max()
                restore_period(m, d, record, k, world)
            elif mode == "reconstructed":
                mujoco.mj_setState(m, d, starts[k], STATE)
                d.ctrl[:] = record[k][1][world]
                d.qacc_warmstart[:] = warm
            elif k == 0:  # carried
                restore_period(m, d, record, 0, world)
            else:
                d.ctrl[:] = record[k][1][world]
                if reset[k]:  # an unstable world restarts: the state, not the warm start
                    mujoco.mj_setState(m, d, starts[k], STATE)
                elif appear[k]:
                    d.qpos[oq:oq + 7] = starts[k, 1 + oq:1 + oq + 7]
                    d.qvel[od:od + 6] = 0.0
            for j in range(n_sub):
                if mode == "reconstructed" and j == n_sub - 1:
                    v_before = d.qvel.copy()
                mujoco.mj_step(m, d)
                n0[k * n_sub + j], ns[k * n_sub + j] = _niter(d)
            if mode == "reconstructed":
                warm = (d.qvel - v_before) / dt
                warm_err = max(warm_err, float(np.abs(warm - d.qacc_warmstart).max()))
                warm_ref = max(warm_ref, float(np.abs(d.qacc_warmstart).max()))
        r = {"niter0_mean": float(n0.mean()), "niter_sum_mean": float(ns.mean()),
             "niter0_max": int(n0.max()), "steps": int(n0.size),
             "at_cap": int((n0 >= m.opt.iterations).sum()),
             "final_z": float(d.qpos[oq + 2]), "final_height": float(d.qpos[oq + 2] - z_appear)
             if k_appear >= 0 else 0.0, "seconds": time.perf_counter() - t0,
             "warnings": int(sum(w.number for w in d.warning))}
        if mode == "cold":
            r["max_qpos_gap_to_record"] = float(gap.max())
        if mode == "reconstructed":
            r["max_abs_warmstart_error"] = warm_err
            r["max_abs_qacc_warmstart"] = warm_ref
        res[mode] = r
    res["appear_period"] = k_appear
    res["unstable_restarts"] = int(reset.sum())
    return res


def run_shape(shape: str, size: str, steps: int | None, n_random: int, sets: dict) -> dict:
    overrides = {"object.shape": shape, "object.size": size, **sets}
    if steps:
        overrides["world.num_steps"] = steps
    cfg = load_config(overrides=overrides)
    worlds, labels = study_worlds(cfg, n_random)
    backend = MujocoC(cfg, num_threads=1)
    record: list = []
    t0 = time.perf_counter()
    try:
        models = backend.hand_models(worlds)
        out = backend.simulate_models(models, backend.idx, worlds, record=record)
    finally:
        backend.close()
    backend_s = time.perf_counter() - t0
    n_sub = cfg.controller.control_substeps
    rows = [replay_world(models[i], record, i, n_sub, backend.idx)
            for i in range(worlds.num_worlds)]
    final_h = np.asarray(out.final_height, np.float64)
    summary = {}
    for mode in MODES:
        steps_w = np.array([r[mode]["steps"] for r in rows])
        summary[mode] = {
            "niter0_mean": float(np.average([r[mode]["niter0_mean"] for r in rows],
                                            weights=steps_w)),
            "niter_sum_mean": float(np.average([r[mode]["niter_sum_mean"] for r in rows],
                                               weights=steps_w)),
            "at_cap": int(sum(r[mode]["at_cap"] for r in rows)),
            "max_abs_final_height_gap": float(np.max(np.abs(
                np.array([r[mode]["final_height"] for r in rows]) - final_h))),
            "seconds": float(sum(r[mode]["seconds"] for r in rows)),
        }
    summary["cold_vs_carried_extra"] = (summary["cold"]["niter0_mean"]
                                        / summary["carried"]["niter0_mean"] - 1)
    summary["reconstructed_vs_carried_extra"] = (summary["reconstructed"]["niter0_mean"]
                                                 / summary["carried"]["niter0_mean"] - 1)
    summary["cold_max_qpos_gap_to_record"] = max(r["cold"]["max_qpos_gap_to_record"]
                                                 for r in rows)
    summary["max_abs_warmstart_error"] = max(r["reconstructed"]["max_abs_warmstart_error"]
                                             for r in rows)
    summary["max_abs_qacc_warmstart"] = max(r["reconstructed"]["max_abs_qacc_warmstart"]
                                            for r in rows)
    return {"shape": shape, "size": size, "hands": labels, "num_steps": cfg.world.num_steps,
            "control_substeps": n_sub, "timestep": cfg.world.timestep,
            "backend_seconds": backend_s, "backend_final_height": final_h.tolist(),
            "summary": summary, "worlds": rows}


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--shapes", nargs="+", default=["sphere", "capsule", "box", "cylinder"])
    p.add_argument("--size", default="medium")
    p.add_argument("--steps", type=int, default=None,
                   help="physics steps per episode (default: the config's world.num_steps)")
    p.add_argument("--random", type=int, default=5, help="random hands beside the 3 reference")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   help="config override, repeatable")
    today = datetime.date.today().isoformat()
    p.add_argument("--out", default=str(RESULTS / f"cpu-warmstart-study-{today}.json"))
    args = p.parse_args(argv)
    sets = dict(kv.split("=", 1) for kv in args.sets)

    t0 = time.perf_counter()
    shapes = []
    print(f"{'shape':9s} {'cold':>11s} {'recon':>11s} {'carried':>11s} {'cold/car':>9s} "
          f"{'qpos gap':>9s} {'final h gap c/r/k (m)':>27s}")
    for shape in args.shapes:
        r = run_shape(shape, args.size, args.steps, args.random, sets)
        shapes.append(r)
        s = r["summary"]
        cols = " ".join(f"{s[m]['niter0_mean']:5.3f}/{s[m]['niter_sum_mean']:5.3f}"
                        for m in MODES)
        gaps = "/".join(f"{s[m]['max_abs_final_height_gap']:.1e}" for m in MODES)
        print(f"{shape:9s} {cols} {100 * s['cold_vs_carried_extra']:+8.1f}% "
              f"{s['cold_max_qpos_gap_to_record']:9.1e} {gaps:>27s}", flush=True)
    wall = time.perf_counter() - t0
    print("iterations per step: first island / all islands; cold/car: cold's extra over "
          f"carried (first island); {wall:.0f} s")
    res = {"question": __doc__.split("\n\n")[1], "shapes": shapes, "size": args.size,
           "steps": args.steps, "random_hands": args.random, "overrides": sets,
           "mujoco": mujoco.__version__, "date": datetime.date.today().isoformat(),
           "host": platform.node(), "host_cores": os.cpu_count(), "wall_seconds": wall}
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(res, indent=1))
    print(f"wrote {out}")
    return res


if __name__ == "__main__":
    main()
