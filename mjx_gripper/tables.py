"""The tables of the robustness scenarios: a scenario's outcomes as rows, and CSV in and out.

`tabulate` turns one TrialSet's outcomes (trials.py) into a row per reporting group
(GROUP_FIELDS: counts and rates of hold / drop / fail) and a row per trial (TRIAL_FIELDS: the
placement, the outcome, heights, fitness and the grasp test's slip); `ScenarioResult` holds a
scenario's rows, `summary_line` its one progress line. `write_csv` / `read_csv` write every
float with all its digits and read numbers back (also used for the sweep report's tables). Pure
numpy: no jax or mujoco import.

The grasp tests (scenarios `pull` and `shake`; grasp_tests.py) add to every trial row
`survived` (held at the end, slip within grasp_test.tolerance: `grasp_tests.survived`) and to
every group row `survived`, `survived_rate` and the median and largest slip (`slip_median_mm`,
`slip_max_mm`). The pull's trial rows also carry `placement`, `direction` and `k`, and its group
rows (one per direction) the largest k held of each placement (`pull_largest`: the largest
level survived with every lower level survived too) as `pulls` (the placements),
`largest_k_mean`, `largest_k_min`, `largest_k_median`, `largest_k_max`, and per level k of the
ladder `survived_<k>x`: the share of placements whose largest k held is at least k. Its counts
(trials, hold, drop, fail) are over the group's worlds, one per placement x level.
"""

from __future__ import annotations

import csv
import dataclasses
import io
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .fitness import CLASS_NAMES, Outcome, classify
from .grasp_tests import DIRECTION_NAMES, largest_held, survived
from .io import atomic
from .judging import class_counts
from .objects import SIZE_FACTOR

if TYPE_CHECKING:
    from .trials import TrialSet

GROUP_FIELDS = ("scenario", "group", "shape", "size", "trials", "hold", "drop", "fail",
                "unstable", "success_rate", "drop_rate", "fail_rate", "credit", "backend")
TRIAL_FIELDS = ("scenario", "group", "shape", "size", "trial", "nominal_angle_deg", "angle_deg",
                "offset_x_mm", "offset_y_mm", "scale", "size_factor", "outcome",
                "max_height_cm", "final_height_cm", "fitness", "unstable", "slip_mm")


@dataclasses.dataclass(frozen=True)
class ScenarioResult:
    """One scenario's tables: a row per group and a row per trial."""

    name: str
    groups: list[dict[str, Any]]
    trials: list[dict[str, Any]]
    seconds: float

    def overall(self) -> dict[str, Any]:
        """All the scenario's trials pooled: counts and rates; for a grasp test also the
        survived count and rate and the slip (`grasp_stats`), for the pull the largest k held
        over every placement x direction (`pull_stats`) and per direction its median
        (`largest_k_median_<direction>`)."""
        codes = {v: k for k, v in CLASS_NAMES.items()}
        row = class_counts(np.array([codes[t["outcome"]] for t in self.trials], np.int8))
        if self.trials and "survived" in self.trials[0]:
            row.update(grasp_stats(self.trials))
        if self.trials and "k" in self.trials[0]:
            row.update(pull_stats(self.trials))
            for d in dict.fromkeys(t["direction"] for t in self.trials):
                sel = [t for t in self.trials if t["direction"] == d]
                row[f"largest_k_median_{d}"] = float(np.median(pull_largest(sel)[1]))
        return row


def grasp_stats(trials: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """survived (count), survived_rate, slip_median_mm and slip_max_mm of grasp-test trial
    rows (NaN rates for none)."""
    ok = np.array([bool(t["survived"]) for t in trials], bool)
    slip = np.array([t["slip_mm"] for t in trials], np.float64)
    n = len(ok)
    return {"survived": int(ok.sum()), "survived_rate": float(ok.mean()) if n else float("nan"),
            "slip_median_mm": float(np.median(slip)) if n else float("nan"),
            "slip_max_mm": float(slip.max()) if n else float("nan")}


def pull_largest(trials: Sequence[dict[str, Any]]) -> tuple[np.ndarray, np.ndarray]:
    """(levels float64[L], largest float64[N]) of pull trial rows: the ladder (every k the rows
    have, increasing) and, for each of the N (placement, direction) pairs in first-seen order,
    the largest k survived with every lower level survived too (grasp_tests.largest_held; a
    level without a row counts as not survived)."""
    levels = np.array(sorted({float(t["k"]) for t in trials}), np.float64)
    at = {k: i for i, k in enumerate(levels)}
    keys = list(dict.fromkeys((t["placement"], t["direction"]) for t in trials))
    index = {k: i for i, k in enumerate(keys)}
    ok = np.zeros((len(keys), len(levels)), bool)
    for t in trials:
        ok[index[(t["placement"], t["direction"])], at[float(t["k"])]] = bool(t["survived"])
    return levels, largest_held(levels, ok)


def pull_stats(trials: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The largest k held of pull trial rows (`pull_largest`): `pulls`, the number of
    (placement, direction) pairs (a direction's row: its placements), their largest k's mean,
    min, median and max, and per level k `survived_<k>x`, the share held at k or more."""
    levels, largest = pull_largest(trials)
    n = len(largest)
    row: dict[str, Any] = {"pulls": n}
    for name, fn in (("mean", np.mean), ("min", np.min), ("median", np.median),
                     ("max", np.max)):
        row[f"largest_k_{name}"] = float(fn(largest)) if n else float("nan")
    for k in levels:
        row[f"survived_{k:g}x"] = float(np.mean(largest >= k)) if n else float("nan")
    return row


def summary_line(result: ScenarioResult) -> str:
    """A scenario's one progress line: its trials and outcome rates (a shake also its survived
    rate and median slip; the pull the median largest k held per direction and the minimum)."""
    o = result.overall()
    head = f"{result.name:<16} {o['trials']:>5} trials  "
    tail = f"  ({result.seconds:.1f} s)"
    if "largest_k_min" in o:
        dirs = [d for d in DIRECTION_NAMES if f"largest_k_median_{d}" in o]
        return (head + "largest k held, median: " + "  ".join(
            f"{d} {o[f'largest_k_median_{d}']:g}x" for d in dirs)
            + f"  min {o['largest_k_min']:g}x" + tail)
    line = (head + f"hold {o['success_rate']:6.1%}  drop {o['drop_rate']:6.1%}  "
            f"fail {o['fail_rate']:6.1%}")
    if "survived_rate" in o:
        line += f"  survived {o['survived_rate']:6.1%}  slip median {o['slip_median_mm']:.1f} mm"
    return line + tail


def group_order(ts: TrialSet) -> list[str]:
    """The groups of a TrialSet in reporting order: the order of its group columns (training
    angles, angle bins, size groups), then any other label in first-seen order."""
    present = dict.fromkeys(ts.group.tolist())
    return [g for g in ts.group_columns if g in present] + [
        g for g in present if g not in ts.group_columns]


def tabulate(name: str, ts: TrialSet, outcome: Outcome, backend: str,
             first_trial: int = 0) -> tuple[list[dict], list[dict]]:
    """(group rows, trial rows) of one TrialSet's outcomes."""
    cfg = ts.cfg
    classes = classify(outcome, cfg)
    unstable = np.asarray(outcome.unstable, bool)
    smp = ts.samples
    test = smp.pull is not None or smp.shake is not None  # a grasp test (grasp_tests.py)
    ok = survived(outcome, cfg) if test else None
    factor = ts.columns.get("size_factor",
                            np.asarray(smp.scale, np.float64) * SIZE_FACTOR[cfg.object.size])
    trials = []
    for i in range(ts.num_trials):
        trials.append({
            "scenario": name, "group": str(ts.group[i]), "shape": cfg.object.shape,
            "size": cfg.object.size, "trial": first_trial + i,
            "angle_deg": float(np.rad2deg(np.float64(smp.angle[i]))),
            "offset_x_mm": float(smp.offset[i, 0]) * 1000.0,
            "offset_y_mm": float(smp.offset[i, 1]) * 1000.0,
            "scale": float(smp.scale[i]), "size_factor": float(factor[i]),
            "outcome": CLASS_NAMES[int(classes[i])],
            "max_height_cm": float(outcome.max_height[i]) * 100.0,
            "final_height_cm": float(outcome.final_height[i]) * 100.0,
            "fitness": float(outcome.fitness[i]), "unstable": bool(unstable[i]),
            "slip_mm": float(outcome.slip[i]) * 1000.0,
            **({"survived": bool(ok[i])} if test else {}),
            **{k: _cell(v[i]) for k, v in ts.columns.items() if k != "size_factor"},
        })
    groups = []
    for label in group_order(ts):
        sel = ts.group == label
        row = {"scenario": name, "group": label, "shape": cfg.object.shape,
               "size": cfg.object.size, **class_counts(classes[sel]),
               "unstable": int(unstable[sel].sum()), "backend": backend}
        row.update(ts.group_columns.get(label, {}))
        mine = [t for t, s in zip(trials, sel, strict=True) if s]
        if test:
            row.update(grasp_stats(mine))
        if "k" in ts.columns:
            row.update(pull_stats(mine))
        groups.append(row)
    return groups, trials


def _cell(v: Any) -> Any:
    """A per-trial column's value: str as it is, an integer as int, else float."""
    if isinstance(v, (str, np.str_)):
        return str(v)
    if isinstance(v, (np.integer, int)) and not isinstance(v, bool):
        return int(v)
    return float(v)


def write_csv(path: str | Path, rows: Sequence[dict[str, Any]],
              first: Sequence[str] = ()) -> Path:
    """Writes rows as CSV (columns: `first`, then any others in first-seen order)."""
    fields = list(first)
    for r in rows:
        fields += [k for k in r if k not in fields]
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=fields, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: _csv_value(r.get(k, "")) for k in fields})
    return atomic.write_text(path, buf.getvalue())


def _csv_value(v: Any) -> Any:
    """Floats with every digit (numpy's too: repr of an np.float64 is 'np.float64(...)')."""
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (float, np.floating)):
        return repr(float(v))
    if isinstance(v, np.integer):
        return int(v)
    return v


def read_csv(path: str | Path) -> list[dict[str, Any]]:
    """Rows of a CSV written by `write_csv`, numbers parsed back."""
    with open(path, newline="") as fh:
        return [{k: _parse(v) for k, v in r.items()} for r in csv.DictReader(fh)]


def _parse(v: str) -> Any:
    if v in ("True", "False"):
        return v == "True"
    for kind in (int, float):
        try:
            return kind(v)
        except ValueError:
            pass
    return v
