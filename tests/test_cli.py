"""The command line end to end (cli.py): `python -m mjx_gripper evolve` on a tiny budget."""

from __future__ import annotations

import contextlib
import io
import json
import os
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest
from cli_probe import PROBE

from mjx_gripper.cli import COMMANDS, build_parser
from mjx_gripper.config import load_config
from mjx_gripper.io.run_dir import METRIC_FIELDS, RunDir

REPO = Path(__file__).resolve().parent.parent
TINY = ["--backend", "mujoco", "--population", "10", "--steps", "200",
        "--set", "ga.elite_fraction=0.2"]
EVOLVE_OPTIONS = ["--object", "--size", "--seed", "--generations", "--population", "--backend",
                  "--steps", "--config", "--set", "--out", "--run-dir", "--resume"]


def cli(*args: str, cwd: Path, probe: bool = False) -> subprocess.CompletedProcess:
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}
    head = ["-c", PROBE] if probe else ["-m", "mjx_gripper"]
    return subprocess.run([sys.executable, *head, *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=300)


def cli_here(*args: str) -> subprocess.CompletedProcess:
    """`mjx-gripper ARGS` in this process (jax is loaded already): the same main() without a
    new interpreter's start-up."""
    from mjx_gripper.cli import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(list(args))
    return subprocess.CompletedProcess(args, code, out.getvalue(), err.getvalue())


def without_seconds(rows):
    return [{k: v for k, v in r.items() if k != "seconds"} for r in rows]


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory):
    """One 3-generation CLI run, then resumed to 5 by `python -m mjx_gripper` (the entry point,
    in a process of its own); and an uninterrupted 5-generation run."""
    root = tmp_path_factory.mktemp("cli")
    run_dir = root / "run"
    first = cli_here("evolve", *TINY, "--generations", "3", "--seed", "2", "--run-dir",
                     str(run_dir))
    snapshot = {p.relative_to(run_dir): p.read_bytes() for p in run_dir.rglob("*")
                if p.is_file()}
    # no other options: the run's own config.toml is the base of a resume
    resumed = cli("evolve", "--generations", "5", "--run-dir", str(run_dir), "--resume",
                  cwd=root)
    full = cli_here("evolve", *TINY, "--generations", "5", "--seed", "2", "--out",
                    str(root / "out"))
    return {"root": root, "run_dir": run_dir, "first": first, "snapshot": snapshot,
            "resumed": resumed, "full": full}


def test_evolve_writes_every_run_file(cli_run):
    first, snapshot = cli_run["first"], cli_run["snapshot"]
    assert first.returncode == 0, first.stderr
    files = {str(p) for p in snapshot}
    expected = {"config.toml", "meta.json", "metrics.csv", "best_genome.json", "population.npz",
                "plots/fitness.png", "best_hand.xml", "checkpoint/state.npz",
                "checkpoint/state.json", *(f"best/gen_{g:04d}.json" for g in range(3))}
    assert files == expected
    assert snapshot[Path("plots/fitness.png")].startswith(b"\x89PNG\r\n\x1a\n")
    out = first.stdout
    assert "backend mujoco on cpu" in out
    assert "10 hands x 1 sample x 3 generations, 200 steps per sample" in out
    assert f"run dir {cli_run['run_dir']}" in out
    assert "make evolve OBJECT=sphere SIZE=medium POPULATION=100 GENERATIONS=250" in out
    assert [line.split()[1] for line in out.splitlines() if line.startswith("gen ")] == [
        "0/3", "1/3", "2/3"]
    assert "best fitness" in out.splitlines()[-1]


def test_run_files_hold_what_they_should(cli_run, tmp_path):
    snapshot = cli_run["snapshot"]
    (tmp_path / "config.toml").write_bytes(snapshot[Path("config.toml")])
    cfg = load_config(tmp_path / "config.toml")
    assert (cfg.ga.population_size, cfg.ga.num_generations, cfg.world.num_steps) == (10, 3, 200)
    assert (cfg.run.seed, cfg.run.backend, cfg.ga.elite_fraction) == (2, "mujoco", 0.2)
    meta = json.loads(snapshot[Path("meta.json")])
    assert meta["seed"] == 2 and meta["backend"] == "mujoco" and meta["device"].startswith("cpu")
    assert set(meta["versions"]) >= {"jax", "mujoco", "mujoco-mjx", "numpy"}
    assert meta["bit_reproducible"] is True  # MuJoCo C: the same bits on a rerun
    assert meta["command"] and meta["start_time"]
    header, *lines = snapshot[Path("metrics.csv")].decode().splitlines()
    assert header.split(",") == list(METRIC_FIELDS) and len(lines) == 3
    best = json.loads(snapshot[Path("best_genome.json")])
    last = dict(zip(METRIC_FIELDS, lines[-1].split(","), strict=True))
    assert best["fitness"] == float(last["best_ever"])
    (tmp_path / "population.npz").write_bytes(snapshot[Path("population.npz")])
    with np.load(tmp_path / "population.npz") as pop:
        assert pop["active"].shape == (10, 5, 3) and pop["fitness"].shape == (10,)
        assert float(pop["fitness"].max()) <= best["fitness"]
    model = mujoco.MjModel.from_xml_string(snapshot[Path("best_hand.xml")].decode())
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) for b in range(model.nbody)]
    assert sum(n.startswith("block_") for n in names) == best["num_blocks"]
    for g in range(3):
        record = json.loads(snapshot[Path(f"best/gen_{g:04d}.json")])
        assert record["generation"] == g and len(record["fingers"]) == 5


def test_resume_continues_to_the_uninterrupted_result(cli_run):
    resumed, full = cli_run["resumed"], cli_run["full"]
    assert resumed.returncode == 0, resumed.stderr
    assert full.returncode == 0, full.stderr
    assert f"resuming {cli_run['run_dir']} after generation 2" in resumed.stdout
    rd = RunDir(cli_run["run_dir"])
    full_rd = RunDir(cli_run["root"] / "out" / "sphere-medium" / "seed-2")
    assert [r["generation"] for r in rd.read_metrics()] == [0, 1, 2, 3, 4]
    assert without_seconds(rd.read_metrics()) == without_seconds(full_rd.read_metrics())
    assert rd.best_genome_path.read_text() == full_rd.best_genome_path.read_text()
    assert resumed.stdout.splitlines()[-1] == full.stdout.splitlines()[-1]


def test_fresh_run_into_an_unfinished_run_is_refused(tmp_path):
    run_dir = RunDir(tmp_path / "run")
    run_dir.checkpoint_dir.mkdir(parents=True)
    (run_dir.checkpoint_dir / "state.json").write_text(json.dumps(
        {"generation": 4, "num_generations": 250}))
    # read_info trusts only a complete npz; write a minimal one with the generation
    np.savez(run_dir.checkpoint_dir / "state.npz", generation=np.int64(4))
    result = cli_here("evolve", *TINY, "--run-dir", str(run_dir.path))
    assert result.returncode == 2
    assert "unfinished run (5 of 250 generations)" in result.stderr
    assert "--resume" in result.stderr


@pytest.mark.parametrize(("args", "words"), [
    (["--object", "cube"], ["--object", "'cube'", "capsule", "cylinder", "box", "sphere"]),
    (["--size", "huge"], ["--size", "small", "medium", "large"]),
    (["--set", "ga.population_size=abc"], ["ga.population_size = 'abc'", "integer"]),
    (["--population", "15"], ["ga.population_size = 15", "multiple"]),
    (["--steps", "0"], ["world.num_steps", ">= 1"]),
    (["--set", "ga.mutation_rate"], ["--set", "SECTION.KEY=VALUE"]),
    (["--set", "physics.cone=round"], ["physics.cone", "pyramidal, elliptic"]),
])
def test_bad_arguments_exit_2_with_one_line_before_jax(tmp_path, args, words):
    result = cli("evolve", *args, cwd=tmp_path, probe=True)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    for word in words:
        assert word in lines[0], lines[0]
    assert "jax imported: False" in result.stdout
    assert not (tmp_path / "runs").exists()


def test_help_lists_every_option(tmp_path):
    result = cli("evolve", "--help", cwd=tmp_path)
    assert result.returncode == 0
    for option in EVOLVE_OPTIONS:
        assert option in result.stdout, option
    top = cli("--help", cwd=tmp_path)
    assert top.returncode == 0 and "evolve" in top.stdout


def test_every_option_has_help_text():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    for name in COMMANDS:
        for action in sub.choices[name]._actions:
            assert action.help, (name, action.option_strings)
