"""The fitness curve of one run, as the thesis drew it (docs/design.md, 'Figures and files').

The thesis's appendix graphs plot fitness against generation: the best hand of each generation,
with the mean over seeds. For one run we draw the best of each generation, the best so far and
the population mean. Figures are drawn on matplotlib's Agg canvas (no display, no pyplot state).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from mjx_gripper.io import atomic


def fitness_figure(rows: Sequence[dict[str, Any]], title: str) -> Figure:
    """A Figure of best-per-generation, best-ever and mean fitness against generation."""
    generation = [r["generation"] for r in rows]
    fig = Figure(figsize=(7.0, 4.2), dpi=120)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    # best so far under the others, wide and light: with unmutated elites it equals the best
    ax.plot(generation, [r["best_ever"] for r in rows], color="tab:blue", lw=4.0, alpha=0.25,
            label="best so far")
    ax.plot(generation, [r["best"] for r in rows], color="tab:blue", lw=1.4,
            label="best of generation")
    ax.plot(generation, [r["mean"] for r in rows], color="tab:orange", lw=1.2,
            label="population mean")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("generation")
    ax.set_ylabel("fitness (thesis eq. 3)")
    ax.set_title(title)
    if len(generation) == 1:  # a single point draws no line
        ax.set_xlim(generation[0] - 1, generation[0] + 1)
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    fig.tight_layout()
    return fig


def run_title(shape: str, size: str, seed: int) -> str:
    """The figure title of one run, e.g. 'medium sphere, seed 0'."""
    return f"{size} {shape}, seed {seed}"


def save_fitness_plot(path: str | Path, rows: Sequence[dict[str, Any]], title: str) -> Path:
    """Draws `fitness_figure` and writes it atomically as a PNG."""
    fig = fitness_figure(rows, title)
    return atomic.write_with(path, lambda fh: fig.savefig(fh, format="png"))
