"""Do physics settings keep the outcomes? (MuJoCo C backend; for speed settings, NOTES.md)

Each variant is a set of config overrides. For each, the reference hands in their expected
samples and 200 random hands per shape (medium, the four training angles) are simulated;
the script prints, one JSON line a variant, the reference mismatches, unstable counts, hold
rates and per-hand class agreement with the baseline (no overrides).
Usage: python benchmarks/variant_study.py [--config PATH] [--n N] "KEY=VALUE,KEY=VALUE" ...
(--config: the base profile, default configs/default.toml; --n: random hands per shape, 200)
"""
import argparse
import json
import time

import numpy as np

from mjx_gripper.backends.mujoco_c import MujocoC
from mjx_gripper.bench import bench_worlds
from mjx_gripper.config import load_config
from mjx_gripper.fitness import CLASS_NAMES, classify
from mjx_gripper.objects import palm_gap, size_scale
from mjx_gripper.reference import load_reference_hands
from mjx_gripper.worlds import as_worlds

SHAPES = ("sphere", "capsule", "box", "cylinder")


def parse(variant: str) -> dict:
    return dict(kv.split("=", 1) for kv in variant.split(",") if kv)


def simulate(cfg, worlds):
    """The worlds on MuJoCo C (all cores)."""
    peer = MujocoC(cfg)
    try:
        return peer.simulate(worlds)
    finally:
        peer.close()


def study(overrides: dict, n: int = 200, config=None):
    bad, hold, unstable, classes = [], {}, {}, {}
    for h in load_reference_hands().values():
        for e in h.expect:
            cfg = load_config(config, overrides={**overrides, "object.shape": e.shape,
                                                 "object.size": e.size})
            k = len(e.angles)
            o = simulate(cfg, as_worlds(np.stack([h.active] * k), np.stack([h.length] * k),
                                        np.stack([h.height] * k), np.deg2rad(e.angles),
                                        np.zeros((k, 2)), np.full(k, size_scale(cfg)),
                                        np.full(k, palm_gap(cfg))))
            for a, c in zip(e.angles, classify(o, cfg), strict=True):
                got = CLASS_NAMES[int(c)]
                if not (got == e.outcome or (e.outcome == "lifts" and c > 0)):
                    bad.append(f"{h.name}/{e.shape}/{e.size}/{a:g}: {got}")
    for shape in SHAPES:
        cfg = load_config(config, overrides={**overrides, "object.shape": shape})
        o = simulate(cfg, bench_worlds(cfg, n, seed=5))
        classes[shape] = classify(o, cfg)
        hold[shape] = float(np.mean(classes[shape] == 2))
        unstable[shape] = int(o.unstable.sum())
    return bad, hold, unstable, classes


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", default=None,
                   help="the base profile (default configs/default.toml)")
    p.add_argument("--n", type=int, default=200, help="random hands per shape (default 200)")
    p.add_argument("variants", metavar="KEY=VALUE,KEY=VALUE", nargs="*",
                   help="one variant: config overrides, comma-separated")
    cli = p.parse_args(argv)
    config, n = cli.config, cli.n
    variants = [""] + cli.variants
    base = None
    for v in variants:
        t = time.time()
        bad, hold, unstable, classes = study(parse(v), n, config)
        line = {"config": config or "configs/default.toml", "variant": v or "baseline",
                "seconds": round(time.time() - t),
                "reference_mismatches": bad, "unstable": unstable, "hold_rate": hold}
        if base is None:
            base = classes
        else:
            line["class_agreement_vs_baseline"] = {
                s: float(np.mean(classes[s] == base[s])) for s in SHAPES}
        print(json.dumps(line), flush=True)


if __name__ == "__main__":
    main()
