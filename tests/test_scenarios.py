"""The robustness scenarios (trials.py, tables.py, scenario_plots.py, scenarios.py): the
thesis's five and the grasp tests pull and shake: tables, figures, noise, seeds, the cylinder's
per-size models. Run directories come from the real runner.run on a seconds-long budget, or
hold a reference hand (reference_runs.py) where a grasp test needs a hand that holds."""

import json
import subprocess
import sys

import numpy as np
import pytest
from reference_runs import SHORT_LADDER, reference_run

from mjx_gripper import runner
from mjx_gripper.backends.mujoco_c import MujocoC
from mjx_gripper.config import SHAPES, load_config
from mjx_gripper.fitness import Outcome, classify
from mjx_gripper.genome import Genome
from mjx_gripper.grasp_tests import DIRECTION_NAMES
from mjx_gripper.objects import palm_gap
from mjx_gripper.reference import load_reference_hands
from mjx_gripper.samples import make_samples
from mjx_gripper.scenarios import Evaluators, run_robustness, run_scenario
from mjx_gripper.scene import build_sensor_model
from mjx_gripper.tables import GROUP_FIELDS, TRIAL_FIELDS, read_csv, summary_line, tabulate
from mjx_gripper.trials import (
    DEFAULT_GRASP_TRIALS,
    SCENARIOS,
    TrialSet,
    build_trials,
    scenario_rng,
    scenario_trials,
    size_factors,
)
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
                             progress=lines.append, grasp_trials=1,
                             overrides={"grasp_test.pull_levels": [2.0]})
    out = capsule_run / "robustness"
    expected = {  # scenario -> (group labels, trials per group)
        "angles": (["0", "45", "90", "135"], [2, 2, 2, 2]),
        "solids": (["cylinder", "box", "sphere"], [8, 8, 2]),  # sphere: one angle
        "size_increments": (["1", "2"], [8, 8]),  # 2 sizes x 4 angles per group
        "sizes": (["small", "large"], [8, 8]),
        "pull": (list(DIRECTION_NAMES), [4] * 6),  # 4 angles x 1 trial x 1 level
        "shake": (["0", "45", "90", "135"], [1, 1, 1, 1]),
    }
    for name in SCENARIOS:
        rows = read_csv(out / f"{name}.csv")
        trials = read_csv(out / f"{name}_trials.csv")
        assert list(rows[0])[:len(GROUP_FIELDS)] == list(GROUP_FIELDS)
        assert list(trials[0])[:len(TRIAL_FIELDS)] == list(TRIAL_FIELDS)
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
    assert s["scenarios"]["pull"]["trials"] == 1
    assert s["scenarios"]["pull"]["grasp_test"]["pull_levels"] == [2.0]
    assert len(lines) == len(SCENARIOS) and all("\n" not in line for line in lines)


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
                 "--scenarios", "angles", "shake", "--grasp-trials", "2", "--backend",
                 "mujoco"])
    assert code == 0
    rows = read_csv(capsule_run / "robustness" / "angles.csv")
    assert [r["trials"] for r in rows] == [1, 1, 1, 1]
    shake = read_csv(capsule_run / "robustness" / "shake.csv")
    assert [r["trials"] for r in shake] == [2, 2, 2, 2]  # --grasp-trials, not --trials
    out = capsys.readouterr().out
    assert "angles" in out and "shake" in out
    assert main(["robustness", "--run", str(capsule_run / "nope")]) == 2


# ------------------------------------------------------------------- the grasp tests


def test_grasp_trials_are_placements_x_directions_x_levels():
    cfg = cfg_for("capsule")
    levels = list(cfg.grasp_test.pull_levels)
    (ts,) = build_trials("pull", cfg, trials=2, seed=4)
    d, n = len(DIRECTION_NAMES), len(levels)
    assert ts.num_trials == 4 * 2 * d * n  # 4 training angles x 2 trials x 6 x 8
    assert list(ts.group_columns) == list(DIRECTION_NAMES)
    per = d * n
    np.testing.assert_array_equal(ts.columns["placement"], np.repeat(np.arange(8), per))
    np.testing.assert_array_equal(ts.columns["k"], np.tile(levels, 8 * d))
    assert ts.group.tolist() == ts.columns["direction"].tolist()
    assert ts.group[:per].tolist() == [x for x in DIRECTION_NAMES for _ in levels]
    np.testing.assert_array_equal(ts.columns["nominal_angle_deg"][::2 * per], [0, 45, 90, 135])
    # the pull: k x the direction's unit vector; every pull of a placement has its pose
    k = np.linalg.norm(ts.samples.pull, axis=1)
    np.testing.assert_allclose(k, ts.columns["k"], rtol=1e-6)
    np.testing.assert_allclose(ts.samples.pull[1], [0, 0, levels[1]])  # up
    np.testing.assert_allclose(ts.samples.pull[n], [0, 0, -levels[0]])  # down
    assert ts.samples.shake is None
    pose = np.c_[ts.samples.angle, ts.samples.offset].reshape(8, per, 3)
    assert (pose == pose[:, :1]).all() and len(np.unique(pose[:, 0], axis=0)) == 8
    # same seed, same trials; the pull's noise is its own stream
    (again,) = build_trials("pull", cfg, trials=2, seed=4)
    np.testing.assert_array_equal(again.samples.offset, ts.samples.offset)
    (other,) = build_trials("pull", cfg, trials=2, seed=5)
    assert not np.array_equal(other.samples.offset, ts.samples.offset)
    assert [scenario_rng(0, n).integers(1 << 30) for n in ("angles", "pull", "shake")] == [
        np.random.default_rng(np.random.SeedSequence([0, i])).integers(1 << 30)
        for i in (0, 5, 6)]  # appended: the thesis scenarios' streams unchanged

    (sh,) = build_trials("shake", cfg, trials=3, seed=4)
    assert sh.num_trials == 12 and sh.group.tolist() == [a for a in ("0", "45", "90", "135")
                                                         for _ in range(3)]
    np.testing.assert_allclose(sh.samples.shake, cfg.grasp_test.shake_amplitude)
    assert sh.samples.pull is None and sh.columns["shake_mm"][0] == pytest.approx(20.0)
    (sphere,) = build_trials("pull", cfg_for("sphere"), trials=2)
    assert sphere.num_trials == 2 * per  # the sphere: one training angle


def test_grasp_trials_have_their_own_smaller_defaults():
    assert DEFAULT_GRASP_TRIALS == {"pull": 5, "shake": 20}
    assert scenario_trials("angles", 100) == 100
    assert scenario_trials("pull", 100) == 5 and scenario_trials("shake", 100) == 20
    assert scenario_trials("pull", 2) == 2 and scenario_trials("shake", 2) == 2  # capped
    assert scenario_trials("pull", 2, grasp_trials=7) == 7


def synthetic_outcome(held, slip):
    """An Outcome whose worlds are held at the end (or never lifted), with the given slip."""
    held = np.asarray(held, bool)
    n = held.size
    return Outcome(fitness=np.zeros(n, np.float32), max_height=np.where(held, 0.1, 0.0),
                   final_height=np.where(held, 0.1, 0.0), touched=np.ones(n, bool),
                   touch_time=np.zeros(n), lift_time=np.zeros(n),
                   ground_contact_end=~held, final_distance=np.zeros(n),
                   unstable=np.zeros(n, bool), max_speed=np.zeros(n),
                   overflow=np.zeros(n, bool), slip=np.asarray(slip, np.float32),
                   palm_clearance=np.full(n, 0.05, np.float32), touch_end=np.ones(n, bool))


def test_pull_tables_largest_k_held_from_synthetic_outcomes():
    """No simulation: chosen survivals per (placement, direction, level) give the largest k
    held with every lower level held, its mean / min / median, and the share per level."""
    cfg = cfg_for("sphere").with_overrides({"grasp_test.pull_levels": [1.0, 2.0, 5.0]})
    (ts,) = build_trials("pull", cfg, trials=3)  # 3 placements x 6 directions x 3 levels
    held = np.ones((3, 6, 3), bool)  # [placement, direction, level]: held at the end
    held[0, 0] = [True, True, True]  # up: 5, 1, 0 for the three placements
    held[1, 0] = [True, False, True]  # a gap: the higher level held does not count
    held[2, 0] = [False, True, True]
    held[:, 1, 2] = False  # down: 2, 2, 2
    slip = np.full((3, 6, 3), 0.001)  # m
    slip[0, 2, 1] = 0.02  # +x, placement 0, 2 x: still held at the end but slipped 2 cm
    groups, trials = tabulate("pull", ts, synthetic_outcome(held.reshape(-1),
                                                            slip.reshape(-1)), "mujoco")
    assert [g["group"] for g in groups] == list(DIRECTION_NAMES)
    up, down, px = groups[0], groups[1], groups[2]
    assert (up["pulls"], up["trials"]) == (3, 9)
    assert (up["largest_k_mean"], up["largest_k_min"], up["largest_k_median"],
            up["largest_k_max"]) == (2.0, 0.0, 1.0, 5.0)
    assert (up["survived_1x"], up["survived_2x"], up["survived_5x"]) == pytest.approx(
        (2 / 3, 1 / 3, 1 / 3))
    assert (down["largest_k_min"], down["largest_k_max"], down["survived_5x"]) == (2.0, 2.0, 0)
    assert px["largest_k_min"] == 1.0 and px["survived"] == 8  # one of 9 slipped
    assert groups[3]["largest_k_min"] == 5.0 and groups[3]["survived_rate"] == 1.0
    t = trials[3 * 6 * 0 + 2 * 3 + 1]  # placement 0, +x, 2 x
    assert (t["direction"], t["k"], t["placement"], t["survived"]) == ("+x", 2.0, 0, False)
    assert t["slip_mm"] == pytest.approx(20.0) and t["outcome"] == "hold"
    from mjx_gripper.tables import ScenarioResult

    result = ScenarioResult("pull", groups, trials, 1.5)
    o = result.overall()
    assert o["pulls"] == 18 and o["largest_k_min"] == 0.0
    assert o["largest_k_median_up"] == 1.0 and o["largest_k_median_down"] == 2.0
    line = summary_line(result)
    assert "\n" not in line and "up 1x" in line and "down 2x" in line and "min 0x" in line


def test_shake_tables_add_survived_and_slip_from_synthetic_outcomes():
    cfg = cfg_for("box")
    (ts,) = build_trials("shake", cfg, trials=2)  # 4 angles x 2
    held = np.array([1, 1, 1, 0, 1, 1, 1, 1], bool)
    slip = np.array([1, 3, 30, 0, 2, 2, 5, 7], np.float32) / 1000  # m
    groups, trials = tabulate("shake", ts, synthetic_outcome(held, slip), "mujoco")
    assert [g["group"] for g in groups] == ["0", "45", "90", "135"]
    assert [g["survived"] for g in groups] == [2, 0, 2, 2]  # 30 mm > 10 mm; one not held
    assert [g["hold"] for g in groups] == [2, 1, 2, 2]
    assert groups[0]["slip_median_mm"] == pytest.approx(2.0)
    assert [t["survived"] for t in trials] == [True, True, False, False] + [True] * 4
    from mjx_gripper.tables import ScenarioResult

    line = summary_line(ScenarioResult("shake", groups, trials, 0.2))
    assert "survived  75.0%" in line and "hold  87.5%" in line and "slip median 2.5 mm" in line


def test_pull_and_shake_end_to_end_on_a_holding_hand(tmp_path):
    """MuJoCo C, the medium_sphere reference hand at 2000 steps: one noisy placement pulled in
    six directions at 1 and 3 x the weight (12 worlds), one shake; tables, figures, summary."""
    rd = reference_run(tmp_path / "run", overrides=SHORT_LADDER)
    lines = []
    summary = run_robustness(rd.path, scenarios=["pull", "shake"], grasp_trials=1,
                             progress=lines.append)
    out = rd.robustness_dir
    pull = read_csv(out / "pull.csv")
    assert [r["group"] for r in pull] == list(DIRECTION_NAMES)
    # the hand holds the sphere: it takes 1 x its weight in every direction
    assert all(r["largest_k_min"] >= 1.0 and r["survived_1x"] == 1.0 for r in pull)
    trials = read_csv(out / "pull_trials.csv")
    assert len(trials) == 12 and {t["k"] for t in trials} == {1.0, 3.0}
    assert all(0 <= t["slip_mm"] < 50 for t in trials)
    shake = read_csv(out / "shake.csv")
    assert [r["trials"] for r in shake] == [1] and shake[0]["survived"] == 1
    for name in ("pull", "shake"):
        png = (out / f"{name}.png").read_bytes()
        assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
    s = json.loads((out / "summary.json").read_text())
    assert s["scenarios"]["pull"]["overall"]["largest_k_min"] >= 1.0
    assert s["scenarios"]["shake"]["overall"]["survived_rate"] == 1.0
    assert summary["scenarios"]["pull"]["overall"]["pulls"] == 6
    assert len(lines) == 2 and lines[0].startswith("pull") and "largest k held" in lines[0]
