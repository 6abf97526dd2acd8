"""The command line (STYLE 'CLI'): `mjx-gripper <command> ...` or `python -m mjx_gripper ...`.

Each subcommand is one function registered in COMMANDS with `@command(name, help, add_args)`;
add a new one the same way. Every command validates its arguments and config before it imports
jax or mujoco: a bad value exits with status 2 and one line naming the field and what is allowed.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import io
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NoReturn

from mjx_gripper.config import BACKENDS, SHAPES, SIZES, Config, ConfigError, load_config

EXIT_USAGE = 2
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
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see --help)\n")


def say(line: str) -> None:
    """Prints one line of progress to stdout at once (a pipe would otherwise buffer it)."""
    print(line, flush=True)


def fail(prog: str, message: str) -> int:
    """Prints one error line to stderr; returns the usage exit status."""
    print(f"{prog}: error: {message}", file=sys.stderr)
    return EXIT_USAGE


@contextlib.contextmanager
def quiet_imports():
    """Hides what imports print: mujoco.mjx prints 'Failed to import warp' to stdout when the
    optional warp-lang package (MJX's impl='warp', unused here) is not installed."""
    with contextlib.redirect_stdout(io.StringIO()):
        yield


def parse_sets(items: Sequence[str]) -> dict[str, str]:
    """{'ga.population_size': '20'} from ['ga.population_size=20']; UsageError if malformed."""
    overrides = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip() or "." not in key:
            raise UsageError(f"--set {item!r}: expected SECTION.KEY=VALUE, "
                             "e.g. --set ga.population_size=20")
        overrides[key.strip()] = value.strip()
    return overrides


# ------------------------------------------------------------------------------ evolve

# option -> config field it sets (the option's value goes through the config's validation)
EVOLVE_FIELDS = {
    "object": "object.shape", "size": "object.size", "seed": "run.seed",
    "generations": "ga.num_generations", "population": "ga.population_size",
    "backend": "run.backend", "steps": "world.num_steps", "out": "run.out_dir",
}


def add_evolve_arguments(p: argparse.ArgumentParser) -> None:
    """`evolve`'s options; each that sets a config field goes through the config's validation."""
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
    p.add_argument("--backend", choices=BACKENDS,
                   help="simulator: mjx (JAX, for a GPU), mujoco (MuJoCo C on all CPU cores) "
                        "or auto (mjx when JAX has a GPU, else mujoco) (run.backend)")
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
    p.add_argument("--run-dir", metavar="DIR",
                   help="run directory (default OUT/<object>-<size>/seed-<K>)")
    p.add_argument("--resume", action="store_true",
                   help="continue the run in the run directory from its checkpoint (more "
                        "--generations extend a finished run)")


def evolve_config(args: argparse.Namespace) -> tuple[Config, Path]:
    """The validated config and run directory of `evolve`'s arguments (no jax import)."""
    from mjx_gripper.io.run_dir import default_run_dir

    overrides: dict[str, Any] = {field: getattr(args, option)
                                 for option, field in EVOLVE_FIELDS.items()
                                 if getattr(args, option) is not None}
    overrides.update(parse_sets(args.sets))
    cfg = load_config(args.config, overrides)
    run_dir = Path(args.run_dir) if args.run_dir else default_run_dir(cfg)
    stored = run_dir / "config.toml"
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
            f"POPULATION={THESIS_POPULATION} GENERATIONS={THESIS_GENERATIONS} BACKEND=mjx")


@command("evolve", "evolve hands for one object and size (writes a run directory)",
         add_evolve_arguments)
def evolve_command(args: argparse.Namespace) -> int:
    """`mjx-gripper evolve`: the GA on one object/size/seed, into a run directory."""
    prog = "mjx-gripper evolve"
    try:
        cfg, run_dir = evolve_config(args)
    except (ConfigError, UsageError) as e:
        return fail(prog, str(e))

    with quiet_imports():
        import mujoco.mjx  # noqa: F401  (see quiet_imports)

        from mjx_gripper import evolve
        from mjx_gripper.evaluation import Evaluator
        from mjx_gripper.io import checkpoint
        from mjx_gripper.io.run_dir import RunDir, RunDirError, check_run_dir
        from mjx_gripper.samples import training_samples

    rd = RunDir(run_dir)
    try:
        check_run_dir(rd, cfg, args.resume, checkpoint.read_info(rd.checkpoint_dir))
    except RunDirError as e:
        return fail(prog, str(e))
    evaluator = Evaluator(cfg)
    ga, num_samples = cfg.ga, training_samples(cfg).num_samples
    say(f"backend {evaluator.backend} on {evolve.device_name(evaluator.backend, cfg)}")
    say(f"object {cfg.object.size} {cfg.object.shape}, seed {cfg.run.seed}: "
        f"{ga.population_size} hands x {num_samples} sample{'s' if num_samples > 1 else ''} x "
        f"{ga.num_generations} generations, {cfg.world.num_steps} steps per sample")
    say(f"run dir {run_dir}")
    hint = thesis_scale_hint(cfg)
    if hint:
        say(hint)
    try:
        state, run_dir = evolve.run(cfg, run_dir, resume=args.resume, progress=say,
                                    evaluator=evaluator)
    except RunDirError as e:
        return fail(prog, str(e))
    except KeyboardInterrupt:
        print(f"\ninterrupted; continue with: mjx-gripper evolve --run-dir {run_dir} --resume",
              file=sys.stderr)
        return 130
    finally:
        evaluator.close()
    say(f"run dir {run_dir}")
    say(evolve.best_summary(state))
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
    if args.command is None:
        parser.print_help(sys.stderr)
        return EXIT_USAGE
    return COMMANDS[args.command].run(args)
