"""`make bench`: rollout speed on the default JAX device against the MuJoCo C peer.

Measures, for one object: the MJX rollout's compile time (`lower().compile()`, timed apart from
the run) and its run time per batch size W (worlds = hands x samples), from one population
(400 = 100 hands x 4 samples) up to what fills the device; env-steps/s (W x steps / run
seconds) and hand-evaluations/s (worlds / s); seconds per generation of 100 x 4 at the full
4000 steps; peak device memory; and the peer, classic MuJoCo C (`mujoco.rollout`, one thread per
core) running the same hands for the same steps, with the ratio. Results go to
`benchmarks/results/<device>-<date>.json` and a table is printed.

The hands are random genomes with a uniform number of blocks per finger (0 to 3), so the
benchmark sees realistic contact loads, not generation 0's three-block hands only.
"""

from __future__ import annotations

import dataclasses
import datetime as dt
import json
import os
import platform
import time
from pathlib import Path

import numpy as np

from .config import Config

RESULTS_DIR = Path(__file__).resolve().parent.parent / "benchmarks" / "results"


def bench_hands(cfg: Config, n: int, seed: int = 0):
    """n random hands (active, length, height), each finger 0..3 blocks, sizes in bounds."""
    rng = np.random.default_rng(seed)
    w = cfg.world
    depth = rng.integers(0, 4, (n, 5))
    active = np.arange(3)[None, None, :] < depth[:, :, None]
    length = np.where(active, rng.uniform(w.length_min, w.length_max, (n, 5, 3)), 0.0)
    height = np.where(active, rng.uniform(w.height_min, w.height_max, (n, 5, 3)), 0.0)
    return active, length.astype(np.float32), height.astype(np.float32)


def bench_worlds(cfg: Config, n: int, seed: int = 0):
    """Flat world arrays for n worlds (rollout.make_rollout's arguments): random hands, the
    training angles in turn, the configured size and gap."""
    active, length, height = bench_hands(cfg, n, seed)
    angles = np.deg2rad(np.asarray(cfg.object.angles, np.float32))
    angle = angles[np.arange(n) % len(angles)]
    from .scene import palm_gap, size_scale

    return (active, length, height, angle.astype(np.float32), np.zeros((n, 2), np.float32),
            np.full(n, size_scale(cfg), np.float32), np.full(n, palm_gap(cfg), np.float32))


def _device_info():
    import jax

    d = jax.devices()[0]
    return {"platform": d.platform, "device_kind": d.device_kind,
            "device_count": jax.device_count(), "host_cores": os.cpu_count(),
            "host": platform.node()}


def _program_bytes(compiled):
    """Device memory this executable needs (arguments + outputs + XLA's scratch), from
    `memory_analysis`; None where the backend does not report it."""
    try:
        m = compiled.memory_analysis()
        return int(m.argument_size_in_bytes + m.output_size_in_bytes + m.temp_size_in_bytes)
    except Exception:  # noqa: BLE001 - not every backend implements it
        return None


def _peak_memory():
    import jax

    stats = jax.devices()[0].memory_stats() or {}
    return stats.get("peak_bytes_in_use")


SECOND_RUN_BELOW_S = 30.0  # time a second run when the first took less than this (always for
# Warp, which compiles its CUDA kernels at their first launch: on an H100 a first 4000-world run
# took 87.7 s, against 3 s for 16000 worlds once compiled)


def bench_mjx(cfg: Config, num_worlds: int, backend: str = "mjx") -> dict:
    """Compile and run the MJX rollout once for `num_worlds` worlds; timings in seconds.
    `backend`: "mjx" (MJX's JAX implementation) or "warp" (MJX with MuJoCo Warp)."""
    import jax

    from .evaluation import Evaluator

    ev = Evaluator(cfg, backend=backend)
    args = ev.device_args(bench_worlds(cfg, num_worlds))
    t0 = time.perf_counter()
    compiled = ev._rollout.lower(*args).compile()
    compile_s = time.perf_counter() - t0
    program_bytes = _program_bytes(compiled)
    t0 = time.perf_counter()
    out = jax.block_until_ready(compiled(*args))
    first_s = time.perf_counter() - t0
    run_s = first_s
    if first_s < SECOND_RUN_BELOW_S or backend == "warp":  # one-time costs matter here
        t0 = time.perf_counter()
        out = jax.block_until_ready(compiled(*args))
        run_s = time.perf_counter() - t0
    steps = cfg.world.num_steps
    return {
        "backend": backend, "worlds": num_worlds, "steps": steps, "compile_s": compile_s,
        "first_run_s": first_s, "run_s": run_s,
        "env_steps_per_s": num_worlds * steps / run_s,
        "hand_evals_per_s": num_worlds / run_s,
        "unstable": int(np.asarray(out.unstable).sum()),
        "peak_bytes": _peak_memory(),  # the process's peak so far, not this size's alone
        "program_bytes": program_bytes,
    }


def bench_peer(cfg: Config, num_worlds: int, num_threads: int = 0) -> dict:
    """The same hands for the same steps on MuJoCo C over all cores."""
    from .mujoco_c import MujocoRollout

    roll = MujocoRollout(cfg, num_threads)
    args = bench_worlds(cfg, num_worlds)
    t0 = time.perf_counter()
    out = roll(*args)
    run_s = time.perf_counter() - t0
    roll.close()
    steps = cfg.world.num_steps
    return {"backend": "mujoco", "worlds": num_worlds, "steps": steps, "run_s": run_s,
            "threads": roll.num_threads, "env_steps_per_s": num_worlds * steps / run_s,
            "hand_evals_per_s": num_worlds / run_s,
            "unstable": int(np.asarray(out.unstable).sum())}


def run_bench(cfg: Config, batch_sizes=(400, 4000, 16000), num_steps: int | None = None,
              peer_worlds: int = 400, out_dir: Path | None = None, log=print,
              time_budget_s: float | None = None, backend: str = "mjx") -> dict:
    """Runs the benchmark, writes the JSON (again after every batch size, so a run cut short
    keeps what it measured), prints and returns the results. The peer runs first (it is fast);
    with `time_budget_s`, batch sizes that would start after the budget is spent are skipped
    and listed under "skipped". `backend`: "mjx", "warp", a comma list of them ("warp,mjx"),
    or "auto" (`bench_backends`)."""
    from .jax_setup import enable_compilation_cache

    start = time.monotonic()
    enable_compilation_cache()
    if num_steps:
        cfg = cfg.replace(world=dataclasses.replace(cfg.world, num_steps=num_steps))
    info = _device_info()
    log(f"bench: {cfg.object.shape}/{cfg.object.size} on {info['device_kind']} "
        f"({info['platform']}), {cfg.world.num_steps} steps")
    out_dir = Path(out_dir) if out_dir else RESULTS_DIR
    out_dir.mkdir(parents=True, exist_ok=True)
    kind = info["device_kind"].replace(" ", "_").replace("/", "_")
    backends = bench_backends(backend)
    tag = "" if backends == ["mjx"] else "-" + "-".join(backends)
    path = out_dir / f"{kind}{tag}-{dt.date.today().isoformat()}.json"
    peer = None
    if peer_worlds:
        peer = bench_peer(cfg, peer_worlds)
        log(f"  mujoco W={peer_worlds:6d}  ({peer['threads']} threads)  "
            f"run {peer['run_s']:7.2f} s  {peer['env_steps_per_s']:10.0f} env-steps/s")
    rows, skipped = [], []
    for backend, w in [(b, w) for b in backends for w in batch_sizes]:
        if time_budget_s is not None and time.monotonic() - start > time_budget_s:
            skipped.append(w if backends == ["mjx"] else f"{backend}:{w}")
            log(f"  {backend:6s} W={w:6d}  skipped: time budget of {time_budget_s:.0f} s spent")
            continue
        r = bench_mjx(cfg, w, backend)
        rows.append(r)
        log(f"  {backend:6s} W={w:6d}  compile {r['compile_s']:6.1f} s  run {r['run_s']:7.2f} s  "
            f"{r['env_steps_per_s']:10.0f} env-steps/s")
        _write_json(path, _summary(cfg, info, rows, peer, skipped))
    result = _summary(cfg, info, rows, peer, skipped)
    _write_json(path, result)
    log(_table(result))
    log(f"wrote {path}")
    result["path"] = str(path)
    return result


def bench_backends(name: str) -> list[str]:
    """The MJX implementations a bench times: "auto" -> Warp and MJX's JAX backend on an NVIDIA
    GPU with warp-lang (the one `run.backend = auto` picks, and the other), else the JAX backend
    alone; otherwise the comma list given."""
    if name == "auto":
        from .evaluation import resolve_backend

        return ["warp", "mjx"] if resolve_backend("auto") == "warp" else ["mjx"]
    names = [b.strip() for b in name.split(",") if b.strip()]
    bad = [b for b in names if b not in ("mjx", "warp")]
    if bad or not names:
        raise ValueError(f"--backend {name!r}: expected auto, mjx, warp or a comma list of them")
    return names


def _summary(cfg: Config, info: dict, rows: list, peer: dict | None, skipped: list) -> dict:
    full = 4000
    per_gen = {}  # each backend's first 400-world row (one population)
    for r in rows:
        if r["worlds"] == 400:
            per_gen.setdefault(r["backend"], r["run_s"] * full / cfg.world.num_steps)
    best = max(rows, key=lambda r: r["env_steps_per_s"]) if rows else None
    return {
        "date": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
        "device": info,
        "object": {"shape": cfg.object.shape, "size": cfg.object.size},
        "physics": dataclasses.asdict(cfg.physics),
        "timestep": cfg.world.timestep,
        "warp_fused": cfg.run.warp_fused,
        "mjx": sorted(rows, key=lambda r: r["worlds"]),
        "skipped": list(skipped),
        "peer": peer,
        "seconds_per_generation_100x4": min(per_gen.values()) if per_gen else None,
        "seconds_per_generation_100x4_by_backend": per_gen,
        "best_backend": best["backend"] if best else None,
        "best_env_steps_per_s": best["env_steps_per_s"] if best else None,
        "speedup_vs_peer": (best["env_steps_per_s"] / peer["env_steps_per_s"]
                            if peer and best else None),
        "versions": _versions(),
    }


def _write_json(path: Path, result: dict) -> None:
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(result, indent=2))
    os.replace(tmp, path)


def _versions() -> dict:
    import jax
    import mujoco

    return {"jax": jax.__version__, "mujoco": mujoco.__version__, "numpy": np.__version__}


def _table(r: dict) -> str:
    lines = [f"{'backend':8s} {'worlds':>7s} {'steps':>6s} {'compile s':>10s} {'run s':>8s} "
             f"{'1st run s':>10s} {'env-steps/s':>12s} {'hand-evals/s':>13s} {'peak MiB':>9s} "
             f"{'prog MiB':>9s}"]
    for x in r["mjx"] + ([r["peer"]] if r["peer"] else []):
        peak = x.get("peak_bytes")
        lines.append(
            f"{x['backend']:8s} {x['worlds']:7d} {x['steps']:6d} "
            f"{x.get('compile_s', float('nan')):10.1f} {x['run_s']:8.2f} "
            f"{x.get('first_run_s', float('nan')):10.2f} "
            f"{x['env_steps_per_s']:12.0f} {x['hand_evals_per_s']:13.1f} "
            f"{(peak / 2**20 if peak else float('nan')):9.0f} "
            f"{(x['program_bytes'] / 2**20 if x.get('program_bytes') else float('nan')):9.0f}")
    for backend, s in r["seconds_per_generation_100x4_by_backend"].items():
        lines.append(f"seconds per generation (100 x 4, 4000 steps), {backend}: {s:.1f}")
    if r["speedup_vs_peer"]:
        lines.append(f"best MJX ({r['best_backend']}) / MuJoCo C peer: "
                     f"{r['speedup_vs_peer']:.2f}x")
    lines.append("peak MiB: the process's device-memory peak so far (JAX's allocator); prog MiB: "
                 "the executable's own need")
    if r.get("skipped"):
        lines.append(f"skipped (time budget): {r['skipped']}")
    return "\n".join(lines)


DEFAULT_BATCHES = (400, 4000, 16000)


def add_arguments(p) -> None:
    """The `bench` subcommand's options."""
    from .config import SHAPES, SIZES

    p.add_argument("--object", choices=SHAPES, default="capsule",
                   help="object shape (default capsule: 4 samples, as most thesis runs)")
    p.add_argument("--size", choices=SIZES, default="large", help="object size (default large)")
    p.add_argument("--batches", default=",".join(map(str, DEFAULT_BATCHES)), metavar="W,W,..",
                   help="MJX batch sizes in worlds (hands x samples); default "
                        f"{','.join(map(str, DEFAULT_BATCHES))} (400 = one population)")
    p.add_argument("--steps", type=int, default=600, metavar="N",
                   help="physics steps per run (default 600: past the first contacts, so the "
                        "contact phase is measured; per-step rates scale to 4000)")
    p.add_argument("--peer", type=int, default=400, metavar="W",
                   help="worlds for the MuJoCo C peer on all cores (0: skip; default 400)")
    p.add_argument("--backend", default="auto", metavar="B[,B]",
                   help="MJX implementations timed against the peer: mjx (MJX's JAX backend), "
                        "warp (MuJoCo Warp through MJX; needs warp-lang), a comma list, or auto "
                        "(default: warp and mjx on an NVIDIA GPU with warp-lang, else mjx)")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   help="config override, repeatable (e.g. physics.iterations=10)")
    p.add_argument("--out", metavar="DIR", help=f"results folder (default {RESULTS_DIR})")
    p.add_argument("--budget", type=float, default=None, metavar="SECONDS",
                   help="skip batch sizes that would start after this many seconds")

