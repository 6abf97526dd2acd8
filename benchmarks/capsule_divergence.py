"""Where MJX's JAX backend parts from MuJoCo C on the tilted-capsule grasp (CPU).

Usage: python benchmarks/capsule_divergence.py OUTDIR [ANGLE] [HAND] [mjx|ours] [key=value ...]

MuJoCo C runs the grasp (`medium_sphere`, large capsule, ANGLE deg, default 45) through the
script, recording each control period's start state. From every period's C state both engines
then step that period's 10 physics steps with the same controls: C (`mj_step`) and MJX's JAX
backend (`mjx.step`, float32, same model). The one-period difference in the object's position
and velocity shows which periods the two disagree on; the largest are printed with the
contacts C and MJX see there (object pairs: geom, distance, normal force). Writes
OUTDIR/capsule-divergence-HAND-ANGLE-WHICH.json; `ours` swaps in mjx_fixes.capsule_box_c
(and MJX steps with both mjx_fixes corrections; `mjx`: MJX as it is).
"""
import json
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from capsule_contacts import c_grasp, use_capsule_box  # benchmarks/, this script's folder
from mujoco import mjx

from mjx_gripper.config import load_config
from mjx_gripper.mujoco_c import restore_period
from mjx_gripper.reference import load_reference_hands

out_dir = Path(sys.argv[1])
angle = float(sys.argv[2]) if len(sys.argv) > 2 else 45.0
name = sys.argv[3] if len(sys.argv) > 3 else "medium_sphere"
which = sys.argv[4] if len(sys.argv) > 4 else "mjx"
use_capsule_box(which)
overrides = {"object.shape": "capsule", "object.size": "large"}
overrides.update(kv.split("=", 1) for kv in sys.argv[5:])  # key=value config overrides
cfg = load_config(overrides=overrides)
roll, m, _, record = c_grasp(cfg, load_reference_hands()[name], [angle])
oq, od, obj = roll.idx.object_qpos, roll.idx.object_dof, roll.idx.object_geom
n_sub = cfg.controller.control_substeps
mx = mjx.put_model(m)


@jax.jit
def mjx_period(qpos, qvel, ctrl, act):
    d = mjx.make_data(mx).replace(qpos=qpos, qvel=qvel, ctrl=ctrl, act=act)
    d = jax.lax.fori_loop(0, n_sub, lambda _, x: mjx.step(mx, x), d)
    return d.qpos, d.qvel


def contacts_c(d):
    rows = []
    for i, c in enumerate(d.contact[:d.ncon]):
        if obj in c.geom:
            f = np.zeros(6)
            mujoco.mj_contactForce(m, d, i, f)
            other = int(c.geom[1] if c.geom[0] == obj else c.geom[0])
            rows.append([mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, other),
                         round(1e3 * float(c.dist), 3), round(float(f[0]), 4)])
    return rows


d = mujoco.MjData(m)
rows = []
for k in range(len(record) - 1):
    restore_period(m, d, record, k, 0)
    if np.linalg.norm(d.qpos[oq:oq + 2]) > 1.0:  # the object is not there yet
        continue
    q0, v0 = d.qpos.copy(), d.qvel.copy()
    ctrl, act = d.ctrl.copy(), d.act.copy()
    for _ in range(n_sub):
        mujoco.mj_step(m, d)
    qc, vc = d.qpos.copy(), d.qvel.copy()
    qx, vx = (np.asarray(a) for a in mjx_period(jnp.asarray(q0, jnp.float32),
                                                 jnp.asarray(v0, jnp.float32),
                                                 jnp.asarray(ctrl, jnp.float32),
                                                 jnp.asarray(act, jnp.float32)))
    rows.append({"period": k, "t": round(k * n_sub * cfg.world.timestep, 3),
                 "object_pos_diff_mm": 1e3 * float(np.linalg.norm(qx[oq:oq + 3] - qc[oq:oq + 3])),
                 "object_vel_diff": float(np.linalg.norm(vx[od:od + 3] - vc[od:od + 3])),
                 "object_speed_c": float(np.linalg.norm(vc[od:od + 3])),
                 "object_speed_mjx": float(np.linalg.norm(vx[od:od + 3]))})
worst = sorted(rows, key=lambda r: -r["object_vel_diff"])[:8]
print(f"{which}: {name} on the large capsule at {angle:.0f} deg: {len(rows)} periods compared")
vd = np.array([r["object_vel_diff"] for r in rows])
print(f"  one-period object velocity difference: median {np.median(vd):.4f} m/s, "
      f"90th percentile {np.percentile(vd, 90):.4f}, max {vd.max():.4f}")
for r in sorted(worst, key=lambda r: r["period"]):
    restore_period(m, d, record, r["period"], 0)
    mujoco.mj_forward(m, d)
    r["contacts_c_start"] = contacts_c(d)
    print(f"  t {r['t']:.3f} s: object speed C {r['object_speed_c']:.3f}, MJX "
          f"{r['object_speed_mjx']:.3f} m/s (difference {r['object_vel_diff']:.3f}), position "
          f"{r['object_pos_diff_mm']:.2f} mm apart; C's object contacts at the start "
          f"(geom, mm, normal N): {r['contacts_c_start']}")
out_dir.mkdir(parents=True, exist_ok=True)
tag = "".join(f"-{kv}" for kv in sys.argv[5:])
(out_dir / f"capsule-divergence-{name}-{angle:.0f}-{which}{tag}.json").write_text(
    json.dumps({"angle": angle, "hand": name, "capsule_box": which, "overrides": overrides,
                "periods": rows,
                "worst": worst}, indent=1))
