"""`mjx-gripper bench` (`make bench`): rollout speed on the default JAX device against the
MuJoCo C peer; with `--check` the compiling backends' outcome classes against MuJoCo C
(`run_check`), with `--evolve` seconds a generation of evolution (`run_evolve`), with `--solve`
the time until the best hand holds in every sample (`solve_time.py`).

The timing (`run_bench`) measures, for one object: the MJX rollout's compile time
(`lower().compile()`, timed apart from the run) and its run time per batch size W (worlds =
hands x samples), from one population (400 = 100 hands x 4 samples) up to what fills the device;
env-steps/s (W x steps / run seconds) and hand-evaluations/s (worlds / s); seconds per
generation of 100 x 4 at the full 4000 steps; peak device memory; and the peer, classic MuJoCo C
(`mujoco.rollout`) running the same hands for the same steps at several batch sizes and thread
counts (`run_peers`), with the ratio best against best and at equal worlds. Results go to
`benchmarks/results/<device>-<date>.json` and a table is printed. The check, the evolution
timing and the time to solution write `<device>-check-...`, `<device>-evolve-...` and
`<device>-solve-...` beside it.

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
from .reference import random_hands

RESULTS_DIR = Path(__file__).resolve().parent.parent / "benchmarks" / "results"
DEFAULT_BENCH = "mjx"  # the backend timed unless --backend says otherwise


def bench_worlds(cfg: Config, n: int, seed: int = 0):
    """n worlds: random hands (`reference.random_hands`), the training angles in turn, the
    configured size and gap."""
    from .objects import palm_gap, size_scale
    from .worlds import as_worlds

    active, length, height = random_hands(cfg, n, seed)
    angles = np.deg2rad(np.asarray(cfg.object.angles, np.float32))
    return as_worlds(active, length, height, angles[np.arange(n) % len(angles)],
                     np.zeros((n, 2)), np.full(n, size_scale(cfg)), np.full(n, palm_gap(cfg)))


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


def bench_compiled(cfg: Config, num_worlds: int, name: str = DEFAULT_BENCH) -> dict:
    """Compile and run a compiling backend's rollout (`Backend.compiles_per_size`: mjx, warp)
    once for `num_worlds` worlds; timings in seconds."""
    import jax

    from .backends.registry import make_backend

    backend = make_backend(cfg, name)
    args = backend.device_args(bench_worlds(cfg, num_worlds))
    t0 = time.perf_counter()
    compiled = backend.rollout.lower(*args).compile()
    compile_s = time.perf_counter() - t0
    program_bytes = _program_bytes(compiled)
    t0 = time.perf_counter()
    out = jax.block_until_ready(compiled(*args))
    first_s = time.perf_counter() - t0
    run_s = first_s
    # A second run when the first was short, and always on a backend that compiles kernels at
    # their first launch (Warp): there one-time costs dominate the first run.
    if first_s < SECOND_RUN_BELOW_S or backend.first_run_compiles:
        t0 = time.perf_counter()
        out = jax.block_until_ready(compiled(*args))
        run_s = time.perf_counter() - t0
    backend.close()
    steps = cfg.world.num_steps
    return {
        "backend": name, "worlds": num_worlds, "steps": steps, "compile_s": compile_s,
        "first_run_s": first_s, "run_s": run_s,
        "env_steps_per_s": num_worlds * steps / run_s,
        "hand_evals_per_s": num_worlds / run_s,
        "unstable": int(np.asarray(out.unstable).sum()),
        "overflow": int(np.asarray(out.overflow).sum()),  # of the unstable: episode.py
        "peak_bytes": _peak_memory(),  # the process's peak so far, not this size's alone
        "program_bytes": program_bytes,
    }


def bench_peer(cfg: Config, num_worlds: int, num_threads: int = 0) -> dict:
    """The same hands for the same steps on MuJoCo C (`mujoco.rollout`) with `num_threads`
    threads (0: the config's, else one per core). The hands' models are built first and timed
    apart (`build_s`), as the compiling backends' compile is: `run_s` is the stepping alone."""
    from .backends.mujoco_c import MujocoC

    peer = MujocoC(cfg, num_threads)
    worlds = bench_worlds(cfg, num_worlds)
    t0 = time.perf_counter()
    models = peer.hand_models(worlds)
    build_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    out = peer.simulate_models(models, peer.idx, worlds)
    run_s = time.perf_counter() - t0
    peer.close()
    steps = cfg.world.num_steps
    return {"backend": peer.name, "worlds": num_worlds, "steps": steps, "build_s": build_s,
            "run_s": run_s, "threads": peer.num_threads,
            "env_steps_per_s": num_worlds * steps / run_s,
            "env_steps_per_s_per_thread": num_worlds * steps / run_s / peer.num_threads,
            "hand_evals_per_s": num_worlds / run_s,
            "unstable": int(np.asarray(out.unstable).sum()),
            "overflow": int(np.asarray(out.overflow).sum())}


def peer_threads(cores: int | None = None) -> tuple[int, ...]:
    """The peer's default thread counts: 1, 2, 4, ... below the host's cores, then all of
    them (os.cpu_count: logical cores, hyperthreads included)."""
    cores = cores or os.cpu_count() or 1
    counts, t = [], 1
    while t < cores:
        counts.append(t)
        t *= 2
    return (*counts, cores)


def run_peers(cfg: Config, worlds: tuple[int, ...], threads: tuple[int, ...],
              log=print) -> list[dict]:
    """The peer scan: every thread count at the first batch size (`worlds[0]`, one population
    by default), then the other batch sizes at the best thread count found and at the most
    threads (one run where they are the same). Rows as `bench_peer`'s."""
    rows = []

    def one(w, t):
        r = bench_peer(cfg, w, t)
        rows.append(r)
        log(f"  mujoco W={w:6d}  {r['threads']:3d} threads  run {r['run_s']:7.2f} s  "
            f"{r['env_steps_per_s']:10.0f} env-steps/s  "
            f"({r['env_steps_per_s_per_thread']:.0f} a thread; models built in "
            f"{r['build_s']:.2f} s)")
        return r

    first = [one(worlds[0], t) for t in threads]
    best_t = max(first, key=lambda r: r["env_steps_per_s"])["threads"]
    for w in worlds[1:]:
        for t in dict.fromkeys((best_t, max(r["threads"] for r in first))):
            one(w, t)
    return rows


def run_bench(cfg: Config, batch_sizes=(400, 4000, 16000), num_steps: int | None = None,
              peer_worlds=(400,), out_dir: Path | None = None, log=print,
              time_budget_s: float | None = None, backend: str = DEFAULT_BENCH,
              peer_thread_counts: tuple[int, ...] | None = None) -> dict:
    """Runs the benchmark, writes the JSON (again after every batch size, so a run cut short
    keeps what it measured), prints and returns the results. The peer runs first (it is fast);
    with `time_budget_s`, batch sizes that would start after the budget is spent are skipped
    and listed under "skipped". `backend`: "mjx", "warp", a comma list of them ("warp,mjx"),
    or "auto" (`bench_backends`). `peer_worlds`: the peer's batch sizes (() for none), scanned
    over `peer_thread_counts` (default `peer_threads()`) by `run_peers`."""
    from .jax_setup import enable_compilation_cache

    start = time.monotonic()
    enable_compilation_cache()
    if num_steps:
        cfg = cfg.replace(world=dataclasses.replace(cfg.world, num_steps=num_steps))
    info = _device_info()
    log(f"bench: {cfg.object.shape}/{cfg.object.size} on {info['device_kind']} "
        f"({info['platform']}), {cfg.world.num_steps} steps")
    backends = bench_backends(backend)
    tag = "" if backends == [DEFAULT_BENCH] else "-" + "-".join(backends)
    path = results_path(info, out_dir, tag)
    peers = (run_peers(cfg, tuple(peer_worlds), tuple(peer_thread_counts or peer_threads()),
                       log) if peer_worlds else [])
    rows, skipped = [], []
    for backend, w in [(b, w) for b in backends for w in batch_sizes]:
        if time_budget_s is not None and time.monotonic() - start > time_budget_s:
            skipped.append(w if backends == [DEFAULT_BENCH] else f"{backend}:{w}")
            log(f"  {backend:6s} W={w:6d}  skipped: time budget of {time_budget_s:.0f} s spent")
            continue
        r = bench_compiled(cfg, w, backend)
        rows.append(r)
        log(f"  {backend:6s} W={w:6d}  compile {r['compile_s']:6.1f} s  run {r['run_s']:7.2f} s  "
            f"{r['env_steps_per_s']:10.0f} env-steps/s")
        _write_json(path, _summary(cfg, info, rows, peers, skipped))
    result = _summary(cfg, info, rows, peers, skipped)
    _write_json(path, result)
    log(_table(result))
    log(f"wrote {path}")
    result["path"] = str(path)
    return result


def bench_backends(name: str) -> list[str]:
    """The compiling backends a bench times: "auto" -> those that suit this device, best first
    (`backends.registry.preferred`: on an NVIDIA GPU with warp-lang, Warp then MJX's JAX
    backend), else the comma list given."""
    from .backends import CPU_ONLY, NAMES
    from .backends.registry import preferred

    if name == "auto":
        return [b for b in preferred() if b not in CPU_ONLY]
    names = [b.strip() for b in name.split(",") if b.strip()]
    allowed = [b for b in NAMES if b not in CPU_ONLY]
    if not names or any(b not in allowed for b in names):
        raise ValueError(f"--backend {name!r}: expected auto, {', '.join(allowed)} or a comma "
                         "list of them")
    return names


def _best(rows: list) -> dict | None:
    return max(rows, key=lambda r: r["env_steps_per_s"]) if rows else None


def _summary(cfg: Config, info: dict, rows: list, peers: list, skipped: list) -> dict:
    """The results: the compiling backends' rows ("mjx"), every peer row ("peers"), the best
    peer ("peer"), the best row against the best peer (`speedup_vs_peer`) and, per batch size
    both ran, the best compiling backend against the best peer at that size
    (`speedup_at_equal_worlds`)."""
    full = 4000
    per_gen = {}  # each backend's first 400-world row (one population)
    for r in rows:
        if r["worlds"] == 400:
            per_gen.setdefault(r["backend"], r["run_s"] * full / cfg.world.num_steps)
    best, peer = _best(rows), _best(peers)
    equal = {}
    for w in sorted({r["worlds"] for r in rows} & {r["worlds"] for r in peers}):
        equal[str(w)] = (_best([r for r in rows if r["worlds"] == w])["env_steps_per_s"]
                         / _best([r for r in peers if r["worlds"] == w])["env_steps_per_s"])
    return {
        "date": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
        "device": info,
        "object": {"shape": cfg.object.shape, "size": cfg.object.size},
        "physics": dataclasses.asdict(cfg.physics),
        "timestep": cfg.world.timestep,
        "mjx": sorted(rows, key=lambda r: r["worlds"]),
        "skipped": list(skipped),
        "peer": peer,
        "peers": peers,
        "seconds_per_generation_100x4": min(per_gen.values()) if per_gen else None,
        "seconds_per_generation_100x4_by_backend": per_gen,
        "best_backend": best["backend"] if best else None,
        "best_env_steps_per_s": best["env_steps_per_s"] if best else None,
        "speedup_vs_peer": (best["env_steps_per_s"] / peer["env_steps_per_s"]
                            if peer and best else None),
        "speedup_at_equal_worlds": equal,
        "versions": _versions(),
    }


def results_path(info: dict, out_dir, study: str) -> Path:
    """`<out_dir>/<device><study>-<date>.json` (out_dir made; default RESULTS_DIR), the device
    `_device_info`'s kind with spaces and slashes as underscores."""
    out_dir = Path(out_dir) if out_dir else RESULTS_DIR
    out_dir.mkdir(parents=True, exist_ok=True)
    kind = info["device_kind"].replace(" ", "_").replace("/", "_")
    return out_dir / f"{kind}{study}-{dt.date.today().isoformat()}.json"


def _write_json(path: Path, result: dict) -> None:
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(result, indent=2))
    os.replace(tmp, path)


def _versions() -> dict:
    import jax
    import mujoco

    return {"jax": jax.__version__, "mujoco": mujoco.__version__, "numpy": np.__version__}


def _table(r: dict) -> str:
    lines = [f"{'backend':8s} {'threads':>7s} {'worlds':>7s} {'steps':>6s} {'compile s':>10s} "
             f"{'run s':>8s} {'1st run s':>10s} {'env-steps/s':>12s} {'hand-evals/s':>13s} "
             f"{'peak MiB':>9s} {'prog MiB':>9s}"]
    for x in r["mjx"] + r.get("peers", []):
        peak = x.get("peak_bytes")
        lines.append(
            f"{x['backend']:8s} {x.get('threads', ''):>7} {x['worlds']:7d} {x['steps']:6d} "
            f"{x.get('compile_s', float('nan')):10.1f} {x['run_s']:8.2f} "
            f"{x.get('first_run_s', float('nan')):10.2f} "
            f"{x['env_steps_per_s']:12.0f} {x['hand_evals_per_s']:13.1f} "
            f"{(peak / 2**20 if peak else float('nan')):9.0f} "
            f"{(x['program_bytes'] / 2**20 if x.get('program_bytes') else float('nan')):9.0f}")
    for backend, s in r["seconds_per_generation_100x4_by_backend"].items():
        lines.append(f"seconds per generation (100 x 4, 4000 steps), {backend}: {s:.1f}")
    if r["speedup_vs_peer"]:
        p = r["peer"]
        lines.append(f"best MJX ({r['best_backend']}) / best MuJoCo C peer ({p['worlds']} "
                     f"worlds, {p['threads']} threads): {r['speedup_vs_peer']:.3g}x")
    for w, x in r.get("speedup_at_equal_worlds", {}).items():
        lines.append(f"  at {w} worlds, best MJX / best MuJoCo C peer: {x:.3g}x")
    lines.append("peak MiB: the process's device-memory peak so far (JAX's allocator); prog MiB: "
                 "the executable's own need")
    if r.get("skipped"):
        lines.append(f"skipped (time budget): {r['skipped']}")
    return "\n".join(lines)


# ------------------------------------------------------------------ --check: agreement

CHECK_OBJECT = ("sphere", "large")  # the check's object unless --object/--size say otherwise
CHECK_RANDOM = 60  # random hands beside the reference hands
CHECK_SEED = 11  # their seed (`reference.reference_worlds`'s)


def check_worlds(cfg: Config, n_random: int, seed: int = CHECK_SEED):
    """(worlds, labels, expected): one world per reference hand and angle that
    configs/reference_hands.toml expects an outcome for on the configured shape and size
    (labels "name" or "name@angle", expected "hold", "drop", "fail" or "lifts"), then
    `n_random` random hands (`reference.random_hands`) at angle 0; no offset, the configured
    size and gap.
    On the large sphere: full (hold), short_fingers, one_block, empty (fail), as
    tests/test_physics_mjx.py's worlds."""
    from .objects import palm_gap, size_scale
    from .reference import load_reference_hands
    from .worlds import as_worlds

    rows, labels, expected = [], [], []
    for hand in load_reference_hands().values():
        for e in hand.expect:
            if (e.shape, e.size) != (cfg.object.shape, cfg.object.size):
                continue
            for a in e.angles:
                rows.append((hand.active, hand.length, hand.height, np.deg2rad(a)))
                labels.append(hand.name if len(e.angles) == 1 else f"{hand.name}@{a:g}")
                expected.append(e.outcome)
    a, ln, h = random_hands(cfg, n_random, seed=seed)
    rows += [(a[i], ln[i], h[i], 0.0) for i in range(n_random)]
    w = len(rows)
    if not w:
        raise ValueError("no worlds: no reference hand expects an outcome on the "
                         f"{cfg.object.size} {cfg.object.shape}, and --random is 0")
    active, length, height, angle = (np.stack([r[k] for r in rows]) for k in range(4))
    return (as_worlds(active, length, height, angle, np.zeros((w, 2)),
                      np.full(w, size_scale(cfg)), np.full(w, palm_gap(cfg))),
            labels, expected)


def as_expected(expected: list[str], classes) -> list[bool]:
    """Whether each class (`fitness.classify`) is the expected outcome ("lifts": hold or
    drop)."""
    from .fitness import CLASS_NAMES, FAIL

    return [CLASS_NAMES[int(c)] == e or (e == "lifts" and int(c) != FAIL)
            for e, c in zip(expected, classes, strict=True)]


def _max_or_none(x) -> float | None:
    x = np.asarray(x)
    return float(x.max()) if x.size else None


def run_check(cfg: Config, n_random: int = CHECK_RANDOM, num_steps: int | None = None,
              backends: list[str] | None = None, out_dir: Path | None = None,
              log=print) -> dict:
    """Agreement of the compiling backends (default `bench_backends("auto")`; [] runs MuJoCo C
    alone) with MuJoCo C on this device, on `check_worlds` (the reference hands, then
    `n_random` random hands).

    MuJoCo C runs the worlds once; each backend runs them in one call (compile included in its
    seconds) and is compared with C world by world: the reference hands' classes, the random
    hands' class agreement, touch flags, the largest touch-time and final-height differences,
    unstable worlds. The reference hands' expectations (configs/reference_hands.toml) hold for
    the full episode: with `num_steps` shorter than the config's, C also runs the reference
    hands for the full episode to check them, and the backends are compared with C at
    `num_steps`. Writes `<out_dir>/<device>-check-<backends>-<date>.json`, prints a summary and
    returns the results."""
    from .backends.mujoco_c import MujocoC
    from .evaluation import Evaluator
    from .fitness import CLASS_NAMES, HOLD, classify
    from .jax_setup import enable_compilation_cache

    enable_compilation_cache()
    full_cfg, full = cfg, cfg.world.num_steps
    if num_steps:
        cfg = cfg.replace(world=dataclasses.replace(cfg.world, num_steps=num_steps))
    steps = cfg.world.num_steps
    backends = bench_backends("auto") if backends is None else list(backends)
    info = _device_info()
    worlds, labels, expected = check_worlds(cfg, n_random)
    n_ref, w = len(labels), worlds.num_worlds
    log(f"bench --check: {cfg.object.size} {cfg.object.shape}, {n_ref} reference + {n_random} "
        f"random hands, {steps} steps, on {info['device_kind']} ({info['platform']}): "
        f"{', '.join(backends) or 'no other backend'} against MuJoCo C")

    def names(classes):
        return [CLASS_NAMES[int(c)] for c in classes]

    peer = MujocoC(cfg)
    t0 = time.perf_counter()
    ref = peer.simulate(worlds)
    c_s = time.perf_counter() - t0
    peer.close()
    ref_cls = classify(ref, cfg)
    if steps == full or not n_ref:
        full_cls = ref_cls[:n_ref]
    else:  # the expectations are for the full episode
        full_peer = MujocoC(full_cfg)
        full_cls = classify(full_peer.simulate(worlds.first(n_ref)), full_cfg)
        full_peer.close()
    ok = as_expected(expected, full_cls)
    result = {
        "date": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
        "device": info,
        "object": {"shape": cfg.object.shape, "size": cfg.object.size},
        "steps": steps, "full_episode_steps": full, "worlds": w,
        "random_hands": n_random, "random_seed": CHECK_SEED,
        "reference": {"hands": labels, "expected": expected,
                      "mujoco_full_episode": names(full_cls),
                      "as_expected": all(ok) if n_ref else None,
                      "mismatches": [lb for lb, good in zip(labels, ok, strict=True)
                                     if not good]},
        "mujoco": {"threads": peer.num_threads, "s": c_s, "classes": names(ref_cls),
                   "unstable": int(np.asarray(ref.unstable).sum()),
                   "overflow": int(np.asarray(ref.overflow).sum()),
                   "hold_rate_random": (float(np.mean(ref_cls[n_ref:] == HOLD))
                                        if n_random else None)},
        "backends": {},
        "physics": dataclasses.asdict(cfg.physics),
        "versions": _versions(),
    }
    log(f"  mujoco: reference {result['mujoco']['classes'][:n_ref]} at {steps} steps; at the "
        f"full episode {result['reference']['mujoco_full_episode']}, expected {expected}: "
        f"{'as expected' if all(ok) else 'NOT as expected'}; {c_s:.1f} s")
    path = results_path(info, out_dir, f"-check-{'-'.join(backends) or 'mujoco'}")
    for name in backends:
        ev = Evaluator(cfg, backend=name)
        t0 = time.perf_counter()
        o = ev.simulate(worlds)
        s = time.perf_counter() - t0
        device = ev.backend.device
        ev.close()
        cls = classify(o, cfg)
        both = np.asarray(o.touched, bool) & np.asarray(ref.touched, bool)
        r = result["backends"][name] = {
            "device": device, "s_with_compile": s, "classes": names(cls),
            "reference_hands_equal": bool((cls[:n_ref] == ref_cls[:n_ref]).all()),
            "reference_as_expected": (all(as_expected(expected, cls[:n_ref]))
                                      if steps == full and n_ref else None),
            "random_class_agreement": (float((cls[n_ref:] == ref_cls[n_ref:]).mean())
                                       if n_random else None),
            "touched_equal": float((np.asarray(o.touched) == np.asarray(ref.touched)).mean()),
            "max_touch_time_diff_s": _max_or_none(
                np.abs(np.asarray(o.touch_time) - np.asarray(ref.touch_time))[both]),
            "max_final_height_diff_m": float(
                np.abs(np.asarray(o.final_height) - np.asarray(ref.final_height)).max()),
            "unstable": int(np.asarray(o.unstable).sum()),
            "overflow": int(np.asarray(o.overflow).sum()),
            "hold_rate_random": float(np.mean(cls[n_ref:] == HOLD)) if n_random else None,
        }
        agree = ("" if not n_random else
                 f"random hands agree {100 * r['random_class_agreement']:.0f}%, ")
        touch = r["max_touch_time_diff_s"]
        log(f"  {name}: reference {r['classes'][:n_ref]} "
            f"({'= C' if r['reference_hands_equal'] else '!= C'}); {agree}touch dt <= "
            f"{'-' if touch is None else f'{touch:.3f}'} s, final height dz <= "
            f"{r['max_final_height_diff_m'] * 1e3:.1f} mm, unstable {r['unstable']} "
            f"(overflow {r['overflow']}); "
            f"{s:.0f} s with compile")
        _write_json(path, result)
    _write_json(path, result)
    log(f"wrote {path}")
    result["path"] = str(path)
    return result


# ------------------------------------------------------------ --evolve: seconds a generation

def parse_pair(flag: str, spec: str, form: str, example: str) -> tuple[int, int]:
    """"A:B", two positive integers -> (a, b); ValueError naming `flag` and `form`."""
    from .config import show

    try:
        a, b = (int(x) for x in spec.split(":"))
        if a < 1 or b < 1:
            raise ValueError
    except ValueError:
        raise ValueError(f"{flag} {show(spec)}: expected {form}, two positive integers, e.g. "
                         f"{example}") from None
    return a, b


def parse_evolve(spec: str) -> tuple[int, int]:
    """"RUNS:GENERATIONS" -> (runs, generations); ValueError with the message to print."""
    return parse_pair("--evolve", spec, "RUNS:GENERATIONS", "10:3")


def evolve_configs(cfg: Config, runs: int, generations: int, tag: str) -> list[Config]:
    """`runs` configs of cfg's shape: the three sizes in turn (seeds 0, 0, 0, 1, ...), or for a
    mesh (its size fixed at compile time) cfg's size (seeds 0, 1, ...); run directories under
    cfg.run.out_dir/tag."""
    from .objects import scales_at_run_time

    sizes = (["large", "medium", "small"] if scales_at_run_time(cfg.object.shape)
             else [cfg.object.size])
    return [cfg.with_overrides({"object.size": sizes[i % len(sizes)],
                                "run.seed": i // len(sizes),
                                "ga.num_generations": generations,
                                "run.out_dir": str(Path(cfg.run.out_dir) / tag)})
            for i in range(runs)]


IDENTITY_GENERATIONS = 2  # seed 0 alone against seed 0 batched, this many generations


def run_evolve(cfg: Config, runs: int, generations: int, num_steps: int | None = None,
               backend: str = "auto", out_dir: Path | None = None, log=print) -> dict:
    """Evolution timing: `runs` runs of cfg's population (`evolve_configs`) evolved together
    by `runner.run_many` for `generations` generations on `backend` (a name, or auto: the
    config's run.backend resolved). Reports run 0's seconds a generation (the first, which
    compiles, and the second apart), the steady mean of the later ones and the projected time
    of 250 generations. With runs > 1 also whether seed 0 run alone for 2 generations gives the
    metrics (seconds aside) of seed 0 inside a batch of all the runs (bit for bit on MuJoCo C
    and on a CPU; not on a GPU: `Backend.bit_reproducible`). The run directories go to a
    temporary folder, removed at the end. Writes
    `<out_dir>/<device>-evolve-<shape>-<runs>x<generations>-<backend>-<date>.json`."""
    import tempfile

    from .backends.registry import resolve
    from .evaluation import Evaluator
    from .io.run_dir import RunDir
    from .jax_setup import enable_compilation_cache
    from .runner import run, run_many
    from .samples import fitness_samples

    enable_compilation_cache()
    if num_steps:
        cfg = cfg.replace(world=dataclasses.replace(cfg.world, num_steps=num_steps))
    name = resolve(cfg.run.backend if backend == "auto" else backend)
    info = _device_info()
    samples = fitness_samples(cfg).num_samples  # S x replicas
    population = cfg.ga.population_size
    with tempfile.TemporaryDirectory(prefix="mjx-gripper-bench-") as tmp:
        cfg = cfg.with_overrides({"run.backend": name, "run.out_dir": tmp})
        cfgs = evolve_configs(cfg, runs, generations, "batch")
        log(f"bench --evolve: {runs} run(s) x {population} hands x {samples} samples "
            f"({runs * population * samples} worlds a generation), {generations} generations, "
            f"{cfg.world.num_steps} steps, {cfg.object.shape} "
            f"{'/'.join(dict.fromkeys(c.object.size for c in cfgs))}, on {name} "
            f"({info['device_kind']})")
        ev = Evaluator(cfgs[0], backend=name)
        try:
            t0 = time.perf_counter()
            res = run_many(cfgs, progress=log, evaluator=ev)
            total = time.perf_counter() - t0
            secs = [r["seconds"] for r in RunDir(res[0][1]).read_metrics()]
            steady = float(np.mean(secs[2:])) if len(secs) > 2 else None
            result = {
                "date": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
                "device": info, "backend": name, "backend_device": ev.backend.device,
                "bit_reproducible": ev.backend.bit_reproducible,
                "shape": cfg.object.shape, "sizes": [c.object.size for c in cfgs],
                "seeds": [c.run.seed for c in cfgs], "runs": runs, "population": population,
                "samples_per_hand": samples, "worlds_per_call": runs * population * samples,
                "steps": cfg.world.num_steps, "generations": generations, "total_s": total,
                "gen_seconds": secs, "steady_s_per_gen": steady,
                "projected_250_generations_s": (secs[0] + secs[1] + steady * 248
                                                if steady is not None else None),
                "best_fitness": [float(s.best_fitness) for s, _ in res],
                "physics": dataclasses.asdict(cfg.physics), "versions": _versions(),
            }
            if runs > 1:
                t1 = time.perf_counter()
                alone = cfg.with_overrides({"run.seed": cfgs[0].run.seed,
                                            "object.size": cfgs[0].object.size,
                                            "ga.num_generations": IDENTITY_GENERATIONS,
                                            "run.out_dir": str(Path(tmp) / "alone")})
                _, p_alone = run(alone, progress=lambda _: None, evaluator=ev)
                result["alone_2_generations_s"] = time.perf_counter() - t1
                batch = run_many(evolve_configs(cfg, runs, IDENTITY_GENERATIONS, "batch2"),
                                 progress=lambda _: None, evaluator=ev)

                def rows(path):
                    return [{k: v for k, v in r.items() if k != "seconds"}
                            for r in RunDir(path).read_metrics()]

                result["seed0_alone_equals_batch"] = rows(p_alone) == rows(batch[0][1])
        finally:
            ev.close()
    path = results_path(info, out_dir, f"-evolve-{cfg.object.shape}-{runs}x{generations}-{name}")
    _write_json(path, result)
    log("seconds a generation (run 0): " + ", ".join(f"{s:.1f}" for s in secs)
        + (f"; steady {steady:.2f} s, 250 generations ~{result['projected_250_generations_s']:.0f}"
           " s" if steady is not None else ""))
    if "seed0_alone_equals_batch" in result:
        log(f"seed 0 alone ({IDENTITY_GENERATIONS} generations) equals seed 0 batched: "
            f"{result['seed0_alone_equals_batch']} (bit-reproducible here: "
            f"{result['bit_reproducible']})")
    log(f"wrote {path}")
    result["path"] = str(path)
    return result


# ------------------------------------------------------------------------- the subcommand

DEFAULT_BATCHES = (400, 4000, 16000)
DEFAULT_STEPS = 600  # the timing's steps per run
DEFAULT_PEER = 400


def add_arguments(p) -> None:
    """The `bench` subcommand's options."""
    from .backends import NAMES
    from .config import SHAPES, SIZES

    p.description = (
        "Four measurements on this machine, each written to a JSON file in the results "
        "folder. Default: the rollout's compile and run time per batch size on the compiling "
        "backends (MJX's JAX backend, MuJoCo Warp) against the MuJoCo C peer on every core "
        "(<device>[-<backends>]-<date>.json). --check: do the compiling backends give MuJoCo "
        "C's outcome classes on the reference hands and on random hands? "
        "(<device>-check-<backends>-<date>.json). --evolve RUNS:GENERATIONS: seconds a "
        "generation of runner.run_many, and whether seed 0 alone equals seed 0 batched "
        "(<device>-evolve-<shape>-<runs>x<generations>-<backend>-<date>.json). --solve "
        "SEEDS:MAXGEN: per backend, the wall time and generations until the best hand holds "
        "in every sample (<device>-solve-<shape>-<size>-<seeds>x<maxgen>-<backends>-"
        "<date>.json).")
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--check", action="store_true",
                      help="agreement with MuJoCo C instead of the timing: the reference hands "
                           "that configs/reference_hands.toml expects an outcome for on the "
                           "object (default the large sphere: full holds; short_fingers, "
                           "one_block and empty fail) and --random bench hands, the full "
                           "episode unless --steps; per backend the reference classes, the "
                           "random hands' class agreement, touch-time and final-height "
                           "differences, unstable worlds; MuJoCo C's reference classes "
                           "against the expectations (at the full episode)")
    mode.add_argument("--solve", metavar="SEEDS:MAXGEN",
                      help="time to solution instead: seeds 0..SEEDS-1 of the object (default "
                           f"the {SOLVE_OBJECT[1]} {SOLVE_OBJECT[0]}) evolved one at a time on "
                           "each --backend (a comma list; mujoco included) until the "
                           "generation's best hand holds in every sample, at most MAXGEN "
                           "generations; per seed the wall time and the generations, after a "
                           "warm-up that compiles (timed apart)")
    mode.add_argument("--evolve", metavar="RUNS:GENERATIONS",
                      help="evolution timing instead: RUNS runs of the object (the three sizes "
                           "in turn, seeds 0..; a mesh at --size) evolved together by "
                           "runner.run_many for GENERATIONS generations on --backend; seconds "
                           "a generation, the steady rate, 250 generations projected; with "
                           "RUNS > 1 whether seed 0 alone (2 generations) equals seed 0 in "
                           "the batch. Population and other settings: --set (e.g. "
                           "ga.population_size=10)")
    p.add_argument("--object", choices=SHAPES, default=None,
                   help="object shape (default capsule: 4 samples, as most thesis runs; "
                        "--check: sphere)")
    p.add_argument("--size", choices=SIZES, default=None, help="object size (default large)")
    p.add_argument("--batches", default=None, metavar="W,W,..",
                   help="timing: batch sizes in worlds (hands x samples); default "
                        f"{','.join(map(str, DEFAULT_BATCHES))} (400 = one population)")
    p.add_argument("--steps", type=int, default=None, metavar="N",
                   help=f"physics steps per run (timing: default {DEFAULT_STEPS}, past the "
                        "first contacts, so the contact phase is measured; per-step rates "
                        "scale to 4000. --check, --evolve: default the full episode, "
                        "world.num_steps)")
    p.add_argument("--peer", default=None, metavar="W,W,..",
                   help="timing: batch sizes for the MuJoCo C peer (0: no peer; default "
                        f"{DEFAULT_PEER}, 4000 and the largest of --batches). The first is run "
                        "at every --peer-threads count, the others at the best count and at "
                        "the most")
    p.add_argument("--peer-threads", default=None, metavar="T,T,..",
                   help="timing: the peer's thread counts (default 1, 2, 4, ... and all "
                        "cores)")
    p.add_argument("--random", type=int, default=None, metavar="N",
                   help=f"--check: random bench hands beside the reference hands (default "
                        f"{CHECK_RANDOM})")
    p.add_argument("--backend", default="auto", metavar="B[,B]",
                   help="timing and --check: the compiling backends, mjx (MJX's JAX backend), "
                        "warp (MuJoCo Warp through MJX; needs warp-lang), a comma list, or auto "
                        "(default: warp and mjx on an NVIDIA GPU with warp-lang, else mjx). "
                        f"--evolve: one of {', '.join(NAMES)} or auto (run.backend, resolved)")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   help="config override, repeatable (e.g. physics.iterations=10)")
    p.add_argument("--out", metavar="DIR", help=f"results folder (default {RESULTS_DIR})")
    p.add_argument("--budget", type=float, default=None, metavar="SECONDS",
                   help="timing: skip batch sizes that would start after this many seconds")


SOLVE_OBJECT = ("capsule", "medium")  # --solve's object unless --object/--size say otherwise
MAX_EVOLVE_RUNS = 1000  # --evolve RUNS: each is a config (and a run directory) made up front


def options(args) -> dict:
    """The bench options checked, before jax is imported: mode ("time", "check" or "evolve"),
    object, size, steps and the mode's own; ValueError with the one line to print."""
    from .config import INT32_MAX, show

    mode = ("check" if args.check else "evolve" if args.evolve else "solve" if args.solve
            else "time")
    shape, size = {"check": CHECK_OBJECT, "solve": SOLVE_OBJECT}.get(mode, ("capsule", "large"))
    opts = {"mode": mode, "object": args.object or shape, "size": args.size or size,
            "steps": args.steps}
    if args.steps is not None and args.steps < 1:
        raise ValueError("--steps must be >= 1")
    for flag, value in (("--steps", args.steps), ("--random", args.random)):
        if value is not None and value > INT32_MAX:  # a world count or step count of JAX's
            raise ValueError(f"{flag} {show(value)}: must be <= {INT32_MAX}")
    if args.out is not None and "\0" in args.out:  # else a traceback after the measurement
        raise ValueError(f"--out {show(args.out)}: a path cannot hold a NUL character")
    only = {"--batches": (args.batches, "time"), "--peer": (args.peer, "time"),
            "--peer-threads": (args.peer_threads, "time"),
            "--budget": (args.budget, "time"), "--random": (args.random, "check")}
    for flag, (value, its_mode) in only.items():
        if value is not None and mode != its_mode:
            what = {"time": "the timing (no --check, --evolve or --solve)",
                    "check": "--check"}[its_mode]
            raise ValueError(f"{flag} is an option of {what}")
    if mode == "time":
        batches = _counts("--batches", args.batches or ",".join(map(str, DEFAULT_BATCHES)),
                          "400,4000,16000", INT32_MAX)
        if args.peer is None:
            peer = tuple(dict.fromkeys((DEFAULT_PEER, 4000, max(batches))))
        elif args.peer.strip() == "0":
            peer = ()
        else:
            peer = _counts("--peer", args.peer, "400,4000 (or 0: no peer)", INT32_MAX)
        threads = (peer_threads() if args.peer_threads is None else
                   _counts("--peer-threads", args.peer_threads, "1,2,4", MAX_PEER_THREADS))
        if args.budget is not None and not args.budget > 0:  # nan too
            raise ValueError(f"--budget {args.budget}: must be > 0 seconds (inf: no limit)")
        opts.update(batches=batches, peer=peer, peer_threads=threads, budget=args.budget,
                    steps=args.steps or DEFAULT_STEPS)
    elif mode == "check":
        n = CHECK_RANDOM if args.random is None else args.random
        if n < 0:
            raise ValueError("--random must be >= 0")
        opts["random"] = n
    elif mode == "solve":
        from .solve_time import parse_solve, solve_backends

        opts["seeds"], opts["generations"] = parse_solve(args.solve)
        if opts["seeds"] > MAX_EVOLVE_RUNS or opts["generations"] > INT32_MAX:
            raise ValueError(f"--solve {show(args.solve)}: at most {MAX_EVOLVE_RUNS} seeds "
                             f"and {INT32_MAX} generations")
        opts["backends"] = solve_backends(args.backend)
    else:
        opts["runs"], opts["generations"] = parse_evolve(args.evolve)
        if opts["runs"] > MAX_EVOLVE_RUNS or opts["generations"] > INT32_MAX:
            raise ValueError(f"--evolve {show(args.evolve)}: at most {MAX_EVOLVE_RUNS} runs "
                             f"and {INT32_MAX} generations")
    if mode == "evolve":  # --backend checked here, before jax: "auto" is resolved later
        evolve_backend(args.backend)
    elif mode != "solve" and args.backend != "auto":
        bench_backends(args.backend)
    return opts


MAX_PEER_THREADS = 4096  # --peer-threads: a thread pool of this many at most


def _counts(flag: str, text: str, example: str, most: int) -> tuple[int, ...]:
    """A comma list of positive integers, at most `most`; ValueError naming `flag`."""
    from .config import show

    try:
        values = tuple(int(x) for x in text.split(",") if x.strip())
        if not values or min(values) < 1 or max(values) > most:
            raise ValueError
    except ValueError:
        raise ValueError(f"{flag} {show(text)}: expected positive integers (at most {most}), "
                         f"e.g. {example}") from None
    return values


def evolve_backend(name: str) -> str:
    """--evolve's backend: auto or one name of backends.NAMES."""
    from .backends import CHOICES

    if name not in CHOICES:
        raise ValueError(f"--backend {name!r} with --evolve: expected one of "
                         f"{', '.join(CHOICES)}")
    return name


def run_options(cfg: Config, opts: dict, backend: str, out_dir=None, log=print) -> dict:
    """Runs the measurement `options` chose."""
    if opts["mode"] == "check":
        return run_check(cfg, opts["random"], opts["steps"], backend.split(","), out_dir, log)
    if opts["mode"] == "solve":
        from .solve_time import run_solve

        return run_solve(cfg, opts["seeds"], opts["generations"], opts["backends"],
                         opts["steps"], out_dir, log)
    if opts["mode"] == "evolve":
        return run_evolve(cfg, opts["runs"], opts["generations"], opts["steps"], backend,
                          out_dir, log)
    return run_bench(cfg, batch_sizes=opts["batches"], num_steps=opts["steps"],
                     peer_worlds=opts["peer"], out_dir=out_dir, log=log,
                     time_budget_s=opts["budget"], backend=backend,
                     peer_thread_counts=opts["peer_threads"])
