"""What the hand's own collisions (self_contacts.py) cost and change, on MuJoCo C.

Usage: python benchmarks/self_contact_study.py OUT.json [--config configs/thesis.toml]
           [--hands 50] [--size medium] [--threads 2]
       python benchmarks/self_contact_study.py OUT.json --evolved SWEEP_DIR [--threads 2]

For each shape, N random hands (`reference.random_hands`, seed 11: 0-3 blocks a finger) in every
training angle, run with `physics.self_contacts` off and on: the wall time of the episodes, each
world's outcome class, and how deep the hand's parts went into each other (`reach.penetration`,
at every other control period: a deeper block in the palm, blocks of two fingers, a depth-0 block
in its slot's notch). Written to OUT.json with the versions; benchmarks/NOTES.md quotes it.

`--evolved SWEEP_DIR`: the same depths for every run's best hand of a sweep (or reproduction
profile) directory, in its own world and training samples, every control period.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

SHAPES = ("sphere", "capsule", "box", "cylinder")


def worlds_of(cfg, n: int):
    """n random hands x the config's training angles (the sphere: its one)."""
    from mjx_gripper.objects import palm_gap
    from mjx_gripper.reference import random_hands
    from mjx_gripper.samples import training_samples
    from mjx_gripper.worlds import as_worlds

    a, ln, h = random_hands(cfg, n, seed=11)
    angles = np.asarray(training_samples(cfg).angle, np.float64)
    k = len(angles)
    rep = lambda x: np.repeat(x, k, axis=0)  # noqa: E731
    w = n * k
    return as_worlds(rep(a), rep(ln), rep(h), np.tile(angles, n), np.zeros((w, 2)),
                     np.ones(w), np.full(w, palm_gap(cfg)))


def run(config: str | None, n: int, size: str, threads: int) -> dict:
    import mujoco

    from mjx_gripper import reach
    from mjx_gripper.backends.mujoco_c import MujocoC
    from mjx_gripper.config import load_config
    from mjx_gripper.fitness import CLASS_NAMES, classify

    result = {"mujoco": mujoco.__version__, "config": config or "configs/default.toml",
              "hands": n, "size": size, "threads": threads, "shapes": {}}
    for shape in SHAPES:
        row = {}
        for on in (False, True):
            cfg = load_config(config, overrides={
                "object.shape": shape, "object.size": size, "physics.self_contacts": on,
                "run.num_threads": threads})
            worlds = worlds_of(cfg, n)
            c = MujocoC(cfg)
            models = c.hand_models(worlds)
            record: list = []
            t0 = time.perf_counter()
            out = c.simulate_models(models, c.idx, worlds, record=record)
            seconds = time.perf_counter() - t0
            c.close()
            states = np.stack([s for s, _ in record])[::2]
            pen = reach.penetration(cfg, worlds, states)
            classes = classify(out, cfg)
            row["on" if on else "off"] = {
                "seconds": seconds, "worlds": worlds.num_worlds,
                "classes": [CLASS_NAMES[int(x)] for x in classes],
                "penetration_mm": {k: (v * 1000).round(2).tolist() for k, v in pen.items()}}
            print(f"{shape:8s} self_contacts={on!s:5s} {seconds:6.1f} s  "
                  + " ".join(f"{CLASS_NAMES[c]} {int(np.sum(classes == c))}"
                             for c in CLASS_NAMES)
                  + "  deepest mm: " + " ".join(f"{k} {1000 * v.max():.1f}"
                                                for k, v in pen.items()), flush=True)
        off, on = row["off"], row["on"]
        row["changed_class"] = int(sum(a != b for a, b in zip(off["classes"], on["classes"],
                                                                 strict=True)))
        row["time_ratio"] = on["seconds"] / off["seconds"]
        result["shapes"][shape] = row
        print(f"{shape:8s} {row['changed_class']} of {off['worlds']} worlds change class; "
              f"time x{row['time_ratio']:.2f}", flush=True)
    return result


def evolved(sweep_dir: Path, threads: int) -> dict:
    """The deepest overlaps of every best hand of a sweep in its training samples."""
    import mujoco

    from mjx_gripper import reach
    from mjx_gripper.backends.mujoco_c import MujocoC
    from mjx_gripper.fitness import CLASS_NAMES, classify
    from mjx_gripper.genome import stack
    from mjx_gripper.io.run_dir import grid_run_dirs
    from mjx_gripper.samples import training_samples
    from mjx_gripper.scenarios import load_run
    from mjx_gripper.worlds import layout

    result = {"mujoco": mujoco.__version__, "sweep": str(sweep_dir), "runs": {}}
    for rd in grid_run_dirs(sweep_dir):
        if not rd.best_genome_path.exists():
            continue
        cfg, genome, _ = load_run(rd.path)
        cfg = cfg.with_overrides({"run.num_threads": threads})
        worlds = layout(stack([genome]), training_samples(cfg), cfg)
        c = MujocoC(cfg)
        record: list = []
        out = c.simulate_models(c.hand_models(worlds), c.idx, worlds, record=record)
        c.close()
        pen = reach.penetration(cfg, worlds, np.stack([s for s, _ in record]))
        name = rd.path.relative_to(sweep_dir).as_posix()
        result["runs"][name] = {
            "classes": [CLASS_NAMES[int(x)] for x in classify(out, cfg)],
            "penetration_mm": {k: (v * 1000).round(2).tolist() for k, v in pen.items()}}
        print(f"{name:28s} " + " ".join(f"{k} {1000 * v.max():.1f}" for k, v in pen.items())
              + " mm", flush=True)
    deepest = {k: max((max(r["penetration_mm"][k]) for r in result["runs"].values()),
                      default=0.0) for k in reach.KINDS}
    result["deepest_mm"] = deepest
    print("deepest over every best hand: " + ", ".join(f"{k} {v:.1f} mm"
                                                       for k, v in deepest.items()))
    return result


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", type=Path)
    ap.add_argument("--config", default=None)
    ap.add_argument("--hands", type=int, default=50)
    ap.add_argument("--size", default="medium")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--evolved", type=Path, metavar="SWEEP_DIR",
                    help="measure a sweep's best hands instead of random ones")
    args = ap.parse_args(argv)
    result = (evolved(args.evolved, args.threads) if args.evolved else
              run(args.config, args.hands, args.size, args.threads))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
