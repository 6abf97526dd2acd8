"""The command line: `mjx-gripper <command> ...` or `python -m mjx_gripper ...`.

Each subcommand is one function registered in COMMANDS with `@command(name, help, add_args)`;
add a new one the same way. Every command validates its arguments and config before it imports
jax or mujoco: a bad value exits with status 2 and one line naming the field and what is allowed.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import errno
import io
import math
import shlex
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NoReturn

from mjx_gripper.backends import CHOICES as BACKEND_CHOICES
from mjx_gripper.config import (
    INT32_MAX,
    SEED_MAX,
    SHAPES,
    SIZES,
    Config,
    ConfigError,
    load_config,
    parse_sets,
    show,
    show_name,
)

EXIT_USAGE = 2
EXIT_FAULT = 1  # a file could not be read or written (fault_line)
EXIT_NOT_FINISHED = 75  # --time-limit ended the work before its end (sysexits' EX_TEMPFAIL:
# "try again later"): everything is checkpointed and the printed command continues it
THESIS_POPULATION, THESIS_GENERATIONS, THESIS_STEPS = 100, 250, 4000


@dataclasses.dataclass(frozen=True)
class Command:
    """A subcommand: its name, one-line help, argument builder and runner (returns the status)."""

    name: str
    help: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]


COMMANDS: dict[str, Command] = {}


def command(name: str, help: str, add_arguments: Callable[[argparse.ArgumentParser], None]):
    """Registers `fn(args) -> exit status` as subcommand `name`."""

    def register(fn: Callable[[argparse.Namespace], int]):
        COMMANDS[name] = Command(name, help, add_arguments, fn)
        return fn

    return register


class UsageError(Exception):
    """A bad command line; its message is the one line printed."""


class _Parser(argparse.ArgumentParser):
    """argparse that reports an error in one line (no usage block) and exits with status 2."""

    def error(self, message: str) -> NoReturn:
        # a stray word with a newline or other control character must not break the line
        if not message.isprintable():
            message = "".join(c if c.isprintable() else repr(c)[1:-1] for c in message)
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see --help)\n")


def say(line: str) -> None:
    """Prints one line of progress to stdout at once (a pipe would otherwise buffer it)."""
    print(line, flush=True)


def fail(prog: str, message: str, status: int = EXIT_USAGE) -> int:
    """Prints one error line to stderr; returns `status` (default: the usage exit status)."""
    print(f"{prog}: error: {message}", file=sys.stderr)
    return status


# what a user can do about an OSError, by errno
FAULT_ADVICE = {
    errno.ENOSPC: "the disk is full: free space, then run the command again",
    errno.EDQUOT: "the disk quota is used up: free space, then run the command again",
    errno.EROFS: "the location is read-only: choose another output folder",
    errno.EACCES: "no permission: choose another output folder, or fix its permissions",
    errno.EPERM: "no permission: choose another output folder, or fix its permissions",
    errno.ENOENT: "no such file or folder",
    errno.EISDIR: "is a folder, expected a file",
    errno.ENOTDIR: "a part of the path is a file, not a folder",
}


def fault_line(error: OSError) -> str:
    """One line for a failed read or write: the file, what went wrong, what to do."""
    line = error.strerror or str(error)
    if error.filename is not None:
        line = f"{error.filename}: {line}"
    advice = FAULT_ADVICE.get(error.errno)
    return f"{line} ({advice})" if advice else line


@contextlib.contextmanager
def quiet_imports():
    """Hides what imports print: mujoco.mjx prints 'Failed to import warp' to stdout when the
    optional warp-lang package (MJX's impl='warp', unused here) is not installed."""
    with contextlib.redirect_stdout(io.StringIO()):
        yield


# ------------------------------------------------------------------------------ evolve

# option -> config field it sets (the option's value goes through the config's validation)
EVOLVE_FIELDS = {
    "object": "object.shape", "size": "object.size", "seed": "run.seed",
    "generations": "ga.num_generations", "population": "ga.population_size",
    "backend": "run.backend", "steps": "world.num_steps", "out": "run.out_dir",
}


def _refusing_no_value(base: type[argparse.Action]) -> type[argparse.Action]:
    class Checked(base):
        def __call__(self, parser, namespace, values, option_string=None):
            if values == [] and self.nargs in (None, "+"):
                parser.error(f"argument {option_string}: expected a value, not '--'")
            super().__call__(parser, namespace, values, option_string)

    return Checked


def checked_values(p: argparse.ArgumentParser) -> None:
    """An option of `p` given `--OPTION=--` exits with one line, as one given no value does.

    argparse (Python 3.12) drops such a '--' and stores the empty list [] as the option's value,
    bypassing its type and choices: `--config=--` reached load_config as [] (a TypeError), an
    nargs='+' option got no value at all."""
    store = _refusing_no_value(argparse._StoreAction)
    p.register("action", None, store)  # add_argument without action=
    p.register("action", "store", store)
    p.register("action", "append", _refusing_no_value(argparse._AppendAction))


def int_in(lo: int, hi: int) -> Callable[[str], int]:
    """An argparse type: an integer in lo..hi, else one line saying so."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = None
        if value is None or not lo <= value <= hi:
            raise argparse.ArgumentTypeError(f"{show(text)}: expected an integer in {lo}..{hi}")
        return value

    return parse


def finite_float(text: str) -> float:
    """An argparse type: a finite number (not nan or inf)."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{show(text)}: expected a finite number")
    return value


def seconds_arg(text: str) -> float:
    """An argparse type: a positive, finite number of seconds."""
    value = finite_float(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"{show(text)}: expected a positive number of seconds")
    return value


def add_time_limit(p: argparse.ArgumentParser) -> None:
    """`--time-limit SECONDS` (evolve, sweep, reproduce)."""
    p.add_argument("--time-limit", type=seconds_arg, metavar="SECONDS",
                   help="stop at the last generation that fits in this wall time from the "
                        "command's start (a generation starts only if one as long as the last "
                        "would end in time), checkpoint, print the command that continues, and "
                        f"exit with status {EXIT_NOT_FINISHED} (not finished); for slices of a "
                        "long job under a scheduler's time limit")


def deadline_of(args: argparse.Namespace, started: float):
    """The command's runner.Deadline, `started` (time.monotonic()) + --time-limit (None
    without one)."""
    from mjx_gripper.runner import Deadline

    limit = getattr(args, "time_limit", None)
    return None if limit is None else Deadline(started + limit)


def same_command(args: argparse.Namespace) -> str:
    """This command line as typed, to run again (a sweep or a reproduction continues so)."""
    return shlex.join(["mjx-gripper", *args.argv])


def not_finished(error, command: str) -> int:
    """Reports a time limit's end (runner.TimeLimitError) with the command that continues;
    returns EXIT_NOT_FINISHED."""
    say(f"{error}")
    say(f"not finished; continue with: {command}")
    return EXIT_NOT_FINISHED


def path_arg(text: str) -> str:
    """An argparse type: a path, which no operating system lets hold a NUL character."""
    if "\0" in text:
        raise argparse.ArgumentTypeError(f"{show(text)}: a path cannot hold a NUL character")
    return text


def add_evolve_arguments(p: argparse.ArgumentParser) -> None:
    """`evolve`'s options; each that sets a config field goes through the config's validation."""
    checked_values(p)
    p.add_argument("--object", choices=SHAPES,
                   help="object to grab and lift (object.shape; default sphere)")
    p.add_argument("--size", choices=SIZES,
                   help="object size: small = 0.5 x large, medium = 0.75 x large, large = "
                        "can-like (object.size; default medium)")
    p.add_argument("--seed", metavar="K", help="random seed of the run (run.seed; default 0)")
    p.add_argument("--generations", metavar="N",
                   help="number of generations, generation 0 included (ga.num_generations; "
                        "thesis 250)")
    p.add_argument("--population", metavar="N",
                   help="hands per generation, a multiple of the number of elites "
                        "(ga.population_size; thesis 100)")
    p.add_argument("--backend", choices=BACKEND_CHOICES,
                   help="simulator: warp (MJX with MuJoCo Warp, fastest on an NVIDIA GPU, not "
                        "bit-reproducible), mjx (MJX's JAX backend), mujoco (MuJoCo C on all CPU "
                        "cores) or auto (warp on an NVIDIA GPU with warp-lang, else mjx on a "
                        "GPU, else mujoco) (run.backend)")
    p.add_argument("--steps", metavar="N",
                   help="physics steps per sample, 0.9 ms each (world.num_steps; thesis 4000)")
    p.add_argument("--config", metavar="PATH",
                   help="TOML config file (default configs/default.toml; with --resume, the "
                        "run directory's config.toml)")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   help="override any config field, e.g. --set ga.mutation_rate=0.2; "
                        "repeatable; applied after the options above")
    p.add_argument("--out", metavar="DIR",
                   help="parent folder of run directories (run.out_dir; default runs)")
    p.add_argument("--run-dir", metavar="DIR", type=path_arg,
                   help="run directory (default OUT/<object>-<size>/seed-<K>)")
    p.add_argument("--resume", action="store_true",
                   help="continue the run in the run directory from its checkpoint (more "
                        "--generations extend a finished run)")
    add_time_limit(p)


def evolve_config(args: argparse.Namespace) -> tuple[Config, Path]:
    """The validated config and run directory of `evolve`'s arguments (no jax import)."""
    from mjx_gripper.io.run_dir import RunDir, default_run_dir

    overrides: dict[str, Any] = {field: getattr(args, option)
                                 for option, field in EVOLVE_FIELDS.items()
                                 if getattr(args, option) is not None}
    overrides.update(parse_sets(args.sets))
    cfg = load_config(args.config, overrides)
    run_dir = Path(args.run_dir) if args.run_dir else default_run_dir(cfg)
    stored = RunDir(run_dir).config_path
    if args.resume and args.config is None and stored.exists():
        cfg = load_config(stored, overrides)  # the run's own settings, then the options
        run_dir = Path(args.run_dir) if args.run_dir else default_run_dir(cfg)
    return cfg, run_dir


def thesis_scale_hint(cfg: Config) -> str | None:
    """How to run the thesis's budget, if `cfg` is smaller than it."""
    if (cfg.ga.population_size >= THESIS_POPULATION
            and cfg.ga.num_generations >= THESIS_GENERATIONS
            and cfg.world.num_steps >= THESIS_STEPS):
        return None
    return (f"this is a small budget; the thesis scale, on a GPU: make evolve "
            f"OBJECT={cfg.object.shape} SIZE={cfg.object.size} "
            f"POPULATION={THESIS_POPULATION} GENERATIONS={THESIS_GENERATIONS}")


@command("evolve", "evolve hands for one object and size (writes a run directory)",
         add_evolve_arguments)
def evolve_command(args: argparse.Namespace) -> int:
    """`mjx-gripper evolve`: the GA on one object/size/seed, into a run directory."""
    prog = "mjx-gripper evolve"
    started = time.monotonic()
    try:
        cfg, run_dir = evolve_config(args)
    except (ConfigError, UsageError) as e:
        return fail(prog, str(e))

    with quiet_imports():
        import mujoco.mjx  # noqa: F401  (see quiet_imports)

        from mjx_gripper import runner
        from mjx_gripper.evaluation import Evaluator
        from mjx_gripper.evolve import best_summary
        from mjx_gripper.io import checkpoint
        from mjx_gripper.io.run_dir import RunDir, RunDirError, check_run_dir
        from mjx_gripper.samples import training_samples

    from mjx_gripper.io.atomic import check_writable

    rd = RunDir(run_dir)
    try:
        rd.check_unlocked()
        check_run_dir(rd, cfg, args.resume, checkpoint.read_info(rd.checkpoint_dir))
        check_writable(rd.path)
    except RunDirError as e:
        return fail(prog, str(e))
    except OSError as e:
        return fail(prog, fault_line(e), EXIT_FAULT)
    evaluator = Evaluator(cfg)
    ga, num_samples = cfg.ga, training_samples(cfg).num_samples
    backend = evaluator.backend
    say(f"backend {backend.name} on {backend.device}")
    if backend.reproducibility_note:
        say(backend.reproducibility_note)
    say(f"object {cfg.object.size} {cfg.object.shape}, seed {cfg.run.seed}: "
        f"{ga.population_size} hands x {num_samples} sample{'s' if num_samples > 1 else ''} x "
        + (f"{cfg.fitness.replicas} noisy replicas x " if cfg.fitness.replicas > 1 else "")
        + f"{ga.num_generations} generations, {cfg.world.num_steps} steps per sample")
    say(f"run dir {run_dir}")
    hint = thesis_scale_hint(cfg)
    if hint:
        say(hint)
    try:
        state, run_dir = runner.run(cfg, run_dir, resume=args.resume, progress=say,
                                    evaluator=evaluator, deadline=deadline_of(args, started))
    except runner.TimeLimitError as e:
        limit = f" --time-limit {args.time_limit:g}"
        return not_finished(e, f"mjx-gripper evolve --run-dir {run_dir} --resume{limit}")
    except RunDirError as e:
        return fail(prog, str(e))
    except OSError as e:  # the last checkpoint is intact (writes are atomic: io/atomic.py)
        return fail(prog, f"{fault_line(e)}; then continue with: mjx-gripper evolve "
                          f"--run-dir {run_dir} --resume", EXIT_FAULT)
    except KeyboardInterrupt:
        print(f"\ninterrupted; continue with: mjx-gripper evolve --run-dir {run_dir} --resume",
              file=sys.stderr)
        return 130
    finally:
        evaluator.close()
    say(f"run dir {run_dir}")
    say(best_summary(state))
    return 0


# ------------------------------------------- judging: robustness, sweep, report, render


def _run_dir_problem(run_dir: Path) -> str | None:
    """Why `run_dir` is not a usable run directory (no jax import), or None."""
    from mjx_gripper.io.run_dir import RunDir

    rd = RunDir(run_dir)
    for path in (rd.config_path, rd.best_genome_path):
        if not path.exists():
            return (f"{show_name(run_dir)}: no {path.name}; expected a run directory "
                    "(e.g. runs/sphere-medium/seed-0)")
    try:
        rd.read_config()
    except ConfigError as e:  # a file problem names the file already, a bad value does not
        where = show_name(rd.config_path)
        return str(e) if str(e).startswith(where) else f"{where}: {e}"
    return None


def add_robustness_arguments(p: argparse.ArgumentParser) -> None:
    from mjx_gripper.io.run_dir import RunDir
    from mjx_gripper.trials import DEFAULT_GRASP_TRIALS, DEFAULT_TRIALS, SCENARIOS

    checked_values(p)
    rd = RunDir("DIR")
    p.add_argument("--run", required=True, metavar="DIR", help="run directory whose best hand "
                   f"({rd.best_genome_path}) is tested, in its config ({rd.config_path})")
    p.add_argument("--trials", type=int_in(1, INT32_MAX), default=DEFAULT_TRIALS, metavar="N",
                   help=f"trials per angle, random angles, and sizes (default {DEFAULT_TRIALS}, "
                        "the thesis's)")
    grasp = ", ".join(f"{k} {v}" for k, v in DEFAULT_GRASP_TRIALS.items())
    p.add_argument("--grasp-trials", type=int_in(1, INT32_MAX), metavar="N",
                   help="trials per angle of the grasp tests pull and shake (default: "
                        f"{grasp}, at most --trials: a pull trial is 6 directions x the "
                        "grasp_test.pull_levels ladder, 48 worlds by default)")
    p.add_argument("--backend", choices=BACKEND_CHOICES, help="simulator (default: the run's)")
    p.add_argument("--seed", type=int_in(0, SEED_MAX), default=0, metavar="K",
                   help="noise seed (default 0)")
    p.add_argument("--scenarios", nargs="+", choices=SCENARIOS, default=list(SCENARIOS),
                   metavar="NAME", help=f"which scenarios (default all: {', '.join(SCENARIOS)})")
    p.add_argument("--steps", type=int, metavar="N",
                   help="physics steps per trial (default: the run's world.num_steps)")


@command("robustness", "test a run's best hand in the thesis's five robustness scenarios "
         "and the pull and shake grasp tests (writes RUN/robustness/)",
         add_robustness_arguments)
def robustness_command(args: argparse.Namespace) -> int:
    """`mjx-gripper robustness --run DIR`: scenarios.run_robustness."""
    from mjx_gripper.io.run_dir import RunDir

    prog = "mjx-gripper robustness"
    run_dir = Path(args.run)
    problem = _run_dir_problem(run_dir)
    if problem:
        return fail(prog, problem)
    if args.trials < 1:
        return fail(prog, f"--trials {args.trials}: must be >= 1")
    overrides = {}
    if args.steps is not None:
        try:
            load_config(RunDir(run_dir).config_path, {"world.num_steps": args.steps})
        except ConfigError as e:
            return fail(prog, str(e))
        overrides["world.num_steps"] = args.steps
    from mjx_gripper.io.atomic import check_writable

    check_writable(RunDir(run_dir).path)  # read-only: one line (main) before jax loads
    with quiet_imports():
        import mujoco.mjx  # noqa: F401  (see quiet_imports)

        from mjx_gripper.scenarios import run_robustness
    run_robustness(run_dir, trials=args.trials, backend=args.backend, seed=args.seed,
                   scenarios=args.scenarios, overrides=overrides, progress=say,
                   grasp_trials=args.grasp_trials)
    say(f"wrote {RunDir(run_dir).robustness_dir}")
    return 0


def add_sweep_arguments(p: argparse.ArgumentParser) -> None:
    from mjx_gripper.sweep import (
        DEFAULT_BUDGET,
        DEFAULT_OBJECTS,
        DEFAULT_OUT,
        DEFAULT_SEEDS,
        ENGINES,
        MAX_WORKERS,
    )

    checked_values(p)
    budget = ", ".join(f"{k}={v}" for k, v in DEFAULT_BUDGET.items())
    p.add_argument("--objects", nargs="+", choices=SHAPES, default=list(DEFAULT_OBJECTS),
                   metavar="SHAPE", help=f"objects (default {' '.join(DEFAULT_OBJECTS)}; "
                                         f"any of {', '.join(SHAPES)})")
    p.add_argument("--sizes", nargs="+", choices=SIZES, default=["medium"], metavar="SIZE",
                   help=f"sizes (default medium; any of {', '.join(SIZES)})")
    p.add_argument("--seeds", type=int, default=DEFAULT_SEEDS, metavar="N",
                   help=f"seeds 0..N-1 per object and size (default {DEFAULT_SEEDS}; thesis 10)")
    p.add_argument("--generations", metavar="N", help="ga.num_generations of every run")
    p.add_argument("--population", metavar="N", help="ga.population_size of every run")
    p.add_argument("--steps", metavar="N", help="world.num_steps of every run")
    p.add_argument("--thesis", action="store_true",
                   help="start from the thesis's budget (100 hands x 250 generations x 4000 "
                        f"steps) instead of the small default ({budget})")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   help="override any config field of every run; repeatable")
    p.add_argument("--config", metavar="PATH", help="base TOML config (default "
                                                    "configs/default.toml)")
    p.add_argument("--backend", choices=BACKEND_CHOICES, help="simulator (default: the config's)")
    p.add_argument("--robustness", type=int_in(0, INT32_MAX), default=0, metavar="TRIALS",
                   help="also run the robustness scenarios on every best hand with this many "
                        "trials (default 0: no)")
    p.add_argument("--out", default=DEFAULT_OUT, metavar="DIR",
                   help=f"sweep directory (default {DEFAULT_OUT})")
    p.add_argument("--workers", type=int_in(1, MAX_WORKERS), default=1, metavar="N",
                   help="evolve in N processes, one per visible NVIDIA GPU "
                        "(CUDA_VISIBLE_DEVICES), the runs balanced by worlds (default 1: this "
                        "process); more workers than GPUs share them and run slower")
    p.add_argument("--engine", choices=ENGINES, default="local",
                   help="local: this host's processes (--workers); ray: one Ray task per group "
                        "of runs, on a local Ray instance or a cluster (--address), retried from "
                        "its checkpoints when a worker dies (needs pip install -e '.[ray]')")
    p.add_argument("--address", metavar="ADDR",
                   help="ray: the cluster to join ('auto', HOST:6379); default RAY_ADDRESS if "
                        "set, else a new local Ray instance")
    p.add_argument("--gpus-per-task", type=float, metavar="G",
                   help="ray: GPUs per task (default 1 when the backend may use a GPU and the "
                        "cluster has one, else 0: CPU tasks)")
    p.add_argument("--cpus-per-task", type=int_in(1, MAX_WORKERS), metavar="N",
                   help="ray: CPUs per CPU task, and MuJoCo C's threads unless run.num_threads "
                        "is set (default run.num_threads, else 1)")
    p.add_argument("--max-retries", type=int_in(0, 100), default=3, metavar="N",
                   help="ray: new attempts of a task whose worker died (default 3); each "
                        "resumes its runs from their checkpoints")
    p.add_argument("--no-report", dest="report", action="store_false",
                   help="evolve only; write the report later with `mjx-gripper report --sweep "
                        "DIR`")
    add_time_limit(p)


@command("sweep", "evolve every object x size x seed into one sweep directory, then report",
         add_sweep_arguments)
def sweep_command(args: argparse.Namespace) -> int:
    """`mjx-gripper sweep`: sweep.run_sweep (finished runs are skipped, partial ones resumed)."""
    from mjx_gripper.sweep import DEFAULT_BUDGET, THESIS_BUDGET, seed_list, sweep_configs

    prog = "mjx-gripper sweep"
    started = time.monotonic()
    overrides: dict[str, Any] = dict(THESIS_BUDGET if args.thesis else DEFAULT_BUDGET)
    for option, field in (("generations", "ga.num_generations"),
                          ("population", "ga.population_size"), ("steps", "world.num_steps")):
        if getattr(args, option) is not None:
            overrides[field] = getattr(args, option)
    try:
        overrides.update(parse_sets(args.sets))
        seeds = seed_list(args.seeds)
        if args.workers < 1:
            raise UsageError(f"--workers {args.workers}: must be >= 1")
        if args.engine == "ray" and args.workers > 1:
            raise UsageError(f"--workers {args.workers} is for --engine local; Ray runs one "
                             "task per group of runs (--gpus-per-task, --cpus-per-task)")
        if args.engine != "ray" and (args.address or args.gpus_per_task is not None
                                     or args.cpus_per_task is not None):
            raise UsageError("--address, --gpus-per-task and --cpus-per-task need --engine ray")
        if args.gpus_per_task is not None and not 0 <= args.gpus_per_task <= 64:
            raise UsageError(f"--gpus-per-task {args.gpus_per_task:g}: must be in 0..64")
        if args.time_limit is not None and (args.engine != "local" or args.workers > 1):
            raise UsageError("--time-limit is for --engine local with --workers 1 (a "
                             "scheduler's job per slice)")
        sweep_configs(args.objects, args.sizes, seeds, overrides, Path(args.out), args.backend,
                      args.config)  # validates every run's config before jax loads
    except (ConfigError, UsageError, ValueError) as e:
        return fail(prog, str(e))
    with quiet_imports():
        import mujoco.mjx  # noqa: F401  (see quiet_imports)

        from mjx_gripper.io.run_dir import RunDirError
        from mjx_gripper.runner import TimeLimitError
        from mjx_gripper.sweep import SweepError, run_sweep
    ray_options = None
    try:
        if args.engine == "ray":
            from mjx_gripper.sweep_ray import RayOptions, import_ray

            import_ray()  # one line with the install command when Ray is missing
            ray_options = RayOptions(args.address, args.gpus_per_task, args.cpus_per_task,
                                     args.max_retries)
        result = run_sweep(args.objects, args.sizes, seeds, overrides, args.out, args.backend,
                           args.config, robustness_trials=args.robustness, progress=say,
                           workers=args.workers, report=args.report, engine=args.engine,
                           ray_options=ray_options, deadline=deadline_of(args, started))
    except TimeLimitError as e:
        return not_finished(e, same_command(args))
    except (SweepError, RunDirError) as e:
        return fail(prog, str(e))
    except KeyboardInterrupt:
        print(f"\ninterrupted; the same command continues the sweep in {args.out}",
              file=sys.stderr)
        return 130
    say(f"wrote {result.report}" if result.report else
        f"evolved into {args.out}; report: mjx-gripper report --sweep {args.out}")
    return 0


def add_report_arguments(p: argparse.ArgumentParser) -> None:
    checked_values(p)
    p.add_argument("--sweep", required=True, metavar="DIR", type=path_arg,
                   help="sweep directory (holding <shape>-<size>/seed-<k>/ run directories)")
    p.add_argument("--backend", choices=BACKEND_CHOICES,
                   help="simulator for judging the hands (default: each run's)")
    p.add_argument("--no-pull", dest="pull", action="store_false",
                   help="skip the pull test of the hands held in all samples (6 directions x "
                        "the grasp_test.pull_levels ladder per hand and sample)")


@command("report", "judge a sweep's best hands and write its figures and report.md",
         add_report_arguments)
def report_command(args: argparse.Namespace) -> int:
    """`mjx-gripper report --sweep DIR`: report.write_report."""
    prog = "mjx-gripper report"
    if not Path(args.sweep).is_dir():
        return fail(prog, f"{show_name(args.sweep)}: no such directory")
    from mjx_gripper.io.atomic import check_writable

    check_writable(args.sweep)  # read-only: one line (main) before jax loads
    with quiet_imports():
        import mujoco.mjx  # noqa: F401  (see quiet_imports)

        from mjx_gripper.report import write_report
    try:
        path = write_report(args.sweep, backend=args.backend, progress=say, pull=args.pull)
    except FileNotFoundError as e:
        return fail(prog, str(e))
    say(f"wrote {path}")
    return 0


def add_reproduce_arguments(p: argparse.ArgumentParser) -> None:
    from mjx_gripper.reproduce import DEFAULT_BUDGET, DEFAULT_OUT, DEFAULT_PROFILES, DEFAULT_SEEDS
    from mjx_gripper.sweep import MAX_WORKERS

    checked_values(p)
    p.add_argument("--profile", dest="profiles", action="append", metavar="SPEC",
                   help="a column of the comparison: NAME=PATH[:KEY=VALUE,...], e.g. "
                        "fixed-gap=configs/default.toml:world.gap_rule=fixed; a bare NAME (or "
                        "PATH) is configs/NAME.toml; repeatable; default: "
                        f"{' '.join(DEFAULT_PROFILES)}")
    p.add_argument("--out", default=DEFAULT_OUT, metavar="DIR",
                   help=f"output folder: DIR/<profile>/ per profile, DIR/report.md (default "
                        f"{DEFAULT_OUT})")
    p.add_argument("--objects", nargs="+", choices=SHAPES, default=list(SHAPES),
                   metavar="SHAPE", help=f"objects (default all: {' '.join(SHAPES)})")
    p.add_argument("--sizes", nargs="+", choices=SIZES, default=list(SIZES), metavar="SIZE",
                   help=f"sizes (default all: {' '.join(SIZES)})")
    p.add_argument("--seeds", type=int, default=DEFAULT_SEEDS, metavar="N",
                   help=f"seeds 0..N-1 per object and size (default {DEFAULT_SEEDS}; thesis 10)")
    p.add_argument("--population", default=DEFAULT_BUDGET["ga.population_size"], metavar="N",
                   help="hands per generation (ga.population_size; default "
                        f"{DEFAULT_BUDGET['ga.population_size']}; thesis 100)")
    p.add_argument("--generations", default=DEFAULT_BUDGET["ga.num_generations"], metavar="N",
                   help="generations (ga.num_generations; default "
                        f"{DEFAULT_BUDGET['ga.num_generations']}; thesis 250); a larger one "
                        "later extends the finished runs")
    p.add_argument("--steps", metavar="N",
                   help="world.num_steps of every run (default: the fast config's, else each "
                        "profile's)")
    p.add_argument("--fast", default=None, metavar="PATH",
                   help="TOML whose keys override every profile first, e.g. configs/fast.toml "
                        "(twice the thesis's timestep, half the time; it changes 11-23%% of the "
                        "default profile's outcome classes: benchmarks/NOTES.md section 32); "
                        "never for a profile of ODE's contacts (physics.contact_model = "
                        "ode_slip); default none: the thesis's 0.9 ms")
    p.add_argument("--no-fast", dest="fast", action="store_const", const=None,
                   help="keep each profile's own timestep (the default)")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   help="override any config field of every profile's runs (before each "
                        "profile's own overrides); repeatable")
    p.add_argument("--backend", choices=BACKEND_CHOICES,
                   help="simulator of the evolution and judging (default: the configs')")
    p.add_argument("--workers", type=int_in(1, MAX_WORKERS), default=1, metavar="N",
                   help="evolve each profile in N processes, one per visible NVIDIA GPU "
                        "(as sweep --workers; default 1)")
    add_time_limit(p)
    p.add_argument("--report-only", action="store_true",
                   help="evolve nothing: judge the runs already in DIR/<profile>/ again and "
                        "rebuild every report")


@command("reproduce", "the thesis's results table (ch. 4) side by side with one column per "
         "profile: evolve the 4 x 3 grid per profile, judge it, write OUT/report.md",
         add_reproduce_arguments)
def reproduce_command(args: argparse.Namespace) -> int:
    """`mjx-gripper reproduce`: reproduce.run_reproduce (finished runs skipped, partial resumed)."""
    from mjx_gripper import reproduce as rp
    from mjx_gripper.sweep import seed_list

    prog = "mjx-gripper reproduce"
    started = time.monotonic()
    try:
        if args.time_limit is not None and args.workers > 1:
            raise UsageError("--time-limit is for --workers 1 (a scheduler's job per slice)")
        profiles = rp.parse_profiles(args.profiles)
        sets = parse_sets(args.sets)
        if args.report_only:
            for profile in profiles:
                rp.check_profile_dir(Path(args.out) / profile.name)
        else:
            seeds = seed_list(args.seeds)
            if args.workers < 1:
                raise UsageError(f"--workers {args.workers}: must be >= 1")
            budget: dict[str, Any] = {"ga.population_size": args.population,
                                      "ga.num_generations": args.generations}
            if args.steps is not None:
                budget["world.num_steps"] = args.steps
            fast = None if args.fast is None else Path(args.fast)
            if fast is not None and not fast.exists() and args.fast == "configs/fast.toml":
                fast = rp.FAST_CONFIG  # the package's own, from any working directory
            common = rp.common_overrides(fast, budget, sets)
            # validates every run's config of every profile before jax loads
            rp.plan(profiles, args.objects, args.sizes, seeds, common, args.out, args.backend)
    except (ConfigError, UsageError, ValueError) as e:
        return fail(prog, str(e))
    with quiet_imports():
        import mujoco.mjx  # noqa: F401  (see quiet_imports)

        from mjx_gripper.io.run_dir import RunDirError
        from mjx_gripper.runner import TimeLimitError
        from mjx_gripper.sweep import SweepError
    try:
        if args.report_only:
            path = rp.run_reproduce(profiles, out_dir=args.out, backend=args.backend,
                                    report_only=True, progress=say)
        else:
            path = rp.run_reproduce(profiles, args.objects, args.sizes, seeds, common,
                                    args.out, args.backend, workers=args.workers, progress=say,
                                    deadline=deadline_of(args, started))
    except TimeLimitError as e:
        return not_finished(e, same_command(args))
    except (SweepError, RunDirError, rp.ProfileError) as e:
        return fail(prog, str(e))
    except KeyboardInterrupt:
        print(f"\ninterrupted; the same command continues in {args.out}", file=sys.stderr)
        return 130
    say(f"wrote {path}")
    return 0


def add_render_arguments(p: argparse.ArgumentParser) -> None:
    from mjx_gripper.grasp_tests import DIRECTION_NAMES
    from mjx_gripper.io.run_dir import RunDir
    from mjx_gripper.render import DEFAULT_PULL, DEFAULT_PULL_LEVEL, NO_PULL, VIDEO_FPS

    checked_values(p)
    p.add_argument("--run", required=True, metavar="DIR", help="run directory")
    p.add_argument("--out", metavar="PNG", type=path_arg,
                   help=f"picture to write (default {RunDir('DIR').hand_picture_path}; the "
                        "filmstrip goes beside it as <name>_filmstrip.png)")
    p.add_argument("--angle", type=finite_float, metavar="DEG",
                   help="object angle about x (default: training sample 0)")
    p.add_argument("--no-filmstrip", action="store_true", help="only the mid-grasp picture")
    p.add_argument("--no-picture", action="store_true", help="no picture: only the video")
    p.add_argument("--no-video", action="store_true", help="no video: only the picture(s)")
    p.add_argument("--video-out", metavar="MP4", type=path_arg,
                   help=f"video to write (default {RunDir('DIR').hand_video_path}, a GIF beside "
                        "it where imageio-ffmpeg finds no ffmpeg; a .gif name writes a GIF)")
    p.add_argument("--pull", choices=(*DIRECTION_NAMES, NO_PULL), default=DEFAULT_PULL,
                   help=f"the pull test filmed after the episode (default {DEFAULT_PULL}; a "
                        f"sideways one as --pull=-x; {NO_PULL}: the episode only)")
    p.add_argument("--pull-level", type=finite_float, default=DEFAULT_PULL_LEVEL, metavar="K",
                   help=f"the pull's peak force, x the object's weight (default "
                        f"{DEFAULT_PULL_LEVEL:g})")
    p.add_argument("--fps", type=finite_float, default=VIDEO_FPS, metavar="F",
                   help=f"video frames per second of simulated time (default {VIDEO_FPS:g}: "
                        "real time)")
    p.add_argument("--max-frames", type=int_in(1, INT32_MAX), metavar="N",
                   help="at most N video frames, spread from lift-off to the end (then it "
                        "plays faster than real time)")


@command("render", "draw a run's best hand mid-grasp (PNG) and film its grasp through a pull "
         "test (MP4; offscreen OpenGL)", add_render_arguments)
def render_command(args: argparse.Namespace) -> int:
    """`mjx-gripper render --run DIR`: render.render_run."""
    prog = "mjx-gripper render"
    if args.no_picture and args.no_video:
        return fail(prog, "--no-picture with --no-video leaves nothing to render")
    run_dir = Path(args.run)
    problem = _run_dir_problem(run_dir)
    if problem:
        return fail(prog, problem)
    from mjx_gripper.render import VideoOptions, render_run

    try:
        video = None if args.no_video else VideoOptions(args.video_out, args.pull,
                                                        args.pull_level, args.fps,
                                                        args.max_frames)
    except ValueError as e:
        return fail(prog, str(e))
    try:
        written = render_run(run_dir, args.out, filmstrip=not args.no_filmstrip,
                             angle_deg=args.angle, picture=not args.no_picture, video=video)
    except RuntimeError as e:
        print(f"{prog}: error: {e}", file=sys.stderr)
        return 1
    for path in written:
        say(f"wrote {path}")
    return 0


def add_export_arguments(p: argparse.ArgumentParser) -> None:
    from mjx_gripper.io.run_dir import RunDir

    checked_values(p)
    p.add_argument("--run", required=True, metavar="DIR",
                   help=f"run directory; the files go to {RunDir('DIR').print_dir}/")


@command("export", "the run's best hand as printable parts: an STL per block piece (fin, "
         "block, servo pocket), the palm with its five mounts, the assembled hand (STL + PNG) "
         "and parts.csv, in DIR/print/ (needs the print extra: trimesh, manifold3d)",
         add_export_arguments)
def export_command(args: argparse.Namespace) -> int:
    """`mjx-gripper export --run DIR`: printing.export_run."""
    prog = "mjx-gripper export"
    run_dir = Path(args.run)
    problem = _run_dir_problem(run_dir)
    if problem:
        return fail(prog, problem)
    from mjx_gripper.printing import PrintError, export_run, require_libraries

    try:
        require_libraries()
    except PrintError as e:
        return fail(prog, str(e), EXIT_FAULT)
    try:
        with quiet_imports():
            import mjx_gripper.scenarios  # noqa: F401 (jax, mujoco)
        export_run(run_dir, progress=say)
    except PrintError as e:
        return fail(prog, str(e), EXIT_FAULT)
    return 0


def add_bench_arguments(p: argparse.ArgumentParser) -> None:
    from mjx_gripper.bench import add_arguments

    checked_values(p)
    add_arguments(p)


@command("bench", "time the rollout per batch size against the MuJoCo C peer; --check: the "
         "backends' outcome classes against MuJoCo C; --evolve: seconds a generation; "
         "--solve: time until the best hand holds in every sample (writes "
         "benchmarks/results/<device>-*.json)", add_bench_arguments)
def bench_command(args: argparse.Namespace) -> int:
    """`mjx-gripper bench`: bench.run_bench, bench.run_check (--check), bench.run_evolve
    (--evolve) or solve_time.run_solve (--solve)."""
    prog = "mjx-gripper bench"
    from mjx_gripper.bench import options  # no jax import

    try:
        opts = options(args)
        overrides = {"object.shape": opts["object"], "object.size": opts["size"],
                     **parse_sets(args.sets)}
        cfg = load_config(overrides=overrides)
    except (ValueError, UsageError) as e:  # ConfigError is a ValueError
        return fail(prog, str(e))
    with quiet_imports():
        from mjx_gripper.bench import bench_backends, evolve_backend, run_options
    try:
        backend = (evolve_backend(args.backend) if opts["mode"] == "evolve"
                   else args.backend if opts["mode"] == "solve"
                   else ",".join(bench_backends(args.backend)))
    except ValueError as e:
        return fail(prog, str(e))
    run_options(cfg, opts, backend, out_dir=args.out, log=say)
    return 0


# -------------------------------------------------------------------------------- main


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with one subparser per registered command."""
    parser = _Parser(prog="mjx-gripper",
                     description="Evolve robot-gripper morphologies with a genetic algorithm "
                                 "on MuJoCo MJX (see README.md).")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for cmd in COMMANDS.values():
        cmd.add_arguments(sub.add_parser(cmd.name, help=cmd.help, description=cmd.help))
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Parses the command line and runs the chosen command; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)  # same_command's words
    if args.command is None:
        parser.print_help(sys.stderr)
        return EXIT_USAGE
    from mjx_gripper.io.run_dir import RunDirError

    try:
        return COMMANDS[args.command].run(args)
    except RunDirError as e:  # a damaged file or a busy run directory: one line, never a trace
        return fail(f"mjx-gripper {args.command}", str(e), EXIT_FAULT)
    except OSError as e:  # a read-only or full disk, a missing permission
        return fail(f"mjx-gripper {args.command}", fault_line(e), EXIT_FAULT)
