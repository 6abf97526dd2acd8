"""Where the whole Warp rollout's time goes on a GPU: a `jax.profiler` trace.

Usage: python benchmarks/rollout_trace.py OUTDIR [NAME] [WORLDS,...] [STEPS] [MODE,...]
       python benchmarks/rollout_trace.py --per-step RAW.trace.json.gz

For each world count W, the Warp rollout (large capsule, bench hands, STEPS physics steps,
default 1000: the object appears and the fingers close) is compiled, run twice to warm up, timed
once, and traced once. MODE `bare` also traces MJX's `mjx.step` (impl warp) alone in a
`lax.scan` of 100 steps over W copies of warp_profile's mid-grasp state: what the call costs
without the script around it.

The trace is summarised here, on the machine that made it (the raw trace is large):
  gpu      per kernel (or memcpy/memset) name: count and GPU time a physics step; the GPU's busy
           time (union of its activity) against the traced wall time, so idle GPU time shows
  host     per host event name (XLA thunks, CUDA API calls, Warp's callback): count and time a
           step, the longest first
  per_step the GPU timeline cut into physics steps, per 100 steps: span, busy, largest idle
           gap, solver kernels seen (`--per-step` re-cuts a kept raw trace)
The copies XLA put inside the computations holding the Warp call are counted from the optimized
HLO. Environment: SET=key=value,... overrides the config; SYNC=1 makes the host wait for each
Warp graph launch to finish (cuStreamSynchronize after Warp's cuGraphLaunch); UNROLL=N unrolls
the rollout's inner loop N steps an iteration; XLA_FLAGS are recorded. Writes OUTDIR/NAME.json
and prints a summary; with KEEP=1 also the first W's optimized HLO and raw trace
(OUTDIR/hlo-<W>.txt.gz, trace-<W>.json.gz). TRACE_DIR (default /tmp/traces) holds the traces.

The variants of benchmarks/NOTES.md section 14 (one process each; NAME is the variant's name):
  base      KEEP=1 and MODE rollout,bare (every other variant: MODE rollout)
  unroll10  UNROLL=10
  nocb      XLA_FLAGS=--xla_gpu_enable_command_buffer=  (XLA's command buffers off)
  tol6      SET=physics.tolerance=1e-6
  sync      SYNC=1
  gmin1     XLA_FLAGS=--xla_gpu_graph_min_graph_size=1
  syncg     SYNC=1 and gmin1's XLA_FLAGS
  itN       SET=physics.iterations=N
(The `fused` variant, SET=run.warp_fused=true, timed the fused Warp period that is gone: this
script at commit 9017f3e.)
"""
import argparse
import gzip
import json
import math
import os
import re
import sys
import time
from collections import defaultdict
from pathlib import Path

import jax
import numpy as np

from mjx_gripper.bench import bench_worlds
from mjx_gripper.config import load_config


def load_trace(log_dir: Path) -> dict:
    """The newest `*.trace.json.gz` under a jax.profiler log dir."""
    files = sorted(log_dir.glob("plugins/profile/*/*.trace.json.gz"),
                   key=lambda p: p.stat().st_mtime)
    if not files:
        raise FileNotFoundError(f"no trace.json.gz under {log_dir}")
    with gzip.open(files[-1], "rb") as fp:
        return json.load(fp)


def union_us(spans) -> float:
    """Total length of the union of (start, end) intervals."""
    total, end = 0.0, -math.inf
    for s, e in sorted(spans):
        if e <= end:
            continue
        total += e - max(s, end)
        end = e
    return total


def _events_and_names(trace) -> tuple[list, dict, dict]:
    """(events, {pid: process name}, {(pid, tid): thread name}) of a Chrome-format trace."""
    events = trace["traceEvents"] if isinstance(trace, dict) else trace
    pname, tname = {}, {}
    for e in events:
        if e.get("ph") == "M" and e.get("name") == "process_name":
            pname[e["pid"]] = e["args"]["name"]
        if e.get("ph") == "M" and e.get("name") == "thread_name":
            tname[(e["pid"], e.get("tid"))] = e["args"]["name"]
    return events, pname, tname


def _on_gpu(e, pname) -> bool:
    return "GPU" in pname.get(e["pid"], "")


def summarise(trace: dict, steps: int, top: int = 40) -> dict:
    """Per-name counts and time a physics step on the GPU and on the host (see module doc)."""
    events, pname, tname = _events_and_names(trace)
    xs = [e for e in events if e.get("ph") == "X"]
    gpu = defaultdict(lambda: [0, 0.0])
    host = defaultdict(lambda: [0, 0.0])
    gpu_spans, all_spans, streams = [], [], defaultdict(float)
    for e in xs:
        ts, dur = float(e["ts"]), float(e.get("dur", 0.0))
        all_spans.append((ts, ts + dur))
        name = re.sub(r"_[0-9a-f]{8}\b", "", e["name"])[:90]
        if _on_gpu(e, pname):
            g = gpu[name]
            gpu_spans.append((ts, ts + dur))
            streams[tname.get((e["pid"], e.get("tid")), str(e.get("tid")))] += dur
        else:
            g = host[name]
        g[0] += 1
        g[1] += dur
    wall = (max(e for _, e in all_spans) - min(s for s, _ in all_spans)) if all_spans else 0.0
    gpu_wall = ((max(e for _, e in gpu_spans) - min(s for s, _ in gpu_spans))
                if gpu_spans else 0.0)

    # one stretch of the timeline from the middle of the trace: what runs when, both sides
    xs.sort(key=lambda e: float(e["ts"]))
    window = []
    if xs:
        t0 = float(xs[len(xs) // 2]["ts"])
        for e in xs:
            ts = float(e["ts"])
            if t0 <= ts <= t0 + 3 * wall / steps and len(window) < 600:
                window.append([round(ts - t0, 1), round(float(e.get("dur", 0.0)), 1),
                               "gpu" if _on_gpu(e, pname) else "host",
                               tname.get((e["pid"], e.get("tid")), str(e.get("tid")))[:30],
                               e["name"][:80]])

    def table(d):
        rows = sorted(d.items(), key=lambda kv: -kv[1][1])[:top]
        return [[k, c / steps, us / steps / 1e3] for k, (c, us) in rows]

    return {
        "processes": sorted(set(pname.values())),
        "traced_wall_ms_per_step": wall / steps / 1e3,
        "gpu_span_ms_per_step": gpu_wall / steps / 1e3,
        "gpu_busy_ms_per_step": union_us(gpu_spans) / steps / 1e3,
        "gpu_events_per_step": sum(c for c, _ in gpu.values()) / steps,
        "gpu_time_by_stream_ms_per_step": {k: v / steps / 1e3 for k, v in streams.items()},
        "gpu_top": table(gpu),
        "host_top": table(host),
        "timeline_3_steps": window,
    }


def per_step(trace: dict, block: int = 100) -> list[dict]:
    """The GPU timeline cut into physics steps (at each step's one narrowphase kernel), averaged
    over blocks of `block` steps: span, busy time and the largest idle gap (us), and how many
    line searches and Cholesky factorizations (the Newton solver's init plus one per traced
    iteration) the trace shows a step."""
    events, pname, _ = _events_and_names(trace)
    gpu = sorted((e for e in events if e.get("ph") == "X" and _on_gpu(e, pname)),
                 key=lambda e: float(e["ts"]))
    cuts = [i for i, e in enumerate(gpu) if e["name"].startswith("_primitive_narrowphase")]
    rows = []
    for a, b in zip(cuts, cuts[1:]):
        seg = gpu[a:b]
        end = float(seg[0]["ts"]) + float(seg[0].get("dur", 0.0))
        gap = 0.0
        for e in seg[1:]:
            gap = max(gap, float(e["ts"]) - end)
            end = max(end, float(e["ts"]) + float(e.get("dur", 0.0)))
        rows.append((end - float(seg[0]["ts"]), sum(float(e.get("dur", 0.0)) for e in seg), gap,
                     sum(e["name"].startswith("_linesearch") for e in seg),
                     sum(e["name"].startswith("_update_gradient_cholesky") for e in seg)))
    out = []
    for i in range(0, len(rows), block):
        blk = np.asarray(rows[i:i + block])
        out.append({"steps": [i, i + len(blk) - 1], "span_us": float(blk[:, 0].mean()),
                    "busy_us": float(blk[:, 1].mean()), "largest_gap_us": float(blk[:, 2].mean()),
                    "linesearch_per_step": float(blk[:, 3].mean()),
                    "cholesky_per_step": float(blk[:, 4].mean())})
    return out


def loop_copies(hlo: str) -> dict:
    """Copies XLA placed inside computations that hold a custom call (the loop bodies around the
    Warp call): count and bytes."""
    sizes = {"f32": 4, "s32": 4, "pred": 1, "u32": 4, "f64": 8, "s64": 8, "u8": 1, "s8": 1}
    out, cur, body = {}, None, []
    for line in hlo.split("\n") + ["END {"]:
        m = re.match(r"^(?:ENTRY )?%?([\w.\-]+) \(.*\{$", line)
        if m or line == "END {":
            if cur and any("custom-call(" in b for b in body):
                n, nbytes = 0, 0
                for b in body:
                    c = re.search(r"= (\w+)\[([\d,]*)\]\S* copy\(", b)
                    if c:
                        n += 1
                        dims = [int(x) for x in c.group(2).split(",") if x]
                        nbytes += sizes.get(c.group(1), 4) * math.prod(dims)
                out[cur] = {"copies": n, "bytes": nbytes}
            cur, body = (m.group(1) if m else None), []
        elif cur:
            body.append(line)
    return out


def trace_call(fn, args, log_dir: Path, steps: int) -> dict:
    jax.block_until_ready(fn(*args))
    t0 = time.perf_counter()
    jax.block_until_ready(fn(*args))
    run_s = time.perf_counter() - t0
    with jax.profiler.trace(str(log_dir)):
        jax.block_until_ready(fn(*args))
    trace = load_trace(log_dir)
    s = summarise(trace, steps)
    s["per_step"] = per_step(trace)
    s["untraced_run_ms_per_step"] = 1e3 * run_s / steps
    return s


def print_summary(label: str, s: dict, rows: int = 15):
    print(f"{label}: untraced {s['untraced_run_ms_per_step']:.3f} ms/step, traced wall "
          f"{s['traced_wall_ms_per_step']:.3f}, GPU busy {s['gpu_busy_ms_per_step']:.3f} "
          f"(span {s['gpu_span_ms_per_step']:.3f}), {s['gpu_events_per_step']:.1f} GPU "
          "events/step")
    for name, c, ms in s["gpu_top"][:rows]:
        print(f"   gpu  {c:7.2f} x {name[:70]:70s} {ms:8.4f} ms")
    for name, c, ms in s["host_top"][:rows]:
        print(f"   host {c:7.2f} x {name[:70]:70s} {ms:8.4f} ms")


def bare_scan(w: int, steps: int):
    """mjx.step (impl warp) in a lax.scan over w copies of warp_profile's mid-grasp state."""
    import jax.numpy as jnp
    from mujoco import mjx

    sys.path.insert(0, str(Path(__file__).resolve().parent))  # benchmarks/: warp_profile
    from warp_profile import profiled_state

    from mjx_gripper.backends.warp import constraint_rows, contact_slots

    _, mjm, mjd, *_ = profiled_state()
    cpw = contact_slots(mjx.put_model(mjm))
    mx = mjx.put_model(mjm, impl="warp")
    d0 = mjx.make_data(mjm, impl="warp", naconmax=w * cpw,
                       njmax=constraint_rows(mjm.njnt, cpw))
    tile = lambda a: jnp.tile(jnp.asarray(a, jnp.float32), (w, 1))  # noqa: E731

    def one(q, v, c):
        def body(x, _):
            return mjx.step(mx, x), None
        d, _ = jax.lax.scan(body, d0.replace(qpos=q, qvel=v, ctrl=c), None, length=steps)
        return d.qpos

    return jax.jit(jax.vmap(one)), (tile(mjd.qpos), tile(mjd.qvel), tile(mjd.ctrl))


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("out", metavar="OUTDIR", nargs="?")
    p.add_argument("name", metavar="NAME", nargs="?", default="trace")
    p.add_argument("worlds", metavar="WORLDS,...", nargs="?", default="400,16000")
    p.add_argument("steps", metavar="STEPS", type=int, nargs="?", default=1000)
    p.add_argument("modes", metavar="MODE,...", nargs="?", default="rollout,bare",
                   help="rollout, bare (default both)")
    p.add_argument("--per-step", metavar="RAW.trace.json.gz",
                   help="re-cut a kept raw trace into steps, print it and stop")
    cli = p.parse_args(argv)
    if cli.per_step:
        with gzip.open(cli.per_step, "rb") as fp:
            print(json.dumps(per_step(json.load(fp)), indent=1))
        return
    if cli.out is None:
        p.error("OUTDIR is required (or --per-step RAW.trace.json.gz)")
    out = Path(cli.out)
    name = cli.name
    worlds = [int(x) for x in cli.worlds.split(",")]
    steps = cli.steps
    modes = cli.modes.split(",")
    keep = os.environ.get("KEEP") == "1"  # the first W's HLO and raw rollout trace to OUTDIR
    out.mkdir(parents=True, exist_ok=True)
    logs = Path(os.environ.get("TRACE_DIR", "/tmp/traces")) / name
    steps_bare = 100
    overrides = {"object.shape": "capsule", "object.size": "large", "world.num_steps": steps}
    overrides.update(kv.split("=", 1) for kv in os.environ.get("SET", "").split(",") if kv)
    cfg = load_config(overrides=overrides)
    unroll = int(os.environ.get("UNROLL", "1"))  # inner-loop unroll of the rollout
    backend = None
    if "rollout" in modes:
        from mjx_gripper.backends.warp import WarpBackend

        backend = WarpBackend(cfg, unroll=unroll)
    if os.environ.get("SYNC") == "1":  # the host waits for each Warp graph before going on
        import warp as wp

        wp.init()
        core = wp._src.context.runtime.core
        launch = core.wp_cuda_graph_launch

        def launch_and_wait(graph_exec, stream):
            ok = launch(graph_exec, stream)
            core.wp_cuda_stream_synchronize(stream)
            return ok

        core.wp_cuda_graph_launch = launch_and_wait
    device = jax.devices()[0].device_kind
    results = {"device": device, "steps": steps, "unroll": unroll, "overrides": overrides,
               "sync": os.environ.get("SYNC") == "1",
               "xla_flags": os.environ.get("XLA_FLAGS", ""), "by_worlds": {}}
    for i, w in enumerate(worlds):
        res = results["by_worlds"][str(w)] = {}
        if backend is not None:
            args = backend.device_args(bench_worlds(cfg, w))
            t0 = time.perf_counter()
            compiled = backend.rollout.lower(*args).compile()
            res["compile_s"] = time.perf_counter() - t0
            hlo = compiled.as_text()
            if keep and i == 0:
                (out / f"hlo-{w}.txt.gz").write_bytes(gzip.compress(hlo.encode()))
            res["loop_copies"] = loop_copies(hlo)
            res["rollout"] = trace_call(compiled, args, logs / f"rollout-{w}", steps)
            res["fitness_sum"] = float(np.asarray(compiled(*args).fitness).sum())
            if keep and i == 0:
                raw = sorted((logs / f"rollout-{w}").glob("plugins/profile/*/*.trace.json.gz"))
                if raw and raw[-1].stat().st_size < 15 * 2**20:
                    (out / f"trace-{w}.json.gz").write_bytes(raw[-1].read_bytes())
            print_summary(f"{device} {name} rollout W={w}", res["rollout"])
            print("   copies in computations with a custom call:",
                  {k: v for k, v in res["loop_copies"].items() if v["copies"]})
        if "bare" in modes:
            fn, bargs = bare_scan(w, steps_bare)
            res["bare"] = trace_call(fn, bargs, logs / f"bare-{w}", steps_bare)
            print_summary(f"{device} {name} bare mjx.step scan W={w}", res["bare"])
        (out / f"{name}.json").write_text(json.dumps(results, indent=1))
    if backend is not None:
        backend.close()


if __name__ == "__main__":
    main()
