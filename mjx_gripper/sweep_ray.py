"""Sweeps on Ray (`mjx-gripper sweep --engine ray`; README 'Sweeps on a cluster (Ray)',
docs/design.md 'Figures and files').

The runs are split as `sweep --workers N` splits them (sweep.partition: groups of runs that
evolve together, one shape's seeds and sizes, balanced by worlds, a large group cut into pieces
of consecutive runs), N = the tasks the cluster runs at once; each piece becomes one Ray task
asking for one GPU, or for CPUs where the backend is MuJoCo C or the cluster has no GPU. The
task runs its runs as a sweep worker does (sweep_worker.run_plan): a partial run resumes from
its checkpoint, a finished one is skipped. So when a task's worker dies, Ray starts it again
(`max_retries`) and the new attempt goes on from the checkpoints the dead one left; on MuJoCo C
the runs end bit-identical to an unbroken sweep (tests/test_sweep_ray.py). Under MJX and Warp
a world's last bits depend on its batch, as with local workers (sweep.py).

The run directories are written by the tasks, wherever Ray places them: on a cluster the sweep
directory must be on a file system every node mounts at the same path (the tasks change to the
driver's working directory first, so a relative --out works). Progress lines come back through
a Ray queue (one actor, no CPU) and pass to `progress` as they arrive; every attempt sends one
'started' message, from which the driver counts the retries.

Ray is an optional dependency (`pip install -e '.[ray]'`), imported only here, on use.
"""

from __future__ import annotations

import dataclasses
import os
import signal
import socket
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from .backends import CPU_ONLY
from .config import Config
from .io.run_dir import default_run_dir
from .sweep import SweepError, SweepRun, partition, run_worlds

INSTALL = "pip install -e '.[ray]'"
# Test hook: when this variable names a file that exists, the first task to see a generation
# line removes the file and kills its own worker process (SIGKILL), as a node failure would.
KILL_ONCE_ENV = "MJX_GRIPPER_RAY_KILL_ONCE"
POLL_SECONDS = 0.2  # how often the driver drains the progress queue


@dataclasses.dataclass(frozen=True)
class RayOptions:
    """How the sweep uses Ray.

    address: a running cluster ('auto', 'HOST:6379', 'ray://HOST:10001'); None = RAY_ADDRESS
      if set, else a new local instance (shut down at the end). An instance already started in
      this process (ray.init) is used as it is and left running.
    gpus_per_task: GPUs a group's task asks for; None = 1 if the backend may use a GPU and the
      cluster has one, else 0 (CPU tasks).
    cpus_per_task: CPUs a CPU task asks for; None = run.num_threads if set, else 1. Unless
      run.num_threads is set, MuJoCo C then runs this many threads.
    max_retries: attempts after the first when a task's worker dies (Ray's max_retries).
    tasks: how many tasks the runs are split into (sweep.partition, as local workers); None =
      as many as the cluster can run at once (its GPUs / gpus_per_task, or CPUs / CPUs a task).
    """

    address: str | None = None
    gpus_per_task: float | None = None
    cpus_per_task: int | None = None
    max_retries: int = 3
    tasks: int | None = None


def import_ray():
    """The ray module, or SweepError with the install command."""
    try:
        import ray
    except ImportError:
        raise SweepError(f"--engine ray needs Ray, an optional dependency: {INSTALL}") from None
    return ray


def task_plans(pieces: Sequence[Sequence[Config]], overrides: dict[str, Any], out_dir: Path,
               backend: str | None, config: str | Path | None) -> list[dict[str, Any]]:
    """One plan (sweep_worker.run_plan's input) per piece of sweep.partition."""
    base = {**overrides, "run.out_dir": str(out_dir)}
    if backend is not None:
        base["run.backend"] = backend
    plans = []
    for i, cfgs in enumerate(pieces):
        plans.append({
            "name": f"task-{i}",
            "config": None if config is None else str(Path(config).resolve()),
            "cwd": os.getcwd(),
            "runs": [{**base, "object.shape": c.object.shape, "object.size": c.object.size,
                      "run.seed": c.run.seed} for c in cfgs],
        })
    return plans


def task_resources(cfg: Config, cluster_gpus: float, options: RayOptions,
                   overrides: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """A group's Ray resource request (num_gpus, num_cpus) and the config overrides it adds."""
    gpus = options.gpus_per_task
    if gpus is None:
        gpus = 1 if cfg.run.backend not in CPU_ONLY and cluster_gpus >= 1 else 0
    if gpus > 0:
        resources: dict[str, Any] = {"num_gpus": gpus, "num_cpus": options.cpus_per_task or 1}
        if gpus < 1 and "XLA_PYTHON_CLIENT_MEM_FRACTION" not in os.environ:
            # tasks sharing a GPU share its memory (JAX preallocates 75% otherwise)
            resources["runtime_env"] = {"env_vars": {
                "XLA_PYTHON_CLIENT_MEM_FRACTION": f"{0.9 * gpus:.2f}"}}
        return resources, {}
    cpus = options.cpus_per_task or cfg.run.num_threads or 1
    extra = {} if "run.num_threads" in overrides else {"run.num_threads": cpus}
    return {"num_gpus": 0, "num_cpus": cpus}, extra


def evolve_plan_task(plan: dict[str, Any], lines) -> str:
    """The body of a Ray task: evolves the plan's runs, sending progress lines to the
    `lines` queue; returns the plan's name."""
    from .sweep_worker import run_plan

    name = plan["name"]
    gpus = os.environ.get("CUDA_VISIBLE_DEVICES")  # Ray sets it per task
    lines.put(("started", name, f"pid {os.getpid()} on {socket.gethostname()}"
                                + (f", GPU {gpus}" if gpus else "")))
    if os.path.isdir(plan["cwd"]):
        os.chdir(plan["cwd"])
    kill_file = os.environ.get(KILL_ONCE_ENV)

    def progress(line: str) -> None:
        lines.put(("line", name, line))
        if kill_file and "] gen " in line:
            try:
                os.remove(kill_file)  # one task wins the kill
            except FileNotFoundError:
                return
            os.kill(os.getpid(), signal.SIGKILL)

    run_plan(plan, progress)
    return name


def run_ray(cfgs: Sequence[Config], statuses: Sequence[str], overrides: dict[str, Any],
            out_dir: Path, backend: str | None, config: str | Path | None,
            progress: Callable[[str], None], options: RayOptions | None = None
            ) -> tuple[list[SweepRun], dict[str, int]]:
    """Evolves `cfgs` (with their run_status) as Ray tasks, split as sweep.partition splits
    them over local workers: by default one task per GPU (or CPU slot) of the cluster.

    Returns the runs (as sweep.run_workers) and the retries per task name (attempts - 1,
    tasks without retries left out). SweepError if a task fails for good (its worker died
    more than max_retries times, or the run itself raised); the same command resumes.
    """
    from .sweep import finished_runs

    ray = import_ray()
    options = options or RayOptions()
    status = {id(c): st for c, st in zip(cfgs, statuses, strict=True)}
    todo = [c for c in cfgs if status[id(c)] != "finished"]
    for c in cfgs:
        if status[id(c)] == "finished":
            progress(f"[{c.object.size} {c.object.shape} seed {c.run.seed}] finished already: "
                     f"{default_run_dir(c)}")
    if not todo:
        return finished_runs(cfgs, status), {}
    attempts: dict[str, int] = {}
    own = not ray.is_initialized()
    if own:
        ray.init(address=options.address, include_dashboard=False,
                 log_to_driver=True, logging_level="warning")
    try:
        from ray.util.queue import Queue

        lines = Queue(actor_options={"num_cpus": 0})
        cluster = ray.cluster_resources()
        cluster_gpus, cluster_cpus = float(cluster.get("GPU", 0)), float(cluster.get("CPU", 0))
        resources, extra = task_resources(todo[0], cluster_gpus, options, overrides)
        slots = (cluster_gpus / resources["num_gpus"] if resources["num_gpus"]
                 else cluster_cpus / resources["num_cpus"])
        pieces = partition(todo, options.tasks or max(1, int(slots)))
        plans = task_plans(pieces, {**overrides, **extra}, out_dir, backend, config)
        where = (f"{resources['num_gpus']:g} GPU" if resources["num_gpus"]
                 else f"{resources['num_cpus']} CPU")
        progress(f"ray: {len(plans)} task(s) of {where} each, on a cluster of {cluster_cpus:g} "
                 f"CPU(s) and {cluster_gpus:g} GPU(s)")
        body = ray.remote(max_calls=1)(evolve_plan_task)  # a fresh process per attempt
        pending = {}
        for plan, group in zip(plans, pieces, strict=True):
            progress(f"{plan['name']}: {len(group)} run(s), "
                     f"{sum(run_worlds(c) for c in group)} worlds: "
                     + ", ".join(f"{c.object.size} {c.object.shape} seed {c.run.seed}"
                                 for c in group))
            ref = body.options(max_retries=options.max_retries, retry_exceptions=False,
                               name=f"sweep-{plan['name']}", **resources).remote(plan, lines)
            pending[ref] = plan["name"]

        def drain() -> None:
            n = lines.qsize()
            for kind, name, text in (lines.get_nowait_batch(n) if n else []):
                if kind == "started":
                    attempts[name] = attempts.get(name, 0) + 1
                    if attempts[name] > 1:
                        progress(f"{name}: attempt {attempts[name]} ({text}), resuming "
                                 "from its runs' checkpoints")
                else:
                    progress(text)

        failures = []
        while pending:
            ready, _ = ray.wait(list(pending), timeout=POLL_SECONDS)
            drain()
            for ref in ready:
                name = pending.pop(ref)
                try:
                    ray.get(ref)
                except ray.exceptions.RayError as e:
                    failures.append(f"{name}: {type(e).__name__}: "
                                    f"{str(e).strip().splitlines()[-1]}")
        drain()  # a task's puts are done (each waits for the queue) before it returns
    finally:
        if own:
            ray.shutdown()
    retries = {name: n - 1 for name, n in attempts.items() if n > 1}
    progress(f"ray: {len(plans)} task(s), " + (
        f"{sum(retries.values())} retried attempt(s): "
        + ", ".join(f"{name} {n}" for name, n in retries.items()) if retries else "no retries"))
    if failures:
        raise SweepError("; ".join(failures) + f" (after up to {options.max_retries} retries); "
                         "the same command resumes the sweep")
    return finished_runs(cfgs, status), retries
