"""How much the script's values of ours shape the evolved grasps (configs/thesis.toml's header).

Usage: python benchmarks/script_sensitivity.py SWEEP_DIR OUT.json [--threads 2]
           [--variant KEY=VALUE[,KEY=VALUE] ...]

Every run's best hand of a sweep (or reproduction profile) directory, judged on MuJoCo C in its
training samples in its own world (its config.toml), then again with each variant's overrides
(default: the lift's speed halved and doubled, its height 10 and 20 cm against 15, the servo's
gain halved and doubled, the start gap 0.8x and 1.25x): per variant, the share of samples whose
outcome class changed, and how many hands still hold in all their samples. Written to OUT.json
with the MuJoCo version; benchmarks/NOTES.md quotes it.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

VARIANTS = (
    "controller.lift_speed=0.025", "controller.lift_speed=0.1",
    "controller.lift_height=0.1", "controller.lift_height=0.2",
    "physics.servo_kv=0.25", "physics.servo_kv=1.0",
    "world.gap_factor=1.28", "world.gap_factor=2.0",
)


def parse(variant: str) -> dict:
    return dict(kv.split("=", 1) for kv in variant.split(",") if kv)


def run(sweep_dir: Path, variants, threads: int) -> dict:
    import mujoco

    from mjx_gripper.backends.mujoco_c import MujocoC
    from mjx_gripper.fitness import CLASS_NAMES, HOLD, classify
    from mjx_gripper.genome import stack
    from mjx_gripper.io.run_dir import grid_run_dirs
    from mjx_gripper.samples import training_samples
    from mjx_gripper.scenarios import load_run
    from mjx_gripper.worlds import layout

    runs = [load_run(rd.path)[:2] + (rd.path.relative_to(sweep_dir).as_posix(),)
            for rd in grid_run_dirs(sweep_dir) if rd.best_genome_path.exists()]

    def classes(over: dict) -> dict[str, np.ndarray]:
        out = {}
        for cfg, genome, name in runs:
            cfg = cfg.with_overrides({**over, "run.num_threads": threads})
            worlds = layout(stack([genome]), training_samples(cfg), cfg)
            c = MujocoC(cfg)
            out[name] = classify(c.simulate(worlds), cfg)
            c.close()
        return out

    base = classes({})
    result = {"mujoco": mujoco.__version__, "sweep": str(sweep_dir), "hands": len(runs),
              "baseline": {k: [CLASS_NAMES[int(x)] for x in v] for k, v in base.items()},
              "held_in_all": int(sum((v == HOLD).all() for v in base.values())),
              "variants": {}}
    print(f"baseline: {result['held_in_all']} of {len(runs)} hands held in all samples")
    for variant in variants:
        got = classes(parse(variant))
        changed = sum(int((got[k] != base[k]).sum()) for k in base)
        samples = sum(v.size for v in base.values())
        held = int(sum((v == HOLD).all() for v in got.values()))
        kept = int(sum((got[k] == HOLD).all() for k in base if (base[k] == HOLD).all()))
        result["variants"][variant] = {
            "changed_samples": changed, "samples": samples, "held_in_all": held,
            "held_in_all_kept": kept,
            "classes": {k: [CLASS_NAMES[int(x)] for x in v] for k, v in got.items()}}
        print(f"{variant:32s} {changed}/{samples} samples change class; held in all "
              f"{held} (of the baseline's {result['held_in_all']}: {kept} still)", flush=True)
    return result


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sweep", type=Path)
    ap.add_argument("out", type=Path)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--variant", action="append", default=None)
    args = ap.parse_args(argv)
    result = run(args.sweep, args.variant or VARIANTS, args.threads)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
