"""Run directories under faults, reuse and bad input: damaged files, a full or read-only disk,
a second writer, a replaced run's stale results, a resume's budget, a sweep inside a sweep.

Each fault must give one line naming the file and what to do, never a traceback, and lose
nothing: the last good checkpoint stays loadable."""

from __future__ import annotations

import contextlib
import errno
import io
import json
import os
import stat
import subprocess
from pathlib import Path

import jax
import numpy as np
import pytest

from mjx_gripper.cli import fault_line, main
from mjx_gripper.config import load_config
from mjx_gripper.genome import random_genome, to_dict
from mjx_gripper.io import atomic, checkpoint
from mjx_gripper.io.run_dir import RunDir, RunDirError, make_meta
from mjx_gripper.report import (
    budget,
    find_runs,
    report_markdown,
    robustness_tables,
    stale_robustness,
)
from mjx_gripper.tables import _csv_value, group_order
from mjx_gripper.trials import random_angle_trials

REPO = Path(__file__).resolve().parent.parent
TINY = ["--backend", "mujoco", "--population", "10", "--steps", "200",
        "--set", "ga.elite_fraction=0.2"]


def cli_here(*args: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(list(args))
    return code, out.getvalue(), err.getvalue()


def one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


def fake_run(path: Path, seed: int = 0, overrides: dict | None = None) -> RunDir:
    """A finished-looking run directory without simulating: config, meta, metrics, best hand."""
    cfg = load_config(overrides={"run.seed": seed, **(overrides or {})})
    rd = RunDir(path)
    rd.start(cfg, make_meta(cfg, "mujoco", "cpu"))
    hand = to_dict(random_genome(jax.random.key(seed), cfg))
    for g in range(cfg.ga.num_generations):
        rd.append_metrics({"generation": g, "best": 1.0, "mean": 0.5, "median": 0.5,
                           "best_ever": 1.0, "mean_blocks": 3.0, "best_blocks": 3,
                           "seconds": 0.1, "num_unstable": 0, "num_overflow": 0,
                           "best_held": 0})
    rd.write_best_genome(0, hand, 1.0)
    return rd


def fake_robustness(rd: RunDir) -> None:
    """Robustness tables and a summary that judged the run's present best hand."""
    rd.robustness_dir.mkdir(exist_ok=True)
    rd.robustness_csv("angles").write_text(
        "scenario,group,shape,size,trials,hold\nangles,0,sphere,medium,4,4\n")
    summary = {"hand_fitness": 1.0, "best_genome": rd.read_best_genome(),
               "scenarios": {"angles": {"trials": 4}}}
    rd.robustness_summary_path.write_text(json.dumps(summary))


# ------------------------------------------------------------ 1. one writer per directory

def test_a_second_evolve_hears_of_the_writer_first(finished_run, tmp_path):
    rd = _copy(finished_run, tmp_path / "run")
    with rd.lock():
        for extra in ([], ["--resume", "--generations", "3"]):
            code, _, err = cli_here("evolve", *TINY, "--generations", "2", "--run-dir",
                                    str(rd.path), *extra)
            line = one_line(err)
            assert code == 2 and f"another run (PID {os.getpid()}) is writing" in line


def test_robustness_and_render_refuse_a_directory_another_writer_holds(tmp_path):
    from mjx_gripper.render import render_run
    from mjx_gripper.scenarios import run_robustness

    rd = fake_run(tmp_path / "run", overrides={"ga.num_generations": 2})
    with rd.lock():
        with pytest.raises(RunDirError, match=r"another run \(PID \d+\) is writing"):
            run_robustness(rd.path, trials=1)
        with pytest.raises(RunDirError, match=r"another run \(PID \d+\) is writing"):
            render_run(rd.path)
    assert not rd.writer_path.exists()  # the holder's PID goes with the lock


# ---------------------------------------------- 2. replacing a run replaces all of it

def test_a_fresh_run_clears_the_earlier_runs_derived_results(tmp_path):
    rd = fake_run(tmp_path / "run", overrides={"ga.num_generations": 2})
    fake_robustness(rd)
    rd.hand_picture_path.write_bytes(b"png")
    fake_run(rd.path, overrides={"ga.num_generations": 2, "ga.population_size": 20})
    assert not rd.robustness_dir.exists()
    assert not rd.hand_picture_path.exists()


def test_robustness_of_an_earlier_best_hand_is_left_out_of_the_report(tmp_path):
    sweep = tmp_path / "sweep"
    current = fake_run(sweep / "sphere-medium" / "seed-0", overrides={"ga.num_generations": 2})
    fake_robustness(current)
    old = fake_run(sweep / "sphere-medium" / "seed-1", seed=1,
                   overrides={"ga.num_generations": 2})
    fake_robustness(old)
    # a resume found a better hand: the tables judged the one before it
    old.write_best_genome(1, to_dict(random_genome(jax.random.key(9), current.read_config())),
                          2.0)
    runs = find_runs(sweep)
    assert [r.seed for r in runs] == [0, 1]
    tables = robustness_tables(runs)
    assert [row["seed"] for row in tables["angles"]] == [0]
    assert [r.seed for r in stale_robustness(runs)] == [1]


# -------------------------------------------------------- 3. damaged checkpoint files

def _checkpointed_run(tmp_path: Path) -> RunDir:
    rd = RunDir(tmp_path / "run")
    code, _, err = cli_here("evolve", *TINY, "--generations", "2", "--run-dir", str(rd.path))
    assert code == 0, err
    return rd


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory) -> dict[Path, bytes]:
    """A tiny finished run's files (MuJoCo C), to damage copies of."""
    rd = _checkpointed_run(tmp_path_factory.mktemp("finished"))
    return {p.relative_to(rd.path): p.read_bytes() for p in rd.path.rglob("*") if p.is_file()}


def _copy(files: dict[Path, bytes], to: Path) -> RunDir:
    for rel, data in files.items():
        (to / rel).parent.mkdir(parents=True, exist_ok=True)
        (to / rel).write_bytes(data)
    return RunDir(to)


DAMAGE = {
    "truncated npz": ("state.npz", lambda b: b[: len(b) // 2]),
    "empty npz": ("state.npz", lambda b: b""),
    "garbage npz": ("state.npz", lambda b: b"\x80\x04not a zip at all" * 8),
    "flipped npz byte": ("state.npz", lambda b: b[:200] + bytes([b[200] ^ 0xFF]) + b[201:]),
    "truncated sidecar": ("state.json", lambda b: b[: len(b) // 2]),
    "sidecar not an object": ("state.json", lambda b: b"[1, 2]"),
}


@pytest.mark.parametrize("damage", list(DAMAGE))
@pytest.mark.parametrize("resume", [True, False], ids=["resume", "fresh"])
def test_a_damaged_checkpoint_is_one_line_naming_it(finished_run, tmp_path, damage, resume):
    rd = _copy(finished_run, tmp_path / "run")
    name, corrupt = DAMAGE[damage]
    path = rd.checkpoint_dir / name
    path.write_bytes(corrupt(path.read_bytes()))
    extra = ["--resume", "--generations", "3"] if resume else []
    code, _, err = cli_here("evolve", *TINY, "--generations", "2", "--run-dir", str(rd.path),
                            *extra)
    if not resume and damage == "flipped npz byte":
        # the generation still reads (another member's byte): a finished run, replaced
        assert code == 0, err
        return
    line = one_line(err)
    assert code != 0
    assert str(path) in line and "damaged checkpoint" in line and "delete" in line
    assert "pickle" not in line  # np.load's advice to load it unsafely misleads


@pytest.mark.parametrize("name", ["meta.json", "metrics.csv", "best_genome.json"])
def test_other_damaged_run_files_are_one_line_naming_them(finished_run, tmp_path, name):
    rd = _copy(finished_run, tmp_path / "run")
    (rd.path / name).write_bytes(b"\xff\xfe{garbage,\n1,2\n")
    command = (["evolve", *TINY, "--generations", "3", "--run-dir", str(rd.path), "--resume"]
               if name != "best_genome.json" else ["robustness", "--run", str(rd.path)])
    code, _, err = cli_here(*command)
    assert code != 0
    assert str(rd.path / name) in one_line(err)


# ---------------------------------------------------- 4. a full or read-only disk

def test_a_full_disk_mid_run_is_one_line_and_keeps_the_last_checkpoint(tmp_path, monkeypatch):
    rd = RunDir(tmp_path / "run")
    real = atomic.write_bytes
    calls = []

    def fill_up(path, data):  # the second checkpoint's npz: half written, then the disk is full
        calls.append(Path(path).name)
        if calls.count(checkpoint.STATE_FILE) == 2 and Path(path).name == checkpoint.STATE_FILE:
            def half(fh):
                fh.write(data[: len(data) // 2])
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))  # as a write: no name
            return atomic.write_with(path, half)
        return real(path, data)

    monkeypatch.setattr(checkpoint.atomic, "write_bytes", fill_up)
    code, _, err = cli_here("evolve", *TINY, "--generations", "3", "--run-dir", str(rd.path))
    line = one_line(err)
    assert code == 1
    assert "No space left on device" in line and "disk is full" in line and "--resume" in line
    assert str(rd.checkpoint_dir / checkpoint.STATE_FILE) in line
    assert not list(rd.checkpoint_dir.glob(atomic.TMP_PREFIX + "*"))  # no half file left
    state, _ = checkpoint.load(rd.checkpoint_dir)  # the last good one, intact
    assert state.generation == 0
    monkeypatch.setattr(checkpoint.atomic, "write_bytes", real)
    code, out, err = cli_here("evolve", "--run-dir", str(rd.path), "--resume")
    assert code == 0, err
    assert [r["generation"] for r in rd.read_metrics()] == [0, 1, 2]


@pytest.mark.parametrize("command", ["evolve", "robustness", "report", "render"])
def test_a_read_only_location_is_one_line_before_any_work(finished_run, tmp_path, monkeypatch,
                                                           command):
    rd = _copy(finished_run, tmp_path / "sphere-medium" / "seed-0")

    def read_only(directory):
        raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(directory))

    monkeypatch.setattr(atomic, "check_writable", read_only)
    args = {"evolve": ["evolve", *TINY, "--run-dir", str(tmp_path / "new")],
            "robustness": ["robustness", "--run", str(rd.path)],
            "report": ["report", "--sweep", str(tmp_path)],
            "render": ["render", "--run", str(rd.path)]}[command]
    code, _, err = cli_here(*args)
    line = one_line(err)
    assert code == 1
    assert "Read-only file system" in line and "choose another output folder" in line
    assert "rendering" not in line and "MUJOCO_GL" not in line  # not blamed on the renderer


def test_fault_lines_name_the_file_and_the_remedy():
    e = OSError(errno.ENOSPC, "No space left on device", "/runs/x/metrics.csv")
    assert fault_line(e) == ("/runs/x/metrics.csv: No space left on device (the disk is full: "
                             "free space, then run the command again)")
    assert fault_line(OSError(errno.EIO, "Input/output error")) == "Input/output error"


# -------------------------------------------------- 5. a resume keeps its own budget

def _make_dry(*args: str) -> str:
    out = subprocess.run(["make", "-n", "--no-print-directory", "evolve", *args], cwd=REPO,
                         capture_output=True, text=True, check=True).stdout
    (line,) = [x for x in out.splitlines() if "mjx-gripper evolve" in x]
    return line


def test_make_evolve_resume_passes_only_what_the_user_gave():
    assert "--generations 20" in _make_dry() and "--population 50" in _make_dry()
    resumed = _make_dry("ARGS=--resume")
    assert "--generations" not in resumed and "--population" not in resumed
    assert "--backend" not in resumed
    assert "--generations 40" in _make_dry("ARGS=--resume", "GENERATIONS=40")


# ---------------------------------------- 6. the report of a folder holding a sweep

def test_report_counts_each_run_once_and_flags_mixed_budgets(tmp_path):
    runs_dir = tmp_path / "runs"
    fake_run(runs_dir / "sphere-medium" / "seed-0", overrides={"ga.num_generations": 12})
    fake_run(runs_dir / "sphere-medium" / "seed-1", seed=1, overrides={"ga.num_generations": 5})
    for seed in (0, 1):  # a sweep inside runs/: not the same runs
        fake_run(runs_dir / "sweep" / "sphere-medium" / f"seed-{seed}", seed=seed,
                 overrides={"ga.num_generations": 5})
    runs = find_runs(runs_dir)
    assert [(r.seed, budget(r.cfg)[1]) for r in runs] == [(0, 12), (1, 5)]
    hands = [{"shape": r.shape, "size": r.size, "seed": r.seed, "hand": "h", "fitness": 1.0,
              "num_blocks": 3, "credit": 1.0, "category": "all", "outcomes": "hold"}
             for r in runs]
    text = report_markdown(runs_dir, runs, hands, {}, [])
    assert "**Mixed budgets**" in text
    assert "12 generations" in text and "5 generations" in text
    table = [x for x in text.splitlines() if x.startswith("| sphere") or x.startswith("| Sphere")]
    assert sum("generations" in x for x in table) == 2  # one row per budget, never pooled
    assert "Mixed budgets" not in report_markdown(runs_dir, runs[:1], hands[:1], {}, [])


def test_report_of_a_folder_without_runs_points_at_the_sweeps_inside_it(tmp_path):
    fake_run(tmp_path / "runs" / "sweep" / "box-large" / "seed-0",
             overrides={"object.shape": "box", "object.size": "large"})
    code, _, err = cli_here("report", "--sweep", str(tmp_path / "runs"))
    assert code != 0
    assert str(tmp_path / "runs" / "sweep") in one_line(err)


# ------------------------------------------------------------------- 7. small items

def test_tables_write_numpy_numbers_as_plain_numbers():
    assert _csv_value(np.float64(0.25)) == "0.25"
    assert _csv_value(np.float32(0.5)) == "0.5"
    assert _csv_value(np.int64(3)) == 3
    assert _csv_value(np.bool_(True)) is True


def test_random_angle_groups_come_in_angle_order():
    cfg = load_config(overrides={"object.shape": "capsule"})
    (ts,) = random_angle_trials(cfg, trials=60)
    order = group_order(ts)
    assert order == sorted(order) and len(order) > 3
    assert all(type(v) is float for cols in ts.group_columns.values() for v in cols.values())


def test_written_files_are_readable_by_others(tmp_path):
    old = os.umask(0o022)
    try:
        path = atomic.write_text(tmp_path / "x.txt", "hi")
    finally:
        os.umask(old)
    assert stat.S_IMODE(path.stat().st_mode) == 0o644
