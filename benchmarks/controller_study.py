"""Does co-evolving the controller help? Script, evolved controller and evolved controller with
the memetic refinement at equal budgets (issue: co-evolved controllers).

  python benchmarks/controller_study.py run --out DIR [--profiles default thesis]
      [--shapes capsule cylinder box sphere] [--size medium] [--seeds 0 1 2]
      [--population 20] [--generations 10] [--jobs N]
  python benchmarks/controller_study.py summarise DIR [--json OUT.json] [--figure OUT.png]

`run` evolves every (profile, method, shape, seed) on MuJoCo C (bit-reproducible), one run a
process (`--jobs` processes, one thread each), into DIR/<profile>/<method>/<shape>-<size>/
seed-<k>/ (ordinary run directories; a finished run is skipped, an interrupted one resumed).
Equal budgets: the same population, generations, samples and episode for every method, and
`run.reuse_fitness = false`, so that every generation simulates population x samples worlds
whatever the method (repeated hands would otherwise cost the script and evolved runs nothing
and the refinement's perturbations always something). Methods:

- `script`: the thesis's experiment (`controller.kind = "script"`);
- `evolved`: `controller.kind = "evolved"`;
- `evolved+refine`: the same with `refine.elites = 1` (one elite, `refine.pairs` = 4 pairs: 9
  of every generation's hands are the refinement's);
- `evolved-from-script`, `evolved-from-script+refine`: the two above with generation 0's
  controllers at the script's genes (`controller.initial = "script"`), so that the evolved
  controller starts where the script is.

`summarise` judges each run's best hand on its training samples (noise-free, MuJoCo C) and
writes per (profile, method, shape): the share of seeds whose best hand holds in all samples,
the mean and spread of the best fitness; and a figure of best-ever fitness against simulated
physics steps, one line per method (mean over seeds, shaded min..max), a panel per profile.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import csv
import json
import multiprocessing
import os
import sys
import time
from pathlib import Path

METHODS = {
    "script": {"controller.kind": "script"},
    "evolved": {"controller.kind": "evolved"},
    "evolved+refine": {"controller.kind": "evolved", "refine.elites": 1, "refine.pairs": 4},
    "evolved-from-script": {"controller.kind": "evolved", "controller.initial": "script"},
    "evolved-from-script+refine": {"controller.kind": "evolved", "controller.initial": "script",
                                   "refine.elites": 1, "refine.pairs": 4},
}
PROFILES = {"default": None, "thesis": "configs/thesis.toml"}
ROOT = Path(__file__).resolve().parent.parent


def run_config(profile: str, method: str, shape: str, size: str, seed: int, population: int,
               generations: int, methods: dict | None = None):
    """The config of one run: `methods[method]`'s overrides (default METHODS) on the budget."""
    from mjx_gripper.config import load_config

    path = PROFILES[profile]
    overrides = {"object.shape": shape, "object.size": size, "run.seed": seed,
                 "ga.population_size": population, "ga.elite_fraction": 0.1,
                 "ga.num_generations": generations, "run.backend": "mujoco",
                 "run.num_threads": 1, "run.reuse_fitness": False,
                 **(METHODS if methods is None else methods)[method]}
    return load_config(ROOT / path if path else None, overrides=overrides)


def run_dir(out: Path, profile: str, method: str, shape: str, size: str, seed: int) -> Path:
    return out / profile / method / f"{shape}-{size}" / f"seed-{seed}"


def _one(args) -> tuple[str, float]:
    out, profile, method, shape, size, seed, population, generations, methods = args
    os.environ.setdefault("JAX_PLATFORMS", "cpu")
    from mjx_gripper import runner
    from mjx_gripper.io import checkpoint
    from mjx_gripper.jax_setup import enable_compilation_cache

    enable_compilation_cache()  # the GA operators compile once per method, not once a run
    cfg = run_config(profile, method, shape, size, seed, population, generations, methods)
    path = run_dir(Path(out), profile, method, shape, size, seed)
    info = checkpoint.read_info(path / "checkpoint") if path.exists() else None
    name = f"{profile}/{method}/{shape}-{size}/seed-{seed}"
    if info is not None and info["generation"] >= generations - 1:
        return name, 0.0
    t = time.time()
    runner.run(cfg, path, resume=info is not None, progress=lambda line: None)
    return name, time.time() - t


def run_jobs(jobs: list[tuple], n_jobs: int) -> None:
    """Evolves every (out, profile, method, shape, size, seed, population, generations,
    methods) job in `n_jobs` processes, a line per finished run."""
    t0 = time.time()
    ctx = multiprocessing.get_context("spawn")  # JAX does not survive a fork
    with cf.ProcessPoolExecutor(n_jobs, mp_context=ctx) as pool:
        for i, (name, seconds) in enumerate(pool.map(_one, jobs), 1):
            print(f"[{i}/{len(jobs)}] {name}: {seconds:.0f} s  ({time.time() - t0:.0f} s in all)",
                  flush=True)


def cmd_run(a) -> int:
    jobs = [(str(a.out), p, m, s, a.size, k, a.population, a.generations, METHODS)
            for p in a.profiles for m in a.methods for s in a.shapes for k in a.seeds]
    # the slowest first (four samples), so the pool ends together; profiles in the order given
    jobs.sort(key=lambda j: (j[3] == "sphere", a.profiles.index(j[1])))
    run_jobs(jobs, a.jobs)
    return 0


def _read_metrics(path: Path) -> list[dict]:
    with open(path / "metrics.csv") as f:
        return list(csv.DictReader(f))


def cmd_summarise(a) -> int:
    import numpy as np

    from mjx_gripper.config import load_config
    from mjx_gripper.evaluation import Evaluator
    from mjx_gripper.genome import from_dict, stack
    from mjx_gripper.judging import judge
    from mjx_gripper.samples import training_samples

    out = Path(a.dir)
    rows, curves = [], {}
    for cfg_path in sorted(out.glob("*/*/*/seed-*/config.toml")):
        rd = cfg_path.parent
        profile, method, group = rd.parts[-4], rd.parts[-3], rd.parts[-2]
        cfg = load_config(cfg_path)
        best = json.loads((rd / "best_genome.json").read_text())
        metrics = _read_metrics(rd)
        samples = training_samples(cfg)
        steps_per_gen = (cfg.ga.population_size * samples.num_samples * cfg.fitness.replicas
                         * cfg.world.num_steps)
        ev = Evaluator(cfg, backend="mujoco")
        judged = judge(ev.evaluate(stack([from_dict(best)]), samples).outcome, cfg)
        ev.close()
        rows.append({"profile": profile, "method": method, "object": group,
                     "seed": cfg.run.seed, "best_fitness": float(best["fitness"]),
                     "holds_all": bool(judged.category[0] == "all"),
                     "success_rate": float(judged.success_rate[0]),
                     "generations": len(metrics), "simulated_steps": steps_per_gen * len(metrics),
                     "population": cfg.ga.population_size, "samples": samples.num_samples})
        curves.setdefault((profile, method, group), []).append(
            [float(m["best_ever"]) for m in metrics])
        print(f"{profile:8s} {method:15s} {group:16s} seed {cfg.run.seed}: best "
              f"{best['fitness']:9.1f}  holds in all samples: {rows[-1]['holds_all']}",
              flush=True)
    table = []
    for key in sorted({(r["profile"], r["method"], r["object"]) for r in rows}):
        rs = [r for r in rows if (r["profile"], r["method"], r["object"]) == key]
        f = np.array([r["best_fitness"] for r in rs])
        table.append({"profile": key[0], "method": key[1], "object": key[2], "runs": len(rs),
                      "holds_all_share": float(np.mean([r["holds_all"] for r in rs])),
                      "mean_best_fitness": float(f.mean()), "min_best_fitness": float(f.min()),
                      "max_best_fitness": float(f.max())})
    budget = {k: rows[0][k] for k in ("population", "generations", "simulated_steps")} if rows \
        else {}
    result = {"budget": budget, "runs": rows, "table": table}
    if a.json:
        Path(a.json).write_text(json.dumps(result, indent=1) + "\n")
    print(markdown(table))
    if a.figure:
        figure(curves, rows, Path(a.figure))
    return 0


def markdown(table: list[dict]) -> str:
    lines = ["| profile | object | method | runs | best holds in all samples | mean best "
             "fitness (min..max) |", "|---|---|---|---|---|---|"]
    for t in sorted(table, key=lambda t: (t["profile"], t["object"], list(METHODS).index(
            t["method"]))):
        lines.append(f"| {t['profile']} | {t['object']} | {t['method']} | {t['runs']} | "
                     f"{t['holds_all_share']:.0%} | {t['mean_best_fitness']:,.0f} "
                     f"({t['min_best_fitness']:,.0f}..{t['max_best_fitness']:,.0f}) |")
    return "\n".join(lines)


def figure(curves: dict, rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    profiles = sorted({k[0] for k in curves})
    groups = sorted({k[2] for k in curves})
    fig, axes = plt.subplots(len(profiles), len(groups), figsize=(3.2 * len(groups),
                             2.8 * len(profiles)), squeeze=False, sharex="col")
    colours = {"script": "tab:gray", "evolved": "tab:blue", "evolved+refine": "tab:orange",
               "evolved-from-script": "tab:green", "evolved-from-script+refine": "tab:red"}
    for i, p in enumerate(profiles):
        for j, g in enumerate(groups):
            ax = axes[i][j]
            per_gen = next((r["simulated_steps"] / r["generations"] for r in rows
                            if r["profile"] == p and r["object"] == g), 1.0)
            for m in METHODS:
                runs = curves.get((p, m, g))
                if not runs:
                    continue
                n = min(len(r) for r in runs)
                y = np.array([r[:n] for r in runs])
                x = (np.arange(n) + 1) * per_gen / 1e6
                ax.plot(x, y.mean(0), color=colours[m], label=m)
                ax.fill_between(x, y.min(0), y.max(0), color=colours[m], alpha=0.2)
            ax.set_title(f"{p}: {g}", fontsize=9)
            if i == len(profiles) - 1:
                ax.set_xlabel("simulated steps (millions)")
            if j == 0:
                ax.set_ylabel("best-ever fitness")
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run")
    r.add_argument("--out", type=Path, required=True)
    r.add_argument("--profiles", nargs="+", default=list(PROFILES), choices=list(PROFILES))
    r.add_argument("--methods", nargs="+", default=list(METHODS), choices=list(METHODS))
    r.add_argument("--shapes", nargs="+", default=["capsule", "cylinder", "box", "sphere"])
    r.add_argument("--size", default="medium")
    r.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    r.add_argument("--population", type=int, default=20)
    r.add_argument("--generations", type=int, default=10)
    r.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    s = sub.add_parser("summarise")
    s.add_argument("dir", type=Path)
    s.add_argument("--json", type=Path)
    s.add_argument("--figure", type=Path)
    a = parser.parse_args(argv)
    return cmd_run(a) if a.cmd == "run" else cmd_summarise(a)


if __name__ == "__main__":
    sys.exit(main())
