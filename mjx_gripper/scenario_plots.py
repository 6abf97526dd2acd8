"""Figures of the robustness scenarios (docs/design.md, 'Figures and files': per-angle success,
success against size; thesis figs. 5.1 to 5.8), one per scenario's `tables.ScenarioResult`.

Every bar is a stack of the three outcome fractions of its group's trials: held (green), lifted
then dropped (orange), never lifted (grey), with the success (held) percentage written on top.
Random angles are drawn on a polar axis: one bar per 30 deg bin (its radius = the bin's success
rate) and every trial as a dot at its angle, coloured by its outcome.

The grasp tests (ours): the pull's figure shows the largest force held (x the object's weight;
`tables.pull_largest`) per direction on a log radius (`force_radius`: the ladder's lowest
level at radius 1, each decade one more, "none held" at the centre). Left, a polar plot of the
four sideways directions seen from above (+x at 0 deg, +y at 90 deg): the median over the
placements as a closed line, the minimum dashed, every placement a dot; right, up and down on
the same log scale (median bar, placements as dots, minimum as a bar). The shake's figure is
scenario 1's stacked bars per training angle with the share that survived the shake (held and
slipped at most grasp_test.tolerance) marked on each bar, and the median slip under it. Drawn on
matplotlib's Agg canvas (no display, no pyplot state), written atomically.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from .config import Config
from .grasp_tests import DIRECTIONS
from .io import atomic
from .objects import SIZE_FACTOR
from .tables import pull_largest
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


def outcome_legend(fig: Figure, extra: Sequence[Any] = ()) -> None:
    """The hold/drop/fail colour key (and any `extra` handles) along the bottom of the
    figure."""
    handles = [Patch(color=OUTCOME_COLORS[k], label=OUTCOME_LABELS[k])
               for k in ("hold", "drop", "fail")]
    fig.legend(handles=[*handles, *extra], loc="lower center", fontsize="small",
               ncol=3 + len(extra), frameon=False)


def scenario_figure(result: ScenarioResult, cfg: Config, hand: str) -> Figure:
    """The figure of one scenario's ScenarioResult."""
    name, rows = result.name, result.groups
    trained = f"hand ({hand}) evolved for the {cfg.object.size} {SHAPE_NAMES[cfg.object.shape]}"
    if name == "pull":
        return _pull(result, cfg, trained)
    fig = _figure()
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
            elif name == "shake":
                labels = [f"{r['group']}°\nslip {r['slip_median_mm']:.1f} mm" for r in rows]
                _survived_marks(ax, x, rows)
                g = cfg.grasp_test
                ax.set_xlabel(f"training angle about x (+ noise); shaken ±"
                              f"{g.shake_amplitude * 1000:g} mm, {g.shake_frequency:g} Hz, "
                              f"{g.shake_duration:g} s")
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
    outcome_legend(fig, [Line2D([], [], color="k", lw=2, label="survived the shake")]
                   if name == "shake" else ())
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


def _survived_marks(ax, x, rows: Sequence[dict[str, Any]]) -> None:
    """The grasp test's survived share of each bar: a black tick across it, labelled."""
    for xi, r in zip(x, rows, strict=True):
        rate = r["survived_rate"]
        ax.plot([xi - 0.35, xi + 0.35], [rate, rate], color="k", lw=2)
        ax.text(xi + 0.37, rate, f"survived\n{rate:.0%}", fontsize=7, va="center")



def force_radius(k, lowest: float) -> np.ndarray:
    """The pull figure's radius of a force k (x weight): 1 + log10(k / lowest); 0 for k = 0
    (not even the lowest level held)."""
    k = np.asarray(k, np.float64)
    return np.where(k > 0, 1.0 + np.log10(np.maximum(k, 1e-12) / lowest), 0.0)


def _force_ticks(levels: np.ndarray) -> tuple[list[float], list[str]]:
    """Radii and labels of the ladder's levels, skipping any too close to the one before."""
    r = force_radius(levels, levels[0])
    at, labels, last = [0.0], ["none"], 0.0
    for ri, k in zip(r, levels, strict=True):
        if ri - last >= 0.22 or ri == r[0]:
            at.append(float(ri))
            labels.append(f"{k:g}x")
            last = ri
    return at, labels


def _pull(result: ScenarioResult, cfg: Config, trained: str) -> Figure:
    """The pull's figure (module doc): sideways directions on a polar axis, up and down
    beside it, radius = the largest force held on a log scale."""
    fig = _figure(9.0, 4.8)
    by_dir = {}
    levels = None
    for d in DIRECTIONS:
        rows = [t for t in result.trials if t["direction"] == d]
        if rows:
            levels, largest = pull_largest(rows)
            by_dir[d] = largest
    if levels is None:  # no pull trials: an empty figure says so
        fig.text(0.5, 0.5, "no pull trials", ha="center")
        return fig
    lowest = float(levels[0])
    top = float(force_radius(levels[-1], lowest)) * 1.08
    ticks, labels = _force_ticks(levels)
    ax = fig.add_subplot(1, 2, 1, projection="polar")
    side = [d for d in ("+x", "+y", "-x", "-y") if d in by_dir]
    theta = {d: np.arctan2(DIRECTIONS[d][1], DIRECTIONS[d][0]) % (2 * np.pi) for d in side}
    rng = np.random.default_rng(0)  # the dots' spread about their direction (drawing only)
    for d in side:
        r = force_radius(by_dir[d], lowest)
        ax.scatter(theta[d] + rng.uniform(-0.12, 0.12, r.size), r, s=12, color="#3f7fbf",
                   alpha=0.6, edgecolor="none", zorder=3)
    if side:
        loop = [*side, side[0]]
        ax.plot([theta[d] for d in loop], [force_radius(np.median(by_dir[d]), lowest)
                                           for d in loop], color="k", lw=2, label="median")
        ax.plot([theta[d] for d in loop], [force_radius(by_dir[d].min(), lowest)
                                           for d in loop], color="k", lw=1, ls="--",
                label="minimum")
        ax.set_xticks([theta[d] for d in side], side)
    ax.set_thetalim(0, 2 * np.pi)  # set_xticks may have narrowed it
    ax.set_ylim(0, top)
    ax.set_yticks(ticks[1:], labels[1:], fontsize=7)  # the centre: none held
    ax.set_rlabel_position(67.5)
    ax.set_xlabel("sideways, seen from above (centre: none held)", fontsize=9)
    ax.legend(loc="upper left", bbox_to_anchor=(-0.2, 1.12), fontsize=7, frameon=False)
    bx = fig.add_subplot(1, 2, 2)
    vert = [d for d in ("up", "down") if d in by_dir]
    for i, d in enumerate(vert):
        r = force_radius(by_dir[d], lowest)
        bx.bar(i, force_radius(np.median(by_dir[d]), lowest), 0.6, color="#8fb3d9",
               label="median" if i == 0 else None)
        bx.plot([i - 0.3, i + 0.3], [r.min()] * 2, color="k", ls="--", lw=1,
                label="minimum" if i == 0 else None)
        bx.scatter(i + rng.uniform(-0.2, 0.2, r.size), r, s=12, color="#3f7fbf", alpha=0.6,
                   edgecolor="none", zorder=3)
    n = len(next(iter(by_dir.values())))
    bx.set_xticks(range(len(vert)), [f"{d}\n({n} placement{'s' * (n != 1)})" for d in vert])
    bx.set_xlim(-0.7, max(len(vert), 1) - 0.3)
    bx.set_ylim(0, top)
    bx.set_yticks(ticks, labels)
    bx.set_ylabel("largest force held (x the object's weight, log scale)")
    bx.grid(axis="y", alpha=0.3)
    bx.set_title("up and down", fontsize=9)
    bx.legend(fontsize=7, frameon=False)
    g = cfg.grasp_test
    fig.text(0.5, 0.01, f"Force on the object's centre, ramped over {g.pull_ramp:g} s, held "
             f"{g.pull_hold:g} s. Held: still held at the end, slipped at most "
             f"{g.tolerance * 1000:g} mm in the hand, at this level and every lower one.\n"
             "Dots: placements (noisy poses at the training angles); line or bar: their median.",
             ha="center", fontsize=7)
    total = sum(len(v) for v in by_dir.values())
    fig.suptitle(f"{SCENARIO_TITLES['pull']} ({total} pulls, {len(result.trials)} worlds)\n"
                 f"{trained}", fontsize=10)
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    return fig


def save_scenario_figure(path: str | Path, result: ScenarioResult, cfg: Config,
                         hand: str) -> Path:
    """Draws `scenario_figure` and writes it as a PNG."""
    fig = scenario_figure(result, cfg, hand)
    return atomic.write_with(path, lambda fh: fig.savefig(fh, format="png"))
