"""Kept results cannot go stale unnoticed (mjx_gripper/provenance.py, docs/kept_results.toml)."""

from __future__ import annotations

import pytest

from mjx_gripper import provenance as pv


@pytest.mark.parametrize("name", sorted(pv.kept_results()))
def test_a_kept_result_is_current_or_says_why_not(name):
    """A result claiming to be current was made under the pinned versions and today's physics;
    one that is not says why, and every path it names exists."""
    rec = pv.kept_results()[name]
    assert rec["status"] in ("current", "stale"), rec["status"]
    for path in rec["paths"]:
        assert (pv.ROOT / path).exists(), path
    if rec["status"] == "current":
        assert pv.stale_reasons(rec) == [], (
            f"{name} is stale: {pv.stale_reasons(rec)}; regenerate it ({rec['command']}) or "
            "mark it stale in docs/kept_results.toml")
    else:
        assert len(rec["stale"]) > 20


def test_the_digest_sees_code_and_values_not_comments(tmp_path, monkeypatch):
    """A record made now holds; another MuJoCo, or one changed number in the physics code,
    makes it stale, while an edited comment, docstring or error message does not; a backend's
    own module counts only for the results made on that backend."""
    rec = pv.record_now("abc1234")
    c_only = pv.record_now("abc1234", ("mujoco",))
    assert pv.versions() == pv.pinned_versions()
    assert pv.stale_reasons(rec) == [] and pv.stale_reasons(c_only) == []
    assert pv.stale_reasons({**rec, "versions": {**rec["versions"], "mujoco": "3.17.0"}})
    pkg = tmp_path / "pkg"
    (pkg / "backends").mkdir(parents=True)
    for name in {*pv.PHYSICS_MODULES, *sum(pv.BACKEND_MODULES.values(), ())}:
        (pkg / name).write_text((pv.PACKAGE / name).read_text())
    monkeypatch.setattr(pv, "PACKAGE", pkg)
    assert pv.physics_digest() == rec["physics_digest"]

    def edit(name, old, new):
        text = (pv.PACKAGE / name).read_text()
        assert old in text
        (pkg / name).write_text(text.replace(old, new, 1))

    edit("fitness.py", '"""The thesis', '"""Edited. The thesis')  # a docstring
    edit("episode.py", "# a static choice", "# edited: a static choice")  # a comment
    assert pv.physics_digest() == rec["physics_digest"]
    edit("scene.py", "impedance cap (d <=", "impedance limit (d <=")  # an error message
    assert pv.physics_digest() == rec["physics_digest"]
    edit("fitness.py", "CM = 100.0", "CM = 100.1")  # a number
    assert pv.physics_digest() != rec["physics_digest"]
    edit("fitness.py", "CM = 100.1", "CM = 100.0")  # back as it was
    assert pv.physics_digest() == rec["physics_digest"]
    edit("backends/warp.py", "from __future__ import annotations",
         "from __future__ import annotations\nEDITED = 1")  # a line of one backend
    assert pv.physics_digest(("mujoco",)) == c_only["physics_digest"]
    assert pv.physics_digest() != rec["physics_digest"]
