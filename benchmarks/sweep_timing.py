"""Throughput of `mjx-gripper sweep` from its progress lines (benchmarks/gpu_call_trace.sh SWEEP).

  ... | python benchmarks/sweep_timing.py stamp > LOG
      prefixes every line with the wall clock (s since the epoch) as it arrives;
  python benchmarks/sweep_timing.py summarise LOG SWEEP_DIR WORKERS OUT.json
      per worker (its runs from SWEEP_DIR/workers/worker-<i>.json, or every run with one
      worker): worlds, the time each generation finished (its runs' last 'gen k/' line) and the
      generations' durations; then the sweep's evolution time (first line to the last
      generation line), the report's time after it, and the steady throughput: every worker's
      worlds x steps over its mean duration of generations 2 and later (0 compiles, 1 still
      warms up, section 13), summed over the workers, with the span of time in which all
      workers were in those generations at once (the sum holds only where they overlap).
      Worlds are the whole populations' (hands x samples), so with run.reuse_fitness (repeated
      hands not simulated again) the rate counts the worlds a generation accounts for, not the
      ones it simulated: compare seconds a generation.
"""
from __future__ import annotations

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
        per_worker.append({"runs": len(names), "generation_end_s": ends,
                           "generation_s": durs})
    # worlds: hands x samples of a run (config.toml of one run: all runs of the sweep share it)
    from mjx_gripper.config import load_config
    from mjx_gripper.samples import training_samples
    first = next(sweep_dir.glob("*-*/seed-*/config.toml"))
    c = load_config(first)
    steps, population = c.world.num_steps, c.ga.population_size
    samples = training_samples(c).num_samples
    rate = 0.0
    spans = []
    for w in per_worker:
        w["worlds"] = w["runs"] * population * samples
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


def main(argv: list[str]) -> int:
    if argv[:1] == ["stamp"]:
        stamp()
        return 0
    if argv[:1] == ["summarise"] and len(argv) == 5:
        r = summarise(Path(argv[1]), Path(argv[2]), int(argv[3]))
        ov = r["steady_overlap_s"] or [float("nan")] * 2
        Path(argv[4]).write_text(json.dumps(r, indent=1))
        rows = ", ".join(f"worker {i}: {w['worlds']} worlds, gens "
                         + " ".join(f"{s:.1f}" for s in w["generation_s"]) + " s"
                         for i, w in enumerate(r["per_worker"]))
        print(f"sweep with {r['workers']} worker(s): evolution {r['evolution_s']:.0f} s, "
              f"report {r['after_evolution_s']:.0f} s; {rows}; steady "
              f"{r['steady_env_steps_per_s'] / 1e6:.2f} M env-steps/s "
              f"(all workers steady from {ov[0]:.0f} to {ov[1]:.0f} s)")
        return 0
    print(__doc__, file=sys.stderr)
    return 2


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
