"""The tables of the robustness scenarios: a scenario's outcomes as rows, and CSV in and out.

`tabulate` turns one TrialSet's outcomes (trials.py) into a row per reporting group
(GROUP_FIELDS: counts and rates of hold / drop / fail) and a row per trial (TRIAL_FIELDS: the
placement, the outcome, heights and fitness); `ScenarioResult` holds a scenario's rows.
`write_csv` / `read_csv` write every float with all its digits and read numbers back (also used
for the sweep report's tables). Pure numpy: no jax or mujoco import.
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
from .io import atomic
from .judging import class_counts
from .objects import SIZE_FACTOR

if TYPE_CHECKING:
    from .trials import TrialSet

GROUP_FIELDS = ("scenario", "group", "shape", "size", "trials", "hold", "drop", "fail",
                "unstable", "success_rate", "drop_rate", "fail_rate", "credit", "backend")
TRIAL_FIELDS = ("scenario", "group", "shape", "size", "trial", "nominal_angle_deg", "angle_deg",
                "offset_x_mm", "offset_y_mm", "scale", "size_factor", "outcome",
                "max_height_cm", "final_height_cm", "fitness", "unstable")


@dataclasses.dataclass(frozen=True)
class ScenarioResult:
    """One scenario's tables: a row per group and a row per trial."""

    name: str
    groups: list[dict[str, Any]]
    trials: list[dict[str, Any]]
    seconds: float

    def overall(self) -> dict[str, Any]:
        """All the scenario's trials pooled: counts and rates."""
        codes = {v: k for k, v in CLASS_NAMES.items()}
        return class_counts(np.array([codes[t["outcome"]] for t in self.trials], np.int8))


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
    groups = []
    for label in group_order(ts):
        sel = ts.group == label
        row = {"scenario": name, "group": label, "shape": cfg.object.shape,
               "size": cfg.object.size, **class_counts(classes[sel]),
               "unstable": int(unstable[sel].sum()), "backend": backend}
        row.update(ts.group_columns.get(label, {}))
        groups.append(row)
    smp = ts.samples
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
            **{k: float(v[i]) for k, v in ts.columns.items() if k != "size_factor"},
        })
    return groups, trials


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
