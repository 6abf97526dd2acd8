"""`mjx-gripper bench --solve SEEDS:MAXGEN`: time to a working hand.

Steps per second say how fast a backend simulates; a user waits for a hand that works. This
measures, per backend, for one object and the seeds 0..SEEDS-1, how long an evolution takes
until the generation's best hand first holds its object in every fitness sample (`best_held`
of the metrics row equal to the samples a hand gets, S x replicas), and how many generations
that took; a seed that has not got there after MAXGEN generations is reported unsolved.

Each seed is evolved alone by `runner.run` (the same loop as `mjx-gripper evolve`: repeated
hands reused, run directory written, in a temporary folder), stopping at its first solving
generation. Before the seeds, a warm-up run of 2 generations (seed 0) compiles the backend's
programs; its seconds are reported apart (`warmup_s`), and the seeds' times are what a user
whose compilation cache is warm waits (`wall_s`: the run from start to its last file; `gen_s`:
the generations' own seconds, summed). Writes
`<out>/<device>-solve-<shape>-<size>-<seeds>x<maxgen>-<backends>-<date>.json`.
"""

from __future__ import annotations

import dataclasses
import datetime as dt
import tempfile
import time
from pathlib import Path

import numpy as np

from .config import Config

WARMUP_GENERATIONS = 2


def parse_solve(text: str) -> tuple[int, int]:
    """'SEEDS:MAXGEN' -> (seeds, max generations), both >= 1; ValueError with the line."""
    from .bench import parse_pair

    return parse_pair("--solve", text, "SEEDS:MAXGEN", "5:50 (seeds 0-4, at most 50 generations "
                      "each)")


def solve_backends(name: str) -> list[str]:
    """--solve's backends: auto (run.backend's choice for this machine) or a comma list of
    backends.NAMES."""
    from .backends import NAMES

    names = [b.strip() for b in name.split(",") if b.strip()]
    if name == "auto":
        return ["auto"]
    if not names or any(b not in NAMES for b in names):
        raise ValueError(f"--backend {name!r} with --solve: expected auto, one of "
                         f"{', '.join(NAMES)} or a comma list of them")
    return names


def solved(row: dict, num_samples: int) -> bool:
    """Whether a metrics row's best hand held in all `num_samples` samples."""
    return row["best_held"] >= num_samples


def solved_at(rows: list[dict], num_samples: int) -> int | None:
    """The first generation whose best hand held in all `num_samples` samples, or None."""
    return next((r["generation"] for r in rows if solved(r, num_samples)), None)


def time_seeds(cfg: Config, seeds: int, max_generations: int, backend: str, tmp: Path,
               log=print) -> dict:
    """One backend's warm-up and seeds (module doc); the backend's result entry."""
    from .backends.registry import resolve
    from .evaluation import Evaluator
    from .io.run_dir import RunDir
    from .runner import run
    from .samples import fitness_samples

    backend = resolve(cfg.run.backend if backend == "auto" else backend)
    cfg = cfg.with_overrides({"run.backend": backend, "run.out_dir": str(tmp)})
    num_samples = fitness_samples(cfg).num_samples
    ev = Evaluator(cfg, backend=backend)
    try:
        warm = cfg.with_overrides({"run.seed": 0, "ga.num_generations": WARMUP_GENERATIONS})
        t0 = time.perf_counter()
        run(warm, tmp / backend / "warmup", progress=lambda _: None, evaluator=ev)
        warmup_s = time.perf_counter() - t0
        log(f"  {ev.backend.name}: warm-up ({WARMUP_GENERATIONS} generations) {warmup_s:.1f} s "
            f"on {ev.backend.device}")
        per_seed = []
        for seed in range(seeds):
            c = cfg.with_overrides({"run.seed": seed, "ga.num_generations": max_generations})
            t0 = time.perf_counter()
            _, path = run(c, tmp / backend / f"seed-{seed}", progress=lambda _: None,
                          evaluator=ev, stop=lambda row: solved(row, num_samples))
            wall = time.perf_counter() - t0
            rows = RunDir(path).read_metrics()
            g = solved_at(rows, num_samples)
            per_seed.append({"seed": seed, "solved_generation": g,
                             "generations": len(rows), "wall_s": wall,
                             "gen_s": float(sum(r["seconds"] for r in rows)),
                             "best_held": [r["best_held"] for r in rows],
                             "best_fitness": float(max(r["best_ever"] for r in rows))})
            n = f"{len(rows)} generation{'s' if len(rows) != 1 else ''}"
            log(f"  {ev.backend.name} seed {seed}: "
                + (f"solved at generation {g} ({n})" if g is not None else f"not solved in {n}")
                + f", {wall:.1f} s")
        name, device = ev.backend.name, ev.backend.device
    finally:
        ev.close()
    done = [s for s in per_seed if s["solved_generation"] is not None]
    return {"backend": name, "backend_device": device, "num_samples": num_samples,
            "warmup_s": warmup_s, "seeds": per_seed, "solved": len(done),
            "median_wall_s_solved": (float(np.median([s["wall_s"] for s in done]))
                                     if done else None),
            "median_generations_solved": (float(np.median([s["generations"] for s in done]))
                                          if done else None),
            "total_wall_s": float(sum(s["wall_s"] for s in per_seed))}


def run_solve(cfg: Config, seeds: int, max_generations: int, backends: list[str],
              num_steps: int | None = None, out_dir: Path | None = None, log=print) -> dict:
    """Time to solution on each of `backends` (module doc); writes and returns the results."""
    from .bench import _device_info, _versions, _write_json, results_path
    from .jax_setup import enable_compilation_cache

    enable_compilation_cache()
    if num_steps:
        cfg = cfg.replace(world=dataclasses.replace(cfg.world, num_steps=num_steps))
    info = _device_info()
    o = cfg.object
    log(f"bench --solve: {o.size} {o.shape}, seeds 0-{seeds - 1}, at most {max_generations} "
        f"generations of {cfg.ga.population_size} hands, {cfg.world.num_steps} steps, on "
        f"{info['device_kind']}: until the best hand holds in every sample")
    entries = []
    with tempfile.TemporaryDirectory(prefix="mjx-gripper-solve-") as tmp:
        for b in backends:
            entries.append(time_seeds(cfg, seeds, max_generations, b, Path(tmp), log))
    result = {
        "date": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"), "device": info,
        "object": {"shape": o.shape, "size": o.size}, "population": cfg.ga.population_size,
        "steps": cfg.world.num_steps, "max_generations": max_generations,
        "seeds": list(range(seeds)), "backends": entries,
        "physics": dataclasses.asdict(cfg.physics), "versions": _versions(),
    }
    names = "-".join(e["backend"] for e in entries)
    path = results_path(info, out_dir, f"-solve-{o.shape}-{o.size}-{seeds}x{max_generations}-"
                                       f"{names}")
    _write_json(path, result)
    for e in entries:
        med = e["median_wall_s_solved"]
        log(f"{e['backend']:7s} solved {e['solved']}/{seeds}"
            + (f"  median {med:.1f} s, {e['median_generations_solved']:.0f} generations"
               if med is not None else "")
            + f"  (warm-up {e['warmup_s']:.1f} s; all seeds {e['total_wall_s']:.1f} s)")
    log(f"wrote {path}")
    result["path"] = str(path)
    return result
