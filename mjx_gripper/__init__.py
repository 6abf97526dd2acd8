"""mjx_gripper: evolve gripper morphologies with a genetic algorithm on MuJoCo MJX.

The public API, loaded lazily (so `import mjx_gripper` and the CLI's argument checks do not pull
in jax or mujoco):

    from mjx_gripper import load_config, Evaluator, training_samples, random_population, run
    cfg = load_config(overrides={"object.shape": "capsule", "ga.population_size": 20})
    state, run_dir = run(cfg)                       # one evolution into runs/capsule-medium/seed-0
"""

import importlib

_EXPORTS = {
    "Config": "config", "ConfigError": "config", "load_config": "config",
    "Genome": "genome", "random_population": "genome", "describe": "genome",
    "Samples": "samples", "training_samples": "samples", "make_samples": "samples",
    "fitness_samples": "samples",
    "Evaluator": "evaluation", "Evaluation": "evaluation",
    "Outcome": "fitness", "classify": "fitness",
    "EvolutionState": "evolve", "run": "runner", "run_many": "runner",
    "run_robustness": "scenarios", "run_sweep": "sweep", "write_report": "report",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name):
    if name in _EXPORTS:
        return getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
    raise AttributeError(f"module 'mjx_gripper' has no attribute {name!r}")
