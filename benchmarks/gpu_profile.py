"""Where a step of MJX's JAX backend spends its time, by ablation (results to OUTDIR).

Usage: python benchmarks/gpu_profile.py OUTDIR WORLDS [SHAPE] [SIZE]

Takes W bench hands (bench.bench_worlds) to mid-grasp on MJX's JAX backend (the full rollout's
first 300 steps are replaced by stepping the plain model with the fingers closing), with the
`mjx` backend's corrections (`mjx_fixes`; MJX_AS_IS=1: without them, as NOTES sections 7 and 13
ran before they existed), then times, per step on those W states, median of 3 timed scans of
50 steps each after a warm-up:
  step          mjx.step (the whole step)
  forward       mjx.forward (everything but integration)
  collision     kinematics + mjx.collision (the contact slots only)
  no_contact    mjx.step with contacts disabled (what the dynamics cost without them)
  solver_1      mjx.step with 1 solver and 1 line-search iteration (the rest is solver)
  solver_I_L    mjx.step with I solver and L line-search iterations, for each I/L in the
                environment's SOLVER (e.g. SOLVER=50/10,50/20,1/50; default none)
PARTS (default step,forward,collision,no_contact,solver_1) picks among the first five. (MJX's
JAX solver does not write `solver_niter` back to Data, so Newton iterations are not read.)
Prints a table and writes OUTDIR/profile-<shape>-<W>.json.
"""
import argparse
import copy
import json
import os
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from mjx_gripper import mjx_fixes
from mjx_gripper.backends.warp import contact_slots
from mjx_gripper.bench import bench_worlds
from mjx_gripper.config import load_config
from mjx_gripper.model import apply_genome, batch_in_axes
from mjx_gripper.scene import build_model, initial_qpos


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("out", metavar="OUTDIR")
    p.add_argument("w", metavar="WORLDS", type=int)
    p.add_argument("shape", metavar="SHAPE", nargs="?", default="capsule")
    p.add_argument("size", metavar="SIZE", nargs="?", default="large")
    args = p.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    w, shape, size = args.w, args.shape, args.size
    cfg = load_config(overrides={"object.shape": shape, "object.size": size})
    mjx_fixes.ENABLED = os.environ.get("MJX_AS_IS") != "1"
    mjx_fixes.install()  # as the mjx backend steps
    m, idx = build_model(cfg)
    worlds = bench_worlds(cfg, w)
    q0 = initial_qpos(m, cfg, idx)

    def models_for(mj):
        mx = mjx.put_model(mj)
        axes = batch_in_axes(mx)
        return jax.jit(jax.vmap(lambda a, ln, h, s: apply_genome(mx, a, ln, h, s, cfg, idx),
                                out_axes=axes))(worlds.active, worlds.length, worlds.height,
                                                worlds.scale), axes

    models, axes = models_for(m)
    ctrl = np.zeros(m.nu, np.float32)
    ctrl[np.asarray(idx.block_actuator).reshape(-1)] = 1.0  # close every hinge

    @jax.jit
    def start(models):
        def one(model):
            d = mjx.make_data(model).replace(qpos=jnp.asarray(q0, jnp.float32),
                                             ctrl=jnp.asarray(ctrl))
            d = jax.lax.scan(lambda d, _: (mjx.step(model, d), None), d, None, length=300)[0]
            return d
        return jax.vmap(one, in_axes=(axes,))(models)

    t0 = time.perf_counter()
    d = jax.block_until_ready(start(models))
    setup_s = time.perf_counter() - t0

    def timed(fn, mods, ax=axes, n=50):
        f = jax.jit(lambda mods, d: jax.vmap(
            lambda mo, dd: jax.lax.scan(lambda x, _: (fn(mo, x), None), dd, None, length=n)[0],
            in_axes=(ax, 0))(mods, d))
        t0 = time.perf_counter()
        jax.block_until_ready(f(mods, d))
        compile_s = time.perf_counter() - t0
        runs = []
        for _ in range(3):
            t0 = time.perf_counter()
            jax.block_until_ready(f(mods, d))
            runs.append(time.perf_counter() - t0)
        return {"compile_and_first_s": compile_s,
                "ms_per_step": 1e3 * float(np.median(runs)) / n}

    def collision(mo, dd):
        dd = mjx.kinematics(mo, dd)
        return mjx.collision(mo, dd)

    res = {"device": jax.devices()[0].device_kind, "shape": shape, "size": size, "worlds": w,
           "mjx_fixes": mjx_fixes.ENABLED,
           "contact_slots": contact_slots(mjx.put_model(m)),
           "setup_300_steps_s": setup_s}
    parts = os.environ.get("PARTS", "step,forward,collision,no_contact,solver_1").split(",")
    if "step" in parts:
        res["step"] = timed(mjx.step, models)
    if "forward" in parts:
        res["forward"] = timed(mjx.forward, models)
    if "collision" in parts:
        res["collision"] = timed(collision, models)
    if "no_contact" in parts:
        m_nc = copy.copy(m)  # build_model is cached: change a copy
        m_nc.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
        res["no_contact"] = timed(mjx.step, *models_for(m_nc))
    variants = [(1, 1)] if "solver_1" in parts else []
    variants += [tuple(int(x) for x in v.split("/"))
                 for v in os.environ.get("SOLVER", "").split(",") if v]
    for it, ls in variants:
        m_s = copy.copy(m)
        m_s.opt.iterations, m_s.opt.ls_iterations = it, ls
        res["solver_1" if (it, ls) == (1, 1) else f"solver_{it}_{ls}"] = timed(
            mjx.step, *models_for(m_s))
    print(f"{res['device']}  {shape}/{size}  W={w}  slots/world={res['contact_slots']}")
    for k, r in res.items():
        if not isinstance(r, dict):
            continue
        print(f"  {k:11s} {r['ms_per_step']:8.2f} ms/step  "
              f"{w / r['ms_per_step'] * 1e3:12.0f} env-steps/s  "
              f"(compile+first {r['compile_and_first_s']:.0f} s)")
    (out / f"profile-{shape}-{w}.json").write_text(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
