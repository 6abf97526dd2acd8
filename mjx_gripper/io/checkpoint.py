"""Checkpoints of an evolution (STYLE 'Run directory'): `checkpoint/state.npz` + `state.json`.

`state.npz` holds the whole EvolutionState (population, fitness, per-sample outcomes, best-ever
hand and fitness, generation) as numpy arrays; it is all a resume needs besides the config, since
generation g's key is fold_in(key(seed), g). `state.json` is a readable sidecar (generation,
number of generations, seed, backend, sizes, best fitness, the npz's SHA-256).

Both are written atomically, the npz first. A kill between the two renames leaves a complete new
npz beside the previous sidecar; `load` takes the generation from the npz itself, so it is never
fooled, and the next save rewrites the sidecar.
"""

from __future__ import annotations

import hashlib
import io
import json
from pathlib import Path
from typing import Any

import jax.numpy as jnp
import numpy as np

from mjx_gripper.fitness import Outcome
from mjx_gripper.genome import Genome
from mjx_gripper.io import atomic

STATE_FILE = "state.npz"
INFO_FILE = "state.json"
FORMAT_VERSION = 1


def _genome_arrays(prefix: str, g: Genome) -> dict[str, np.ndarray]:
    return {f"{prefix}_active": np.asarray(g.active, bool),
            f"{prefix}_length": np.asarray(g.length, np.float32),
            f"{prefix}_height": np.asarray(g.height, np.float32)}


def _genome(arrays: Any, prefix: str) -> Genome:
    return Genome(active=jnp.asarray(arrays[f"{prefix}_active"]),
                  length=jnp.asarray(arrays[f"{prefix}_length"]),
                  height=jnp.asarray(arrays[f"{prefix}_height"]))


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
    info = json.loads((directory / INFO_FILE).read_text())
    with np.load(directory / STATE_FILE) as arrays:  # the npz is the truth (see module doc)
        info["generation"] = int(arrays["generation"])
    return info


def load(directory: str | Path):
    """(EvolutionState, sidecar dict) from `directory`; FileNotFoundError if there is none."""
    from mjx_gripper.evolve import EvolutionState  # evolve imports this module

    directory = Path(directory)
    path = directory / STATE_FILE
    if not path.exists():
        raise FileNotFoundError(f"no checkpoint at {path}")
    with np.load(path) as arrays:
        version = int(arrays["format_version"])
        if version != FORMAT_VERSION:
            raise ValueError(f"{path}: checkpoint format {version}, expected {FORMAT_VERSION}")
        outcome = Outcome(**{name: np.array(arrays[f"outcome_{name}"])
                             for name in Outcome._fields})
        state = EvolutionState(
            population=_genome(arrays, "population"),
            fitness=np.array(arrays["fitness"]),
            outcome=outcome,
            best=_genome(arrays, "best"),
            best_fitness=np.array(arrays["best_fitness"]),
            generation=int(arrays["generation"]),
        )
    info = read_info(directory) or {}
    return state, info
