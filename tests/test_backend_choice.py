"""`run.backend = "auto"`: which simulator a machine gets (backends.registry.resolve, preferred),
and what each backend says of its reruns (`Backend.bit_reproducible`)."""
import importlib.util
from types import SimpleNamespace

import jax
import pytest

from mjx_gripper.backends import registry
from mjx_gripper.backends.mjx import MjxBackend
from mjx_gripper.backends.mujoco_c import MujocoC
from mjx_gripper.backends.warp import WarpBackend


def _machine(monkeypatch, backend, kind, has_warp):
    monkeypatch.setattr(jax, "default_backend", lambda: backend)
    monkeypatch.setattr(jax, "devices", lambda: [SimpleNamespace(platform=backend,
                                                                 device_kind=kind, id=0)])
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
    assert registry.resolve("auto") == expected
    assert registry.preferred()[0] == expected


@pytest.mark.parametrize("backend, kind, has_warp, expected", [
    ("gpu", "NVIDIA H100 80GB HBM3", True, ["warp", "mjx", "mujoco"]),
    ("gpu", "NVIDIA H100 80GB HBM3", False, ["mjx", "mujoco"]),
    ("gpu", "AMD Instinct MI300X", True, ["mjx", "mujoco"]),
    ("tpu", "TPU v5 lite", True, ["mjx", "mujoco"]),
    ("cpu", "cpu", True, ["mujoco", "mjx"]),
])
def test_preferred_backends_best_first(monkeypatch, backend, kind, has_warp, expected):
    _machine(monkeypatch, backend, kind, has_warp)
    assert registry.preferred() == expected


def test_named_backend_is_kept(monkeypatch):
    _machine(monkeypatch, "cpu", "cpu", False)
    assert [registry.resolve(b) for b in ("mjx", "warp", "mujoco")] == \
        ["mjx", "warp", "mujoco"]


def test_unknown_backend_is_refused():
    with pytest.raises(ValueError, match="auto, mjx, warp, mujoco"):
        registry.resolve("cuda")


@pytest.mark.parametrize("cls, platform, expected", [
    (MujocoC, "cpu", True),                         # tested bit-identical (test_evolve*)
    (MjxBackend, "cpu", True),                      # reruns of one call (NOTES 16, 17)
    (WarpBackend, "gpu", False), (MjxBackend, "gpu", False),  # seen on an H100 (NOTES.md)
    (WarpBackend, "cpu", None),                     # not measured
])
def test_bit_reproducible_says_what_was_measured(monkeypatch, cls, platform, expected):
    """The property read on the class's own code, without building a backend (no model, no
    compile): `bit_reproducible` and `reproducibility_note` look only at the JAX device."""
    _machine(monkeypatch, platform, "NVIDIA H100 80GB HBM3", True)
    backend = object.__new__(cls)  # the properties need no state of an instance
    assert backend.bit_reproducible is expected
    # a backend that is not bit-reproducible says why, and how to get bit-identical reruns
    note = backend.reproducibility_note
    if expected is False:
        assert note and "--backend mujoco" in note
    else:
        assert note is None
