"""Where MJX's JAX backend parts from MuJoCo C on one random-hand sphere grasp (CPU).

Usage: python benchmarks/sphere_divergence.py OUTDIR WORLD [--n 64] [--seed 0] [--size medium]
           [--x64] [--set KEY=VALUE ...]

WORLD is a world of `benchmarks/agreement.py` (same --n, --seed: the hand `bench.bench_hands`
draws there). MuJoCo C runs it through the script, recording every control period's start
state. From each of C's period states after the object appeared:
- contacts: C (`mj_forward`) and MJX (`mjx.forward`, same per-hand model, same qpos/qvel)
  compute the contacts of every geom pair of the object and the fingertips; per pair the
  smallest distance each engine reports (MJX fills an empty slot with 1.0 m), and for pairs
  both have within 1 mm: the normal angle and contact-position distance;
- dynamics: both engines step the period's 10 physics steps with the same controls (C
  `mj_step`, MJX `mjx.step`); the object's velocity difference after one period shows where
  they part. `--x64` runs MJX in float64, separating float32 rounding from the algorithm.
Prints the worst periods and the per-pair worst contact differences; writes
OUTDIR/cpu-sphere-divergence-w<WORLD>-n<N>-s<seed>[-x64][-overrides].json.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def main(argv=None) -> dict:
    p = argparse.ArgumentParser()
    p.add_argument("out")
    p.add_argument("world", type=int)
    p.add_argument("--n", type=int, default=64)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--size", default="medium")
    p.add_argument("--x64", action="store_true", help="MJX in float64")
    p.add_argument("--fix", action="store_true",
                   help="MJX with mjx_gripper.mjx_fixes installed (C's saturated-actuator rule)")
    p.add_argument("--every", type=int, default=1, help="compare every k-th period")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE")
    args = p.parse_args(argv)

    import jax

    if args.x64:
        jax.config.update("jax_enable_x64", True)
    if args.fix:
        from mjx_gripper import mjx_fixes

        mjx_fixes.install()
    import jax.numpy as jnp
    import mujoco
    import numpy as np
    from mujoco import mjx

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from agreement import agreement_worlds

    from mjx_gripper.config import load_config
    from mjx_gripper.fitness import CLASS_NAMES, classify
    from mjx_gripper.mujoco_c import MujocoRollout, restore_period

    overrides = {"object.shape": "sphere", "object.size": args.size}
    overrides.update(kv.split("=", 1) for kv in args.sets)
    cfg = load_config(overrides=overrides)
    worlds = agreement_worlds(cfg, args.n, args.seed)
    w = args.world
    active, length, height, angle, offset, scale, gap = (x[w:w + 1] for x in worlds)
    roll = MujocoRollout(cfg, 1)
    m = roll.hand_model(active[0], length[0], height[0], scale[0])
    record = []
    out_c = roll.simulate([m], roll.idx, active, np.asarray(angle, np.float64),
                          np.asarray(offset, np.float64), np.asarray(scale, np.float64),
                          np.asarray(gap, np.float64), record=record)
    idx = roll.idx
    oq, od = idx.object_qpos, idx.object_dof
    n_sub = cfg.controller.control_substeps
    dt = cfg.world.timestep
    ftype = jnp.float64 if args.x64 else jnp.float32
    mx = mjx.put_model(m)

    def gname(g):
        return mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, int(g))

    @jax.jit
    def mjx_forward(qpos, qvel):
        return mjx.forward(mx, mjx.make_data(mx).replace(qpos=qpos, qvel=qvel))

    @jax.jit
    def mjx_period(qpos, qvel, ctrl, act):
        d = mjx.make_data(mx).replace(qpos=qpos, qvel=qvel, ctrl=ctrl, act=act)
        d = jax.lax.fori_loop(0, n_sub, lambda _, x: mjx.step(mx, x), d)
        return d.qpos, d.qvel

    def by_pair(geom, dist, normal, pos):
        """{(name1, name2): (min dist, its normal, its pos)} over an engine's contacts."""
        out = {}
        for (g1, g2), dd, nn, pp in zip(geom, dist, normal, pos, strict=True):
            key = tuple(sorted((gname(g1), gname(g2))))
            sgn = 1.0 if gname(g1) == key[0] else -1.0
            if key not in out or dd < out[key][0]:
                out[key] = (float(dd), sgn * np.asarray(nn, float), np.asarray(pp, float))
        return out

    d = mujoco.MjData(m)
    rows, pair_worst = [], {}
    for k in range(0, len(record) - 1, args.every):
        restore_period(m, d, record, k, 0)
        if np.linalg.norm(d.qpos[oq:oq + 2]) > 1.0:  # the object is not there yet
            continue
        q0, v0, ctrl, act = d.qpos.copy(), d.qvel.copy(), d.ctrl.copy(), d.act.copy()
        mujoco.mj_forward(m, d)
        con = d.contact[:d.ncon]
        c_pairs = by_pair(con.geom, con.dist, con.frame[:, :3], con.pos)
        dx = mjx_forward(jnp.asarray(q0, ftype), jnp.asarray(v0, ftype))
        xc = dx._impl.contact
        x_pairs = by_pair(np.asarray(xc.geom), np.asarray(xc.dist),
                          np.asarray(xc.frame)[:, 0], np.asarray(xc.pos))
        pair_rows = []
        for key in sorted(set(c_pairs) | {kk for kk, v in x_pairs.items() if v[0] < 1e-3}):
            cd = c_pairs.get(key, (np.inf, None, None))
            xd = x_pairs.get(key, (np.inf, None, None))
            if min(cd[0], xd[0]) > 1e-3:
                continue
            r = {"pair": "/".join(key), "c_mm": 1e3 * cd[0], "mjx_mm": 1e3 * xd[0]}
            if cd[1] is not None and xd[1] is not None:
                r["normal_deg"] = float(np.degrees(np.arccos(np.clip(
                    cd[1] @ xd[1] / (np.linalg.norm(cd[1]) * np.linalg.norm(xd[1])), -1, 1))))
                r["pos_mm"] = 1e3 * float(np.linalg.norm(cd[2] - xd[2]))
            pair_rows.append(r)
            dd_mm = abs(r["c_mm"] - r["mjx_mm"]) if np.isfinite(r["c_mm"] - r["mjx_mm"]) \
                else np.inf
            worst = pair_worst.setdefault(r["pair"], {"dist_mm": 0.0, "normal_deg": 0.0,
                                                      "pos_mm": 0.0, "periods": 0})
            worst["periods"] += 1
            worst["dist_mm"] = max(worst["dist_mm"], dd_mm)
            worst["normal_deg"] = max(worst["normal_deg"], r.get("normal_deg", 0.0))
            worst["pos_mm"] = max(worst["pos_mm"], r.get("pos_mm", 0.0))
        restore_period(m, d, record, k, 0)
        for _ in range(n_sub):
            mujoco.mj_step(m, d)
        qc, vc = d.qpos.copy(), d.qvel.copy()
        qx, vx = (np.asarray(a, float) for a in mjx_period(
            jnp.asarray(q0, ftype), jnp.asarray(v0, ftype), jnp.asarray(ctrl, ftype),
            jnp.asarray(act, ftype)))
        rows.append({"period": k, "t": round(k * n_sub * dt, 4),
                     "object_vel_diff": float(np.linalg.norm(vx[od:od + 3] - vc[od:od + 3])),
                     "object_angvel_diff": float(np.linalg.norm(vx[od + 3:od + 6]
                                                                - vc[od + 3:od + 6])),
                     "object_pos_diff_mm": 1e3 * float(np.linalg.norm(qx[oq:oq + 3]
                                                                      - qc[oq:oq + 3])),
                     "qvel_diff_max": float(np.abs(vx - vc).max()),
                     "object_speed_c": float(np.linalg.norm(vc[od:od + 3])),
                     "object_speed_mjx": float(np.linalg.norm(vx[od:od + 3])),
                     "object_z_c": float(qc[oq + 2]),
                     "pairs": pair_rows})
    cls = CLASS_NAMES[int(classify(out_c, cfg)[0])]
    vd = np.array([r["object_vel_diff"] for r in rows])
    print(f"world {w} (x64={args.x64}, fix={args.fix}): C {cls}, touch "
          f"{float(out_c.touch_time[0]):.3f} s, lift "
          f"{float(out_c.lift_time[0]):.3f} s, peak speed {float(out_c.max_speed[0]):.2f} m/s; "
          f"{len(rows)} periods compared")
    print(f"  one-period object velocity difference: median {np.median(vd):.2e}, 90th pct "
          f"{np.percentile(vd, 90):.2e}, max {vd.max():.2e} m/s")
    for r in sorted(rows, key=lambda r: -r["object_vel_diff"])[:10]:
        pairs = "; ".join(f"{x['pair']} C {x['c_mm']:.3f} MJX {x['mjx_mm']:.3f} mm"
                          + (f" n {x['normal_deg']:.1f} deg" if "normal_deg" in x else "")
                          for x in r["pairs"])
        print(f"  t {r['t']:.3f} s: dv {r['object_vel_diff']:.3e} m/s (speed C "
              f"{r['object_speed_c']:.3f}, MJX {r['object_speed_mjx']:.3f}); {pairs}")
    print("  per pair, worst |dist C - dist MJX|, normal angle, position distance:")
    for key, v in sorted(pair_worst.items()):
        print(f"    {key:28s} {v['periods']:4d} periods  dist {v['dist_mm']:.4f} mm  normal "
              f"{v['normal_deg']:.3f} deg  pos {v['pos_mm']:.3f} mm")
    res = {"world": w, "n": args.n, "seed": args.seed, "x64": args.x64, "fix": args.fix,
           "overrides": overrides,
           "class_c": cls, "touch_time_c": float(out_c.touch_time[0]),
           "lift_time_c": float(out_c.lift_time[0]), "pair_worst": pair_worst, "periods": rows}
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    tag = (("-x64" if args.x64 else "") + ("-fix" if args.fix else "")
           + "".join(f"-{kv}" for kv in args.sets))
    path = out / f"cpu-sphere-divergence-w{w}-n{args.n}-s{args.seed}{tag}.json"
    path.write_text(json.dumps(res, indent=1))
    print(f"wrote {path}")
    return res


if __name__ == "__main__":
    main()
