"""Sweeps over objects, sizes and seeds (SPEC: "sweeps over seeds are driven from notebooks";
thesis ch. 4: 4 objects x 3 sizes x 10 seeds = 120 evolved hands).

`run_sweep` evolves one run directory per (object, size, seed), `<out_dir>/<shape>-<size>/
seed-<k>/` (evolve.run), building one Evaluator per (object, size) and reusing it for all that
world's seeds (and for judging), then `aggregate(out_dir)` writes the report (report.py).

Re-running a sweep continues it: a run directory that already holds a finished run with the same
settings is skipped, a partial one (a checkpoint short of the last generation, e.g. after a kill,
or a finished run asked for more generations) is resumed; one holding a run with other settings
is an error rather than being overwritten.

The default grid is small (the medium sphere and capsule, 2 seeds, `DEFAULT_BUDGET`: minutes on a
2-core CPU); `THESIS_GRID` with `THESIS_BUDGET` is the thesis's experiment (a GPU's work).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

from .config import SHAPES, SIZES, Config, load_config

DEFAULT_OBJECTS = ("sphere", "capsule")
DEFAULT_SIZES = ("medium",)
DEFAULT_SEEDS = 2
DEFAULT_OUT = "runs/sweep"
# ours: a few minutes on a 2-core CPU with MuJoCo C; 2000 steps (1.8 s) leave the lift 1.4 s,
# about 7 cm, enough for the hold/drop/fail judging (2 cm thresholds).
DEFAULT_BUDGET = {"ga.population_size": 20, "ga.num_generations": 5, "world.num_steps": 2000}
THESIS_BUDGET: dict[str, Any] = {}  # configs/default.toml is the thesis's budget
THESIS_GRID = {"objects": SHAPES, "sizes": SIZES, "seeds": 10}


@dataclasses.dataclass(frozen=True)
class SweepRun:
    shape: str
    size: str
    seed: int
    run_dir: Path
    status: str  # 'new', 'resumed' or 'skipped' (already finished)
    best_fitness: float | None  # None when skipped


@dataclasses.dataclass(frozen=True)
class SweepResult:
    out_dir: Path
    runs: list[SweepRun]
    report: Path | None  # report.md, None if report=False


class SweepError(RuntimeError):
    """A sweep cannot continue as asked (one line saying why and what to do)."""


def seed_list(seeds: int | Iterable[int]) -> list[int]:
    """An int N means seeds 0..N-1; a sequence is taken as given."""
    if isinstance(seeds, int):
        if seeds < 1:
            raise ValueError(f"seeds = {seeds}: must be >= 1")
        return list(range(seeds))
    out = [int(s) for s in seeds]
    if not out:
        raise ValueError("seeds: give at least one seed")
    return out


def sweep_configs(objects: Sequence[str], sizes: Sequence[str], seeds: Sequence[int],
                  overrides: dict[str, Any], out_dir: Path, backend: str | None,
                  config: str | Path | None = None) -> list[Config]:
    """The validated config of every run of the grid, object-major (no jax import)."""
    base: dict[str, Any] = {**overrides, "run.out_dir": str(out_dir)}
    if backend is not None:
        base["run.backend"] = backend
    return [load_config(config, {**base, "object.shape": shape, "object.size": size,
                                 "run.seed": seed})
            for shape in objects for size in sizes for seed in seeds]


def run_status(run_dir: Path, cfg: Config) -> str:
    """'new', 'partial' or 'finished' for `cfg`'s run in `run_dir`; SweepError if it holds a
    run with other settings."""
    from .io import checkpoint
    from .io.run_dir import RunDir, resume_mismatches

    rd = RunDir(run_dir)
    info = checkpoint.read_info(rd.checkpoint_dir)
    if info is None or not rd.config_path.exists():
        return "new"
    diff = resume_mismatches(rd.read_config(), cfg)
    if diff:
        raise SweepError(f"{run_dir} holds a run with other settings ({', '.join(diff)} "
                         "differ): choose another sweep --out, or delete it")
    done = info["generation"] + 1
    if done >= cfg.ga.num_generations and rd.population_path.exists():
        return "finished"
    return "partial"


def run_sweep(objects: Sequence[str] = DEFAULT_OBJECTS, sizes: Sequence[str] = DEFAULT_SIZES,
              seeds: int | Iterable[int] = DEFAULT_SEEDS,
              overrides: dict[str, Any] | None = None, out_dir: str | Path = DEFAULT_OUT,
              backend: str | None = None, config: str | Path | None = None,
              robustness_trials: int = 0, report: bool = True,
              progress: Callable[[str], None] = print) -> SweepResult:
    """Evolves every (object, size, seed) into out_dir, then writes the report.

    Args:
      objects, sizes: the grid (config.SHAPES, config.SIZES).
      seeds: N (seeds 0..N-1) or the seeds themselves.
      overrides: dotted config overrides for every run; None = DEFAULT_BUDGET, {} = the config
        file as it is (configs/default.toml: the thesis's budget).
      backend: 'warp', 'mjx', 'mujoco' or 'auto'; None = the config's run.backend.
      config: the base TOML config (default configs/default.toml).
      robustness_trials: if > 0, run the five robustness scenarios on every run's best hand
        with this many trials (scenarios.run_robustness), before the report.
      progress: called with progress lines (evolution lines are prefixed with the run).
    """
    from . import evolve
    from .report import write_report
    from .scenarios import Evaluators, run_robustness

    for name, values, allowed in (("objects", objects, SHAPES), ("sizes", sizes, SIZES)):
        bad = [v for v in values if v not in allowed]
        if bad or not values:
            raise ValueError(f"{name} = {list(values)}: expected some of {', '.join(allowed)}")
    out_dir = Path(out_dir)
    seeds = seed_list(seeds)
    cfgs = sweep_configs(objects, sizes, seeds, DEFAULT_BUDGET if overrides is None
                         else overrides, out_dir, backend, config)
    done: list[SweepRun] = []
    evaluators = Evaluators(backend)
    try:
        from .io.run_dir import default_run_dir

        # Runs that share a compiled rollout (one shape; the cylinder also one size) evolve
        # together, one batched evaluation per generation (evolve.run_many): on a GPU this
        # fills the device that a single population leaves nearly idle.
        groups: dict[tuple, list[Config]] = {}
        for cfg in cfgs:
            o = cfg.object
            run_dir = default_run_dir(cfg)
            status = run_status(run_dir, cfg)
            if status == "finished":
                progress(f"[{o.size} {o.shape} seed {cfg.run.seed}] finished already: {run_dir}")
                done.append(SweepRun(o.shape, o.size, cfg.run.seed, run_dir, "skipped", None))
                continue
            key = (o.shape, o.size if o.shape == "cylinder" else None)
            groups.setdefault(key, []).append(cfg)
        for group in groups.values():
            statuses = [run_status(default_run_dir(c), c) for c in group]
            progress(f"evolving {len(group)} run(s) of {group[0].object.shape} together: "
                     + ", ".join(f"{c.object.size} seed {c.run.seed} ({st})"
                                 for c, st in zip(group, statuses, strict=True)))
            results = evolve.run_many(group, resume=True, progress=progress,
                                      evaluator=evaluators.get(group[0]))
            for c, st, (state, run_dir) in zip(group, statuses, results, strict=True):
                done.append(SweepRun(c.object.shape, c.object.size, c.run.seed, run_dir,
                                     "resumed" if st == "partial" else "new",
                                     float(state.best_fitness)))
        if robustness_trials > 0:
            for r in done:
                progress(f"[{r.size} {r.shape} seed {r.seed}] robustness, "
                         f"{robustness_trials} trials")
                run_robustness(r.run_dir, trials=robustness_trials, progress=progress,
                               evaluators=evaluators)
        path = write_report(out_dir, evaluators=evaluators, progress=progress) if report else None
    finally:
        evaluators.close()
    return SweepResult(out_dir, done, path)


def aggregate(out_dir: str | Path, backend: str | None = None,
              progress: Callable[[str], None] = print) -> Path:
    """The report of a sweep directory (report.write_report): judged hands, figures,
    report.md; returns report.md's path."""
    from .report import write_report

    return write_report(out_dir, backend=backend, progress=progress)
