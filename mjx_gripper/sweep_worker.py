"""One process of a sweep split over workers (`sweep.run_workers`, `mjx-gripper sweep
--workers N`): `python -m mjx_gripper.sweep_worker PLAN.json` evolves the runs the plan lists
(each a dict of config overrides on the plan's base config) with `sweep.evolve_groups`, printing
the same progress lines as a sweep in one process. The parent picks this process's GPU
(CUDA_VISIBLE_DEVICES) and writes the report afterwards. A Ray task (`sweep_ray.py`) runs the
same `run_plan` on its group.
"""

from __future__ import annotations

import contextlib
import io
import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from .config import load_config


def run_plan(plan: dict[str, Any], progress: Callable[[str], None]) -> None:
    """Evolves a plan's runs ({"config": PATH or None, "runs": [overrides, ...]}), resuming
    partial runs from their checkpoints and skipping finished ones (sweep.evolve_groups)."""
    cfgs = [load_config(plan["config"], run) for run in plan["runs"]]
    with contextlib.redirect_stdout(io.StringIO()):  # cli.quiet_imports: mjx's warp notice
        import mujoco.mjx  # noqa: F401

    from .scenarios import Evaluators
    from .sweep import evolve_groups

    evaluators = Evaluators(cfgs[0].run.backend)
    try:
        evolve_groups(cfgs, evaluators, progress)
    finally:
        evaluators.close()


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print("usage: python -m mjx_gripper.sweep_worker PLAN.json", file=sys.stderr)
        return 2
    plan = json.loads(Path(argv[0]).read_text())
    try:
        run_plan(plan, lambda line: print(line, flush=True))
    except KeyboardInterrupt:
        return 130
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
