"""Throughput of `mjx-gripper sweep`, cut into generations from its progress lines.

  mjx-gripper sweep ... --out SWEEP_DIR 2>&1 | python benchmarks/sweep_timing.py stamp > LOG
      prefixes every line with the wall clock (s since the epoch) as it arrives;
  python benchmarks/sweep_timing.py summarise LOG SWEEP_DIR WORKERS OUT.json
      per worker (its runs from SWEEP_DIR/workers/worker-<i>.json, or every run with one
      worker): worlds, the time each generation finished (its runs' last 'gen k/' line) and the
      generations' durations; then the sweep's evolution time (first line to the last
      generation line), the report's time after it, and the steady throughput: every worker's
      worlds x steps over its mean duration of generations 2 and later (0 compiles, 1 still
      warms up, benchmarks/NOTES.md section 13), summed over the workers, with the span of time
      in which all workers were in those generations at once (the sum holds only where they
      overlap). Worlds are the whole populations' (hands x samples x fitness.replicas, as
      sweep.run_worlds counts them, from each run's config.toml), so with run.reuse_fitness
      (repeated hands not simulated again) the rate counts the worlds a generation accounts
      for, not the ones it simulated: compare seconds a generation.
"""
from __future__ import annotations

import argparse
import json
import re
import sys
import time
from pathlib import Path

GEN = re.compile(r"^\[(\w+) (\w+) seed (\d+)\] gen +(\d+)/(\d+)")


def stamp() -> None:
    for line in sys.stdin:
        sys.stdout.write(f"{time.time():.3f} {line}")
        sys.stdout.flush()


def read_log(path: Path) -> list[tuple[float, str]]:
    out = []
    for raw in path.read_text().splitlines():
        t, _, text = raw.partition(" ")
        try:
            out.append((float(t), text))
        except ValueError:
            continue
    return out


def worker_runs(sweep_dir: Path, workers: int) -> list[set[tuple[str, str, int]] | None]:
    """Each worker's (size, shape, seed) runs; [None] (every run) for one worker."""
    if workers == 1:
        return [None]
    plans = sorted((sweep_dir / "workers").glob("worker-*.json"),
                   key=lambda p: int(p.stem.split("-")[1]))
    return [{(r["object.size"], r["object.shape"], int(r["run.seed"]))
             for r in json.loads(p.read_text())["runs"]} for p in plans]


def run_configs(sweep_dir: Path) -> dict:
    """{(size, shape, seed): Config} of the sweep's run directories (io.run_dir.grid_run_dirs)."""
    from mjx_gripper.config import load_config
    from mjx_gripper.io.run_dir import grid_run_dirs

    out = {}
    for rd in grid_run_dirs(sweep_dir):
        if rd.config_path.exists():
            c = load_config(rd.config_path)
            out[(c.object.size, c.object.shape, c.run.seed)] = c
    return out


def summarise(log: Path, sweep_dir: Path, workers: int) -> dict:
    lines = read_log(log)
    start = lines[0][0]
    per_worker = []
    last_gen_t = start
    for runs in worker_runs(sweep_dir, workers):
        done: dict[int, float] = {}
        names = set()
        for t, text in lines:
            m = GEN.match(text)
            if not m:
                continue
            run = (m[1], m[2], int(m[3]))
            if runs is not None and run not in runs:
                continue
            names.add(run)
            done[int(m[4])] = max(done.get(int(m[4]), 0.0), t)
            last_gen_t = max(last_gen_t, t)
        gens = sorted(done)
        ends = [done[g] - start for g in gens]
        durs = [b - a for a, b in zip([0.0] + ends, ends, strict=False)]
        per_worker.append({"runs": len(names), "run_names": sorted(names),
                           "generation_end_s": ends, "generation_s": durs})
    # worlds: hands x samples x replicas of each run, from its config.toml
    from mjx_gripper.samples import fitness_samples
    from mjx_gripper.sweep import run_worlds

    cfgs = run_configs(sweep_dir)
    if not cfgs:
        raise SystemExit(f"{sweep_dir}: no run directory with a config.toml")
    c = next(iter(cfgs.values()))
    steps, population = c.world.num_steps, c.ga.population_size
    samples = fitness_samples(c).num_samples
    rate = 0.0
    spans = []
    for w in per_worker:
        w["worlds"] = sum(run_worlds(cfgs.get(r, c)) for r in w.pop("run_names"))
        steady = w["generation_s"][2:]
        if steady and sum(steady) > 0:
            w["steady_s_per_generation"] = sum(steady) / len(steady)
            w["steady_env_steps_per_s"] = w["worlds"] * steps / w["steady_s_per_generation"]
            rate += w["steady_env_steps_per_s"]
            spans.append((w["generation_end_s"][1], w["generation_end_s"][-1]))
    overlap = ([max(a for a, _ in spans), min(b for _, b in spans)] if spans else None)
    end = lines[-1][0]
    return {"workers": workers, "steps": steps, "population": population, "samples": samples,
            "per_worker": per_worker, "evolution_s": last_gen_t - start,
            "after_evolution_s": end - last_gen_t, "total_s": end - start,
            "steady_env_steps_per_s": rate, "steady_overlap_s": overlap}


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command", required=True)
    sub.add_parser("stamp", help="prefix each line of stdin with the wall clock")
    sp = sub.add_parser("summarise", help="per-worker generation times and steady env-steps/s")
    sp.add_argument("log", metavar="LOG", type=Path)
    sp.add_argument("sweep_dir", metavar="SWEEP_DIR", type=Path)
    sp.add_argument("workers", metavar="WORKERS", type=int)
    sp.add_argument("out", metavar="OUT.json", type=Path)
    args = p.parse_args(argv)
    if args.command == "stamp":
        stamp()
        return
    r = summarise(args.log, args.sweep_dir, args.workers)
    ov = r["steady_overlap_s"] or [float("nan")] * 2
    args.out.write_text(json.dumps(r, indent=1))
    rows = ", ".join(f"worker {i}: {w['worlds']} worlds, gens "
                     + " ".join(f"{s:.1f}" for s in w["generation_s"]) + " s"
                     for i, w in enumerate(r["per_worker"]))
    print(f"sweep with {r['workers']} worker(s): evolution {r['evolution_s']:.0f} s, "
          f"report {r['after_evolution_s']:.0f} s; {rows}; steady "
          f"{r['steady_env_steps_per_s'] / 1e6:.2f} M env-steps/s "
          f"(all workers steady from {ov[0]:.0f} to {ov[1]:.0f} s)")


if __name__ == "__main__":
    main()
