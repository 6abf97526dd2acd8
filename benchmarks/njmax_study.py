"""How many constraint rows and contacts a world needs at most (MuJoCo C, every physics step).

Usage: python benchmarks/njmax_study.py OUTDIR [N_RANDOM] [SHAPES] [SIZE]

MuJoCo Warp allocates `njmax` constraint rows per world and `naconmax` contacts for the batch,
and many of its solver kernels are launched over that capacity, not over the rows in use
(their threads past a world's rows return at once; the dense Hessian build stops at them). The
rollout sizes them from the JAX backend's contact slots: njmax = 4 x slots + 2 njnt + 8 (238
rows for the capsule), naconmax = slots per world. This measures what the grasps use: the
reference hands and N_RANDOM bench hands per shape, through the script at the four training
angles, each period's 10 steps replayed with mj_step from the recorded state and controls
(with the rollout's cold warm start), and the largest d.nefc and d.ncon over all steps. Writes
OUTDIR/njmax-<size>.json.
"""
import json
import sys
from pathlib import Path

import mujoco
import numpy as np

from mjx_gripper.config import load_config
from mjx_gripper.mujoco_c import MujocoRollout, restore_period
from mjx_gripper.reference import load_reference_hands, reference_worlds


def study(shape: str, size: str, n_random: int) -> dict:
    cfg = load_config(overrides={"object.shape": shape, "object.size": size})
    roll = MujocoRollout(cfg)
    names = sorted(load_reference_hands())
    active, length, height, _, offset, scale = reference_worlds(cfg, names, n_random)
    angles = np.deg2rad(np.asarray(cfg.object.angles, np.float64))
    n = len(active)
    rows = []
    for a in angles:
        models = [roll.hand_model(active[i], length[i], height[i], scale[i]) for i in range(n)]
        record = []
        roll.simulate(models, roll.idx, active, np.full(n, a), offset, scale, record=record)
        nefc = np.zeros(n, int)
        ncon = np.zeros(n, int)
        for i, m in enumerate(models):
            d = mujoco.MjData(m)
            for k in range(len(record)):
                restore_period(m, d, record, k, i)
                for _ in range(cfg.controller.control_substeps):
                    mujoco.mj_step(m, d)
                    nefc[i] = max(nefc[i], d.nefc)
                    ncon[i] = max(ncon[i], d.ncon)
        rows.append((nefc, ncon))
    nefc = np.max([r[0] for r in rows], 0)
    ncon = np.max([r[1] for r in rows], 0)
    m = roll.m
    worst = int(np.argmax(nefc))
    return {"shape": shape, "size": size, "hands": n, "angles_deg": list(cfg.object.angles),
            "njnt": int(m.njnt), "max_nefc": int(nefc.max()), "max_ncon": int(ncon.max()),
            "mean_max_nefc": float(nefc.mean()),
            "worst_hand": names[worst] if worst < len(names) else f"random {worst - len(names)}",
            "reference_max_nefc": {nm: int(nefc[i]) for i, nm in enumerate(names)}}


def main():
    out = Path(sys.argv[1])
    out.mkdir(parents=True, exist_ok=True)
    n_random = int(sys.argv[2]) if len(sys.argv) > 2 else 40
    shapes = (sys.argv[3] if len(sys.argv) > 3 else "sphere,capsule,box,cylinder").split(",")
    size = sys.argv[4] if len(sys.argv) > 4 else "large"
    res = []
    for shape in shapes:
        r = study(shape, size, n_random)
        res.append(r)
        print(f"{shape:8s} {size}: {r['hands']} hands x {len(r['angles_deg'])} angles, every "
              f"step: max nefc {r['max_nefc']} (mean of per-hand max {r['mean_max_nefc']:.1f}, "
              f"worst {r['worst_hand']}), max ncon {r['max_ncon']}", flush=True)
        (out / f"njmax-{size}.json").write_text(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
