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
    """A record made now holds; another MuJoCo, or one changed number in the physics code, makes
    it stale, while an edited comment or docstring does not."""
    rec = pv.record_now("abc1234")
    assert pv.versions() == pv.pinned_versions()
    assert pv.stale_reasons(rec) == []
    assert pv.stale_reasons({**rec, "versions": {**rec["versions"], "mujoco": "3.17.0"}})
    src = (pv.PACKAGE / "fitness.py").read_text()
    pkg = tmp_path / "pkg"
    (pkg / "backends").mkdir(parents=True)
    for name in pv.PHYSICS_MODULES:
        (pkg / name).write_text((pv.PACKAGE / name).read_text())
    monkeypatch.setattr(pv, "PACKAGE", pkg)
    assert pv.physics_digest() == rec["physics_digest"]
    (pkg / "fitness.py").write_text(src.replace('"""The thesis', '"""Edited. The thesis', 1)
                                    + "\n# a comment\n")
    assert pv.physics_digest() == rec["physics_digest"]
    (pkg / "fitness.py").write_text(src.replace("CM = 100.0", "CM = 100.1"))
    assert pv.physics_digest() != rec["physics_digest"]
