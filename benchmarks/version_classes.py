"""Do MuJoCo C's outcome classes change between two MuJoCo releases? (the pin move's guard)

Usage: python benchmarks/version_classes.py record OUT.json [--random N] [--sizes medium ...]
       python benchmarks/version_classes.py compare A.json B.json

`record`, run under one installed MuJoCo: for each shape and size, MuJoCo C (`MujocoC`, all
cores) simulates `bench.check_worlds`' worlds (every reference hand that
configs/reference_hands.toml expects an outcome of there, then N random hands, default 64,
seed 11, at angle 0) for the full episode, and writes each world's class (`fitness.classify`),
final height and max height, with the MuJoCo version. `compare`: per shape and size, how many
worlds changed class between the two files, which reference hands did, and the largest
final-height difference. Run `record` once per release (e.g. in a venv with the old pins and
in the project's .venv), then `compare`.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

SHAPES = ("sphere", "capsule", "box", "cylinder")


def record(out: Path, n_random: int, sizes: list[str]) -> None:
    import mujoco
    import numpy as np

    from mjx_gripper.backends.mujoco_c import MujocoC
    from mjx_gripper.bench import check_worlds
    from mjx_gripper.config import load_config
    from mjx_gripper.fitness import CLASS_NAMES, classify

    result = {"mujoco": mujoco.__version__, "random": n_random, "objects": {}}
    for shape in SHAPES:
        for size in sizes:
            cfg = load_config(overrides={"object.shape": shape, "object.size": size})
            worlds, labels, expected = check_worlds(cfg, n_random)
            labels = labels + [f"random{i}" for i in range(worlds.num_worlds - len(labels))]
            c = MujocoC(cfg)
            out_c = c.simulate(worlds)
            c.close()
            classes = classify(out_c, cfg)
            result["objects"][f"{shape}-{size}"] = {
                "labels": labels, "expected": expected,
                "classes": [CLASS_NAMES[int(k)] for k in classes],
                "final_height": np.asarray(out_c.final_height, float).tolist(),
                "max_height": np.asarray(out_c.max_height, float).tolist()}
            n_ref = sum(not x.startswith("random") for x in labels)
            print(f"{shape:8s} {size:6s} {n_ref} reference + {len(labels) - n_ref} random "
                  "worlds", flush=True)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=1))
    print(f"wrote {out} (MuJoCo {result['mujoco']})")


def compare(a_path: Path, b_path: Path) -> dict:
    a, b = json.loads(a_path.read_text()), json.loads(b_path.read_text())
    print(f"MuJoCo {a['mujoco']} -> {b['mujoco']}")
    summary = {}
    for key, x in a["objects"].items():
        y = b["objects"][key]
        changed = [i for i, (p, q) in enumerate(zip(x["classes"], y["classes"], strict=True))
                   if p != q]
        refs = [f"{x['labels'][i]}: {x['classes'][i]} -> {y['classes'][i]}" for i in changed
                if not x["labels"][i].startswith("random")]
        dh = max(abs(p - q) for p, q in zip(x["final_height"], y["final_height"], strict=True))
        summary[key] = {"worlds": len(x["classes"]), "changed": len(changed),
                        "reference_changed": refs, "max_final_height_diff_m": dh}
        print(f"{key:16s} {len(changed):3d} of {len(x['classes']):3d} worlds changed class"
              f"  (reference hands: {', '.join(refs) or 'none'})  max |final height diff| "
              f"{dh * 1000:.3f} mm")
    return summary


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("record", help="classes under the installed MuJoCo")
    r.add_argument("out", type=Path)
    r.add_argument("--random", type=int, default=64)
    r.add_argument("--sizes", nargs="+", default=["medium"])
    c = sub.add_parser("compare", help="two records side by side")
    c.add_argument("a", type=Path)
    c.add_argument("b", type=Path)
    args = p.parse_args(argv)
    if args.cmd == "record":
        record(args.out, args.random, args.sizes)
    else:
        compare(args.a, args.b)
    return 0


if __name__ == "__main__":
    sys.exit(main())
