"""notebooks/sweep.ipynb: stored without outputs, and runs end to end on the CI budget
(MJX_GRIPPER_NB_TINY=1: MuJoCo C, seconds)."""

import os
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOK = Path(__file__).resolve().parent.parent / "notebooks" / "sweep.ipynb"


def test_notebook_is_stored_without_outputs():
    nb = nbformat.read(NOTEBOOK, as_version=4)
    nbformat.validate(nb)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert code, "no code cells"
    for cell in code:
        assert cell.outputs == [] and cell.execution_count is None


@pytest.fixture
def tiny_env(tmp_path):
    saved = {k: os.environ.get(k) for k in ("MJX_GRIPPER_NB_TINY", "MJX_GRIPPER_NB_OUT")}
    os.environ["MJX_GRIPPER_NB_TINY"] = "1"
    os.environ["MJX_GRIPPER_NB_OUT"] = str(tmp_path / "sweep")
    yield tmp_path / "sweep"
    for k, v in saved.items():
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v


@pytest.mark.slow
def test_notebook_runs_a_tiny_sweep(tiny_env):
    nb = nbformat.read(NOTEBOOK, as_version=4)
    NotebookClient(nb, timeout=300, kernel_name="python3",
                   resources={"metadata": {"path": str(NOTEBOOK.parent.parent)}}).execute()
    out = tiny_env
    assert (out / "report.md").exists()
    for seed in (0, 1):
        assert (out / "sphere-medium" / f"seed-{seed}" / "robustness" / "summary.json").exists()
    for name in ("fitness_curves", "success_breakdown", "blocks_by_size", "per_angle_success",
                 "success_vs_size"):
        assert (out / f"{name}.png").exists(), name
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    images = [o for o in outputs if "image/png" in o.get("data", {})]
    assert len(images) == 5  # the figures, drawn in the notebook
    text = "".join(o.get("data", {}).get("text/markdown", "") for o in outputs)
    assert "28%" in text and "93%" in text  # the report's thesis numbers, shown
