"""`mjx-gripper bench` end to end on a tiny budget (the JAX CPU backend): it writes its JSON and
table. Speed itself is measured by `make bench` on real hardware, never asserted in tests."""

import json

import pytest

from mjx_gripper.cli import main


@pytest.mark.slow  # its own MJX compile: the slower tier
def test_bench_writes_results(tmp_path, capsys):
    # the same program as tests/test_sharding.py's one-device run: one compile serves both
    status = main(["bench", "--object", "sphere", "--size", "large", "--batches", "5",
                   "--steps", "60", "--peer", "5", "--out", str(tmp_path)])
    assert status == 0
    files = list(tmp_path.glob("*.json"))
    assert len(files) == 1
    r = json.loads(files[0].read_text())
    assert r["device"]["platform"] == "cpu"
    (row,) = r["mjx"]
    assert row["worlds"] == 5 and row["steps"] == 60 and row["unstable"] == 0
    assert row["compile_s"] > 0 and row["run_s"] > 0 and row["env_steps_per_s"] > 0
    assert r["peer"]["backend"] == "mujoco" and r["peer"]["worlds"] == 5
    assert r["speedup_vs_peer"] == row["env_steps_per_s"] / r["peer"]["env_steps_per_s"]
    out = capsys.readouterr().out
    assert "env-steps/s" in out and "MuJoCo C peer" in out


def test_bench_rejects_bad_arguments(capsys):
    assert main(["bench", "--batches", "0,x"]) == 2
    assert "--batches" in capsys.readouterr().err
    assert main(["bench", "--set", "physics.cone=round"]) == 2
    assert "physics.cone" in capsys.readouterr().err
    assert main(["bench", "--backend", "mjx,cuda"]) == 2
    assert "auto, mjx, warp" in capsys.readouterr().err
