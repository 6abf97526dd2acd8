"""The run directory (docs/design.md, 'Figures and files'): what a run leaves.

    runs/<shape>-<size>/seed-<k>/
      config.toml          the resolved config (config.to_toml)
      meta.json            seed, backend, device, versions, git sha, start time, command line
      metrics.csv          one row per generation (METRIC_FIELDS), appended and flushed
      best/gen_XXXX.json   best hand of generation XXXX (genome.to_dict + fitness)
      best_genome.json     best hand so far (genome.to_dict + fitness + generation)
      population.npz       final population (active, length, height) and fitness
      plots/fitness.png    fitness curve
      plots/hand.png       picture of the best hand mid-grasp (`mjx-gripper render`, render.py)
      plots/hand.mp4       video of its grasp from lift-off through a pull test (the same;
                           hand.gif where no H.264 encoder is installed)
      best_hand.xml        standalone MJCF of the best hand (io/mjcf_export.py)
      print/               the best hand's printable parts (`mjx-gripper export`, printing.py):
        block_<s>_<d>.stl      one block piece per active block (fin, body, servo end), mm
        palm.stl               the palm with its five hinge mounts, mm
        assembly.stl           the whole hand in its open pose, mm
        assembly.png           a picture of the assembly
        parts.csv              one row per part (printing.PART_FIELDS)
      checkpoint/          state.npz + state.json (io/checkpoint.py)
      .writer              the PID of the process writing the directory now (RunDir.lock)
      robustness/          the robustness scenarios (`mjx-gripper robustness`, scenarios.py):
        <scenario>.csv         one row per group (tables.GROUP_FIELDS)
        <scenario>_trials.csv  one row per trial (tables.TRIAL_FIELDS)
        <scenario>.png         the scenario's figure (scenario_plots.py)
        summary.json           the best hand it judged (best_genome.json's record), every
                               scenario's overall counts, groups, settings and wall time

`RunDir` owns these paths: no other module spells a name of this layout, and constructing a
`RunDir` touches nothing on disk (only `start`, `resume` and the writers do).

Every file is written atomically (io/atomic.py). metrics.csv is the one append-only file: each
row goes out in one write and is fsynced; a reader drops an unfinished last line, and a resume
rewrites the file (atomically) to the checkpoint's generation. No jax import here, so the CLI can
check a run directory before it loads jax.
"""

from __future__ import annotations

import contextlib
import csv
import datetime
import fcntl
import importlib.metadata
import io
import json
import os
import shutil
import sys
from pathlib import Path
from typing import Any

from mjx_gripper.config import Config, ConfigError, load_config, to_dict, to_toml
from mjx_gripper.io import atomic

METRIC_FIELDS = (
    "generation", "best", "mean", "median", "best_ever", "mean_blocks", "best_blocks",
    "seconds", "num_unstable", "num_overflow", "best_held",
)
INT_FIELDS = ("generation", "best_blocks", "num_unstable", "num_overflow", "best_held")
# Columns absent from older runs' metrics.csv, read as these: no overflow (the flag came later);
# best_held (samples the generation's best hand held) -1, not recorded.
ADDED_FIELDS = {"num_overflow": 0, "best_held": -1}
# Settings a resumed run may change: they do not alter the evolution's numbers.
RESUMABLE_KEYS = ("ga.num_generations", "run.checkpoint_every", "run.num_threads",
                  "run.out_dir", "run.backend", "run.reuse_fitness")
RESUMABLE_SECTIONS = ("print",)  # the printed parts' dimensions do not change the evolution
VERSIONED_PACKAGES = ("jax", "jaxlib", "mujoco", "mujoco-mjx", "numpy", "warp-lang")
BEST_GENOME_FILE = "best_genome.json"  # also what marks a folder as a run directory
BEST_PREFIX = "gen_"  # best/gen_XXXX.json


class RunDirError(RuntimeError):
    """A run directory cannot be used as asked (one line saying why and what to do)."""


def default_run_dir(cfg: Config) -> Path:
    """runs/<shape>-<size>/seed-<k> under cfg.run.out_dir (found again by `grid_run_dirs`)."""
    o = cfg.object
    return Path(cfg.run.out_dir) / f"{o.shape}-{o.size}" / f"seed-{cfg.run.seed}"


def grid_run_dirs(out_dir: str | Path) -> list[RunDir]:
    """The folders `default_run_dir` places under `out_dir` (<shape>-<size>/seed-<k>), sorted;
    whether each holds a run is for the caller to check (e.g. `config_path.exists()`)."""
    return [RunDir(p) for p in sorted(Path(out_dir).glob("*-*/seed-*"))]


def find_run_dirs(root: str | Path) -> list[RunDir]:
    """Every run directory at any depth under `root` (a folder holding a best hand), sorted."""
    return [RunDir(p.parent) for p in sorted(Path(root).rglob(BEST_GENOME_FILE))]


def resume_mismatches(stored: Config, cfg: Config) -> list[str]:
    """Dotted settings that differ between a stored config and `cfg`, RESUMABLE_KEYS aside."""
    a, b = to_dict(stored), to_dict(cfg)
    return [
        f"{section}.{key}"
        for section in a
        for key in a[section]
        if section not in RESUMABLE_SECTIONS and f"{section}.{key}" not in RESUMABLE_KEYS
        and a[section][key] != b[section][key]
    ]


def format_metric(name: str, value: Any) -> str:
    """A metric as CSV text: ints as ints, floats with every digit (exact round trip)."""
    return str(int(value)) if name in INT_FIELDS else repr(float(value))


def git_sha(start: Path | None = None) -> str | None:
    """The commit checked out in the repository holding this package, read from .git; or None."""
    here = (start or Path(__file__)).resolve()
    for folder in (here, *here.parents):
        git = folder / ".git"
        if git.is_file():  # a worktree or submodule: "gitdir: <path>"
            text = git.read_text().strip()
            if not text.startswith("gitdir:"):
                return None
            git = (folder / text.partition(":")[2].strip()).resolve()
        if git.is_dir():
            return _read_head(git)
    return None


def _read_head(git: Path) -> str | None:
    try:
        head = (git / "HEAD").read_text().strip()
        if not head.startswith("ref:"):
            return head or None
        ref = head.partition(":")[2].strip()
        for base in (git, _common_dir(git)):
            if (base / ref).is_file():
                return (base / ref).read_text().strip()
            packed = base / "packed-refs"
            if packed.is_file():
                for line in packed.read_text().splitlines():
                    sha, _, name = line.partition(" ")
                    if name == ref:
                        return sha
    except OSError:
        return None
    return None


def _common_dir(git: Path) -> Path:
    common = git / "commondir"
    return (git / common.read_text().strip()).resolve() if common.is_file() else git


def make_meta(cfg: Config, backend: str, device: str, argv: list[str] | None = None,
              bit_reproducible: bool | None = None) -> dict:
    """meta.json's contents for a run starting now. `bit_reproducible`: whether a rerun of the
    seed on this backend and device gives the same bits (None: not measured)."""
    versions = {}
    for name in VERSIONED_PACKAGES:
        try:
            versions[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            versions[name] = None
    return {
        "seed": cfg.run.seed,
        "object": cfg.object.shape,
        "size": cfg.object.size,
        "backend": backend,
        "bit_reproducible": bit_reproducible,
        "device": device,
        "versions": {"python": sys.version.split()[0], **versions},
        "git_sha": git_sha(),
        "start_time": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "command": list(sys.argv if argv is None else argv),
        "resumed": [],
    }


class RunDir:
    """Paths, readers and writers of one run directory (module docstring: its layout).

    Constructing one only stores the path: nothing is read, created or checked.
    """

    def __init__(self, path: str | Path):
        self.path = Path(path)

    config_path = property(lambda self: self.path / "config.toml")
    meta_path = property(lambda self: self.path / "meta.json")
    metrics_path = property(lambda self: self.path / "metrics.csv")
    best_dir = property(lambda self: self.path / "best")
    best_genome_path = property(lambda self: self.path / BEST_GENOME_FILE)
    population_path = property(lambda self: self.path / "population.npz")
    plots_dir = property(lambda self: self.path / "plots")
    fitness_plot_path = property(lambda self: self.plots_dir / "fitness.png")
    hand_picture_path = property(lambda self: self.plots_dir / "hand.png")
    hand_video_path = property(lambda self: self.plots_dir / "hand.mp4")
    hand_xml_path = property(lambda self: self.path / "best_hand.xml")
    checkpoint_dir = property(lambda self: self.path / "checkpoint")
    robustness_dir = property(lambda self: self.path / "robustness")
    writer_path = property(lambda self: self.path / ".writer")  # PID of the lock's holder
    robustness_summary_path = property(lambda self: self.robustness_dir / "summary.json")
    print_dir = property(lambda self: self.path / "print")
    print_palm_path = property(lambda self: self.print_dir / "palm.stl")
    print_assembly_path = property(lambda self: self.print_dir / "assembly.stl")
    print_picture_path = property(lambda self: self.print_dir / "assembly.png")
    print_parts_path = property(lambda self: self.print_dir / "parts.csv")

    def print_block_path(self, slot: int, depth: int) -> Path:
        """print/block_<slot>_<depth>.stl: one block piece."""
        return self.print_dir / f"block_{slot}_{depth}.stl"

    def best_path(self, generation: int) -> Path:
        """best/gen_XXXX.json for one generation."""
        return self.best_dir / f"{BEST_PREFIX}{generation:04d}.json"

    def robustness_csv(self, scenario: str) -> Path:
        """robustness/<scenario>.csv: the scenario's table, one row per group."""
        return self.robustness_dir / f"{scenario}.csv"

    def robustness_trials_csv(self, scenario: str) -> Path:
        """robustness/<scenario>_trials.csv: the scenario's table, one row per trial."""
        return self.robustness_dir / f"{scenario}_trials.csv"

    def robustness_figure_path(self, scenario: str) -> Path:
        """robustness/<scenario>.png: the scenario's figure."""
        return self.robustness_dir / f"{scenario}.png"

    # ---------------------------------------------------------------- start and resume

    @contextlib.contextmanager
    def lock(self):
        """Holds the run directory for one writer (made if missing): a second run, or a resume,
        into a directory another run is writing gets RunDirError instead of mixing its rows in.

        The lock is an flock on the directory itself, released when the writer ends, and by
        the OS if it is killed, so a killed run leaves no stale lock. The holder's PID goes to
        `.writer` beside it, only to be named to a second writer (a stale one is overwritten)."""
        self.path.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_RDONLY)
        try:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = self._writer_pid()
                who = f"another run (PID {holder})" if holder else "another run"
                raise RunDirError(f"{self.path}: {who} is writing this run directory; "
                                  "wait for it to end, or choose another --run-dir/--out"
                                  ) from None
            mine = f"{os.getpid()}\n"
            with contextlib.suppress(OSError):  # read-only: the writes that matter will say so
                atomic.write_text(self.writer_path, mine)
            try:
                yield self
            finally:
                with contextlib.suppress(OSError):
                    if self.writer_path.read_text() == mine:
                        self.writer_path.unlink()
        finally:
            os.close(fd)  # closing the descriptor releases the lock

    def _writer_pid(self) -> int | None:
        try:
            return int(self.writer_path.read_text().strip())
        except (OSError, ValueError):
            return None

    def check_unlocked(self) -> None:
        """RunDirError if another process holds `lock()` now (asked before anything else, so
        that a second writer hears that first, not what the directory's files say)."""
        if self.path.is_dir():
            with self.lock():
                pass

    def start(self, cfg: Config, meta: dict) -> None:
        """Prepares a fresh run: clears every file of an earlier run in this directory, its
        derived results too (robustness tables, pictures: they judged another hand), then
        writes config, meta, CSV header."""
        for path in (self.config_path, self.meta_path, self.metrics_path, self.best_genome_path,
                     self.population_path, self.hand_xml_path):
            path.unlink(missing_ok=True)
        for path in (self.best_dir, self.plots_dir, self.checkpoint_dir, self.robustness_dir,
                     self.print_dir):
            shutil.rmtree(path, ignore_errors=True)
        self.path.mkdir(parents=True, exist_ok=True)
        atomic.remove_stale_temps(self.path)
        self.best_dir.mkdir()
        self.plots_dir.mkdir()
        atomic.write_text(self.config_path, to_toml(cfg))
        self.write_meta(meta)
        atomic.write_text(self.metrics_path, ",".join(METRIC_FIELDS) + "\n")

    def resume(self, generation: int, cfg: Config, argv: list[str] | None = None) -> None:
        """Rolls the run back to a checkpoint at `generation`: metrics.csv and best/ truncated,
        config.toml updated (num_generations may grow), the resume noted in meta.json."""
        for folder in (self.path, self.best_dir, self.plots_dir, self.checkpoint_dir):
            folder.mkdir(parents=True, exist_ok=True)
            atomic.remove_stale_temps(folder)
        rows = [r for r in self.read_metrics() if r["generation"] <= generation]
        self.write_metrics(rows)
        for path in self.best_dir.glob(f"{BEST_PREFIX}*.json"):
            if int(path.stem.removeprefix(BEST_PREFIX)) > generation:
                path.unlink()
        atomic.write_text(self.config_path, to_toml(cfg))
        meta = self.read_meta()
        meta.setdefault("resumed", []).append({
            "generation": generation,
            "time": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
            "command": list(sys.argv if argv is None else argv),
        })
        self.write_meta(meta)

    def read_config(self) -> Config:
        """The run's stored config.toml."""
        return load_config(self.config_path)

    def write_meta(self, meta: dict) -> None:
        """Atomically writes meta.json."""
        atomic.write_text(self.meta_path, json.dumps(meta, indent=2) + "\n")

    def read_meta(self) -> dict:
        """The run's meta.json (RunDirError if it is damaged)."""
        return read_json(self.meta_path)

    def read_best_genome(self) -> dict:
        """best_genome.json's record: the best hand (genome.to_dict), fitness, generation."""
        return read_json(self.best_genome_path)

    def read_robustness_summary(self) -> dict | None:
        """robustness/summary.json, or None if there is none."""
        path = self.robustness_summary_path
        return read_json(path) if path.exists() else None

    def current_robustness(self) -> dict | None:
        """The robustness summary if it judged the run's present best hand, else None: a
        resumed run may have found a better hand since (its tables are then stale)."""
        summary = self.read_robustness_summary()
        if summary is None or not self.best_genome_path.exists():
            return None
        return summary if same_hand(summary, self.read_best_genome()) else None

    # ---------------------------------------------------------------------- metrics

    def append_metrics(self, row: dict[str, Any]) -> None:
        """Appends one generation's row in a single write, flushed and fsynced."""
        line = ",".join(format_metric(k, row[k]) for k in METRIC_FIELDS) + "\n"
        fd = os.open(self.metrics_path, os.O_WRONLY | os.O_APPEND)
        try:
            os.write(fd, line.encode())
            os.fsync(fd)
        except OSError as e:  # a full disk: name the file (a cut line is dropped on reading)
            raise OSError(e.errno, e.strerror, str(self.metrics_path)) from e
        finally:
            os.close(fd)

    def write_metrics(self, rows: list[dict[str, Any]]) -> None:
        """Atomically rewrites metrics.csv with these rows."""
        buf = io.StringIO()
        buf.write(",".join(METRIC_FIELDS) + "\n")
        for row in rows:
            buf.write(",".join(format_metric(k, row[k]) for k in METRIC_FIELDS) + "\n")
        atomic.write_text(self.metrics_path, buf.getvalue())

    def read_metrics(self) -> list[dict[str, Any]]:
        """The rows of metrics.csv (an unfinished last line, from a kill mid-append, dropped;
        columns added since a run was written read as ADDED_FIELDS says). RunDirError if it is
        damaged."""
        if not self.metrics_path.exists():
            return []
        try:
            text = self.metrics_path.read_text()
            if text and not text.endswith("\n"):
                text = text[: text.rfind("\n") + 1]
            rows = []
            for raw in csv.DictReader(io.StringIO(text)):
                rows.append({k: _metric_value(k, raw.get(k)) for k in METRIC_FIELDS})
        except (ValueError, TypeError, UnicodeDecodeError, csv.Error) as e:
            raise damaged_file(self.metrics_path, e) from None
        return rows

    # ------------------------------------------------------------------ hands, files

    def write_best(self, generation: int, genome_dict: dict, fitness: float) -> None:
        """best/gen_XXXX.json: that generation's best hand."""
        record = {"generation": generation, "fitness": float(fitness), **genome_dict}
        atomic.write_text(self.best_path(generation), json.dumps(record, indent=2) + "\n")

    def write_best_genome(self, generation: int, genome_dict: dict, fitness: float) -> None:
        """best_genome.json: the best hand so far, with the generation it first appeared in."""
        record = {"generation": generation, "fitness": float(fitness), **genome_dict}
        atomic.write_text(self.best_genome_path, json.dumps(record, indent=2) + "\n")

    def write_population(self, arrays: dict[str, Any]) -> None:
        """population.npz: named numpy arrays (active, length, height, fitness)."""
        import numpy as np

        atomic.write_with(self.population_path, lambda fh: np.savez(fh, **arrays))

    def write_hand_xml(self, xml: str) -> None:
        """best_hand.xml."""
        atomic.write_text(self.hand_xml_path, xml)


def _metric_value(name: str, text: str | None) -> int | float:
    if text is None and name in ADDED_FIELDS:
        return ADDED_FIELDS[name]
    if text is None:
        raise ValueError(f"no {name} column")
    return int(text) if name in INT_FIELDS else float(text)


def error_text(error: BaseException) -> str:
    """'Type: first line of the message' (the type alone if it says nothing): one line."""
    first = (str(error).strip().splitlines() or [""])[0]
    return f"{type(error).__name__}: {first}" if first else type(error).__name__


def damaged_file(path: Path, error: BaseException) -> RunDirError:
    """The one line for a run-directory file that cannot be read."""
    return RunDirError(f"{path}: damaged ({error_text(error)}); restore it "
                       "from a copy, or delete the run directory and run it again")


def read_json(path: Path) -> dict:
    """A JSON object from a run-directory file (RunDirError naming it if it is damaged)."""
    try:
        data = json.loads(Path(path).read_text())
        if not isinstance(data, dict):
            raise ValueError(f"expected a JSON object, found {type(data).__name__}")
    except FileNotFoundError:
        raise
    except (OSError, ValueError, UnicodeDecodeError) as e:
        raise damaged_file(Path(path), e) from None
    return data


def same_hand(summary: dict, best: dict) -> bool:
    """Whether a robustness summary judged the hand of this best_genome.json record."""
    if "best_genome" in summary:
        return summary["best_genome"] == best
    # Written before summaries held the hand: the best hand only changes when the best fitness
    # rises, so an equal fitness is the same hand.
    return summary.get("hand_fitness") == best.get("fitness")


def check_run_dir(run_dir: RunDir, cfg: Config, resume: bool,
                  checkpoint: dict | None) -> None:
    """Raises RunDirError unless `run_dir` can be used as asked (fresh run or resume).

    Args:
      checkpoint: the run's checkpoint sidecar (io.checkpoint.read_info), None if it has none.
    """
    if not resume:
        if checkpoint is not None:
            done, total = checkpoint["generation"] + 1, checkpoint.get("num_generations", 0)
            if done < total:
                raise RunDirError(
                    f"{run_dir.path} holds an unfinished run ({done} of {total} generations): "
                    "pass --resume to continue it, or choose another --run-dir/--out "
                    "(or delete it)")
        return
    if checkpoint is None or not run_dir.config_path.exists():
        raise RunDirError(f"{run_dir.path}: no checkpoint to resume from; start the run "
                          "without --resume")
    try:
        stored = run_dir.read_config()
    except ConfigError as e:
        raise RunDirError(f"{run_dir.config_path}: {e}") from None
    diff = resume_mismatches(stored, cfg)
    if diff:
        raise RunDirError(
            f"{run_dir.path}: cannot resume with settings other than the run's own "
            f"({', '.join(diff)} differ; only {', '.join(RESUMABLE_KEYS)} may change)")
    done = checkpoint["generation"] + 1
    if cfg.ga.num_generations < done:
        raise RunDirError(
            f"{run_dir.path}: the checkpoint has {done} generations; ga.num_generations = "
            f"{cfg.ga.num_generations} must be at least that")
