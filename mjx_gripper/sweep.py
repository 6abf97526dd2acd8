"""Sweeps over objects, sizes and seeds (docs/design.md, 'Figures and files';
thesis ch. 4: 4 objects x 3 sizes x 10 seeds = 120 evolved hands).

`run_sweep` evolves one run directory per (object, size, seed), `<out_dir>/<shape>-<size>/
seed-<k>/` (runner.run), building one Evaluator per (object, size) and reusing it for all that
world's seeds (and for judging), then `aggregate(out_dir)` writes the report (report.py).

Re-running a sweep continues it: a run directory that already holds a finished run with the same
settings is skipped, a partial one (a checkpoint short of the last generation, e.g. after a kill,
or a finished run asked for more generations) is resumed; one holding a run with other settings
is an error rather than being overwritten.

The default grid is small (the medium sphere and capsule, 2 seeds, `DEFAULT_BUDGET`: minutes on a
2-core CPU); `THESIS_GRID` with `THESIS_BUDGET` is the thesis's experiment (a GPU's work).

`run_sweep(workers=N)` splits the runs over N processes (`sweep_worker.py`), one per visible
NVIDIA GPU (`CUDA_VISIBLE_DEVICES`), for a machine with several (workers that share a GPU
take turns on it, which measured slower than one process: `gpu_sharing_note`). `partition`
balances them by worlds (hands x samples), cutting a large group into pieces of consecutive
runs. On MuJoCo C a run's result does not depend on which runs it is batched with
(tests/test_evolve_batch.py), so the sweep's runs are the same whatever N is; under MJX and
Warp a world's last bits depend on its batch (benchmarks/NOTES.md section 17).

`run_sweep(engine='ray')` hands each group to Ray instead (sweep_ray.py): one task per group,
on a local Ray instance or a cluster of GPU nodes, retried from its runs' checkpoints when its
worker dies.
"""

from __future__ import annotations

import dataclasses
import json
import os
import queue
import shutil
import subprocess
import sys
import threading
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

from .backends import CPU_ONLY
from .config import SEED_MAX, SHAPES, SIZES, Config, load_config, show
from .io.run_dir import RunDir, default_run_dir, resume_mismatches
from .objects import scales_at_run_time

DEFAULT_OBJECTS = ("sphere", "capsule")
DEFAULT_SIZES = ("medium",)
DEFAULT_SEEDS = 2
MAX_SEEDS = 1000  # seeds per object and size: 12,000 runs of the 4 x 3 grid; a list of
# 10**9 seeds would fill the memory before the first run
MAX_WORKERS = 1024  # processes of run_workers: far more than the GPUs of one host
DEFAULT_OUT = "runs/sweep"
# ours: a few minutes on a 2-core CPU with MuJoCo C; 2000 steps (1.8 s) leave the lift 1.4 s,
# about 7 cm, enough for the hold/drop/fail judging (2 cm thresholds).
DEFAULT_BUDGET = {"ga.population_size": 20, "ga.num_generations": 5, "world.num_steps": 2000}
THESIS_BUDGET: dict[str, Any] = {}  # configs/default.toml is the thesis's budget
THESIS_GRID = {"objects": SHAPES, "sizes": SIZES, "seeds": 10}
ENGINES = ("local", "ray")  # run_sweep(engine=...): this host's processes, or Ray tasks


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
    retries: dict[str, int] = dataclasses.field(default_factory=dict)  # engine 'ray': retried
    # attempts per group of runs (a task whose worker died), groups without retries left out


class SweepError(RuntimeError):
    """A sweep cannot continue as asked (one line saying why and what to do)."""


def seed_list(seeds: int | Iterable[int]) -> list[int]:
    """An int N means seeds 0..N-1 (N at most MAX_SEEDS); a sequence is taken as given."""
    if isinstance(seeds, int):
        if not 1 <= seeds <= MAX_SEEDS:
            raise ValueError(f"seeds = {show(seeds)}: must be in 1..{MAX_SEEDS} (seeds "
                             "0..N-1 per object and size; the thesis ran 10)")
        return list(range(seeds))
    out = [int(s) for s in seeds]
    if not out:
        raise ValueError("seeds: give at least one seed")
    return out


def sweep_configs(objects: Sequence[str], sizes: Sequence[str], seeds: Sequence[int],
                  overrides: dict[str, Any], out_dir: Path, backend: str | None,
                  config: str | Path | None = None) -> list[Config]:
    """The validated config of every run of the grid, object-major (no jax import).

    The config file is read and validated once per object and size; the other seeds of it
    differ in run.seed only, each within its range (else load_config says why)."""
    base: dict[str, Any] = {**overrides, "run.out_dir": str(out_dir)}
    if backend is not None:
        base["run.backend"] = backend
    out = []
    for shape in objects:
        for size in sizes:
            first = None
            for seed in seeds:
                if first is None or not (isinstance(seed, int) and 0 <= seed <= SEED_MAX):
                    cfg = load_config(config, {**base, "object.shape": shape,
                                               "object.size": size, "run.seed": seed})
                    first = first or cfg
                else:
                    cfg = dataclasses.replace(first, run=dataclasses.replace(first.run,
                                                                              seed=seed))
                out.append(cfg)
    return out


def run_status(run_dir: Path, cfg: Config) -> str:
    """'new', 'partial' or 'finished' for `cfg`'s run in `run_dir`; SweepError if it holds a
    run with other settings."""
    from .io import checkpoint  # jax: imported on use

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


def group_key(cfg: Config) -> tuple:
    """Runs with the same key share a compiled rollout and evolve together (runner.run_many):
    one shape; a mesh (the cylinder) also one size (its sizes are separate models)."""
    o = cfg.object
    return (o.shape, None if scales_at_run_time(o.shape) else o.size)


def run_worlds(cfg: Config) -> int:
    """Worlds one generation of the run simulates: hands x training samples x replicas."""
    from .samples import fitness_samples

    return cfg.ga.population_size * fitness_samples(cfg).num_samples


def partition(cfgs: Sequence[Config], workers: int) -> list[list[Config]]:
    """Splits runs over at most `workers` processes, balanced by worlds.

    Each group (group_key) is cut into round(group worlds / (all worlds / workers)) pieces of
    consecutive runs (at least one, at most one run each), so a piece stays one batched
    evaluation; pieces go largest first to the least loaded worker. Every worker's runs keep
    the grid's order. Empty workers are dropped.
    """
    if workers < 1:
        raise ValueError(f"workers = {workers}: must be >= 1")
    worlds = {id(c): run_worlds(c) for c in cfgs}

    def total(runs: Sequence[Config]) -> int:
        return sum(worlds[id(c)] for c in runs)

    groups: dict[tuple, list[Config]] = {}
    for cfg in cfgs:
        groups.setdefault(group_key(cfg), []).append(cfg)
    target = total(cfgs) / workers
    pieces: list[list[Config]] = []
    for runs in groups.values():
        n = min(len(runs), max(1, round(total(runs) / target)))
        bounds = [round(i * len(runs) / n) for i in range(n + 1)]
        pieces += [runs[a:b] for a, b in zip(bounds, bounds[1:], strict=False)]
    loads = [0] * workers
    assigned: list[list[Config]] = [[] for _ in range(workers)]
    for piece in sorted(pieces, key=lambda p: -total(p)):
        i = loads.index(min(loads))
        assigned[i] += piece
        loads[i] += total(piece)
    order = {id(c): k for k, c in enumerate(cfgs)}
    return [sorted(a, key=lambda c: order[id(c)]) for a in assigned if a]


def visible_gpus() -> list[str]:
    """NVIDIA GPUs a worker may be given, without importing jax (which would take one):
    CUDA_VISIBLE_DEVICES when set, else `nvidia-smi -L`'s indices, else none."""
    env = os.environ.get("CUDA_VISIBLE_DEVICES")
    if env is not None:
        return [d.strip() for d in env.split(",") if d.strip() and d.strip() != "-1"]
    if shutil.which("nvidia-smi") is None:
        return []
    try:
        out = subprocess.run(["nvidia-smi", "-L"], capture_output=True, text=True, timeout=30,
                             check=True).stdout
    except (OSError, subprocess.SubprocessError):
        return []
    return [str(i) for i, line in enumerate(ln for ln in out.splitlines()
                                            if ln.startswith("GPU "))]


def evolve_groups(cfgs: Sequence[Config], evaluators, progress: Callable[[str], None],
                  deadline=None) -> list[SweepRun]:
    """Evolves every unfinished run of `cfgs`, the runs of one group together (one batched
    evaluation per generation: on a GPU this fills the device that a single population
    leaves nearly idle); finished runs are skipped.

    `deadline` (a runner.Deadline, shared by the groups): once a group stops at it, the groups
    after it are not started, and runner.TimeLimitError lists every run left unfinished (a
    group not started: at the generations its checkpoint holds)."""
    from . import runner
    from .io import checkpoint

    done: list[SweepRun] = []
    groups: dict[tuple, list[Config]] = {}
    status: dict[int, str] = {}
    for cfg in cfgs:
        o = cfg.object
        run_dir = default_run_dir(cfg)
        status[id(cfg)] = run_status(run_dir, cfg)
        if status[id(cfg)] == "finished":
            progress(f"[{o.size} {o.shape} seed {cfg.run.seed}] finished already: {run_dir}")
            done.append(SweepRun(o.shape, o.size, cfg.run.seed, run_dir, "skipped", None))
            continue
        groups.setdefault(group_key(cfg), []).append(cfg)
    stopped: runner.TimeLimitError | None = None
    for group in groups.values():
        if stopped is not None:  # the time limit came: the rest waits for the next slice
            for c in group:
                info = checkpoint.read_info(RunDir(default_run_dir(c)).checkpoint_dir) or {}
                stopped.unfinished.append((default_run_dir(c), info.get("generation", -1) + 1,
                                           c.ga.num_generations))
            continue
        statuses = [status[id(c)] for c in group]
        progress(f"evolving {len(group)} run(s) of {group[0].object.shape} together: "
                 + ", ".join(f"{c.object.size} seed {c.run.seed} ({st})"
                             for c, st in zip(group, statuses, strict=True)))
        try:
            results = runner.run_many(group, resume=True, progress=progress,
                                      evaluator=evaluators.get(group[0]), deadline=deadline)
        except runner.TimeLimitError as e:
            stopped = e
            continue
        for c, st, (state, run_dir) in zip(group, statuses, results, strict=True):
            done.append(SweepRun(c.object.shape, c.object.size, c.run.seed, run_dir,
                                 "resumed" if st == "partial" else "new",
                                 float(state.best_fitness)))
    if stopped is not None:
        raise stopped
    return done


def run_sweep(objects: Sequence[str] = DEFAULT_OBJECTS, sizes: Sequence[str] = DEFAULT_SIZES,
              seeds: int | Iterable[int] = DEFAULT_SEEDS,
              overrides: dict[str, Any] | None = None, out_dir: str | Path = DEFAULT_OUT,
              backend: str | None = None, config: str | Path | None = None,
              robustness_trials: int = 0, report: bool = True,
              progress: Callable[[str], None] = print, workers: int = 1,
              engine: str = "local", ray_options: Any = None,
              deadline=None) -> SweepResult:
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
      workers: evolve in this many processes (run_workers), one per visible GPU; 1 = here.
        Robustness and the report run here afterwards.
      engine: 'local' (this process, or `workers` processes of this host) or 'ray' (one Ray
        task per group of runs, on a local instance or a cluster: sweep_ray.run_ray, with
        `ray_options`, a sweep_ray.RayOptions; workers must be 1).
      deadline: a runner.Deadline (`evolve_groups`; the local engine in one process only):
        runs it leaves unfinished are checkpointed and runner.TimeLimitError raised, before any
        robustness or report.
    """
    from .report import write_report
    from .scenarios import Evaluators, run_robustness

    for name, values, allowed in (("objects", objects, SHAPES), ("sizes", sizes, SIZES)):
        bad = [v for v in values if v not in allowed]
        if bad or not values:
            raise ValueError(f"{name} = {list(values)}: expected some of {', '.join(allowed)}")
    if workers < 1:
        raise ValueError(f"workers = {workers}: must be >= 1")
    if engine not in ENGINES:
        raise ValueError(f"engine = {engine!r}: expected one of {', '.join(ENGINES)}")
    if engine == "ray" and workers > 1:
        raise ValueError(f"workers = {workers}: the ray engine runs one task per group of "
                         "runs (leave workers at 1)")
    if deadline is not None and (engine != "local" or workers > 1):
        raise ValueError("a time limit is for the local engine in one process (workers = 1)")
    out_dir = Path(out_dir)
    seeds = seed_list(seeds)
    overrides = DEFAULT_BUDGET if overrides is None else overrides
    cfgs = sweep_configs(objects, sizes, seeds, overrides, out_dir, backend, config)
    # a run dir holding other settings stops the sweep here, before any work
    statuses = [run_status(default_run_dir(c), c) for c in cfgs]
    retries: dict[str, int] = {}
    if engine == "ray":
        from .sweep_ray import run_ray

        done, retries = run_ray(cfgs, statuses, overrides, out_dir, backend, config, progress,
                                ray_options)
    elif workers > 1:
        done = run_workers(cfgs, statuses, overrides, out_dir, backend, config, workers,
                           progress)
    evaluators = Evaluators(backend)
    try:
        if engine == "local" and workers == 1:
            done = evolve_groups(cfgs, evaluators, progress, deadline)
        if robustness_trials > 0:
            for r in done:
                progress(f"[{r.size} {r.shape} seed {r.seed}] robustness, "
                         f"{robustness_trials} trials")
                run_robustness(r.run_dir, trials=robustness_trials, progress=progress,
                               evaluators=evaluators)
        path = write_report(out_dir, evaluators=evaluators, progress=progress) if report else None
    finally:
        evaluators.close()
    return SweepResult(out_dir, done, path, retries)


def run_workers(cfgs: Sequence[Config], statuses: Sequence[str], overrides: dict[str, Any],
                out_dir: Path, backend: str | None, config: str | Path | None, workers: int,
                progress: Callable[[str], None]) -> list[SweepRun]:
    """Evolves `cfgs` (with their run_status) in `workers` processes (python -m
    mjx_gripper.sweep_worker PLAN.json).

    Worker i sees GPU i (CUDA_VISIBLE_DEVICES, round-robin when workers outnumber GPUs, which
    runs slower: gpu_sharing_note; worker_setting). Without a GPU the workers share the CPU's cores
    (MuJoCo C threads split between them). Their progress lines pass through as they come.
    SweepError if a worker fails (the others finish; rerunning the sweep resumes).
    """
    status = {id(c): st for c, st in zip(cfgs, statuses, strict=True)}
    todo = [c for c in cfgs if status[id(c)] != "finished"]
    plans = partition(todo, workers) if todo else []
    gpus = [] if cfgs[0].run.backend in CPU_ONLY else visible_gpus()
    if plans and not gpus:
        progress(f"{len(plans)} workers share this machine's {os.cpu_count()} CPU cores "
                 "(no NVIDIA GPU visible, or backend mujoco)")
    if plans and len(plans) > len(gpus) > 0:
        progress(gpu_sharing_note(len(plans), len(gpus)))
    plan_dir = out_dir / "workers"
    plan_dir.mkdir(parents=True, exist_ok=True)
    procs, tails = [], []
    lines: queue.Queue = queue.Queue()
    base = {**overrides, "run.out_dir": str(out_dir)}
    if backend is not None:
        base["run.backend"] = backend
    for i, plan in enumerate(plans):
        env, extra = worker_setting(i, len(plans), gpus, os.environ, overrides)
        runs = [{**base, **extra, "object.shape": c.object.shape, "object.size": c.object.size,
                 "run.seed": c.run.seed} for c in plan]
        path = plan_dir / f"worker-{i}.json"
        path.write_text(json.dumps({"config": None if config is None else str(config),
                                    "runs": runs}, indent=1))
        where = f"GPU {env['CUDA_VISIBLE_DEVICES']}" if gpus else "CPU"
        worlds = sum(run_worlds(c) for c in plan)
        progress(f"worker {i} ({where}): {len(plan)} run(s), {worlds} worlds: "
                 + ", ".join(f"{c.object.size} {c.object.shape} seed {c.run.seed}"
                             for c in plan))
        proc = subprocess.Popen([sys.executable, "-m", "mjx_gripper.sweep_worker", str(path)],
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                bufsize=1, env=env)
        procs.append(proc)
        tails.append([])
        threading.Thread(target=_pump, args=(i, proc, lines), daemon=True).start()
    try:
        open_streams = len(procs)
        while open_streams:
            i, line = lines.get()
            if line is None:
                open_streams -= 1
                continue
            tails[i] = (tails[i] + [line])[-15:]
            progress(line)
        codes = [p.wait() for p in procs]
    except BaseException:
        for p in procs:
            if p.poll() is None:
                p.terminate()
        for p in procs:
            p.wait()
        raise
    failed = [i for i, code in enumerate(codes) if code != 0]
    if failed:
        i = failed[0]
        raise SweepError(f"worker {i} of {len(procs)} exited with status {codes[i]} "
                         f"({plan_dir / f'worker-{i}.json'}); its last lines:\n"
                         + "\n".join(tails[i]) + "\nthe same command resumes the sweep")
    return finished_runs(cfgs, status)


def finished_runs(cfgs: Sequence[Config], status: dict[int, str]) -> list[SweepRun]:
    """The SweepRun of every run of `cfgs` once another process evolved them, in the grid's
    order (`status`: run_status before the sweep, by id of the config)."""
    done = []
    for c in cfgs:
        rd = default_run_dir(c)
        if status[id(c)] == "finished":
            done.append(SweepRun(c.object.shape, c.object.size, c.run.seed, rd, "skipped", None))
            continue
        best = RunDir(rd).read_best_genome()
        done.append(SweepRun(c.object.shape, c.object.size, c.run.seed, rd,
                             "resumed" if status[id(c)] == "partial" else "new",
                             float(best["fitness"])))
    return done


def gpu_sharing_note(workers: int, gpus: int) -> str:
    """The progress line of a sweep with more workers than GPUs."""
    return (f"{workers} workers share {gpus} GPU(s). Processes on one GPU take turns on it "
            "unless CUDA MPS runs: on an H100, 3 workers were 32% slower than 1 worker with "
            "all the runs, and as fast under MPS (benchmarks/NOTES.md section 16). "
            "--workers beyond the GPUs does not pay")


def worker_setting(i: int, workers: int, gpus: Sequence[str], environ, overrides: dict
                   ) -> tuple[dict[str, str], dict[str, Any]]:
    """Worker i's environment and extra config overrides: GPU i mod len(gpus) (with JAX's
    preallocation shared out among the workers on one GPU); without GPUs, a share of the
    CPU's cores for MuJoCo C's threads (unless run.num_threads is set)."""
    env = dict(environ, PYTHONUNBUFFERED="1")
    extra: dict[str, Any] = {}
    if gpus:
        env["CUDA_VISIBLE_DEVICES"] = gpus[i % len(gpus)]
        per_gpu = -(-workers // len(gpus))
        if per_gpu > 1 and "XLA_PYTHON_CLIENT_MEM_FRACTION" not in environ:
            env["XLA_PYTHON_CLIENT_MEM_FRACTION"] = f"{0.9 / per_gpu:.2f}"
    elif "run.num_threads" not in overrides:
        extra["run.num_threads"] = max(1, (os.cpu_count() or 1) // workers)
    return env, extra


def _pump(i: int, proc: subprocess.Popen, lines: queue.Queue) -> None:
    """Forwards a worker's output lines to the queue, then None when it closes."""
    assert proc.stdout is not None
    for line in proc.stdout:
        lines.put((i, line.rstrip("\n")))
    lines.put((i, None))


def aggregate(out_dir: str | Path, backend: str | None = None,
              progress: Callable[[str], None] = print) -> Path:
    """The report of a sweep directory (report.write_report): judged hands, figures,
    report.md; returns report.md's path."""
    from .report import write_report

    return write_report(out_dir, backend=backend, progress=progress)
