"""The benchmark suite: every `benchmarks/*.py` imports without running anything and has a
`--help`; `mjx-gripper bench --check`, `--evolve` and `--solve` on tiny shapes write their
JSON. The check's MuJoCo C half and the evolution (on MuJoCo C) run in the core tier, the
solve in the slower one; the check on MJX shares tests/test_bench.py's MJX program (large
sphere, 5 worlds, 60 steps) and its tier (slow)."""

import importlib.util
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from mjx_gripper.bench import as_expected, check_worlds, run_check
from mjx_gripper.cli import main
from mjx_gripper.config import load_config
from mjx_gripper.fitness import DROP, FAIL, HOLD
from mjx_gripper.reference import load_reference_hands

BENCHMARKS = Path(__file__).resolve().parent.parent / "benchmarks"
SCRIPTS = sorted(BENCHMARKS.glob("*.py"))


def _load(path: Path):
    """The script as a module, imported by path (benchmarks/ on sys.path, as when run)."""
    sys.path.insert(0, str(BENCHMARKS))
    try:
        spec = importlib.util.spec_from_file_location(f"bench_script_{path.stem}", path)
        module = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = module  # as an import does: a script's dataclasses need it
        spec.loader.exec_module(module)
        return module
    finally:
        sys.path.remove(str(BENCHMARKS))


def test_there_are_scripts():
    assert len(SCRIPTS) >= 5
    assert not (BENCHMARKS / "backend_check.py").exists()  # folded into bench --check
    assert not (BENCHMARKS / "gpu_evolve.py").exists()  # folded into bench --evolve


@pytest.mark.parametrize("path", SCRIPTS, ids=[p.name for p in SCRIPTS])
def test_script_imports_without_work_and_has_help(path, tmp_path, monkeypatch, capsys):
    if "import warp" in path.read_text() and importlib.util.find_spec("warp") is None:
        pytest.skip("needs warp-lang")
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "argv", [str(path), "--bad-argument"])
    module = _load(path)
    out = capsys.readouterr()
    assert out.out == "" and out.err == "", "importing the script printed"
    assert list(tmp_path.iterdir()) == [], "importing the script wrote files"
    assert callable(getattr(module, "main", None)), "no main()"
    assert 'if __name__ == "__main__":' in path.read_text()
    with pytest.raises(SystemExit) as e:
        module.main(["--help"])
    assert e.value.code == 0
    assert "usage:" in capsys.readouterr().out


def test_check_worlds_are_the_reference_expectations():
    hands = load_reference_hands()
    cfg = load_config(overrides={"object.shape": "sphere", "object.size": "large"})
    worlds, labels, expected = check_worlds(cfg, 2)
    # tests/test_physics_mjx.py's reference worlds, then the random hands
    assert labels == ["full", "short_fingers", "one_block", "empty", "long_pinch"]
    assert expected == ["hold", "fail", "fail", "fail", "hold"]
    assert worlds.num_worlds == 7
    np.testing.assert_array_equal(worlds.active[1], hands["short_fingers"].active)
    cap = load_config(overrides={"object.shape": "capsule", "object.size": "large"})
    _, labels, expected = check_worlds(cap, 0)
    assert labels[:4] == [f"medium_sphere@{a}" for a in (0, 45, 90, 135)]
    assert "empty@90" in labels and len(labels) == len(expected) == 4 + 4 + 2
    assert as_expected(["hold", "lifts", "lifts", "fail"], [HOLD, DROP, FAIL, FAIL]) == [
        True, True, False, True]


def test_check_reference_classes_on_mujoco_c(tmp_path):
    """The check's ground truth: MuJoCo C on the reference hands, at the full episode, gives
    configs/reference_hands.toml's outcomes (the agreement of the shortened run is C's own)."""
    cfg = load_config(overrides={"object.shape": "sphere", "object.size": "large"})
    r = run_check(cfg, n_random=1, num_steps=60, backends=[], out_dir=tmp_path,
                  log=lambda _: None)
    (path,) = tmp_path.glob("cpu-check-mujoco-*.json")
    assert json.loads(path.read_text())["reference"] == r["reference"]
    ref = r["reference"]
    assert ref["hands"] == ["full", "short_fingers", "one_block", "empty", "long_pinch"]
    assert ref["mujoco_full_episode"] == ref["expected"] == ["hold", "fail", "fail", "fail",
                                                            "hold"]
    assert ref["as_expected"] and ref["mismatches"] == []
    assert r["steps"] == 60 and r["full_episode_steps"] == 4000 and r["worlds"] == 6
    assert len(r["mujoco"]["classes"]) == 6 and r["backends"] == {}


@pytest.mark.slow  # an MJX compile (tests/test_bench.py's program): the slower tier
def test_bench_check_writes_agreement_and_reference_classes(tmp_path, capsys):
    status = main(["bench", "--check", "--backend", "mjx", "--random", "1", "--steps", "60",
                   "--out", str(tmp_path)])
    assert status == 0
    (path,) = tmp_path.glob("cpu-check-mjx-*.json")
    r = json.loads(path.read_text())
    assert r["object"] == {"shape": "sphere", "size": "large"}
    assert r["steps"] == 60 and r["full_episode_steps"] == 4000 and r["worlds"] == 6
    ref = r["reference"]
    # MuJoCo C on the reference hands, at the full episode, gives the expected outcomes
    assert ref["hands"] == ["full", "short_fingers", "one_block", "empty", "long_pinch"]
    assert ref["mujoco_full_episode"] == ref["expected"] == ["hold", "fail", "fail", "fail",
                                                            "hold"]
    assert ref["as_expected"] and ref["mismatches"] == []
    assert len(r["mujoco"]["classes"]) == 6
    m = r["backends"]["mjx"]
    assert m["reference_hands_equal"] and m["classes"] == r["mujoco"]["classes"]
    assert m["reference_as_expected"] is None  # 60 steps: the expectations are the episode's
    assert m["random_class_agreement"] == 1.0 and m["unstable"] == 0
    assert m["max_final_height_diff_m"] < 0.01 and m["s_with_compile"] > 0
    assert "wrote" in capsys.readouterr().out


@pytest.mark.slow  # two small evolutions: the slower tier
def test_bench_evolve_times_generations_and_checks_batch_identity(tmp_path):
    status = main(["bench", "--evolve", "2:2", "--object", "sphere", "--backend", "mujoco",
                   "--steps", "200", "--set", "ga.population_size=10",
                   "--set", "ga.elite_fraction=0.2", "--set", "fitness.replicas=2",
                   "--out", str(tmp_path)])
    assert status == 0
    (path,) = tmp_path.glob("cpu-evolve-sphere-2x2-mujoco-*.json")
    r = json.loads(path.read_text())
    assert r["backend"] == "mujoco" and r["sizes"] == ["large", "medium"]
    assert r["seeds"] == [0, 0] and r["steps"] == 200 and r["generations"] == 2
    # S x K worlds a hand: the sphere's 1 sample x 2 replicas
    assert r["samples_per_hand"] == 2 and r["worlds_per_call"] == 2 * 10 * 2
    assert len(r["gen_seconds"]) == 2 and r["steady_s_per_gen"] is None
    assert len(r["best_fitness"]) == 2
    assert r["bit_reproducible"] is True and r["seed0_alone_equals_batch"] is True


@pytest.mark.slow  # ten generations of evolution: the slower tier
def test_bench_solve_stops_each_seed_at_its_first_solving_generation(tmp_path):
    status = main(["bench", "--solve", "2:4", "--object", "sphere", "--size", "medium",
                   "--backend", "mujoco", "--set", "ga.population_size=10",
                   "--out", str(tmp_path)])
    assert status == 0
    (path,) = tmp_path.glob("cpu-solve-sphere-medium-2x4-mujoco-*.json")
    r = json.loads(path.read_text())
    (e,) = r["backends"]
    assert e["backend"] == "mujoco" and e["num_samples"] == 1 and e["warmup_s"] > 0
    assert [s["seed"] for s in e["seeds"]] == [0, 1] and r["max_generations"] == 4
    for s in e["seeds"]:
        held = s["best_held"]
        assert len(held) == s["generations"] and all(0 <= h <= 1 for h in held)
        if s["solved_generation"] is None:  # ran to the end without a hold
            assert s["generations"] == 4 and max(held) == 0
        else:  # stopped at the first generation whose best hand held
            assert held.index(1) == s["solved_generation"] == s["generations"] - 1
        assert s["wall_s"] >= s["gen_s"] > 0
    assert e["solved"] == sum(s["solved_generation"] is not None for s in e["seeds"])


@pytest.mark.parametrize("argv, message", [
    (["--check", "--batches", "8"], "--batches"),
    (["--solve", "3"], "SEEDS:MAXGEN"),
    (["--solve", "0:5"], "SEEDS:MAXGEN"),
    (["--solve", "1:1", "--backend", "mujoco,gpu"], "auto, one of"),
    (["--solve", "1:1", "--peer", "4"], "--peer is an option of the timing"),
    (["--evolve", "3"], "RUNS:GENERATIONS"),
    (["--evolve", "1:1", "--backend", "gpu"], "auto, mjx, warp, mujoco"),
    (["--check", "--evolve", "1:1"], "not allowed"),
    (["--random", "4"], "--check"),
])
def test_bench_modes_reject_bad_arguments(argv, message, capsys):
    try:
        status = main(["bench", *argv])
    except SystemExit as e:  # argparse's own errors
        status = e.code
    assert status == 2
    assert message in capsys.readouterr().err


def test_solved_at_is_the_first_generation_held_in_every_sample():
    from mjx_gripper.solve_time import parse_solve, solved_at

    rows = [{"generation": g, "best_held": h} for g, h in enumerate([1, 3, 4, 2, 4])]
    assert solved_at(rows, 4) == 2 and solved_at(rows, 5) is None
    assert solved_at(rows[:2], 4) is None and solved_at(rows, 1) == 0
    assert parse_solve("5:50") == (5, 50)
