"""Checkpoints of an evolution (docs/design.md, 'Figures and files'): `checkpoint/state.npz` +
`state.json`.

`state.npz` holds the whole EvolutionState (population, fitness, per-sample outcomes, best-ever
hand and fitness, generation) as numpy arrays; it is all a resume needs besides the config, since
generation g's key is fold_in(key(seed), g). `state.json` is a readable sidecar (generation,
number of generations, seed, backend, sizes, best fitness, the npz's SHA-256).

Both are written atomically, the npz first. A kill between the two renames leaves a complete new
npz beside the previous sidecar; `load` takes the generation from the npz itself, so it is never
fooled, and the next save rewrites the sidecar. A damaged or partial file (a copy cut short, a
disk error) is a `RunDirError` naming it, never a raw zip, pickle or JSON error.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import json
import zipfile
from pathlib import Path
from typing import Any

import jax.numpy as jnp
import numpy as np

from mjx_gripper import controller_genes as cg
from mjx_gripper.fitness import Outcome
from mjx_gripper.genome import Genome
from mjx_gripper.io import atomic
from mjx_gripper.io.run_dir import RunDirError, error_text

STATE_FILE = "state.npz"
INFO_FILE = "state.json"
FORMAT_VERSION = 1
# Outcome fields newer than format 1's first checkpoints, and what an older one reads them as
ADDED_OUTCOME_FIELDS = {"overflow": False, "slip": np.float32(0.0),
                        # not recorded before the riding rule (fitness.classify): an older
                        # checkpoint's samples are judged as they were when it was written
                        "palm_clearance": np.float32(np.inf), "touch_end": True}
# What reading a damaged npz or sidecar raises (zip, npy header, missing array, JSON, I/O).
_DAMAGE = (OSError, ValueError, KeyError, EOFError, TypeError, zipfile.BadZipFile)


def damaged(path: Path, error: BaseException | str) -> RunDirError:
    """The one line for a checkpoint file that cannot be read (`error`: what reading it raised,
    or the reason in words)."""
    if isinstance(error, BaseException):
        error = error_text(error)
    run = path.parent.parent
    return RunDirError(f"{path}: damaged checkpoint ({error}); the run "
                       f"cannot continue from it: delete {run} (or choose another "
                       "--run-dir/--out) to start afresh, or restore the file from a copy")


def _genome_arrays(prefix: str, g: Genome) -> dict[str, np.ndarray]:
    arrays = {f"{prefix}_active": np.asarray(g.active, bool),
              f"{prefix}_length": np.asarray(g.length, np.float32),
              f"{prefix}_height": np.asarray(g.height, np.float32)}
    if g.controller is not None:  # the evolved controller's genes
        for f in dataclasses.fields(g.controller):
            arrays[f"{prefix}_controller_{f.name}"] = np.asarray(getattr(g.controller, f.name))
    return arrays


def _genome(arrays: Any, prefix: str) -> Genome:
    controller = None
    names = [f.name for f in dataclasses.fields(cg.ControllerGenes)]
    if f"{prefix}_controller_{names[0]}" in arrays.files:
        controller = cg.ControllerGenes(**{
            n: jnp.asarray(arrays[f"{prefix}_controller_{n}"]) for n in names})
    return Genome(active=jnp.asarray(arrays[f"{prefix}_active"]),
                  length=jnp.asarray(arrays[f"{prefix}_length"]),
                  height=jnp.asarray(arrays[f"{prefix}_height"]), controller=controller)


def _check_zip(path: Path) -> None:
    """A RunDirError unless `path` is a zip archive: np.load would take any other file for a
    pickle and say that pickles are refused, which misleads."""
    try:
        ok = zipfile.is_zipfile(path)
    except OSError as e:
        raise damaged(path, e) from None
    if not ok:
        raise damaged(path, "not an .npz archive: cut short, emptied or overwritten")


def _outcome_field(arrays: Any, name: str) -> np.ndarray:
    """One Outcome field of the npz; a field added to Outcome since the checkpoint was written
    (ADDED_OUTCOME_FIELDS: a flag reads as False everywhere, the grasp test's slip as 0: no
    evolution runs a test but fitness.pull's, whose runs are newer)."""
    key = f"outcome_{name}"
    if key not in arrays.files and name in ADDED_OUTCOME_FIELDS:
        fill = ADDED_OUTCOME_FIELDS[name]
        return np.full(np.shape(arrays["outcome_unstable"]), fill, np.asarray(fill).dtype)
    return np.array(arrays[key])


def state_arrays(state) -> dict[str, np.ndarray]:
    """An EvolutionState as named numpy arrays (the npz's contents)."""
    arrays = {
        "format_version": np.int64(FORMAT_VERSION),
        "generation": np.int64(state.generation),
        "fitness": np.asarray(state.fitness, np.float32),
        "best_fitness": np.asarray(state.best_fitness, np.float32),
        **_genome_arrays("population", state.population),
        **_genome_arrays("best", state.best),
    }
    for name, value in state.outcome._asdict().items():
        arrays[f"outcome_{name}"] = np.asarray(value)
    return arrays


def save(directory: str | Path, state, info: dict[str, Any]) -> None:
    """Writes state.npz then state.json atomically; `info` is added to the sidecar."""
    directory = Path(directory)
    buf = io.BytesIO()
    np.savez(buf, **state_arrays(state))
    data = buf.getvalue()
    atomic.write_bytes(directory / STATE_FILE, data)
    sidecar = {
        "format_version": FORMAT_VERSION,
        "generation": int(state.generation),
        "best_fitness": float(state.best_fitness),
        "population_size": int(np.shape(state.fitness)[0]),
        "num_samples": int(np.shape(state.outcome.fitness)[-1]),
        **info,
        "sha256": hashlib.sha256(data).hexdigest(),
    }
    atomic.write_text(directory / INFO_FILE, json.dumps(sidecar, indent=2) + "\n")


def read_info(directory: str | Path) -> dict[str, Any] | None:
    """The sidecar of the checkpoint in `directory`, or None if there is no checkpoint."""
    directory = Path(directory)
    if not (directory / STATE_FILE).exists() or not (directory / INFO_FILE).exists():
        return None
    try:
        info = json.loads((directory / INFO_FILE).read_text())
        if not isinstance(info, dict) or not isinstance(info.get("num_generations", 0), int):
            raise ValueError("not a checkpoint sidecar")
    except _DAMAGE as e:
        raise damaged(directory / INFO_FILE, e) from None
    _check_zip(directory / STATE_FILE)
    try:
        with np.load(directory / STATE_FILE) as arrays:  # the npz is the truth (module doc)
            info["generation"] = int(arrays["generation"])
    except _DAMAGE as e:
        raise damaged(directory / STATE_FILE, e) from None
    return info


def load(directory: str | Path):
    """(EvolutionState, sidecar dict) from `directory`; FileNotFoundError if there is none."""
    from mjx_gripper.evolve import EvolutionState  # evolve imports this module

    directory = Path(directory)
    path = directory / STATE_FILE
    if not path.exists():
        raise FileNotFoundError(f"no checkpoint at {path}")
    _check_zip(path)
    try:
        with np.load(path) as arrays:
            version = int(arrays["format_version"])
            if version != FORMAT_VERSION:
                raise RunDirError(f"{path}: checkpoint format {version}, this version reads "
                                  f"format {FORMAT_VERSION}")
            outcome = Outcome(**{name: _outcome_field(arrays, name)
                                 for name in Outcome._fields})
            state = EvolutionState(
                population=_genome(arrays, "population"),
                fitness=np.array(arrays["fitness"]),
                outcome=outcome,
                best=_genome(arrays, "best"),
                best_fitness=np.array(arrays["best_fitness"]),
                generation=int(arrays["generation"]),
            )
    except _DAMAGE as e:
        raise damaged(path, e) from None
    info = read_info(directory) or {}
    return state, info
