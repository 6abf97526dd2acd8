"""`mjx-gripper bench` end to end on a tiny budget (the JAX CPU backend): it writes its JSON and
table. Speed itself is measured by `make bench` on real hardware, never asserted in tests."""

import argparse
import json

import pytest

from mjx_gripper import bench
from mjx_gripper.cli import main
from mjx_gripper.config import load_config


@pytest.mark.slow  # its own MJX compile: the slower tier
def test_bench_writes_results(tmp_path, capsys):
    # the same program as tests/test_sharding.py's one-device run: one compile serves both
    status = main(["bench", "--object", "sphere", "--size", "large", "--batches", "5",
                   "--steps", "60", "--peer", "5", "--peer-threads", "1,2", "--out", str(tmp_path)])
    assert status == 0
    files = list(tmp_path.glob("*.json"))
    assert len(files) == 1
    r = json.loads(files[0].read_text())
    assert r["device"]["platform"] == "cpu"
    (row,) = r["mjx"]
    assert row["worlds"] == 5 and row["steps"] == 60 and row["unstable"] == 0
    assert row["compile_s"] > 0 and row["run_s"] > 0 and row["env_steps_per_s"] > 0
    assert r["peer"]["backend"] == "mujoco" and r["peer"]["worlds"] == 5
    assert r["peer"] in r["peers"] and [p["threads"] for p in r["peers"]] == [1, 2]
    assert r["speedup_vs_peer"] == row["env_steps_per_s"] / r["peer"]["env_steps_per_s"]
    assert r["speedup_at_equal_worlds"] == {"5": r["speedup_vs_peer"]}
    out = capsys.readouterr().out
    assert "env-steps/s" in out and "MuJoCo C peer" in out


def test_bench_rejects_bad_arguments(capsys):
    assert main(["bench", "--batches", "0,x"]) == 2
    assert "--batches" in capsys.readouterr().err
    assert main(["bench", "--set", "physics.cone=round"]) == 2
    assert "physics.cone" in capsys.readouterr().err
    assert main(["bench", "--backend", "mjx,cuda"]) == 2
    assert "auto, mjx, warp" in capsys.readouterr().err


def _options(*argv):
    p = argparse.ArgumentParser()
    bench.add_arguments(p)
    return bench.options(p.parse_args(list(argv)))


def test_peer_defaults_and_rejections():
    # the batch sizes: one population, 4000 and the largest compiled batch
    assert _options()["peer"] == (400, 4000, 16000)
    assert _options("--batches", "400,32000")["peer"] == (400, 4000, 32000)
    assert _options("--batches", "4000")["peer"] == (400, 4000)
    assert _options("--peer", "0")["peer"] == ()
    assert _options("--peer", "8,3", "--peer-threads", "2,1")["peer_threads"] == (2, 1)
    assert bench.peer_threads(16) == (1, 2, 4, 8, 16)
    assert bench.peer_threads(6) == (1, 2, 4, 6) and bench.peer_threads(1) == (1,)
    for flag, text in (("--peer", "0,5"), ("--peer", "x"), ("--peer-threads", "0"),
                       ("--peer-threads", "1,,-2"), ("--peer-threads", "5000")):
        with pytest.raises(ValueError, match=flag):
            _options(flag, text)
    with pytest.raises(ValueError, match="--peer-threads is an option of the timing"):
        _options("--check", "--peer-threads", "1")


def test_peer_scan_threads_then_sizes(monkeypatch):
    """Every thread count at the first size; the other sizes at the best count and at the
    most threads; the summary's best peer and ratios come from those rows."""
    cfg = load_config().with_overrides({"world.num_steps": 20})
    rates = {1: 5.0, 2: 9.0, 4: 7.0}  # 2 threads the fastest at the first size

    def fake(cfg, w, t):
        return {"backend": "mujoco", "worlds": w, "threads": t, "steps": 20, "run_s": 1.0,
                "build_s": 0.0, "env_steps_per_s": rates[t] * w,
                "env_steps_per_s_per_thread": rates[t] * w / t, "hand_evals_per_s": w}

    monkeypatch.setattr(bench, "bench_peer", fake)
    rows = bench.run_peers(cfg, (4, 10), (1, 2, 4), log=lambda _: None)
    assert [(r["worlds"], r["threads"]) for r in rows] == [(4, 1), (4, 2), (4, 4), (10, 2),
                                                           (10, 4)]
    compiled = [{"backend": "mjx", "worlds": 4, "run_s": 1.0, "env_steps_per_s": 360.0},
                {"backend": "mjx", "worlds": 50, "run_s": 1.0, "env_steps_per_s": 900.0}]
    s = bench._summary(cfg, {}, compiled, rows, [])
    assert s["peer"] == rows[3]  # 10 worlds, 2 threads: 90 env-steps/s
    assert s["speedup_vs_peer"] == 900.0 / 90.0
    assert s["speedup_at_equal_worlds"] == {"4": 360.0 / 36.0}


def test_peer_times_the_stepping_apart_from_the_models():
    cfg = load_config().with_overrides({"world.num_steps": 20})
    r = bench.bench_peer(cfg, 3, 1)
    assert r["worlds"] == 3 and r["threads"] == 1 and r["steps"] == 20
    assert r["build_s"] > 0 and r["run_s"] > 0
    assert r["env_steps_per_s"] == 3 * 20 / r["run_s"] == r["env_steps_per_s_per_thread"]
