"""The Warp external-stream workaround (`backends.warp._refcount_external_streams`): a CUDA
stream that XLA hands to Warp stays registered while any wrapper of it is alive. Checked against
a stand-in for `warp.Stream` that records native register/unregister calls, so it runs without a
GPU."""
import gc
from types import SimpleNamespace

from mjx_gripper.backends.warp import _refcount_external_streams


def _fake_warp(calls):
    class Stream:
        def __init__(self, device=None, priority=0, **kwargs):
            self.cuda_stream = kwargs.get("cuda_stream") or 1000 + len(calls)
            calls.append(("register", self.cuda_stream))

        def __del__(self):
            calls.append(("unregister", self.cuda_stream))

    return SimpleNamespace(_src=SimpleNamespace(context=SimpleNamespace(Stream=Stream))), Stream


def test_stream_stays_registered_while_a_wrapper_lives():
    calls = []
    warp, Stream = _fake_warp(calls)  # noqa: N806 - the class under test
    _refcount_external_streams(warp)
    _refcount_external_streams(warp)  # idempotent: one patch, not two
    old = Stream("cuda:0", cuda_stream=42)
    new = Stream("cuda:0", cuda_stream=42)
    del old
    gc.collect()
    assert ("unregister", 42) not in calls  # `new` still wraps stream 42
    del new
    gc.collect()
    assert calls.count(("unregister", 42)) == 1


def test_owned_streams_unchanged():
    calls = []
    warp, Stream = _fake_warp(calls)  # noqa: N806 - the class under test
    _refcount_external_streams(warp)
    s = Stream("cuda:0")  # Warp's own stream: destroyed when collected, as before
    key = s.cuda_stream
    del s
    gc.collect()
    assert ("unregister", key) in calls
