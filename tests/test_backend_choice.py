"""`run.backend = "auto"`: which simulator a machine gets (evaluation.resolve_backend)."""
import importlib.util
from types import SimpleNamespace

import jax
import pytest

from mjx_gripper import evaluation


def _machine(monkeypatch, backend, kind, has_warp):
    monkeypatch.setattr(jax, "default_backend", lambda: backend)
    monkeypatch.setattr(jax, "devices", lambda: [SimpleNamespace(platform=backend,
                                                                 device_kind=kind)])
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: (object() if has_warp else None) if name == "warp"
                        else real(name, *a))


@pytest.mark.parametrize("backend, kind, has_warp, expected", [
    ("gpu", "NVIDIA H100 80GB HBM3", True, "warp"),   # the fastest measured (benchmarks/NOTES.md)
    ("gpu", "NVIDIA H100 80GB HBM3", False, "mjx"),   # no warp-lang: MJX's JAX backend
    ("gpu", "AMD Instinct MI300X", True, "mjx"),      # Warp needs CUDA
    ("tpu", "TPU v5 lite", True, "mjx"),
    ("cpu", "cpu", True, "mujoco"),                   # a CPU gets MuJoCo C on all cores
])
def test_auto_backend(monkeypatch, backend, kind, has_warp, expected):
    _machine(monkeypatch, backend, kind, has_warp)
    assert evaluation.resolve_backend("auto") == expected


def test_named_backend_is_kept(monkeypatch):
    _machine(monkeypatch, "cpu", "cpu", False)
    assert [evaluation.resolve_backend(b) for b in ("mjx", "warp", "mujoco")] == \
        ["mjx", "warp", "mujoco"]


@pytest.mark.parametrize("backend, platform, expected", [
    ("mujoco", "cpu", True),                        # tested bit-identical (test_evolve*)
    ("mjx", "cpu", True),                           # reruns of one call (NOTES 16, 17)
    ("warp", "gpu", False), ("mjx", "gpu", False),  # seen on an H100 (benchmarks/NOTES.md)
    ("warp", "cpu", None),                          # not measured
])
def test_bit_reproducible_says_what_was_measured(monkeypatch, backend, platform, expected):
    from mjx_gripper import evolve

    _machine(monkeypatch, platform, "NVIDIA H100 80GB HBM3", True)
    assert evolve.bit_reproducible(backend) is expected
