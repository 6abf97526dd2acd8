"""Is the analytic gradient through MJX of an episode's fitness informative? (MJX's JAX backend)

The function studied is f(z) = the mean fitness (`Outcome.fitness`) over a few worlds: reference
hands (`configs/reference_hands.toml`, default `medium_sphere`) and `--random` bench hands
(`reference.random_hands`), the object of the config (default the medium sphere) at angle 0. z is
the continuous genes in units of their range: every entry of a gene group (`GENE_GROUPS`: a
`Worlds` field and its bounds; the active blocks' lengths and heights) moves by z x (hi - lo).

Per episode length (`--steps`; the episode runs its first `world.num_steps` physics steps):

- reverse mode: whether `jax.grad` of f traces at all (MJX's Newton solver is a `lax.while_loop`);
- MJX as it is, forward mode: the share of non-finite directional derivatives (`jax.jvp`). Its
  line search takes `sqrt` of a squared tangential force that is 0 for a contact not in use, whose
  derivative is 0/0: every derivative is NaN. The rest of the study runs with that `sqrt` given a
  zero derivative at 0 (`safe_solver_sqrt`; the primal is bit-identical, checked);
- along K random unit directions u_k (normalized gene space, all worlds' genes at once): the
  analytic directional derivative D_k = d f(z + t u_k)/dt (forward mode) and the central finite
  differences (f(z + h u_k) - f(z - h u_k)) / 2h at every `--hs` step (in units of the range);
  their sign agreement and ratio, the size of the change the FD sees against the analytic
  prediction, the FD's own agreement between neighbouring steps, and how often an event time
  (first touch, lift start: quantized to the 9 ms control period) differs between the two FD
  points. Per (world, direction) pair: world w's fitness along its part of u_k. The same for the
  object's final height gain (`QUANTITIES`: a physical quantity without the fitness's per-step
  branches, for contrast; it comes from the same evaluations);
- roughness: D_k again at a point `--rough` (in range units) away along a random unit direction,
  against D_k at the base, and the FD at `--rough-fd-h` at both points;
- a zeroth-order estimator: antithetic Gaussian perturbations (`--es-pairs` pairs, `--es-sigma`
  in range units): the estimate g_ES = sum_i (f(z + s e_i) - f(z - s e_i)) e_i / (2 s N), its
  split-half cosine, its projection on each u_k (with standard error) against D_k and the FD; the
  analytic derivative and the FD along g_ES's direction; and an ascent check: the change of f
  after a step `--ascent` along g_ES and along the analytic forward-gradient estimate
  sum_k D_k u_k, against the 2K steps of that length along +-u_k (the FD points);
- wall time of one forward evaluation and of one forward + directional derivative (same worlds).

Every evaluation is one call of the same W-world program (keeps the FD points bit-comparable).
Writes OUT/gradient_study-<device>[-TAG]-<date>.json (OUT: benchmarks/results; <device> is cpu on
a CPU), rewritten after each episode length, and prints a summary.
Usage: python benchmarks/gradient_study.py [--steps 600,1500,4000] [--hands medium_sphere]
           [--random 2] [--directions 6] [--hs 1e-5,1e-4,1e-3,1e-2] [--es-pairs 16]
           [--es-sigma 0.02] [--set KEY=VALUE ...] [--tag TAG] [--out DIR]
On the shared 2-core CPU, pinned to one core (`taskset -c 1`, XLA_FLAGS=
--xla_cpu_multi_thread_eigen=false), 3 worlds: one forward of 4000 steps takes ~10 s, a jvp ~3x
that, compiling each ~1-2 min per episode length.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import time
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"


@dataclasses.dataclass(frozen=True)
class GeneGroup:
    """One continuous gene group: a float field of `Worlds` and its range. `lo`/`hi`: a number,
    or a dotted config key (`world.length_min`). per_block: the field is shaped like `active`
    ([W, 5, 3]) and only the active blocks' entries are genes; False: every entry is."""

    field: str
    lo: float | str
    hi: float | str
    per_block: bool = True


# the gene groups the study perturbs; a later continuous field of Worlds (e.g. a per-block
# controller parameter) is one more row here
GENE_GROUPS = (
    GeneGroup("length", "world.length_min", "world.length_max"),
    GeneGroup("height", "world.height_min", "world.height_max"),
)


def bound(cfg, v) -> float:
    if isinstance(v, str):
        section, key = v.split(".")
        return float(getattr(getattr(cfg, section), key))
    return float(v)


class GeneSpace:
    """The genes of a Worlds batch as one flat vector z in units of each group's range."""

    def __init__(self, worlds, groups, cfg):
        self.base = worlds
        self.fields = tuple(g.field for g in groups)
        self.parts = []  # (field, index tuple, span, slice of z)
        world_of, start = [], 0
        for g in groups:
            arr = np.asarray(getattr(worlds, g.field))
            mask = (np.asarray(worlds.active, bool) if g.per_block
                    else np.ones(arr.shape, bool))
            idx = np.nonzero(mask)
            span = bound(cfg, g.hi) - bound(cfg, g.lo)
            n = len(idx[0])
            self.parts.append((g.field, idx, span, slice(start, start + n)))
            world_of.append(idx[0])
            start += n
        self.dim = start
        self.world_of = np.concatenate(world_of)
        self.groups = [{"field": g.field, "lo": bound(cfg, g.lo), "hi": bound(cfg, g.hi),
                        "per_block": g.per_block, "genes": len(p[1][0])}
                       for g, p in zip(groups, self.parts, strict=True)]

    def worlds_at(self, z):
        """The base worlds with the genes moved by z (range units; computed in float64, stored
        float32 as the layout's dtypes)."""
        out = {}
        for field, idx, span, sl in self.parts:
            a = np.asarray(getattr(self.base, field), np.float64).copy()
            a[idx] += span * np.asarray(z, np.float64)[sl]
            out[field] = a.astype(np.float32)
        return self.base._replace(**out)

    def tangents(self, u) -> tuple:
        """The tangent of each gene field (m per range unit) for a direction u in z."""
        out = []
        for field, idx, span, sl in self.parts:
            t = np.zeros(np.shape(getattr(self.base, field)), np.float32)
            t[idx] = span * np.asarray(u)[sl]
            out.append(t)
        return tuple(out)


# ----------------------------------------------------------------------- MJX's solver sqrt

class _SolverJnp:
    """jax.numpy for MJX's solver module, whose `sqrt` has a zero derivative at 0 while `on`.

    MJX 3.17's elliptic-cone line search (`solver._LSPoint.create`) takes `jp.sqrt(tsqr)` of
    every contact's squared tangential force, 0 for a contact that is not in use; d sqrt = 0/0
    there gives NaN, which `dm * ...` (dm = 0 outside the cone's middle zone) does not remove:
    0 * NaN = NaN, and every tangent of the state is NaN after one step."""

    on = False

    def __init__(self):
        import jax
        import jax.numpy as jnp

        self._jnp = jnp

        @jax.custom_jvp
        def safe_sqrt(x):
            return jnp.sqrt(x)

        @safe_sqrt.defjvp
        def _jvp(primals, tangents):
            (x,), (t,) = primals, tangents
            y = jnp.sqrt(x)
            pos = x > 0
            return y, jnp.where(pos, t / (2 * jnp.where(pos, y, 1.0)), jnp.zeros_like(y))

        self._safe = safe_sqrt

    def sqrt(self, x):
        return self._safe(x) if _SolverJnp.on else self._jnp.sqrt(x)

    def __getattr__(self, name):
        return getattr(self._jnp, name)


def install_solver_jnp() -> None:
    """Puts `_SolverJnp` into MJX's solver module (read at trace time: toggle `_SolverJnp.on`
    before a function is traced)."""
    from mujoco.mjx._src import solver

    if not isinstance(solver.jp, _SolverJnp):
        solver.jp = _SolverJnp()


# ----------------------------------------------------------------------- statistics

def _finite(*xs):
    m = np.ones(np.shape(xs[0]), bool)
    for x in xs:
        m &= np.isfinite(x)
    return m


def compare(a, b) -> dict:
    """How well a (e.g. analytic) matches b (e.g. finite differences), elementwise."""
    a, b = np.asarray(a, np.float64).ravel(), np.asarray(b, np.float64).ravel()
    ok = _finite(a, b)
    res = {"n": int(a.size), "nonfinite_share_a": float(np.mean(~np.isfinite(a))),
           "nonfinite_share_b": float(np.mean(~np.isfinite(b))),
           "zero_share_b": float(np.mean(b[ok] == 0)) if ok.any() else None}
    nz = ok & (b != 0) & (a != 0)
    if not nz.any():
        return res
    r = a[nz] / b[nz]
    lr = np.log10(np.abs(r))
    res.update({
        "sign_agreement": float(np.mean(np.sign(a[nz]) == np.sign(b[nz]))),
        "ratio_median": float(np.median(r)),
        "abs_log10_ratio_median": float(np.median(np.abs(lr))),
        "within_factor_2": float(np.mean(np.abs(lr) < np.log10(2))),
        "rel_err_median": float(np.median(np.abs(a[nz] - b[nz]) / np.abs(b[nz]))),
        "pearson": float(np.corrcoef(a[nz], b[nz])[0, 1]) if nz.sum() > 2 else None,
        "abs_a_median": float(np.median(np.abs(a[nz]))),
        "abs_b_median": float(np.median(np.abs(b[nz]))),
    })
    return res


def cosine(a, b) -> float:
    na, nb = np.linalg.norm(a), np.linalg.norm(b)
    return float(a @ b / (na * nb)) if na > 0 and nb > 0 else float("nan")


# ----------------------------------------------------------------------- the study

def build(cfg):
    """The un-jitted rollout (`make_rollout`) of `MjxBackend` (mjx_fixes installed): each jit
    of it traces anew, so each sees `_SolverJnp.on` as it is then."""
    from mujoco import mjx

    from mjx_gripper import mjx_fixes
    from mjx_gripper.backends.jax_rollout import contact_touch, make_rollout
    from mjx_gripper.jax_setup import enable_compilation_cache
    from mjx_gripper.scene import build_model, initial_qpos

    enable_compilation_cache()
    mjx_fixes.install()
    install_solver_jnp()
    m, idx = build_model(cfg)
    mx = mjx.put_model(m)
    rollout = make_rollout(cfg, mx, idx, initial_qpos(m, cfg, idx), contact_touch(mx, idx))
    return rollout


# the Outcome fields differentiated: the fitness (the study's question) and, for contrast, the
# object's final height gain (m), a physical quantity without the fitness's per-step branches
QUANTITIES = ("fitness", "final_height")


def outcome_of(rollout, fields):
    """g(worlds, *gene fields) -> tuple of QUANTITIES ([W] each)."""
    def g(worlds, *xs):
        o = rollout(worlds._replace(**dict(zip(fields, xs, strict=True))))
        return tuple(getattr(o, q) for q in QUANTITIES)
    return g


class Timer:
    def __init__(self):
        self.s = {}

    def add(self, key, dt):
        self.s.setdefault(key, []).append(dt)


def rel_change_median(new, old) -> float:
    new, old = np.asarray(new, np.float64), np.asarray(old, np.float64)
    ok = _finite(new, old) & (old != 0)
    return float(np.median(np.abs(new[ok] - old[ok]) / np.abs(old[ok]))) if ok.any() else None


def study_horizon(cfg, hand_names, n_random, args, first: bool, log) -> dict:
    import jax

    from mjx_gripper.reference import reference_worlds

    rng = np.random.default_rng(args.seed)
    worlds = reference_worlds(cfg, hand_names, n_random)
    nw = worlds.num_worlds
    gs = GeneSpace(worlds, GENE_GROUPS, cfg)
    n = gs.dim
    rollout = build(cfg)
    g = outcome_of(rollout, gs.fields)
    tm = Timer()
    res = {"num_steps": cfg.world.num_steps, "seconds_simulated": cfg.world.num_steps
           * cfg.world.timestep, "worlds": nw, "genes": n, "gene_groups": gs.groups,
           "hands": list(hand_names) + [f"random{i}" for i in range(n_random)],
           "blocks_per_world": np.asarray(worlds.active).sum((1, 2)).tolist(),
           "quantities": list(QUANTITIES)}

    def primals(w):
        return tuple(getattr(w, k) for k in gs.fields)

    # reverse mode: does it trace?
    if first and not args.skip_grad_check:
        t = time.perf_counter()
        try:
            jax.eval_shape(jax.grad(lambda *xs: g(worlds, *xs)[0].mean()), *primals(worlds))
            res["reverse_mode"] = {"ok": True}
        except Exception as e:  # noqa: BLE001 - recorded: the question is whether it works
            res["reverse_mode"] = {"ok": False, "error": f"{type(e).__name__}: {e}"[:600]}
        res["reverse_mode"]["trace_s"] = time.perf_counter() - t
        log(f"  reverse mode: {res['reverse_mode']}")

    fwd = jax.jit(rollout)
    n_eval, unstable_pts = [0], [0]

    def evaluate(z):
        """{quantity: float64[W]} at z, plus (touch, lift) times and the Outcome."""
        t = time.perf_counter()
        o = jax.device_get(fwd(gs.worlds_at(z)))
        tm.add("forward", time.perf_counter() - t)
        n_eval[0] += 1
        unstable_pts[0] += int(np.asarray(o.unstable).sum())
        vals = {q: np.asarray(getattr(o, q), np.float64) for q in QUANTITIES}
        return vals, (np.asarray(o.touch_time), np.asarray(o.lift_time)), o

    def jvp_fn():
        return jax.jit(lambda w, ts: jax.jvp(lambda *xs: g(w, *xs), primals(w), ts))

    z0 = np.zeros(n)
    t = time.perf_counter()
    v0, (touch0, lift0), o0 = evaluate(z0)
    res["compile_forward_s"] = time.perf_counter() - t
    tm.s["forward"].clear()
    v0b, _, _ = evaluate(z0)
    f0 = v0["fitness"]
    res["deterministic_rerun"] = bool(all(np.array_equal(v0[q], v0b[q]) for q in QUANTITIES))
    res["base"] = {k: np.asarray(v).tolist() for k, v in o0._asdict().items()}
    res["base_mean_fitness"] = float(f0.mean())
    log(f"  base fitness per world {np.round(f0, 3).tolist()} (mean {f0.mean():.4g}); final "
        f"height {np.round(v0['final_height'], 4).tolist()} m; touch {touch0.tolist()} s, lift "
        f"{lift0.tolist()} s; forward compile {res['compile_forward_s']:.0f} s")

    dirs = rng.normal(size=(args.directions, n))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    res["direction_world_norms"] = [[float(np.linalg.norm(u[gs.world_of == w]))
                                     for w in range(nw)] for u in dirs]

    # MJX as it is: forward-mode derivative
    if first and not args.skip_raw:
        _SolverJnp.on = False
        jv_raw = jvp_fn()
        t = time.perf_counter()
        pr, dr = jax.device_get(jv_raw(worlds, gs.tangents(dirs[0])))
        dr = np.stack([np.asarray(x, np.float64) for x in dr])
        res["raw_mjx_jvp"] = {"compile_and_run_s": time.perf_counter() - t,
                              "derivative_per_world": dict(zip(QUANTITIES, dr.tolist(),
                                                               strict=True)),
                              "nonfinite_share": float(np.mean(~np.isfinite(dr))),
                              "primal_equals_forward": bool(np.array_equal(pr[0], f0))}
        log(f"  MJX as it is, jvp along u_0: {dr.tolist()}")
        del jv_raw

    _SolverJnp.on = True
    jv = jvp_fn()

    def derivative(w, u):
        """({q: value [W]}, {q: derivative along u [W]})."""
        t = time.perf_counter()
        pv, dv = jax.device_get(jv(w, gs.tangents(u)))
        tm.add("jvp", time.perf_counter() - t)
        return ({q: np.asarray(x, np.float64) for q, x in zip(QUANTITIES, pv, strict=True)},
                {q: np.asarray(x, np.float64) for q, x in zip(QUANTITIES, dv, strict=True)})

    t = time.perf_counter()
    pv, d = derivative(worlds, dirs[0])
    res["compile_jvp_s"] = time.perf_counter() - t
    tm.s["jvp"].clear()
    res["jvp_primal_equals_forward"] = bool(all(np.array_equal(pv[q], v0[q])
                                                for q in QUANTITIES))
    ds = [d] + [derivative(worlds, u)[1] for u in dirs[1:]]
    an = {q: np.stack([x[q] for x in ds]) for q in QUANTITIES}  # [K, W] along u_k, world w
    log(f"  analytic D_k of the mean fitness: {np.round(an['fitness'].mean(1), 4).tolist()}")

    # central finite differences
    hs = [float(h) for h in args.hs.split(",")]
    fd = {q: {} for q in QUANTITIES}
    pts = {}  # h -> (plus, minus) fitness [K, W]
    ev_change = {}
    for h in hs:
        plus, minus, chg = [], [], []
        for u in dirs:
            vp, (tp, lp), _ = evaluate(h * u)
            vm, (tmi, lm), _ = evaluate(-h * u)
            plus.append(vp)
            minus.append(vm)
            chg.append((tp != tmi) | (lp != lm))
        for q in QUANTITIES:
            fd[q][h] = np.stack([(a[q] - b[q]) / (2 * h) for a, b in zip(plus, minus,
                                                                        strict=True)])
        pts[h] = (np.stack([a["fitness"] for a in plus]), np.stack([b["fitness"]
                                                                     for b in minus]))
        ev_change[h] = np.stack(chg)
        log(f"  FD h={h:g}: {np.round(fd['fitness'][h].mean(1), 4).tolist()}; median "
            f"|f+ - f-|/2 {np.median(np.abs(pts[h][0] - pts[h][1])) / 2:.3g}; touch or lift "
            f"time differs in {ev_change[h].mean():.2f} of (world, direction) pairs")

    res["directions"] = {
        "K": args.directions,
        "analytic_per_world": {q: an[q].tolist() for q in QUANTITIES},
        "fd_per_world": {q: {f"{h:g}": fd[q][h].tolist() for h in hs} for q in QUANTITIES},
        "fitness_points": {f"{h:g}": {"plus": pts[h][0].tolist(), "minus": pts[h][1].tolist()}
                           for h in hs},
        "event_time_differs": {f"{h:g}": ev_change[h].tolist() for h in hs},
    }
    cmp = {}
    for q in QUANTITIES:
        cmp[q] = {}
        for h in hs:
            e = ev_change[h]
            cmp[q][f"{h:g}"] = {
                "mean_over_worlds": compare(an[q].mean(1), fd[q][h].mean(1)),
                "per_world": compare(an[q], fd[q][h]),
                "per_world_no_event_change": compare(an[q][~e], fd[q][h][~e]),
                "event_change_share": float(e.mean()),
                # the size of the change FD sees: |q(z + h u) - q(z - h u)| / 2
                "abs_half_difference_median": float(np.median(np.abs(fd[q][h]) * h)),
                "analytic_change_median": float(np.median(np.abs(an[q]) * h)),
            }
    res["analytic_vs_fd"] = cmp
    res["fd_vs_fd_next_h"] = {q: {f"{a:g}/{b:g}": compare(fd[q][a], fd[q][b])
                                  for a, b in zip(hs[:-1], hs[1:], strict=True)}
                              for q in QUANTITIES}

    # roughness: the same derivatives at a point args.rough away
    v = rng.normal(size=n)
    v /= np.linalg.norm(v)
    z1 = args.rough * v
    w1 = gs.worlds_at(z1)
    ds1 = [derivative(w1, u)[1] for u in dirs]
    an1 = {q: np.stack([x[q] for x in ds1]) for q in QUANTITIES}
    hr = args.rough_fd_h
    fd1 = {q: [] for q in QUANTITIES}
    for u in dirs:
        vp, _, _ = evaluate(z1 + hr * u)
        vm, _, _ = evaluate(z1 - hr * u)
        for q in QUANTITIES:
            fd1[q].append((vp[q] - vm[q]) / (2 * hr))
    rough = {"distance": args.rough, "fd_h": hr}
    for q in QUANTITIES:
        fd1q = np.stack(fd1[q])
        fd0q = fd[q].get(hr, np.full_like(fd1q, np.nan))
        rough[q] = {"analytic_at_second_point": an1[q].tolist(),
                    "analytic_second_vs_first": compare(an1[q], an[q]),
                    "analytic_rel_change_median": rel_change_median(an1[q], an[q]),
                    "fd_at_second_point": fd1q.tolist(),
                    "fd_second_vs_first": compare(fd1q, fd0q),
                    "fd_rel_change_median": rel_change_median(fd1q, fd0q)}
    res["roughness"] = rough
    rf = rough["fitness"]
    log(f"  roughness ({args.rough:g} apart): analytic sign kept "
        f"{rf['analytic_second_vs_first'].get('sign_agreement')}, median relative change "
        f"{rf['analytic_rel_change_median']:.3g}; FD(h={hr:g}) sign kept "
        f"{rf['fd_second_vs_first'].get('sign_agreement')}, change "
        f"{rf['fd_rel_change_median']:.3g}")

    # zeroth order: antithetic Gaussian perturbations of the mean fitness
    s = args.es_sigma
    eps = rng.normal(size=(args.es_pairs, n))
    slopes = []
    for e in eps:
        vp, _, _ = evaluate(s * e)
        vm, _, _ = evaluate(-s * e)
        slopes.append((vp["fitness"] - vm["fitness"]).mean() / (2 * s))
    slopes = np.asarray(slopes)
    contrib = slopes[:, None] * eps  # [N, n]
    g_es = contrib.mean(0)
    half = args.es_pairs // 2
    proj = contrib @ dirs.T  # [N, K]
    fm = an["fitness"].mean(1)
    zo = {
        "pairs": args.es_pairs, "sigma": s, "g_norm": float(np.linalg.norm(g_es)),
        "split_half_cosine": cosine(contrib[:half].mean(0), contrib[half:].mean(0)),
        "pair_slopes": slopes.tolist(),
        "projection_on_u": proj.mean(0).tolist(),
        "projection_stderr": (proj.std(0, ddof=1) / np.sqrt(args.es_pairs)).tolist(),
        "projection_vs_analytic": compare(proj.mean(0), fm),
        "projection_vs_fd": {f"{h:g}": compare(proj.mean(0), fd["fitness"][h].mean(1))
                             for h in hs},
    }

    def unit(x):
        nx = np.linalg.norm(x)
        return x / nx if np.isfinite(nx) and nx > 0 else None

    # the analytic and FD derivative along g_ES's direction (where g_ES is not 0)
    e_es = unit(g_es)
    along = {"g_es_norm": float(np.linalg.norm(g_es)), "fd": {}}
    if e_es is not None:
        along["analytic"] = float(derivative(worlds, e_es)[1]["fitness"].mean())
        for h in sorted({max(hs), s}):
            vp, _, _ = evaluate(h * e_es)
            vm, _, _ = evaluate(-h * e_es)
            along["fd"][f"{h:g}"] = float((vp["fitness"] - vm["fitness"]).mean() / (2 * h))
    zo["along_g_es"] = along

    # ascent: a step along each estimate, against steps of the same length along the random
    # u_k (the FD points: f(z +- h u_k) - f(z), 2K of them)
    g_an = fm @ dirs  # the forward-gradient estimate in span(u_k) (unscaled)
    e_an = unit(g_an)
    asc = {}
    for a in [float(x) for x in args.ascent.split(",")]:
        row = {}
        if a in pts:
            rnd = np.concatenate([pts[a][0].mean(1), pts[a][1].mean(1)]) - f0.mean()
            row["random_directions"] = {"mean": float(rnd.mean()), "std": float(rnd.std()),
                                        "max": float(rnd.max()), "n": len(rnd)}
        for name, e, pred in (("analytic", e_an, None if e_an is None else
                               a * np.sum(fm ** 2) / np.linalg.norm(g_an)),
                              ("es", e_es, a * np.linalg.norm(g_es))):
            if e is None:
                continue
            vp, _, _ = evaluate(a * e)
            delta = float(vp["fitness"].mean() - f0.mean())
            row[name] = {"delta": delta, "first_order_prediction": float(pred)}
            if a in pts:
                row[name]["share_of_random_beaten"] = float(np.mean(delta > rnd))
        asc[f"{a:g}"] = row
    zo["ascent"] = asc
    res["zeroth_order"] = zo
    log(f"  zeroth order (N={args.es_pairs}, sigma={s:g}): |g_ES| {np.linalg.norm(g_es):.4g}, "
        f"split-half cosine {zo['split_half_cosine']:.3f}; along g_ES {along}; ascent {asc}")

    res["unstable_points"] = unstable_pts[0]
    res["evaluations"] = n_eval[0]
    fw, jj = np.median(tm.s["forward"]), np.median(tm.s["jvp"])
    res["timing"] = {"forward_s_median": float(fw), "jvp_s_median": float(jj),
                     "jvp_over_forward": float(jj / fw), "forward_calls": len(tm.s["forward"]),
                     "jvp_calls": len(tm.s["jvp"])}
    return res


def verdict(h: dict, q: str = "fitness") -> str:
    """A one-line reading of one episode length's numbers for quantity q: informative if the
    analytic derivative has the FD's sign in >= 80% of the (world, direction) pairs and is
    within a factor 2 of it (median) at every FD step >= 1e-3, and keeps its value (median
    relative change < 0.5) over the roughness distance."""
    c = h["analytic_vs_fd"][q]
    big = [k for k in c if float(k) >= 1e-3]
    agree = [c[k]["per_world"].get("sign_agreement", float("nan")) for k in big]
    lr = [c[k]["per_world"].get("abs_log10_ratio_median", float("nan")) for k in big]
    rough = h["roughness"][q]["analytic_rel_change_median"]
    rough = float("nan") if rough is None else rough
    ok = all(a >= 0.8 for a in agree) and all(x < np.log10(2) for x in lr) and rough < 0.5
    return (("informative" if ok else "not informative")
            + f": sign agreement with FD at h = {', '.join(big)}: {np.round(agree, 2).tolist()},"
              f" median |log10 ratio| {np.round(lr, 2).tolist()}, median relative change over "
              f"{h['roughness']['distance']:g}: {rough:.3g}")


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--steps", default="600,1500,4000",
                   help="episode lengths (world.num_steps), comma-separated")
    p.add_argument("--shape", default="sphere")
    p.add_argument("--size", default="medium")
    p.add_argument("--hands", default="medium_sphere", help="reference hands, comma-separated")
    p.add_argument("--random", type=int, default=2, help="random bench hands (default 2)")
    p.add_argument("--directions", type=int, default=6, help="K random directions (default 6)")
    p.add_argument("--hs", default="1e-5,1e-4,1e-3,1e-2",
                   help="FD steps in units of each gene's range")
    p.add_argument("--rough", type=float, default=1e-4,
                   help="distance of the second point (range units; default 1e-4)")
    p.add_argument("--rough-fd-h", type=float, default=1e-2,
                   help="FD step compared at both points (default 1e-2)")
    p.add_argument("--es-pairs", type=int, default=16)
    p.add_argument("--es-sigma", type=float, default=0.02, help="range units (default 0.02)")
    p.add_argument("--ascent", default="1e-3,1e-2",
                   help="step lengths of the ascent check (range units; an FD step gets a "
                        "random-direction baseline)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--skip-grad-check", action="store_true",
                   help="do not try jax.grad (its trace takes a minute)")
    p.add_argument("--skip-raw", action="store_true",
                   help="do not measure MJX's own forward-mode derivative (one more compile)")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   help="config override, repeatable")
    p.add_argument("--tag", default="", help="suffix of the JSON file name")
    p.add_argument("--out", default=str(RESULTS))
    args = p.parse_args(argv)

    import jax

    import mjx_gripper
    from mjx_gripper.config import load_config

    device = jax.devices()[0]
    kind = "cpu" if device.platform == "cpu" else device.device_kind.replace(" ", "_")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    date = datetime.date.today().isoformat()
    path = out / f"gradient_study-{kind}{'-' + args.tag if args.tag else ''}-{date}.json"
    hands = [h for h in args.hands.split(",") if h]
    res = {"study": "gradient_study", "device": f"{device.platform} ({device.device_kind})",
           "package": mjx_gripper.__file__, "date": date, "args": vars(args),
           "jax": jax.__version__, "horizons": []}

    def log(msg):
        print(msg, flush=True)

    for i, steps in enumerate(int(s) for s in args.steps.split(",")):
        overrides = {"object.shape": args.shape, "object.size": args.size,
                     "world.num_steps": steps}
        overrides.update(kv.split("=", 1) for kv in args.sets)
        cfg = load_config(overrides=overrides)
        log(f"episode of {steps} steps ({steps * cfg.world.timestep:.2f} s):")
        t = time.perf_counter()
        h = study_horizon(cfg, hands, args.random, args, i == 0, log)
        h["overrides"] = overrides
        h["seconds"] = time.perf_counter() - t
        h["verdict"] = {q: verdict(h, q) for q in QUANTITIES}
        res["horizons"].append(h)
        path.write_text(json.dumps(res, indent=1, default=float))
        for q in QUANTITIES:
            log(f"  -> {q}: {h['verdict'][q]}")
        log(f"  ({h['seconds']:.0f} s)")

    print("\nsummary (per (world, direction) pair; ratio = analytic / FD)")
    print(f"{'quantity':>12} {'steps':>6} {'h':>6} {'sign':>5} {'|lg r|':>6} {'x2':>5} "
          f"{'|dq|FD':>9} {'|dq|an':>9} {'evt':>5} {'FDnext':>6}")
    for h in res["horizons"]:
        for q in QUANTITIES:
            c = h["analytic_vs_fd"][q]
            nxt = list(h["fd_vs_fd_next_h"][q].values()) + [{}]
            for k, fn in zip(c, nxt, strict=True):
                pw = c[k]["per_world"]
                print(f"{q:>12} {h['num_steps']:>6} {k:>6} "
                      f"{pw.get('sign_agreement', float('nan')):5.2f} "
                      f"{pw.get('abs_log10_ratio_median', float('nan')):6.2f} "
                      f"{pw.get('within_factor_2', float('nan')):5.2f} "
                      f"{c[k]['abs_half_difference_median']:9.3g} "
                      f"{c[k]['analytic_change_median']:9.3g} "
                      f"{c[k]['event_change_share']:5.2f} "
                      f"{fn.get('sign_agreement', float('nan')):6.2f}")
            r = h["roughness"][q]
            print(f"{q:>12} {h['num_steps']:>6} roughness over {h['roughness']['distance']:g}: "
                  f"analytic sign kept {r['analytic_second_vs_first'].get('sign_agreement')}, "
                  f"median rel. change {r['analytic_rel_change_median']}; FD(h="
                  f"{h['roughness']['fd_h']:g}) sign kept "
                  f"{r['fd_second_vs_first'].get('sign_agreement')}, change "
                  f"{r['fd_rel_change_median']}")
            print(f"{q:>12} {h['num_steps']:>6} {h['verdict'][q]}")
        zo = h["zeroth_order"]
        print(f"{'':>12} {h['num_steps']:>6} zeroth order (N={zo['pairs']}, sigma="
              f"{zo['sigma']:g}): |g_ES| {zo['g_norm']:.3g}, split-half cosine "
              f"{zo['split_half_cosine']:.2f}, projection vs analytic sign "
              f"{zo['projection_vs_analytic'].get('sign_agreement')}; along g_ES "
              f"{zo['along_g_es']}")
        for a_, row in zo["ascent"].items():
            print(f"{'':>12} {h['num_steps']:>6} ascent step {a_}: {row}")
        t = h["timing"]
        print(f"{'':>12} {h['num_steps']:>6} forward {t['forward_s_median']:.2f} s, forward + "
              f"directional derivative {t['jvp_s_median']:.2f} s ({t['jvp_over_forward']:.1f}x)"
              f"; {h['evaluations']} forward evaluations, {h['unstable_points']} unstable worlds")
    print("(sign: analytic and FD agree in sign; |lg r|: median |log10(analytic / FD)|; x2: "
          "within a factor 2; |dq|FD: median |q(z + h u) - q(z - h u)| / 2; |dq|an: median "
          "|analytic| x h; evt: share of FD pairs whose touch or lift time differs; FDnext: "
          "sign agreement of FD(h) with FD(10 h))")
    print(f"wrote {path}")
    return res


if __name__ == "__main__":
    main()
