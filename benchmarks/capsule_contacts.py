"""Capsule-block contacts: MuJoCo C against MJX's JAX backend on the same states (CPU).

Usage: python benchmarks/capsule_contacts.py OUTDIR [HAND] [ANGLES] [mjx|ours]

MJX's JAX backend fails to hold the large capsule tilted 45 and 135 deg with the reference hand
`medium_sphere`, where MuJoCo C and MuJoCo Warp hold it (NOTES sections 13 and 15). MJX 3.17
handles a capsule against a box with its generic `capsule_convex`, C with its dedicated
capsule-box routine. This runs the grasp in MuJoCo C (the default ANGLES 0,45,90,135), and at
every 5th control period after the object appears restores the C state, computes the contacts
once with C (`mj_forward`) and once with MJX's JAX backend (`mjx.forward` on the same model,
same qpos and qvel), and compares, for the object's contacts with the finger blocks: how many
penetrate, the deepest penetration, and the angle between the two engines' normals for the
deepest contact of each geom pair both report, and which blocks C has touching that MJX puts
out of contact (with MJX's distance for them). `ours` swaps MJX's capsule-box routine for
`mjx_gripper.mjx_fixes.capsule_box_c` (the package's default since NOTES section 21). Then
the grasp itself runs on the JAX backend (Evaluator, with the servo correction of `mjx_fixes`),
with the swapped routine under `ours`. Writes OUTDIR/capsule-contacts-HAND-WHICH.json.
"""
import json
import sys
from pathlib import Path

import jax
import mujoco
import numpy as np
from mujoco import mjx

from mjx_gripper.config import load_config
from mjx_gripper.mujoco_c import MujocoRollout, restore_period
from mjx_gripper.reference import load_reference_hands
from mjx_gripper.scene import palm_gap, size_scale


def use_capsule_box(which: str) -> None:
    """`ours`: MJX's (capsule, box) pairs through `mjx_fixes.capsule_box_c` from now on, with
    `mjx_fixes` installed now; `mjx`: MJX's own capsule-box routine (`mjx_fixes.CAPSULE_BOX`
    off; the servo correction is still installed when a rollout is built)."""
    from mjx_gripper import mjx_fixes

    mjx_fixes.CAPSULE_BOX = which == "ours"
    if which == "ours":
        mjx_fixes.install()


def c_grasp(cfg, hand, angles_deg):
    """MuJoCo C runs reference hand `hand` (a ReferenceHand) through the script at each angle
    (deg): (MujocoRollout, the hand's MjModel, Outcome, the per-period record)."""
    roll = MujocoRollout(cfg, 1)
    k = len(angles_deg)
    m = roll.hand_model(hand.active, hand.length, hand.height, size_scale(cfg))
    record = []
    outcome = roll.simulate([m] * k, roll.idx, np.stack([hand.active] * k),
                            np.deg2rad(np.asarray(angles_deg, np.float64)), np.zeros((k, 2)),
                            np.full(k, size_scale(cfg)), np.full(k, palm_gap(cfg)),
                            record=record)
    return roll, m, outcome, record


def pair_min_dist(geom, dist, obj, blocks):
    """{block geom: the smallest distance an engine reports for it against the object, over
    all its contact slots (MJX fills a slot it computed no contact for with 1.0)}."""
    out = {}
    for (g1, g2), dd in zip(geom, dist, strict=True):
        if (g1 == obj and g2 in blocks) or (g2 == obj and g1 in blocks):
            other = int(g2 if g1 == obj else g1)
            out[other] = min(out.get(other, np.inf), float(dd))
    return out


def object_block_contacts(geom, dist, normal, obj, blocks):
    """{(block geom): (deepest dist, its unit normal pointing from the object)} for penetrating
    object-block contacts, and the number of them."""
    out, n = {}, 0
    for (g1, g2), dd, nn in zip(geom, dist, normal, strict=True):
        if dd >= 0 or not ((g1 == obj and g2 in blocks) or (g2 == obj and g1 in blocks)):
            continue
        n += 1
        other = g2 if g1 == obj else g1
        nn = nn if g1 == obj else -nn
        if other not in out or dd < out[other][0]:
            out[other] = (float(dd), nn / max(np.linalg.norm(nn), 1e-12))
    return out, n


if __name__ == "__main__":
    out_dir = Path(sys.argv[1])
    name = sys.argv[2] if len(sys.argv) > 2 else "medium_sphere"
    angles_deg = [float(a) for a in (sys.argv[3] if len(sys.argv) > 3
                                     else "0,45,90,135").split(",")]
    which = sys.argv[4] if len(sys.argv) > 4 else "mjx"
    use_capsule_box(which)
    cfg = load_config(overrides={"object.shape": "capsule", "object.size": "large"})
    hand = load_reference_hands()[name]
    roll, m, outcome, record = c_grasp(cfg, hand, angles_deg)
    k = len(angles_deg)
    active = np.stack([hand.active] * k)
    angles = np.deg2rad(np.asarray(angles_deg))
    obj = roll.idx.object_geom
    blocks = {int(g) for g in np.asarray(roll.idx.block_geom).reshape(-1) if g >= 0}
    mx = mjx.put_model(m)
    forward = jax.jit(lambda q, v: mjx.forward(mx, mjx.make_data(mx).replace(qpos=q, qvel=v)))
    d = mujoco.MjData(m)
    period_s = cfg.controller.control_substeps * cfg.world.timestep
    res = {"hand": name, "angles": angles_deg, "capsule_box": which,
           "final_height_c": outcome.final_height.tolist(),
           "by_angle": {}}
    for i, a in enumerate(angles_deg):
        rows = []
        for p in range(0, len(record), 5):
            restore_period(m, d, record, p, i)
            mujoco.mj_forward(m, d)
            oq = roll.idx.object_qpos
            if np.linalg.norm(d.qpos[oq:oq + 2]) > 1.0:  # not there yet: parked far away
                continue
            con = d.contact[:d.ncon]
            c_map, c_n = object_block_contacts(con.geom, con.dist, con.frame[:, :3], obj, blocks)
            dx = forward(np.asarray(d.qpos, np.float32), np.asarray(d.qvel, np.float32))
            xc = dx._impl.contact
            x_map, x_n = object_block_contacts(np.asarray(xc.geom), np.asarray(xc.dist),
                                               np.asarray(xc.frame)[:, 0], obj, blocks)
            both = sorted(set(c_map) & set(x_map))
            x_all = pair_min_dist(np.asarray(xc.geom), np.asarray(xc.dist), obj, blocks)
            missed = {g: x_all.get(g, np.inf) for g in c_map if g not in x_map}
            ang = [float(np.degrees(np.arccos(np.clip(c_map[g][1] @ x_map[g][1], -1, 1))))
                   for g in both]
            rows.append({"t": round(p * period_s, 3), "c_contacts": c_n, "mjx_contacts": x_n,
                         "c_pairs": len(c_map), "mjx_pairs": len(x_map), "common_pairs": len(both),
                         "c_deepest_mm": 1e3 * min((v[0] for v in c_map.values()), default=0.0),
                         "mjx_deepest_mm": 1e3 * min((v[0] for v in x_map.values()), default=0.0),
                         "normal_angle_deg_max": max(ang, default=0.0),
                         "missed_by_mjx": len(missed),
                         "mjx_dist_of_missed_mm": [1e3 * v for v in missed.values()]})
        res["by_angle"][str(a)] = rows
        touching = [r for r in rows if r["c_pairs"] or r["mjx_pairs"]]
        print(f"{which}: {name} at {a:5.1f} deg (C final height {outcome.final_height[i]:+.3f} m): "
              f"{len(touching)} sampled periods with object-block contact")
        for r in touching[:12]:
            print(f"  t {r['t']:5.3f} s  contacts C {r['c_contacts']:2d} MJX {r['mjx_contacts']:2d}"
                  f"  block pairs C {r['c_pairs']} MJX {r['mjx_pairs']} both {r['common_pairs']}"
                  f"  deepest C {r['c_deepest_mm']:6.2f} MJX {r['mjx_deepest_mm']:6.2f} mm"
                  f"  normals apart up to {r['normal_angle_deg_max']:5.1f} deg"
                  + ("  MJX puts C's touching block(s) at "
                     + ", ".join(f"{v:.1f}" for v in r["mjx_dist_of_missed_mm"]) + " mm"
                     if r["missed_by_mjx"] else ""))
        miss = [r for r in touching if r["missed_by_mjx"]]
        print(f"  {len(miss)} of {len(touching)} periods: a block C has touching the capsule is "
              "out of contact in MJX")
    # the grasp itself on the JAX backend
    from mjx_gripper.evaluation import Evaluator
    from mjx_gripper.fitness import CLASS_NAMES, classify

    mjx_out = Evaluator(cfg, backend="mjx").worlds(
        active, np.stack([hand.length] * k), np.stack([hand.height] * k),
        angles.astype(np.float32), np.zeros((k, 2), np.float32),
        np.full(k, size_scale(cfg), np.float32), gap=np.full(k, palm_gap(cfg), np.float32))
    res["classes_c"] = [CLASS_NAMES[int(c)] for c in classify(outcome, cfg)]
    res["classes_jax_backend"] = [CLASS_NAMES[int(c)] for c in classify(mjx_out, cfg)]
    res["max_speed_jax_backend"] = np.asarray(mjx_out.max_speed).tolist()
    print(f"{which}: classes MuJoCo C {res['classes_c']}, JAX backend "
          f"{res['classes_jax_backend']} (object's peak speed "
          + ", ".join(f"{v:.2f}" for v in res["max_speed_jax_backend"]) + " m/s)")
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / f"capsule-contacts-{name}-{which}.json").write_text(json.dumps(res, indent=1))
