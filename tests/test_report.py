"""Sweeps and their report (sweep.py, report.py), on the real evolve.run with a tiny budget."""

import numpy as np
import pytest
from conftest import TINY_OVERRIDES
from reference_runs import SHORT_LADDER, reference_run

from mjx_gripper.config import SHAPES, SIZES, load_config
from mjx_gripper.fitness import CLASS_NAMES
from mjx_gripper.judging import categorize
from mjx_gripper.sweep import (
    SweepError,
    aggregate,
    group_key,
    partition,
    run_sweep,
    run_worlds,
    seed_list,
    sweep_configs,
    worker_setting,
)
from mjx_gripper.tables import read_csv

BUDGET = {"ga.population_size": 10, "ga.elite_fraction": 0.2, "ga.num_generations": 2,
          "world.num_steps": 400}
FIGURES = ("fitness_curves.png", "success_breakdown.png", "blocks_by_size.png",
           "per_angle_success.png", "pull_survival.png")


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    """2 seeds x the medium sphere, evolved, judged, reported; the progress lines; and each
    run's best_genome.json and metrics.csv as first written (a later test extends seed 1)."""
    out = tmp_path_factory.mktemp("sweep")
    lines = []
    result = run_sweep(objects=["sphere"], sizes=["medium"], seeds=2, overrides=BUDGET,
                       out_dir=out, backend="mujoco", progress=lines.append)
    files = {(r.seed, name): read_csv(r.run_dir / name) if name.endswith(".csv")
             else (r.run_dir / name).read_text()
             for r in result.runs for name in ("best_genome.json", "metrics.csv")}
    return result, lines, files


def is_png(path):
    data = path.read_bytes()
    return data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5_000


def test_sweep_evolves_each_seed_into_its_run_dir(sweep):
    result, lines, _ = sweep
    assert [(r.shape, r.size, r.seed, r.status) for r in result.runs] == [
        ("sphere", "medium", 0, "new"), ("sphere", "medium", 1, "new")]
    for r in result.runs:
        assert r.run_dir == result.out_dir / "sphere-medium" / f"seed-{r.seed}"
        assert (r.run_dir / "population.npz").exists()
        assert len(read_csv(r.run_dir / "metrics.csv")) == 2
    assert any(line.startswith("[medium sphere seed 1] gen 1/2") for line in lines)


def test_report_has_figures_tables_and_thesis_numbers(sweep):
    result, _, _ = sweep
    out = result.out_dir
    assert result.report == out / "report.md"
    for name in FIGURES:
        assert is_png(out / name), name
    assert not (out / "success_vs_size.png").exists()  # no robustness results yet
    text = result.report.read_text()
    for number in ("28%", "39%", "33%", "93%", "17%", "3%"):
        assert f"| {number} |" in text, number
    assert "| cylinder | 0 | no runs | - | 0% | - | - | - |" in text
    assert "smaller budget than the thesis" in text
    assert ("| object | hands | ours | held and robust | thesis | held, also survive 1 x pull "
            "| held, also survive 3 x pull | riding samples |") in text
    assert "survives k when, in every training sample" in text  # "survive", said precisely
    hands = read_csv(out / "hands.csv")
    assert {"pull_k", "pull_k_up", "pull_k_-y", "pull_1x", "pull_3x"} <= set(hands[0])
    samples = read_csv(out / "hand_samples.csv")
    assert [h["seed"] for h in hands] == [0, 1] and len(samples) == 2  # sphere: one sample
    for h, s in zip(hands, samples, strict=True):
        assert h["outcomes"] == s["outcome"]
        codes = {v: k for k, v in CLASS_NAMES.items()}
        assert h["category"] == categorize(np.array([[codes[s["outcome"]]]]))[0]
        # judging re-evaluates the hand in its own world: the same fitness as the evolution
        assert h["judged_fitness"] == pytest.approx(h["fitness"], rel=1e-6, abs=1e-4)
        assert f"| {h['outcomes']} |" in text


def test_rerun_skips_finished_runs_and_resumes_for_more_generations(sweep, tmp_path):
    result, _, _ = sweep
    again = run_sweep(objects=["sphere"], sizes=["medium"], seeds=2, overrides=BUDGET,
                      out_dir=result.out_dir, backend="mujoco", report=False,
                      progress=lambda _: None)
    assert [r.status for r in again.runs] == ["skipped", "skipped"]
    more = run_sweep(objects=["sphere"], sizes=["medium"], seeds=[1],
                     overrides={**BUDGET, "ga.num_generations": 3}, out_dir=result.out_dir,
                     backend="mujoco", report=False, progress=lambda _: None)
    assert [r.status for r in more.runs] == ["resumed"]
    assert len(read_csv(result.out_dir / "sphere-medium" / "seed-1" / "metrics.csv")) == 3
    with pytest.raises(SweepError, match="world.num_steps"):
        run_sweep(objects=["sphere"], sizes=["medium"], seeds=[0],
                  overrides={**BUDGET, "world.num_steps": 300}, out_dir=result.out_dir,
                  backend="mujoco", report=False, progress=lambda _: None)


@pytest.mark.slow  # a sweep, robustness and a report: the slower tier (.ci/run runs it)
def test_report_with_robustness_draws_success_against_size(tmp_path):
    result = run_sweep(objects=["sphere"], sizes=["small"], seeds=[3], overrides=BUDGET,
                       out_dir=tmp_path, backend="mujoco", robustness_trials=2,
                       progress=lambda _: None)
    run_dir = result.runs[0].run_dir
    assert (run_dir / "robustness" / "summary.json").exists()
    assert is_png(tmp_path / "success_vs_size.png")
    text = result.report.read_text()
    assert "## Robustness" in text and "| sphere | small | 3 |" in text
    # aggregate rebuilds the same report from the directory alone
    assert aggregate(tmp_path, backend="mujoco", progress=lambda _: None).read_text() == text


def test_bad_grid_and_seeds_are_refused(tmp_path):
    with pytest.raises(ValueError, match="objects"):
        run_sweep(objects=["cube"], out_dir=tmp_path, progress=lambda _: None)
    with pytest.raises(ValueError, match="seeds"):
        seed_list(0)
    assert seed_list(3) == [0, 1, 2] and seed_list([5, 7]) == [5, 7]
    with pytest.raises(FileNotFoundError, match="no run directories"):
        aggregate(tmp_path)


def test_cli_sweep_and_report(tmp_path, capsys):
    from mjx_gripper.cli import main

    out = tmp_path / "sw"
    code = main(["sweep", "--objects", "sphere", "--sizes", "medium", "--seeds", "1",
                 "--generations", "2", "--population", "10", "--steps", "400",
                 "--set", "ga.elite_fraction=0.2", "--backend", "mujoco", "--out", str(out),
                 "--no-report"])
    assert code == 0
    assert (out / "sphere-medium" / "seed-0" / "best_genome.json").exists()
    assert not (out / "report.md").exists()  # --no-report: evolve only, and say how to report
    assert f"mjx-gripper report --sweep {out}" in capsys.readouterr().out
    assert main(["report", "--sweep", str(out), "--backend", "mujoco"]) == 0
    assert (out / "report.md").exists()
    assert "report.md" in capsys.readouterr().out
    with pytest.raises(SystemExit) as e:
        main(["sweep", "--objects", "cube"])
    assert e.value.code == 2
    assert main(["sweep", "--generations", "0", "--out", str(tmp_path / "x")]) == 2
    assert main(["report", "--sweep", str(tmp_path / "nope")]) == 2
    cfg = load_config(out / "sphere-medium" / "seed-0" / "config.toml")
    assert cfg.world.num_steps == 400 and cfg.ga.population_size == 10


def test_partition_covers_every_run_once_balanced_by_worlds(tmp_path):
    cfgs = sweep_configs(SHAPES, SIZES, list(range(10)), {}, tmp_path, None)  # thesis grid
    assert sum(run_worlds(c) for c in cfgs) == 39_000  # 3 shapes x 12,000 + the sphere's 3,000
    assert partition(cfgs, 1) == [cfgs]
    for workers in (2, 4, 8, 16):
        parts = partition(cfgs, workers)
        assert len(parts) == workers
        flat = [c for p in parts for c in p]
        assert sorted(map(id, flat)) == sorted(map(id, cfgs))  # each run exactly once
        for p in parts:  # the grid's order within a worker
            assert [cfgs.index(c) for c in p] == sorted(cfgs.index(c) for c in p)
    loads = [sum(run_worlds(c) for c in p) for p in partition(cfgs, 8)]
    assert max(loads) == 6_000 and min(loads) == 3_000
    assert all(len({group_key(c) for c in p}) == 1 for p in partition(cfgs, 8))
    with pytest.raises(ValueError, match="workers"):
        partition(cfgs, 0)


def test_worker_setting_deals_gpus_round_robin_and_shares_memory_only_when_shared():
    env = {"PATH": "/bin"}
    for i, gpu in enumerate("01010"):  # 5 workers on 2 GPUs: 3 on a GPU at most
        e, extra = worker_setting(i, 5, ["0", "1"], env, {})
        assert e["CUDA_VISIBLE_DEVICES"] == gpu and e["PATH"] == "/bin" and extra == {}
        assert e["XLA_PYTHON_CLIENT_MEM_FRACTION"] == "0.30"
    e, _ = worker_setting(1, 2, ["0", "1"], env, {})  # one worker a GPU: JAX's own default
    assert "XLA_PYTHON_CLIENT_MEM_FRACTION" not in e and e["CUDA_VISIBLE_DEVICES"] == "1"
    e, _ = worker_setting(0, 3, ["0"], {**env, "XLA_PYTHON_CLIENT_MEM_FRACTION": "0.5"}, {})
    assert e["XLA_PYTHON_CLIENT_MEM_FRACTION"] == "0.5"  # the user's own setting is kept
    e, extra = worker_setting(0, 2, [], env, {})  # CPU: MuJoCo C's threads split
    assert "CUDA_VISIBLE_DEVICES" not in e and extra["run.num_threads"] >= 1
    assert worker_setting(0, 2, [], env, {"run.num_threads": 3})[1] == {}


@pytest.mark.slow  # two worker processes: the slower tier
def test_sweep_in_two_worker_processes_equals_one_process(sweep, tmp_path):
    """Each of the 2 sphere seeds evolves in its own process (python -m
    mjx_gripper.sweep_worker): the same run files as the one-process fixture."""
    result, _, files = sweep
    lines = []
    two = run_sweep(objects=["sphere"], sizes=["medium"], seeds=2, overrides=BUDGET,
                    out_dir=tmp_path, backend="mujoco", report=False, progress=lines.append,
                    workers=2)
    assert any(line.startswith("worker 1 (CPU): 1 run(s), 10 worlds: medium sphere seed 1")
               for line in lines)
    assert any(line.startswith("[medium sphere seed 1] gen 1/2") for line in lines)
    assert [(r.seed, r.status) for r in two.runs] == [(0, "new"), (1, "new")]
    for one, r in zip(result.runs, two.runs, strict=True):
        assert r.best_fitness == one.best_fitness
        assert (r.run_dir / "best_genome.json").read_text() == files[r.seed, "best_genome.json"]
        rows = read_csv(r.run_dir / "metrics.csv")
        assert len(rows) == 2
        for a, b in zip(rows, files[r.seed, "metrics.csv"], strict=True):
            assert {k: v for k, v in a.items() if k != "seconds"} == {
                k: v for k, v in b.items() if k != "seconds"}
    again = run_sweep(objects=["sphere"], sizes=["medium"], seeds=2, overrides=BUDGET,
                      out_dir=tmp_path, backend="mujoco", report=False,
                      progress=lambda _: None, workers=2)
    assert [r.status for r in again.runs] == ["skipped", "skipped"]


@pytest.mark.slow  # its own sweep and report (~13 s): make test stays under 4 min on 2 cores
def test_report_shows_an_evolved_hands_controller(tmp_path):
    """A tiny evolved run (controller.kind = "evolved"): its best hand's row carries the
    controller summary, and report.md tables its genes per block in N m and shares of the
    stall cap, as best_genome.json has them."""
    import mujoco

    from mjx_gripper import controller_genes as cg
    from mjx_gripper.genome import describe, num_blocks
    from mjx_gripper.report import controller_rows, find_runs

    overrides = {**TINY_OVERRIDES, "controller.kind": "evolved", "ga.num_generations": 2}
    result = run_sweep(objects=["sphere"], sizes=["medium"], seeds=1, overrides=overrides,
                       out_dir=tmp_path, backend="mujoco", progress=lambda _: None)
    (run,) = find_runs(tmp_path)
    genes, active = run.genome.controller, np.asarray(run.genome.active)
    assert genes is not None  # best_genome.json restored the controller
    summary = cg.describe(genes, active)
    (hand,) = read_csv(tmp_path / "hands.csv")
    assert hand["hand"] == describe(run.genome) and hand["hand"].endswith(summary)
    text = result.report.read_text()
    assert "## Evolved controllers" in text and "### medium sphere, seed 0" in text
    assert f"| {describe(run.genome)} |" in text and f"{summary} (`{run.path}`)" in text
    rows = controller_rows(run.cfg, run.genome)
    assert len(rows) == int(num_blocks(run.genome))
    xml = mujoco.MjModel.from_xml_path(str(run.path / "best_hand.xml"))  # io/mjcf_export.py
    assert xml.nnumeric == len(rows) + 1 and xml.ntext == 1
    for row in rows:
        s, d = row["slot"], row["depth"]
        stall = run.cfg.world.torque / (d + 1)
        for phase in cg.PHASES:
            frac = float(np.asarray(getattr(genes, phase))[s, d])
            assert row[f"{phase}_frac"] == frac
            assert row[f"{phase}_nm"] == pytest.approx(frac * stall)
        caps = " | ".join(f"{row[f'{p}_nm']:.3f} ({row[f'{p}_frac']:.0%})" for p in cg.PHASES)
        press = bool(np.asarray(genes.press)[s, d])
        assert (f"| {s} | {d} | {float(np.asarray(genes.speed)[s, d]):.2f} | {caps} | "
                f"{'press' if press else 'stop'} |") in text


def test_script_hands_have_no_controller_section(sweep):
    from mjx_gripper.report import controller_rows, find_runs

    result, _, _ = sweep
    assert "Evolved controllers" not in result.report.read_text()
    assert all(controller_rows(r.cfg, r.genome) == [] for r in find_runs(result.out_dir))


def test_report_pulls_the_hands_held_in_all_samples(tmp_path):
    """Two reference-hand runs of the medium sphere (2000 steps, MuJoCo C): the hand that
    holds is pulled in 6 directions x the ladder 1, 3 (12 worlds, one batched call); the one
    that never lifts is not pulled. report.md's per-object columns, hands.csv, the figure;
    --no-pull leaves them out."""
    from mjx_gripper.report import write_report

    reference_run(tmp_path / "sphere-medium" / "seed-0", "medium_sphere", 0, SHORT_LADDER)
    reference_run(tmp_path / "sphere-medium" / "seed-1", "one_block", 1, SHORT_LADDER)
    lines = []
    path = write_report(tmp_path, backend="mujoco", progress=lines.append)
    assert any("1 held hand(s) x 1 sample(s) x 6 directions x 2 levels = 12 worlds" in line
               for line in lines)
    assert any("1 held hand(s) x 1 sample(s) x 10 noisy trials = 10 worlds" in line
               for line in lines)
    held, never = read_csv(tmp_path / "hands.csv")
    assert held["category"] == "all" and never["category"] == "none"
    # the robust-hold trials: the held hand's share of 10 noisy trials held, decided at 8
    assert held["robust"] is (held["robust_share"] >= 0.8) and held["robust_share"] > 0
    assert never["robust"] == "" and held["riding"] == never["riding"] == 0
    assert held["pull_1x"] is True and held["pull_k"] >= 1.0
    assert held["pull_k"] == min(held[f"pull_k_{d}"] for d in ("up", "down", "+x", "-x",
                                                                "+y", "-y"))
    assert never["pull_k"] == "" and never["pull_1x"] == ""  # not held: not pulled
    text = path.read_text()
    three = "100% (1/1)" if held["pull_3x"] else "0% (0/1)"
    robust = "1 of 2" if held["robust"] else "0 of 2"
    assert f"| sphere | 2 | 50% (1/2) | {robust} | 93% | 100% (1/1) | {three} | 0 |" in text
    assert "![pull_survival.png](pull_survival.png)" in text
    assert is_png(tmp_path / "pull_survival.png")
    write_report(tmp_path, backend="mujoco", progress=lambda _: None, pull=False)
    assert not (tmp_path / "pull_survival.png").exists()
    assert read_csv(tmp_path / "hands.csv")[0]["pull_k"] == ""
    assert (f"| sphere | 2 | 50% (1/2) | {robust} | 93% | - | - | 0 |"
            in (tmp_path / "report.md").read_text())


def test_robustness_cells_of_the_grasp_tests():
    """report.md's robustness table: the pull's share of pulls surviving 1 x and 3 x, the
    shake's survived share, the others' share held (group rows as robustness CSVs have them)."""
    from mjx_gripper.report import _robustness_cell

    pull = [{"pulls": 4, "survived_1x": 1.0, "survived_3x": 0.5},
            {"pulls": 4, "survived_1x": 0.5, "survived_3x": 0.0}]
    assert _robustness_cell("pull", pull) == "1x 75%, 3x 25% of 8"
    shake = [{"trials": 4, "survived": 3, "hold": 4}, {"trials": 4, "survived": 1, "hold": 2}]
    assert _robustness_cell("shake", shake) == "survived 50% of 8"
    assert _robustness_cell("angles", shake) == "75% of 8"
    assert _robustness_cell("pull", []) == "-"
