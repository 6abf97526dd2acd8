"""Where a MuJoCo Warp step's time goes on a GPU (results to OUTDIR).

Usage: python benchmarks/warp_profile.py OUTDIR [WORLDS,...] [SHAPE] [SIZE]

The reference hand "full" (it holds the large capsule) and 7 bench hands, each the superset with
its genome applied as in the Warp rollout, are run by MuJoCo C through the script. The hand and
control period (after the object appears) with the most contacts give the state profiled.
That state is copied into W worlds and stepped on the GPU in three layers:
  warp_graph    MuJoCo Warp alone, one step captured as a CUDA graph and replayed
                (the floor: no JAX, no script), with its top-level node count; also with
                graph_conditional off (the solver then runs all opt.iterations instead of
                stopping when every world has converged): ms over nodes is the cost of a node
  trace         MuJoCo Warp's own event trace of that graph: ms per stage of the step
  kernels       every kernel of one step run eagerly (Warp's CUDA activity timing): how many,
                how long on the GPU, and the longest ones
  mjx_ffi       the same step through MJX (`impl="warp"`, a Warp graph inside an XLA custom call),
                vmapped over the W worlds in a lax.scan: per-step time from the difference of a
                100- and a 50-step scan (what MJX and XLA add on top of warp_graph)
  mjx_ffi_tol6  as mjx_ffi with opt.tolerance 1e-6: MJX passes MuJoCo's 1e-8 to the float32
                solver, where mujoco_warp's own put_model raises it to 1e-6
(The `mjx_ffi_10` row, 10 steps a custom call through the fused Warp period that is gone, is
history: this script at commit 9017f3e.) The rollout itself (script, fitness, touch sensors on
top) is `mjx-gripper bench --backend warp`.
Prints a table and writes OUTDIR/warp-profile-<shape>-<size>.json.
"""
import argparse
import copy
import ctypes
import json
import time
from collections import defaultdict
from pathlib import Path

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import warp as wp
from mujoco import mjx
from mujoco.mjx.third_party import mujoco_warp as mjw
from mujoco.mjx.third_party.mujoco_warp._src import warp_util

from mjx_gripper.backends.mujoco_c import MujocoC, restore_period
from mjx_gripper.backends.warp import constraint_rows, contact_slots
from mjx_gripper.config import load_config
from mjx_gripper.objects import size_scale
from mjx_gripper.reference import reference_worlds


def profiled_state(shape: str = "capsule", size: str = "large", n_hands: int = 8):
    """(cfg, MjModel, MjData, hand, period, contacts): the reference hand "full" and n_hands - 1
    bench hands run by MuJoCo C through the script; the hand and control period (after the
    object appears) with the most contacts, its state and controls set, forward computed."""
    cfg = load_config(overrides={"object.shape": shape, "object.size": size})
    peer = MujocoC(cfg, 1)
    worlds = reference_worlds(cfg, ["full"], n_hands - 1)
    worlds = worlds._replace(scale=np.full(n_hands, size_scale(cfg), np.float32))  # SIZE
    models = peer.hand_models(worlds)
    record = []
    peer.simulate_models(models, peer.idx, worlds, record=record)
    peer.close()
    first = int(0.4 / (cfg.controller.control_substeps * cfg.world.timestep))
    best = (-1, 0, 0)
    for k in range(first, len(record)):
        for i, m in enumerate(models):
            d = mujoco.MjData(m)
            restore_period(m, d, record, k, i)
            mujoco.mj_forward(m, d)
            best = max(best, (d.ncon, i, k))
    ncon, hand, period = best
    mjm = models[hand]
    mjd = mujoco.MjData(mjm)
    restore_period(mjm, mjd, record, period, hand)
    mujoco.mj_forward(mjm, mjd)
    return cfg, mjm, mjd, hand, period, ncon


def flat(trace, prefix=""):
    """MuJoCo Warp's nested event trace -> {stage path: total ms}."""
    rows = {}
    for name, (events, sub) in trace.items():
        key = f"{prefix}{name}"
        rows[key] = float(sum(events))
        rows.update(flat(sub, key + "/"))
    return rows


def graph_nodes(graph) -> int | None:
    """Top-level nodes of a captured CUDA graph (cuGraphGetNodes; a conditional node, which holds
    the solver loop, counts as one). None where the driver call is unavailable."""
    try:
        n = ctypes.c_size_t(0)
        rc = ctypes.CDLL("libcuda.so.1").cuGraphGetNodes(
            ctypes.c_void_p(getattr(graph.graph, "value", graph.graph)), None, ctypes.byref(n))
        return int(n.value) if rc == 0 else None
    except (OSError, AttributeError, TypeError):
        return None


def graph_step(mw, d, n) -> tuple[float, int | None]:
    """(ms a step, top-level graph nodes): one step captured as a CUDA graph, replayed n times."""
    with wp.ScopedCapture() as cap:
        mjw.step(mw, d)
    wp.capture_launch(cap.graph)  # warm
    wp.synchronize()
    t0 = time.perf_counter()
    for _ in range(n):
        wp.capture_launch(cap.graph)
    wp.synchronize()
    return 1e3 * (time.perf_counter() - t0) / n, graph_nodes(cap.graph)


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("out", metavar="OUTDIR")
    p.add_argument("worlds", metavar="WORLDS,...", nargs="?", default="400,4000,16000")
    p.add_argument("shape", metavar="SHAPE", nargs="?", default="capsule")
    p.add_argument("size", metavar="SIZE", nargs="?", default="large")
    cli = p.parse_args(argv)
    out = Path(cli.out)
    out.mkdir(parents=True, exist_ok=True)
    worlds = [int(x) for x in cli.worlds.split(",")]
    shape, size = cli.shape, cli.size
    wp.config.quiet = True
    cfg, mjm, mjd, hand, period, ncon = profiled_state(shape, size)
    cpw = contact_slots(mjx.put_model(mjm))
    njmax = constraint_rows(mjm.njnt, cpw)
    device = wp.get_device()
    res = {"device": jax.devices()[0].device_kind, "warp_device": str(device), "shape": shape,
           "size": size, "hand": hand, "period": period, "contacts": int(ncon),
           "contact_slots_per_world": cpw, "njmax": njmax, "nv": mjm.nv, "ngeom": mjm.ngeom,
           "iterations_cap": mjm.opt.iterations, "by_worlds": {}}
    print(f"{res['device']}  {shape}/{size}  hand {hand}, period {period}: {ncon} contacts, "
          f"nv {mjm.nv}, ngeom {mjm.ngeom}")
    for w in worlds:
        r = {}
        mw = mjw.put_model(mjm)
        d = mjw.put_data(mjm, mjd, nworld=w, naconmax=w * cpw, njmax=njmax)
        mjw.step(mw, d)
        wp.synchronize()
        r["solver_niter"] = int(d.solver_niter.numpy().max())
        r["ncon_total"] = int(d.nacon.numpy()[0])
        if device.is_cuda:
            r["warp_graph_ms"], r["warp_graph_nodes"] = graph_step(mw, d, 200)
            mw.opt.graph_conditional = False
            r["warp_graph_no_conditional_ms"], r["warp_graph_no_conditional_nodes"] = \
                graph_step(mw, d, 50)
            mw.opt.graph_conditional = True
            # event trace of the captured step, summed over 20 replays
            with warp_util.EventTracer(enabled=True) as tracer:
                with wp.ScopedCapture() as cap:
                    mjw.step(mw, d)
                total = defaultdict(float)
                for _ in range(20):
                    wp.capture_launch(cap.graph)
                    wp.synchronize()
                    for key, ms in flat(tracer.trace()).items():
                        total[key] += ms / 20
            r["trace_ms"] = dict(total)
        # kernel census of one eager step
        wp.timing_begin(cuda_filter=wp.TIMING_ALL)
        mjw.step(mw, d)
        timing = wp.timing_end()
        by_name = defaultdict(lambda: [0, 0.0])
        for t in timing:
            by_name[t.name][0] += 1
            by_name[t.name][1] += t.elapsed
        r["kernels_per_step"] = len(timing)
        r["kernel_gpu_ms"] = float(sum(t.elapsed for t in timing))
        r["top_kernels"] = sorted(([k, c, ms] for k, (c, ms) in by_name.items()),
                                  key=lambda x: -x[2])[:12]
        # the same step through MJX in a lax.scan, vmapped over W worlds
        mx = mjx.put_model(mjm, impl="warp")
        d0 = mjx.make_data(mjm, impl="warp", naconmax=w * cpw, njmax=njmax)
        qpos = jnp.tile(jnp.asarray(mjd.qpos, jnp.float32), (w, 1))
        qvel = jnp.tile(jnp.asarray(mjd.qvel, jnp.float32), (w, 1))
        ctrl = jnp.tile(jnp.asarray(mjd.ctrl, jnp.float32), (w, 1))

        def scan(n, model):
            def one(q, v, c):
                dd = d0.replace(qpos=q, qvel=v, ctrl=c)  # noqa: B023 - used in this iteration

                def body(x, _):
                    x = mjx.step(model, x)
                    return x, x._impl.solver_niter
                dd, niter = jax.lax.scan(body, dd, None, length=n)
                return dd.qpos, niter
            return jax.jit(jax.vmap(one))

        mjm6 = copy.copy(mjm)
        mjm6.opt.tolerance = 1e-6
        mx6 = mjx.put_model(mjm6, impl="warp")
        for key, model in (("mjx_ffi", mx), ("mjx_ffi_tol6", mx6)):
            times = {}
            for n in (50, 100):
                f = scan(n, model)
                t0 = time.perf_counter()
                _, niter = jax.block_until_ready(f(qpos, qvel, ctrl))
                niter = np.asarray(niter).reshape(w, n, -1).max(-1)
                r[f"{key}_niter_mean"] = float(niter.mean())
                r[f"{key}_niter_batch_max_mean"] = float(niter.max(0).mean())
                times[f"compile_{n}_s"] = time.perf_counter() - t0
                runs = []
                for _ in range(3):
                    t0 = time.perf_counter()
                    jax.block_until_ready(f(qpos, qvel, ctrl))
                    runs.append(time.perf_counter() - t0)
                times[n] = float(np.median(runs))
            r[f"{key}_ms"] = 1e3 * (times[100] - times[50]) / 50
            r[f"{key}_compile_s"] = times["compile_50_s"]
        res["by_worlds"][str(w)] = r
        print(f" W={w}: {r['kernels_per_step']} kernels a step, {r['kernel_gpu_ms']:.3f} ms of "
              f"kernel time (eager), solver iterations {r['solver_niter']}, "
              f"{r['ncon_total'] / w:.1f} contacts a world")
        if "warp_graph_ms" in r:
            print(f"   warp graph {r['warp_graph_ms']:.3f} ms/step "
                  f"({w / r['warp_graph_ms'] * 1e3:,.0f} env-steps/s, "
                  f"{r['warp_graph_nodes']} top-level nodes); without the conditional "
                  f"{r['warp_graph_no_conditional_ms']:.3f} ms "
                  f"({r['warp_graph_no_conditional_nodes']} nodes)")
            for key, ms in sorted(r["trace_ms"].items()):
                print(f"     {key:40s} {ms:8.3f} ms")
        for key in ("mjx_ffi", "mjx_ffi_tol6"):
            print(f"   {key.replace('_', ' ')} in scan {r[key + '_ms']:.3f} ms/step "
                  f"({w / r[key + '_ms'] * 1e3:,.0f} env-steps/s), solver iterations "
                  f"{r[key + '_niter_mean']:.2f} a world-step, "
                  f"{r[key + '_niter_batch_max_mean']:.2f} the batch max")
        for name, c, ms in r["top_kernels"][:8]:
            print(f"     {c:4d} x {name[:60]:60s} {ms:8.3f} ms")
        (out / f"warp-profile-{shape}-{size}.json").write_text(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
