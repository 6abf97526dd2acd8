"""What a kept result was made with, and whether it still holds (docs/kept_results.toml).

A result kept in the repository (the reproduction report, the controller study's figure, the
lifted-bonus study, README's results) was made by code at one commit under one set of pinned
packages. `docs/kept_results.toml` lists each with its regenerating command, its commit, the
versions it ran under (MuJoCo, MJX, MuJoCo Warp, jax) and the digest of the physics it
depends on (`physics_digest`). `stale_reasons` says why a record no longer matches this checkout;
tests/test_provenance.py fails when a result claims to be current and is not, so a pin move or a
change of the physics makes the next commit regenerate it or mark it stale with the reason.

The physics digest hashes the source of the modules that decide an outcome (PHYSICS_MODULES:
scene, model, episode, controller, fitness, ...; and BACKEND_MODULES of the backends the result
ran on) as Python's abstract syntax trees without docstrings and without what a `raise` says,
and the config files' values: an edited comment, docstring or error message changes nothing, an
edited number or line of code does.
"""

from __future__ import annotations

import ast
import hashlib
import json
import tomllib
from importlib import metadata
from pathlib import Path
from typing import Any

PACKAGE = Path(__file__).resolve().parent
ROOT = PACKAGE.parent
KEPT_RESULTS = ROOT / "docs" / "kept_results.toml"
PHYSICS_MODULES = (
    "arrays.py", "config.py", "controller.py", "controller_genes.py", "episode.py",
    "evaluation.py", "evolve.py", "fitness.py", "genome.py", "grasp_tests.py", "judging.py",
    "model.py", "objects.py", "ode.py", "operators.py", "refine.py", "samples.py", "scene.py",
    "self_contacts.py", "worlds.py", "backends/base.py",
)
BACKEND_MODULES = {
    "mujoco": ("backends/mujoco_c.py",),
    "mjx": ("mjx_fixes.py", "backends/jax_rollout.py", "backends/mjx.py"),
    "warp": ("mjx_fixes.py", "backends/jax_rollout.py", "backends/warp.py"),
}
PHYSICS_CONFIGS = ("default.toml", "thesis.toml", "fast.toml", "reference_hands.toml")
PACKAGES = ("mujoco", "mujoco-mjx", "warp-lang", "jax")


def _strip_docstrings(tree: ast.AST) -> ast.AST:
    """The tree without docstrings and without the exceptions `raise` statements build."""
    for node in ast.walk(tree):
        if isinstance(node, ast.Raise):
            node.exc = node.cause = None
        body = getattr(node, "body", None)
        if (isinstance(body, list) and body and isinstance(body[0], ast.Expr)
                and isinstance(body[0].value, ast.Constant)
                and isinstance(body[0].value.value, str)):
            node.body = body[1:] or [ast.Pass()]
    return tree


def physics_digest(backends=tuple(BACKEND_MODULES)) -> str:
    """sha256 of the physics modules' code and those of `backends` (no comments, docstrings or
    error messages) and the configs' values."""
    h = hashlib.sha256()
    extra = sorted({m for b in backends for m in BACKEND_MODULES[b]})
    for name in (*PHYSICS_MODULES, *extra):
        tree = _strip_docstrings(ast.parse((PACKAGE / name).read_text()))
        h.update(name.encode() + b"\0" + ast.dump(tree).encode() + b"\0")
    for name in PHYSICS_CONFIGS:
        values = tomllib.loads((ROOT / "configs" / name).read_text())
        h.update(name.encode() + b"\0" + json.dumps(values, sort_keys=True).encode() + b"\0")
    return h.hexdigest()


def versions() -> dict[str, str]:
    """The installed versions of the packages a result depends on ('' if one is absent)."""
    out = {}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = ""
    return out


def pinned_versions() -> dict[str, str]:
    """The versions pyproject.toml pins (dependencies and extras), by package name."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    reqs = list(project["dependencies"])
    for extra in project.get("optional-dependencies", {}).values():
        reqs += extra
    pins = {}
    for r in reqs:
        if "==" in r:
            name, version = r.split("==", 1)
            pins[name.split("[")[0].strip()] = version.strip()
    return {name: pins.get(name, "") for name in PACKAGES}


def record_now(commit: str, backends=tuple(BACKEND_MODULES)) -> dict[str, Any]:
    """A kept result's record for a result made now at `commit` on `backends`."""
    return {"commit": commit, "backends": list(backends), "versions": versions(),
            "physics_digest": physics_digest(backends)}


def stale_reasons(record: dict[str, Any]) -> list[str]:
    """Why a kept result's record does not match this checkout (empty: it holds)."""
    reasons = []
    pins = pinned_versions()
    made = record.get("versions", {})
    for name in PACKAGES:
        if made.get(name, "") != pins[name]:
            reasons.append(f"{name} {made.get(name) or '?'} (pinned: {pins[name] or 'none'})")
    backends = record.get("backends", tuple(BACKEND_MODULES))
    if record.get("physics_digest") != physics_digest(backends):
        reasons.append("the physics code or configs changed since (provenance.physics_digest)")
    return reasons


def kept_results(path: Path = KEPT_RESULTS) -> dict[str, dict[str, Any]]:
    """docs/kept_results.toml: name -> record."""
    return tomllib.loads(path.read_text())["result"]


if __name__ == "__main__":  # python -m mjx_gripper.provenance COMMIT [BACKEND ...]: a record
    import sys

    rec = record_now(sys.argv[1] if len(sys.argv) > 1 else "",
                     tuple(sys.argv[2:]) or tuple(BACKEND_MODULES))
    print(f'commit = "{rec["commit"]}"')
    print("backends = [" + ", ".join(f'"{b}"' for b in rec["backends"]) + "]")
    print("versions = { " + ", ".join(f'{k} = "{v}"' for k, v in rec["versions"].items())
          + " }")
    print(f'physics_digest = "{rec["physics_digest"]}"')
