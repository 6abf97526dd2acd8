"""Figures of the robustness scenarios (docs/design.md, 'Figures and files': per-angle success,
success against size; thesis figs. 5.1 to 5.8), one per scenario's `tables.ScenarioResult`.

Every bar is a stack of the three outcome fractions of its group's trials: held (green), lifted
then dropped (orange), never lifted (grey), with the success (held) percentage written on top.
Random angles are drawn on a polar axis: one bar per 30 deg bin (its radius = the bin's success
rate) and every trial as a dot at its angle, coloured by its outcome. Drawn on matplotlib's Agg
canvas (no display, no pyplot state), written atomically.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Patch

from .config import Config
from .io import atomic
from .objects import SIZE_FACTOR
from .trials import SCENARIO_TITLES

if TYPE_CHECKING:
    from .tables import ScenarioResult

OUTCOME_COLORS = {"hold": "#2e9d4f", "drop": "#f0a030", "fail": "#b8b8b8"}
OUTCOME_LABELS = {"hold": "held (grab and hold)", "drop": "lifted, then dropped",
                  "fail": "never lifted"}
SHAPE_NAMES = {"box": "rectangle (box)", "sphere": "sphere", "capsule": "capsule",
               "cylinder": "cylinder"}


def _figure(width: float = 7.0, height: float = 4.4) -> Figure:
    fig = Figure(figsize=(width, height), dpi=120)
    FigureCanvasAgg(fig)
    return fig


def stacked_bars(ax, x, rows: Sequence[dict[str, Any]], width=0.7, annotate=True) -> None:
    """Stacked hold/drop/fail fractions of each row (keys hold, drop, fail, trials) at x."""
    x = np.asarray(x, float)
    bottom = np.zeros(len(rows))
    for k in ("hold", "drop", "fail"):
        frac = np.array([r[k] / r["trials"] if r["trials"] else 0.0 for r in rows])
        ax.bar(x, frac, width, bottom=bottom, color=OUTCOME_COLORS[k], edgecolor="white",
               linewidth=0.5)
        bottom += frac
    if annotate:
        for xi, r in zip(x, rows, strict=True):
            rate = r["hold"] / r["trials"] if r["trials"] else float("nan")
            ax.text(xi, 1.02, f"{rate:.0%}", ha="center", va="bottom", fontsize=8)
    ax.set_ylim(0, 1.12)
    ax.set_yticks([0, 0.25, 0.5, 0.75, 1.0], ["0%", "25%", "50%", "75%", "100%"])
    ax.set_ylabel("share of trials")
    ax.grid(axis="y", alpha=0.3)


def outcome_legend(fig: Figure) -> None:
    """The hold/drop/fail colour key along the bottom of the figure."""
    handles = [Patch(color=OUTCOME_COLORS[k], label=OUTCOME_LABELS[k])
               for k in ("hold", "drop", "fail")]
    fig.legend(handles=handles, loc="lower center", fontsize="small", ncol=3, frameon=False)


def scenario_figure(result: ScenarioResult, cfg: Config, hand: str) -> Figure:
    """The figure of one scenario's ScenarioResult."""
    name, rows = result.name, result.groups
    fig = _figure()
    trained = f"hand ({hand}) evolved for the {cfg.object.size} {SHAPE_NAMES[cfg.object.shape]}"
    if name == "random_angles":
        _random_angles(fig, result)
    else:
        ax = fig.add_subplot()
        if name == "size_increments":
            lo = np.array([r["size_lo"] for r in rows])
            hi = np.array([r["size_hi"] for r in rows])
            step = (hi - lo).max() if len(rows) > 1 and (hi - lo).max() > 0 else 0.05
            centre = (lo + hi) / 2
            stacked_bars(ax, centre, rows, width=0.9 * max(step, (hi - lo).min() or step))
            ax.set_xticks(centre, [f"{a:.2f}-{b:.2f}" for a, b in zip(lo, hi, strict=True)],
                          rotation=35, ha="right", fontsize=7)
            ax.axvline(SIZE_FACTOR[cfg.object.size], color="k", ls="--", lw=1)
            ax.text(SIZE_FACTOR[cfg.object.size], 0.03, "trained size ", fontsize=7,
                    rotation=90, ha="right", va="bottom")
            ax.set_xlabel("object size (x the large object's)")
        else:
            x = np.arange(len(rows))
            stacked_bars(ax, x, rows)
            if name == "angles":
                labels = [f"{r['group']}°" for r in rows]
                ax.set_xlabel("training angle about x (+ noise)")
            elif name == "solids":
                labels = [SHAPE_NAMES[r["group"]] for r in rows]
                ax.set_xlabel(f"object ({cfg.object.size}; trained on "
                              f"{SHAPE_NAMES[cfg.object.shape]})")
            else:
                labels = [r["group"] for r in rows]
                ax.set_xlabel(f"{SHAPE_NAMES[cfg.object.shape]} size (trained on "
                              f"{cfg.object.size})")
            ax.set_xticks(x, [f"{lb}\n({r['trials']} trials)"
                              for lb, r in zip(labels, rows, strict=True)])
            ax.set_xlim(-0.7, len(rows) - 0.3)
    outcome_legend(fig)
    n = sum(r["trials"] for r in rows)
    fig.suptitle(f"{SCENARIO_TITLES[name]} ({n} trials)\n{trained}", fontsize=10)
    fig.tight_layout(rect=(0, 0.05, 1, 1))
    return fig


def _random_angles(fig: Figure, result: ScenarioResult) -> None:
    ax = fig.add_subplot(projection="polar")
    rows = result.groups
    lo = np.deg2rad([r["angle_lo"] for r in rows])
    hi = np.deg2rad([r["angle_hi"] for r in rows])
    rate = np.array([r["success_rate"] for r in rows])
    ax.bar((lo + hi) / 2, rate, width=(hi - lo) * 0.95, color=OUTCOME_COLORS["hold"],
           alpha=0.55, edgecolor=OUTCOME_COLORS["hold"])
    for k in ("hold", "drop", "fail"):  # every trial, on the rim
        a = [np.deg2rad(t["angle_deg"]) for t in result.trials if t["outcome"] == k]
        ax.scatter(a, np.full(len(a), 1.1), s=14, color=OUTCOME_COLORS[k],
                   edgecolor="k", linewidth=0.3, zorder=3)
    ax.set_ylim(0, 1.18)
    ax.set_yticks([0.25, 0.5, 0.75, 1.0], ["25%", "50%", "75%", "100%"], fontsize=7)
    ax.set_theta_zero_location("N")
    ax.set_xlabel("object angle about x. Bars: share of a 30° bin's trials held; "
                  "dots: trials", fontsize=8)


def save_scenario_figure(path: str | Path, result: ScenarioResult, cfg: Config,
                         hand: str) -> Path:
    """Draws `scenario_figure` and writes it as a PNG."""
    fig = scenario_figure(result, cfg, hand)
    return atomic.write_with(path, lambda fh: fig.savefig(fh, format="png"))
