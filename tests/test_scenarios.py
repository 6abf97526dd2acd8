"""The five robustness scenarios (trials.py, tables.py, scenario_plots.py, scenarios.py):
tables, figures, noise, seeds, the cylinder's per-size models. Run directories come from the
real runner.run on a seconds-long budget."""

import json
import subprocess
import sys

import numpy as np
import pytest

from mjx_gripper import runner
from mjx_gripper.backends.mujoco_c import MujocoC
from mjx_gripper.config import SHAPES, load_config
from mjx_gripper.fitness import classify
from mjx_gripper.genome import Genome
from mjx_gripper.objects import palm_gap
from mjx_gripper.reference import load_reference_hands
from mjx_gripper.samples import make_samples
from mjx_gripper.scenarios import Evaluators, run_robustness, run_scenario
from mjx_gripper.scene import build_sensor_model
from mjx_gripper.tables import GROUP_FIELDS, read_csv
from mjx_gripper.trials import SCENARIOS, TrialSet, build_trials, size_factors
from mjx_gripper.worlds import as_worlds

TINY = {"world.num_steps": 400, "ga.population_size": 10, "ga.elite_fraction": 0.2,
        "ga.num_generations": 2, "run.backend": "mujoco"}
HANDS = load_reference_hands()


def evolved_run(tmp_path_factory, shape, size="medium"):
    out = tmp_path_factory.mktemp(f"runs-{shape}")
    cfg = load_config(overrides={**TINY, "object.shape": shape, "object.size": size,
                                 "run.out_dir": str(out)})
    _, run_dir = runner.run(cfg, progress=lambda _line: None)
    return run_dir


@pytest.fixture(scope="module")
def capsule_run(tmp_path_factory):
    return evolved_run(tmp_path_factory, "capsule")


@pytest.fixture(scope="module")
def sphere_run(tmp_path_factory):
    return evolved_run(tmp_path_factory, "sphere")


def genome_of(name):
    h = HANDS[name]
    return Genome(h.active, h.length, h.height)


def cfg_for(shape, size="medium", steps=400):
    return load_config(overrides={"object.shape": shape, "object.size": size,
                                  "world.num_steps": steps, "run.backend": "mujoco"})


def test_run_robustness_writes_every_table_and_figure(capsule_run):
    lines = []
    summary = run_robustness(capsule_run, trials=2, num_sizes=4, num_groups=2,
                             progress=lines.append)
    out = capsule_run / "robustness"
    expected = {  # scenario -> (group labels, trials per group)
        "angles": (["0", "45", "90", "135"], [2, 2, 2, 2]),
        "solids": (["cylinder", "box", "sphere"], [8, 8, 2]),  # sphere: one angle
        "size_increments": (["1", "2"], [8, 8]),  # 2 sizes x 4 angles per group
        "sizes": (["small", "large"], [8, 8]),
    }
    for name in SCENARIOS:
        rows = read_csv(out / f"{name}.csv")
        trials = read_csv(out / f"{name}_trials.csv")
        assert list(rows[0])[:len(GROUP_FIELDS)] == list(GROUP_FIELDS)
        if name in expected:
            labels, counts = expected[name]
            assert [str(r["group"]) for r in rows] == labels
            assert [r["trials"] for r in rows] == counts
        assert sum(r["trials"] for r in rows) == len(trials)
        for r in rows:
            assert r["hold"] + r["drop"] + r["fail"] == r["trials"]
            assert r["success_rate"] + r["drop_rate"] + r["fail_rate"] == pytest.approx(1.0)
        png = (out / f"{name}.png").read_bytes()
        assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
    assert sum(r["trials"] for r in read_csv(out / "random_angles.csv")) == 2
    inc = read_csv(out / "size_increments.csv")
    assert (inc[0]["size_lo"], inc[-1]["size_hi"]) == (0.5, 1.0)  # small to large
    s = json.loads((out / "summary.json").read_text())
    assert set(s["scenarios"]) == set(SCENARIOS)
    assert s["scenarios"]["angles"]["overall"] == summary["scenarios"]["angles"]["overall"]
    assert s["shape"] == "capsule" and s["num_steps"] == 400 and s["trials"] == 2
    assert len(lines) == len(SCENARIOS)


def test_sphere_scenarios_use_position_noise_only(sphere_run):
    run_robustness(sphere_run, trials=3, scenarios=["angles", "sizes"], progress=lambda _: 0)
    out = sphere_run / "robustness"
    trials = read_csv(out / "angles_trials.csv")
    assert len(trials) == 3 and {t["angle_deg"] for t in trials} == {0.0}
    assert not (out / "solids.csv").exists()  # only the scenarios asked for


@pytest.mark.parametrize("shape", SHAPES)
def test_noise_is_within_thesis_bounds(shape):
    cfg = cfg_for(shape)
    for name in SCENARIOS:
        for ts in build_trials(name, cfg, trials=50, seed=3, num_sizes=20):
            r = np.linalg.norm(ts.samples.offset, axis=1)
            assert (r <= 0.001 + 1e-9).all() and r.max() > 0.0005, name  # U(0, 1 mm)
            if name == "random_angles":
                deg = np.rad2deg(ts.samples.angle.astype(np.float64))
                assert deg.min() >= 0 and deg.max() < 361
                continue
            d = np.rad2deg(ts.samples.angle.astype(np.float64)) - ts.columns["nominal_angle_deg"]
            if ts.cfg.object.shape == "sphere":
                np.testing.assert_array_equal(d, 0.0)  # position noise only
            else:
                assert d.min() >= -1e-4 and d.max() <= 1.0 + 1e-4 and d.max() > 0.5, name


def test_scenario_modules_import_neither_jax_nor_mujoco():
    code = ("import sys, mjx_gripper.trials, mjx_gripper.tables, mjx_gripper.scenarios; "
            "print(sorted({m.split('.')[0] for m in sys.modules} & {'jax', 'mujoco'}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "[]"


def test_size_increments_scale_relative_to_configured_size():
    (ts,) = build_trials("size_increments", cfg_for("box", "medium"), num_sizes=3, seed=0)
    np.testing.assert_allclose(size_factors(3), [0.5, 0.75, 1.0])
    np.testing.assert_allclose(ts.samples.scale, np.repeat([2 / 3, 1.0, 4 / 3], 4), rtol=1e-6)
    assert ts.group.tolist() == ["1"] * 4 + ["2"] * 4 + ["3"] * 4


def test_same_seed_same_tables_other_seed_other_trials():
    cfg = cfg_for("capsule")
    g = genome_of("medium_sphere")
    with Evaluators() as ev:
        a = run_scenario("random_angles", cfg, g, ev, trials=6, seed=1)
        b = run_scenario("random_angles", cfg, g, ev, trials=6, seed=1)
        c = run_scenario("random_angles", cfg, g, ev, trials=6, seed=2)
    assert a.groups == b.groups and a.trials == b.trials
    assert [t["angle_deg"] for t in a.trials] != [t["angle_deg"] for t in c.trials]


def test_full_hand_holds_the_large_sphere_under_noise():
    """Physics end to end: the 15-block reference hand holds the large sphere in every noisy
    trial of scenario 1 (4000 steps), the one-block hand in none."""
    cfg = cfg_for("sphere", "large", steps=4000)
    with Evaluators() as ev:
        full = run_scenario("angles", cfg, genome_of("full"), ev, trials=3, seed=0)
        one = run_scenario("angles", cfg, genome_of("one_block"), ev, trials=3, seed=0)
    assert full.overall()["hold"] == 3
    assert one.overall()["fail"] == 3


def test_cylinder_sizes_get_their_own_mesh():
    """Scale 1 is the configured model exactly; scale k builds the mesh of a k x cylinder
    (here: the small cylinder's mesh from the medium one)."""
    medium, small = cfg_for("cylinder", "medium"), cfg_for("cylinder", "small")
    roll = MujocoC(medium)
    ref = MujocoC(medium)
    try:
        k = 0.5 / 0.75
        assert roll.superset(1.0) is roll.m
        m_small, idx = build_sensor_model(small)
        got = roll.superset(k)
        g = idx.object_geom
        np.testing.assert_allclose(got.geom_rbound[g], m_small.geom_rbound[g], rtol=1e-5)
        np.testing.assert_allclose(got.body_inertia[idx.object_body],
                                   m_small.body_inertia[idx.object_body], rtol=1e-4)
        np.testing.assert_allclose(got.mesh_vert, m_small.mesh_vert, atol=1e-6)

        h = genome_of("medium_sphere")
        n = 2
        rep = lambda x: np.repeat(np.asarray(x)[None], n, 0)  # noqa: E731
        s = make_samples(np.deg2rad([0.0, 90.0]))
        gap = np.full(n, palm_gap(medium))
        a = roll.simulate(as_worlds(rep(h.active), rep(h.length), rep(h.height), s.angle,
                                    s.offset, s.scale, gap))
        b = ref.simulate(as_worlds(rep(h.active), rep(h.length), rep(h.height), s.angle,
                                   s.offset, s.scale, gap))
        for x, y in zip(a, b, strict=True):
            np.testing.assert_array_equal(x, y)
    finally:
        roll.close()
        ref.close()


def test_cylinder_size_increments_run_on_mujoco_c_with_scaled_objects():
    cfg = cfg_for("cylinder", "medium")
    with Evaluators() as ev:
        res = run_scenario("size_increments", cfg, genome_of("medium_sphere"), ev, trials=3,
                           seed=0)
    assert [r["backend"] for r in res.groups] == ["mujoco"] * 3
    assert sorted({t["size_factor"] for t in res.trials}) == [0.5, 0.75, 1.0]
    # the object starts resting on the ground at every size: nothing falls or is thrown
    assert all(t["unstable"] is False for t in res.trials)


def test_trialset_evaluation_is_one_batch_per_world():
    """Evaluators.evaluate runs a TrialSet in one Evaluator call (W = S worlds)."""
    cfg = cfg_for("box")
    calls = []
    with Evaluators() as ev:
        real = ev.get(cfg)
        orig = real.simulate
        real.simulate = lambda w, *a, **kw: calls.append(w.num_worlds) or orig(w, *a, **kw)
        for ts in build_trials("angles", cfg, trials=5):
            out, backend = ev.evaluate(genome_of("one_block"), ts)
            assert isinstance(ts, TrialSet) and backend == "mujoco"
            assert (classify(out, cfg) == 0).all()
    assert calls == [20]


def test_cli_robustness(capsule_run, capsys):
    from mjx_gripper.cli import main

    code = main(["robustness", "--run", str(capsule_run), "--trials", "1",
                 "--scenarios", "angles", "--backend", "mujoco"])
    assert code == 0
    rows = read_csv(capsule_run / "robustness" / "angles.csv")
    assert [r["trials"] for r in rows] == [1, 1, 1, 1]
    assert "angles" in capsys.readouterr().out
    assert main(["robustness", "--run", str(capsule_run / "nope")]) == 2
