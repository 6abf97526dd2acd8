"""Tests of the fitness figure (plots.py)."""

from __future__ import annotations

from mjx_gripper.plots import fitness_figure, run_title, save_fitness_plot

ROWS = [{"generation": g, "best": b, "best_ever": e, "mean": m}
        for g, b, e, m in [(0, -1.0, -1.0, -2.0), (1, 5.0, 5.0, 1.0), (2, 4.0, 5.0, 2.5)]]


def test_fitness_figure_draws_the_three_curves():
    fig = fitness_figure(ROWS, run_title("sphere", "medium", 3))
    ax = fig.axes[0]
    curves = {line.get_label(): list(line.get_ydata()) for line in ax.get_lines()}
    assert curves == {"best so far": [-1.0, 5.0, 5.0], "best of generation": [-1.0, 5.0, 4.0],
                      "population mean": [-2.0, 1.0, 2.5]}
    assert ax.get_xlabel() == "generation" and "fitness" in ax.get_ylabel()
    assert ax.get_title() == "medium sphere, seed 3"


def test_save_fitness_plot_writes_a_png(tmp_path):
    path = save_fitness_plot(tmp_path / "plots" / "fitness.png", ROWS[:1], "one generation")
    assert path.read_bytes().startswith(b"\x89PNG\r\n\x1a\n")
    assert [p.name for p in path.parent.iterdir()] == ["fitness.png"]  # no temp file left
