"""RunDir (io/run_dir.py): the one home of every path of a run directory."""

from pathlib import Path

from mjx_gripper.io.run_dir import RunDir, find_run_dirs, grid_run_dirs

PATHS = ("config_path", "meta_path", "metrics_path", "best_dir", "best_genome_path",
         "population_path", "plots_dir", "fitness_plot_path", "hand_picture_path",
         "hand_xml_path", "checkpoint_dir", "robustness_dir", "robustness_summary_path")


def test_constructing_and_asking_for_paths_touches_nothing(tmp_path):
    rd = RunDir(tmp_path / "runs" / "sphere-medium" / "seed-0")
    paths = [getattr(rd, name) for name in PATHS]
    paths += [rd.best_path(3), rd.robustness_csv("angles"), rd.robustness_trials_csv("angles"),
              rd.robustness_figure_path("angles")]
    assert list(tmp_path.iterdir()) == []
    assert len(set(paths)) == len(paths)
    assert all(p.is_relative_to(rd.path) and p != rd.path for p in paths)
    robustness = [rd.robustness_summary_path, rd.robustness_csv("angles"),
                  rd.robustness_trials_csv("angles"), rd.robustness_figure_path("angles")]
    assert all(p.parent == rd.robustness_dir for p in robustness)
    assert rd.fitness_plot_path.parent == rd.hand_picture_path.parent == rd.plots_dir


def test_run_dirs_are_found_by_their_best_hand(tmp_path):
    found = []
    for rel in ("sphere-medium/seed-0", "box-large/seed-1", "nested/capsule-small/seed-2"):
        rd = RunDir(tmp_path / rel)
        rd.path.mkdir(parents=True)
        rd.best_genome_path.write_text("{}")
        found.append(rd.path)
    (tmp_path / "cylinder-small" / "seed-0").mkdir(parents=True)  # no best hand yet
    assert [rd.path for rd in find_run_dirs(tmp_path)] == sorted(found)
    grid = [rd.path.relative_to(tmp_path) for rd in grid_run_dirs(tmp_path)]
    assert grid == [Path("box-large/seed-1"), Path("cylinder-small/seed-0"),
                    Path("sphere-medium/seed-0")]


def test_an_older_runs_metrics_read_with_the_added_columns_marked(tmp_path):
    # a metrics.csv from before num_overflow and best_held: no overflow, held not recorded
    rd = RunDir(tmp_path)
    rd.metrics_path.write_text("generation,best,mean,median,best_ever,mean_blocks,best_blocks,"
                               "seconds,num_unstable\n0,2.5,1.0,1.0,2.5,9.0,7,0.5,1\n")
    (row,) = rd.read_metrics()
    assert row["num_overflow"] == 0 and row["best_held"] == -1
    assert row["best_blocks"] == 7 and row["best"] == 2.5
    rd.write_metrics([row])  # a resume rewrites it with every column
    assert rd.metrics_path.read_text().splitlines()[0].endswith(",num_overflow,best_held")
    assert rd.read_metrics() == [row]
