"""Largest timestep whose outcomes match a run at half that timestep (MuJoCo C backend).

For each timestep dt (simulated time fixed at 3.6 s, control period fixed at 9 ms), run the
reference hands in their expected samples and 200 random hands per shape (medium size, the four
training angles), and compare outcome classes with the run at dt / 2.
Usage: python benchmarks/timestep_study.py [dt1,dt2,...]
"""
import dataclasses
import json
import sys
import time

import numpy as np

from mjx_gripper.bench import bench_worlds
from mjx_gripper.config import Config, ObjectConfig
from mjx_gripper.fitness import classify
from mjx_gripper.mujoco_c import MujocoRollout
from mjx_gripper.reference import load_reference_hands
from mjx_gripper.scene import size_scale

PERIOD = 0.009
SIM_TIME = 3.6


def cfg_for(shape, size, dt):
    base = Config(object=ObjectConfig(shape=shape, size=size))
    sub = round(PERIOD / dt)
    return base.replace(
        world=dataclasses.replace(base.world, timestep=dt, num_steps=round(SIM_TIME / dt)),
        controller=dataclasses.replace(base.controller, control_substeps=sub))


def reference_classes(dt):
    out = {}
    for h in load_reference_hands().values():
        for e in h.expect:
            cfg = cfg_for(e.shape, e.size, dt)
            n = len(e.angles)
            o = MujocoRollout(cfg)(np.stack([h.active] * n), np.stack([h.length] * n),
                                   np.stack([h.height] * n), np.deg2rad(e.angles),
                                   np.zeros((n, 2)), np.full(n, size_scale(cfg)))
            for a, c in zip(e.angles, classify(o, cfg), strict=True):
                out[f"{h.name}/{e.shape}/{e.size}/{a:g}"] = (int(c), e.outcome)
    return out


def random_classes(dt, n=200):
    out = {}
    for shape in ("sphere", "capsule", "box", "cylinder"):
        cfg = cfg_for(shape, "medium", dt)
        o = MujocoRollout(cfg)(*bench_worlds(cfg, n, seed=5))
        out[shape] = (classify(o, cfg), int(o.unstable.sum()))
    return out


def main():
    dts = [float(x) for x in (sys.argv[1] if len(sys.argv) > 1 else
                             "0.00045,0.0009,0.0018,0.003,0.0045").split(",")]
    rows = {}
    for dt in dts:
        t = time.time()
        rows[dt] = (reference_classes(dt), random_classes(dt))
        print(f"dt {dt}: {time.time() - t:.0f} s", flush=True)
    names = {0: "fail", 1: "drop", 2: "hold"}
    report = []
    for dt in dts:
        ref, rnd = rows[dt]
        bad = [k for k, (c, e) in ref.items()
               if not (names[c] == e or (e == "lifts" and c > 0))]
        line = {"dt": dt, "reference_mismatches": bad,
                "unstable": {k: v[1] for k, v in rnd.items()},
                "hold_rate": {k: float(np.mean(v[0] == 2)) for k, v in rnd.items()}}
        half = dt / 2
        match = [h for h in rows if abs(h - half) < 1e-9]
        if match:
            other = rows[match[0]][1]
            line["class_agreement_vs_half_dt"] = {
                k: float(np.mean(v[0] == other[k][0])) for k, v in rnd.items()}
        report.append(line)
        print(json.dumps(line))


if __name__ == "__main__":
    main()
