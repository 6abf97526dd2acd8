"""Outcome-class agreement of an MJX backend with MuJoCo C on random hands, C-stable worlds only.

Usage: python benchmarks/agreement.py [--n 64] [--seed 0] [--shape sphere] [--size medium]
           [--angle 0] [--backend mjx] [--steps 4000] [--set KEY=VALUE ...]
           [--mjx-as-is | --mjx-servo-only] [--tag TAG] [--out DIR]

Draws N random hands (`bench.random_hands`: 0-3 blocks per finger), each with the object turned
ANGLE deg about x (default 0; the sphere has only that one), no offset. MuJoCo C runs every
world at the nominal pose and under tiny perturbations of it (object offset 1e-6 m along +x, +y
and -x, angle +1e-5 rad): a world whose C class (`fitness.classify`) is the same in all of them
is *C-stable*, so a different class on another backend is not chaos at that scale. The same
nominal worlds then run on BACKEND (`mjx`: MJX's JAX backend, on JAX's default device; or
`warp`), in one call of N worlds (keep N fixed so the compiled rollout is reused from the
persistent cache). `--mjx-as-is` runs MJX without `mjx_gripper.mjx_fixes` (the baseline of
benchmarks/NOTES.md section 20); `--mjx-servo-only` with its servo correction but MJX's own
capsule-box contacts (the baseline of section 21). Prints the class agreement on the C-stable
worlds and, per disagreement, both engines' class, peak object speed, touch time and final
height; writes OUT/<device>-agreement-<shape>-<size>[-a<ANGLE>]-<backend>-n<N>-s<seed>[-as-is
| -servo-only][-TAG].json (OUT: benchmarks/results; <device> is cpu on a CPU). 64 worlds x 4000
steps took ~11 min with compile on the shared 2-core CPU.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np

from mjx_gripper.config import load_config
from mjx_gripper.fitness import CLASS_NAMES, classify
from mjx_gripper.objects import palm_gap, size_scale
from mjx_gripper.reference import random_hands
from mjx_gripper.worlds import Worlds, as_worlds

RESULTS = Path(__file__).resolve().parent / "results"
PERTURBATIONS = {  # name -> (offset x, offset y, angle), m, m, rad
    "nominal": (0.0, 0.0, 0.0),
    "dx+1um": (1e-6, 0.0, 0.0),
    "dy+1um": (0.0, 1e-6, 0.0),
    "dx-1um": (-1e-6, 0.0, 0.0),
    "angle+1e-5": (0.0, 0.0, 1e-5),
}


def agreement_worlds(cfg, n: int, seed: int, angle_deg: float | None = None) -> Worlds:
    """The worlds (`worlds.Worlds`) of n random hands, the object turned angle_deg about x
    (default: the config's first angle), no offset, the configured size and gap."""
    active, length, height = random_hands(cfg, n, seed)
    if angle_deg is None:
        angle_deg = cfg.object.angles[0]
    return as_worlds(active, length, height, np.full(n, np.deg2rad(angle_deg)),
                     np.zeros((n, 2)), np.full(n, size_scale(cfg)), np.full(n, palm_gap(cfg)))


def c_stability(cfg, worlds: Worlds, perturbations=PERTURBATIONS, num_threads: int = 0):
    """MuJoCo C classes of the worlds under each perturbation: ({name: int8[W]}, the nominal
    Outcome, bool[W] C-stable: the same class under every perturbation). The perturbed poses
    stay float64 (MuJoCo C's precision: 1e-5 rad is a few float32 steps at 135 deg)."""
    from mjx_gripper.backends.mujoco_c import MujocoC

    peer = MujocoC(cfg, num_threads)
    classes, nominal = {}, None
    try:
        for name, (dx, dy, da) in perturbations.items():
            out = peer.simulate(worlds._replace(
                angle=np.asarray(worlds.angle, np.float64) + da,
                offset=np.asarray(worlds.offset, np.float64) + np.array([dx, dy])))
            classes[name] = classify(out, cfg)
            if name == "nominal":
                nominal = out
    finally:
        peer.close()
    c = np.stack(list(classes.values()))
    return classes, nominal, (c == c[0]).all(0)


def compare(cfg, c_out, x_out, stable) -> dict:
    """Agreement of x_out's classes with c_out's on the stable worlds, with the details of
    each disagreement."""
    cc, cx = classify(c_out, cfg), classify(x_out, cfg)
    idx = np.flatnonzero(stable)
    agree = cc[idx] == cx[idx]

    def row(i):
        return {"world": int(i), "c": CLASS_NAMES[int(cc[i])], "other": CLASS_NAMES[int(cx[i])],
                "max_speed_c": float(c_out.max_speed[i]), "max_speed": float(x_out.max_speed[i]),
                "touch_time_c": float(c_out.touch_time[i]),
                "touch_time": float(x_out.touch_time[i]),
                "final_height_c": float(c_out.final_height[i]),
                "final_height": float(x_out.final_height[i]),
                "unstable": bool(x_out.unstable[i])}

    counts = {f"{CLASS_NAMES[a]}->{CLASS_NAMES[b]}": int(((cc[idx] == a) & (cx[idx] == b)).sum())
              for a in CLASS_NAMES for b in CLASS_NAMES}
    return {"stable_worlds": len(idx), "agree": int(agree.sum()),
            "agreement": float(agree.mean()) if len(idx) else float("nan"),
            "c_to_other_counts": counts,
            "disagreements": [row(i) for i in idx[~agree]],
            "classes_c": [CLASS_NAMES[int(c)] for c in cc],
            "classes_other": [CLASS_NAMES[int(c)] for c in cx],
            "max_speed_c": np.asarray(c_out.max_speed).tolist(),
            "max_speed_other": np.asarray(x_out.max_speed).tolist()}


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--n", type=int, default=64, help="random hands = worlds (default 64)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--shape", default="sphere")
    p.add_argument("--size", default="medium")
    p.add_argument("--angle", type=float, default=0.0,
                   help="the object's rotation about x, deg (default 0)")
    p.add_argument("--backend", default="mjx", help="mjx or warp (default mjx)")
    p.add_argument("--steps", type=int, default=None, help="physics steps (default: config's)")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   help="config override for both engines, repeatable")
    p.add_argument("--mjx-as-is", action="store_true",
                   help="MJX's JAX backend without mjx_gripper.mjx_fixes (the baseline)")
    p.add_argument("--mjx-servo-only", action="store_true",
                   help="mjx_fixes' servo correction only: MJX's own capsule-box contacts")
    p.add_argument("--tag", default="", help="suffix of the JSON file name")
    p.add_argument("--out", default=str(RESULTS))
    args = p.parse_args(argv)

    overrides = {"object.shape": args.shape, "object.size": args.size}
    if args.steps:
        overrides["world.num_steps"] = args.steps
    overrides.update(kv.split("=", 1) for kv in args.sets)
    cfg = load_config(overrides=overrides)
    worlds = agreement_worlds(cfg, args.n, args.seed, args.angle)

    t0 = time.perf_counter()
    classes, c_out, stable = c_stability(cfg, worlds)
    c_s = time.perf_counter() - t0
    print(f"MuJoCo C: {args.n} worlds x {len(PERTURBATIONS)} poses in {c_s:.1f} s; "
          f"{int(stable.sum())} C-stable; classes (nominal) "
          + ", ".join(f"{CLASS_NAMES[k]} {int((classes['nominal'] == k).sum())}"
                      for k in CLASS_NAMES))

    import jax

    from mjx_gripper import mjx_fixes
    from mjx_gripper.evaluation import Evaluator

    mjx_fixes.ENABLED = not args.mjx_as_is
    mjx_fixes.CAPSULE_BOX = not args.mjx_servo_only

    t0 = time.perf_counter()
    ev = Evaluator(cfg, backend=args.backend)
    x_out = ev.simulate(worlds)
    x_s = time.perf_counter() - t0
    ev.close()
    res = compare(cfg, c_out, x_out, stable)
    fixes = [] if args.backend != "mjx" or args.mjx_as_is else (
        ["servo"] + ([] if args.mjx_servo_only else ["capsule_box"]))
    print(f"{args.backend} ({jax.devices()[0].device_kind}, {x_s:.0f} s with compile; "
          f"fixes: {', '.join(fixes) or 'none'}): agrees "
          f"with C on {res['agree']} of {res['stable_worlds']} C-stable worlds "
          f"({100 * res['agreement']:.1f}%); unstable {int(np.asarray(x_out.unstable).sum())}")
    for r in res["disagreements"]:
        print(f"  world {r['world']:3d}: C {r['c']:4s} {args.backend} {r['other']:4s}  "
              f"peak speed C {r['max_speed_c']:.2f} / {r['max_speed']:.2f} m/s  touch "
              f"{r['touch_time_c']:.3f} / {r['touch_time']:.3f} s  final height "
              f"{r['final_height_c']:+.3f} / {r['final_height']:+.3f} m")
    res.update({
        "shape": args.shape, "size": args.size, "backend": args.backend, "n": args.n,
        "seed": args.seed, "angle_deg": args.angle, "mjx_fixes": fixes, "overrides": overrides,
        "device": jax.devices()[0].device_kind,
        "perturbations": PERTURBATIONS, "c_seconds": c_s, "other_seconds_with_compile": x_s,
        "c_stable": stable.tolist(),
        "c_classes": {k: [CLASS_NAMES[int(c)] for c in v] for k, v in classes.items()},
        "physics": dataclasses.asdict(cfg.physics),
    })
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    tag = ("-as-is" if args.mjx_as_is else "-servo-only" if args.mjx_servo_only else "")
    tag += f"-{args.tag}" if args.tag else ""
    pose = f"-a{args.angle:g}" if args.angle else ""
    kind = jax.devices()[0].device_kind.replace(" ", "_").replace("/", "_")  # cpu on a CPU
    name = (f"{kind}-agreement-{args.shape}-{args.size}{pose}-{args.backend}-n{args.n}"
            f"-s{args.seed}{tag}")
    path = out / f"{name}.json"
    path.write_text(json.dumps(res, indent=1))
    print(f"wrote {path}")
    return res


if __name__ == "__main__":
    main()
