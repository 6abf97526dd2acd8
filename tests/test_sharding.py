"""The MJX evaluation sharded over several devices gives exactly the single-device results.

Runs in subprocesses: the forced host device count must be set before JAX starts.
"""

import json
import os
import subprocess
import sys

import pytest

SCRIPT = r"""
import json, sys
import numpy as np
import jax
from mjx_gripper.bench import bench_worlds
from mjx_gripper.config import load_config
from mjx_gripper.evaluation import Evaluator
cfg = load_config(overrides={"object.size": "large", "world.num_steps": 60})
ev = Evaluator(cfg, backend="mjx")
out = ev.simulate(bench_worlds(cfg, 5, seed=2))  # 5 worlds: padded to 6 on 2 devices
print(json.dumps({"devices": jax.device_count(),
                  "fitness": np.asarray(out.fitness).tolist(),
                  "touch_time": np.asarray(out.touch_time).tolist(),
                  "final_height": np.asarray(out.final_height).tolist()}))
"""


def run(devices: int) -> dict:
    env = dict(os.environ, JAX_PLATFORMS="cpu",
               XLA_FLAGS=f"--xla_force_host_platform_device_count={devices}")
    proc = subprocess.run([sys.executable, "-c", SCRIPT], env=env, capture_output=True,
                          text=True, timeout=900, check=False)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.mark.slow
def test_two_devices_match_one():
    one, two = run(1), run(2)
    assert one["devices"] == 1 and two["devices"] == 2
    assert len(two["fitness"]) == 5  # padding removed
    assert one == {**two, "devices": 1}
