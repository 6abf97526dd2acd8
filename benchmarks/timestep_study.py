"""Does configs/fast.toml (1.8 ms) keep the outcomes of the thesis's 0.9 ms? (per profile)

Usage: python benchmarks/timestep_study.py OUT.json [--config configs/thesis.toml]
           [--hands 100] [--size medium] [--threads 2]

For each shape, N random hands (`reference.random_hands`, seed 11) in every training angle, on
MuJoCo C, once at the profile's own timestep and once with configs/fast.toml's keys: the share
of worlds whose outcome class is the same, and each timestep's hold rate. The yardstick is the
grasp's own chaos: the same worlds at the profile's timestep with the object nudged 1 um
sideways agree with the un-nudged ones in `nudge_agreement` of them; fast.toml keeps the
outcomes as well as the simulator can when its agreement is within sampling noise of that. A
profile whose model refuses fast.toml (`ode_slip`: MuJoCo's impedance cap, docs/physics.md) is
recorded as refused, with its one line. Written to OUT.json with the MuJoCo version;
benchmarks/NOTES.md quotes it.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from self_contact_study import SHAPES, worlds_of  # noqa: E402


def run(config: str | None, n: int, size: str, threads: int) -> dict:
    import mujoco

    from mjx_gripper.backends.mujoco_c import MujocoC
    from mjx_gripper.config import ConfigError, load_config
    from mjx_gripper.fitness import CLASS_NAMES, HOLD, classify
    from mjx_gripper.reproduce import FAST_CONFIG, toml_overrides

    fast = toml_overrides(FAST_CONFIG)
    result = {"mujoco": mujoco.__version__, "config": config or "configs/default.toml",
              "fast": {k: str(v) for k, v in fast.items()}, "hands": n, "size": size,
              "shapes": {}}
    for shape in SHAPES:
        base = {"object.shape": shape, "object.size": size, "run.num_threads": threads}
        row: dict = {}
        classes = {}
        for name, over in (("thesis_step", base), ("nudged", base), ("fast", {**base, **fast})):
            cfg = load_config(config, overrides=over)
            worlds = worlds_of(cfg, n)
            if name == "nudged":
                worlds = worlds._replace(offset=np.asarray(worlds.offset) + [1e-6, 0.0])
            try:
                c = MujocoC(cfg)
            except ConfigError as e:
                row[name] = {"refused": str(e)}
                print(f"{shape:8s} {name}: refused: {e}", flush=True)
                continue
            t0 = time.perf_counter()
            out = c.simulate(worlds)
            seconds = time.perf_counter() - t0
            c.close()
            classes[name] = classify(out, cfg)
            row[name] = {"seconds": seconds, "timestep": cfg.world.timestep,
                         "classes": [CLASS_NAMES[int(x)] for x in classes[name]],
                         "hold_rate": float(np.mean(classes[name] == HOLD))}
        a = classes["thesis_step"]
        row["worlds"] = int(a.size)
        row["nudge_agreement"] = float(np.mean(a == classes["nudged"]))
        if "fast" in classes:
            row["agreement"] = float(np.mean(a == classes["fast"]))
            print(f"{shape:8s} class agreement {row['agreement']:.1%} of {a.size} (a 1 um nudge: "
                  f"{row['nudge_agreement']:.1%}); hold {row['thesis_step']['hold_rate']:.1%} at "
                  f"0.9 ms, {row['fast']['hold_rate']:.1%} at 1.8 ms", flush=True)
        result["shapes"][shape] = row
    return result


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", type=Path)
    ap.add_argument("--config", default=None)
    ap.add_argument("--hands", type=int, default=100)
    ap.add_argument("--size", default="medium")
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args(argv)
    result = run(args.config, args.hands, args.size, args.threads)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
