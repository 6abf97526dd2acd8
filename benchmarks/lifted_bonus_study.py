"""Does telling a drop from a miss help? The thesis's fitness (eq. 3) against eq. 3 plus a bonus
for every lifted sample (`fitness.lifted_bonus`, thesis ch. 6's suggestion) at equal budgets.

  python benchmarks/lifted_bonus_study.py classes [--hands 48] [--size medium] [--json OUT.json]
  python benchmarks/lifted_bonus_study.py run --out DIR [--shapes capsule cylinder box sphere]
      [--size medium] [--seeds 0 1 2] [--population 20] [--generations 6] [--jobs N]
  python benchmarks/lifted_bonus_study.py summarise DIR [--json OUT.json]

`classes` measures what eq. 3 already gives each outcome class: random hands
(`reference.random_hands`, 0-3 blocks a finger) and generation-0 hands (`random_population`)
in every training sample of each shape, MuJoCo C, thesis fitness (bonus 0); per class (hold /
drop / fail, `fitness.classify`) the count and the spread of the per-sample fitness. The bonus
of the `lifted-bonus` method is derived from these numbers (`BONUS`, benchmarks/NOTES.md
section 25), not tuned on the study's result.

`run` evolves every (method, shape, seed) on MuJoCo C (bit-reproducible), one run a process
(`--jobs` processes, one thread each), into DIR/<profile>/<method>/<shape>-<size>/seed-<k>/
(ordinary run directories; a finished run is skipped, an interrupted one resumed). Equal
budgets: the same population, generations, samples and episode for both methods, and
`run.reuse_fitness = false`. Methods:

- `thesis`: eq. 3 (`fitness.lifted_bonus = 0`);
- `lifted-bonus`: eq. 3 + BONUS for a sample whose object was lifted (highest height gain >=
  `fitness.lifted_height`) and did not blow up.

`summarise` judges each run on its training samples (noise-free, MuJoCo C, the thesis's
thresholds: `fitness.classify`): whether the best hand holds in all samples (re-simulated with
bonus 0, which also gives its eq. 3 fitness, comparable across methods), and from the final
checkpoint the share of the final population's hands that hold in all samples (and that lift in
some, or in none). Per (method, shape): the share of seeds whose best hand holds in all samples,
the share of final-population hands that do (pooled over seeds), and the mean best fitness (as
the run scored it: not comparable across methods, the bonus changes the scale) and mean best
eq. 3 fitness. JSON and a markdown table.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the controller study's run machinery
import controller_study as cs  # noqa: E402

# Derived in benchmarks/NOTES.md section 25 from `classes` (cpu-lifted-bonus-study-classes-*):
# the thesis's credits (hold 1, drop 0.5, fail 0) asked of the fitness, with eq. 3's median
# held sample H = 25,599 and the median margin D = 248 of a dropped sample over a never-lifted
# one: a lifted sample gains B, so drop - fail = D + B and hold - fail = H + B; D + B =
# (H + B) / 2 gives B = H - 2 D = 25,103, rounded to two significant digits.
BONUS = 25000.0
METHODS = {
    "thesis": {"fitness.lifted_bonus": 0.0},
    "lifted-bonus": {"fitness.lifted_bonus": BONUS},
}
SHAPES = ["capsule", "cylinder", "box", "sphere"]


def run_config(profile: str, method: str, shape: str, size: str, seed: int, population: int,
               generations: int):
    """The config of one run (the controller study's budget and rules, this study's methods)."""
    return cs.run_config(profile, method, shape, size, seed, population, generations, METHODS)


def cmd_run(a) -> int:
    jobs = [(str(a.out), a.profile, m, s, a.size, k, a.population, a.generations, METHODS)
            for m in a.methods for s in a.shapes for k in a.seeds]
    jobs.sort(key=lambda j: j[3] == "sphere")  # the slowest first (four samples)
    cs.run_jobs(jobs, a.jobs)
    return 0


# ------------------------------------------------------------------ what eq. 3 gives each class

def class_stats(fitness, classes, unstable) -> dict[str, dict]:
    """Per outcome class: the number of samples and the spread of their fitness (unstable
    samples, class fail at the floor fitness, counted apart)."""
    import numpy as np

    from mjx_gripper.fitness import CLASS_NAMES

    f, c, bad = (np.asarray(x).reshape(-1) for x in (fitness, classes, unstable))
    stats, values = {"unstable": int(bad.sum())}, {}
    for code, name in CLASS_NAMES.items():
        x = values[name] = np.sort(f[(c == code) & ~bad].astype(np.float64))
        stats[name] = {"samples": int(x.size)}
        if x.size:
            stats[name].update({"median": float(np.median(x)), "mean": float(x.mean()),
                                "p10": float(np.percentile(x, 10)),
                                "p90": float(np.percentile(x, 90)),
                                "min": float(x.min()), "max": float(x.max())})
    drop, fail = values["drop"], values["fail"]
    if drop.size and fail.size:  # P(a dropped sample scores above a never-lifted one)
        below = np.searchsorted(fail, drop, side="left")  # fail samples below each drop
        stats["drop_above_fail_share"] = float(below.sum() / (drop.size * fail.size))
        stats["drop_above_fail_p90_share"] = float(np.mean(drop > np.percentile(fail, 90)))
    return stats


def cmd_classes(a) -> int:
    os.environ.setdefault("JAX_PLATFORMS", "cpu")
    import jax
    import numpy as np

    from mjx_gripper.config import load_config
    from mjx_gripper.evaluation import Evaluator
    from mjx_gripper.fitness import classify
    from mjx_gripper.genome import Genome, random_population
    from mjx_gripper.reference import random_hands
    from mjx_gripper.samples import training_samples

    t0 = time.time()
    per_shape, pooled = {}, {"fitness": [], "classes": [], "unstable": []}
    for shape in a.shapes:
        cfg = load_config(overrides={"object.shape": shape, "object.size": a.size,
                                     "run.backend": "mujoco", "run.num_threads": 1})
        active, length, height = random_hands(cfg, a.hands, seed=a.seed)
        g0 = random_population(jax.random.key(a.seed), cfg, a.hands)
        hands = Genome(active=np.concatenate([active, np.asarray(g0.active)]),
                       length=np.concatenate([length, np.asarray(g0.length)]),
                       height=np.concatenate([height, np.asarray(g0.height)]))
        ev = Evaluator(cfg, backend="mujoco")
        out = ev.evaluate(hands, training_samples(cfg)).outcome
        ev.close()
        classes = classify(out, cfg)
        per_shape[shape] = {"hands": 2 * a.hands, "samples": int(classes.shape[-1]),
                            **class_stats(out.fitness, classes, out.unstable)}
        for k, v in (("fitness", out.fitness), ("classes", classes), ("unstable", out.unstable)):
            pooled[k].append(np.asarray(v).reshape(-1))
        st = per_shape[shape]
        print(f"{shape}: " + "  ".join(
            f"{n} {st[n]['samples']} (median {st[n].get('median', 0):,.0f})"
            for n in ("hold", "drop", "fail")) + f"  ({time.time() - t0:.0f} s)", flush=True)
    pooled_stats = class_stats(*(np.concatenate(pooled[k]) for k in ("fitness", "classes",
                                                                       "unstable")))
    h, d, f = (pooled_stats[n].get("median") for n in ("hold", "drop", "fail"))
    derived = None
    if None not in (h, d, f):
        margin = d - f
        derived = {"held_median": h, "drop_over_fail_median": margin,
                   "formula": "B = H - 2 D (so that D + B = (H + B) / 2: drop half a hold's "
                              "margin over a fail, the thesis's credits)",
                   "bonus": h - 2 * margin}
    result = {"size": a.size, "hands_per_shape": 2 * a.hands,
              "hand_sources": [f"reference.random_hands (seed {a.seed})",
                               f"genome.random_population (key {a.seed})"],
              "backend": "mujoco", "seconds": time.time() - t0,
              "per_shape": per_shape, "pooled": pooled_stats, "derived": derived}
    if a.json:
        Path(a.json).write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps({"pooled": pooled_stats, "derived": derived}, indent=1))
    return 0


# ------------------------------------------------------------------ summary

def cmd_summarise(a) -> int:
    os.environ.setdefault("JAX_PLATFORMS", "cpu")
    import numpy as np

    from mjx_gripper.config import load_config
    from mjx_gripper.evaluation import Evaluator
    from mjx_gripper.fitness import classify
    from mjx_gripper.genome import from_dict, stack
    from mjx_gripper.io import checkpoint
    from mjx_gripper.judging import categorize, judge
    from mjx_gripper.samples import training_samples

    out = Path(a.dir)
    rows, class_rows = [], {}
    evaluators = {}
    for cfg_path in sorted(out.glob("*/*/*/seed-*/config.toml")):
        rd = cfg_path.parent
        profile, method, group = rd.parts[-4], rd.parts[-3], rd.parts[-2]
        cfg = load_config(cfg_path)
        bonus = cfg.fitness.lifted_bonus
        metrics = cs._read_metrics(rd)
        if len(metrics) < cfg.ga.num_generations:
            print(f"{rd}: unfinished ({len(metrics)} of {cfg.ga.num_generations} generations), "
                  "left out", flush=True)
            continue
        best = json.loads((rd / "best_genome.json").read_text())
        samples = training_samples(cfg)
        # the best hand again, on the thesis's fitness: its class and its eq. 3 score
        thesis_cfg = cfg.with_overrides({"fitness.lifted_bonus": 0.0})
        key = (profile, group)
        if key not in evaluators:
            evaluators[key] = Evaluator(thesis_cfg, backend="mujoco")
        best_out = evaluators[key].evaluate(stack([from_dict(best)]), samples)
        judged = judge(best_out.outcome, thesis_cfg)
        # the final population, from its checkpoint (the same noise-free training samples)
        state, _ = checkpoint.load(rd / "checkpoint")
        classes = classify(state.outcome, cfg)
        cats = categorize(classes)
        lifted = np.asarray(state.outcome.max_height) >= cfg.fitness.lifted_height
        bad = np.asarray(state.outcome.unstable, bool)
        eq3 = np.where(lifted & ~bad, np.asarray(state.outcome.fitness) - bonus,
                       np.asarray(state.outcome.fitness))
        class_rows.setdefault(method, {"fitness": [], "classes": [], "unstable": []})
        for k, v in (("fitness", eq3), ("classes", classes), ("unstable", bad)):
            class_rows[method][k].append(np.asarray(v).reshape(-1))
        rows.append({
            "profile": profile, "method": method, "object": group, "seed": cfg.run.seed,
            "lifted_bonus": bonus, "best_fitness": float(best["fitness"]),
            "best_eq3_fitness": float(best_out.fitness[0]),
            "best_holds_all": bool(judged.category[0] == "all"),
            "best_success_rate": float(judged.success_rate[0]),
            "population_holds_all": float(np.mean(cats == "all")),
            "population_lifts_some": float(np.mean(cats == "some")),
            "population_lifts_none": float(np.mean(cats == "none")),
            "population_sample_hold": float(np.mean(classes == 2)),
            "population_sample_drop": float(np.mean(classes == 1)),
            "generations": len(metrics), "population": cfg.ga.population_size,
            "samples": samples.num_samples,
            "seconds": float(sum(float(m["seconds"]) for m in metrics))})
        r = rows[-1]
        print(f"{method:13s} {group:16s} seed {cfg.run.seed}: best {r['best_fitness']:9.1f} "
              f"(eq. 3 {r['best_eq3_fitness']:9.1f})  holds all: {r['best_holds_all']}  "
              f"population holds all: {r['population_holds_all']:.0%}", flush=True)
    for ev in evaluators.values():
        ev.close()
    table = []
    for key in sorted({(r["profile"], r["method"], r["object"]) for r in rows}):
        rs = [r for r in rows if (r["profile"], r["method"], r["object"]) == key]
        table.append({
            "profile": key[0], "method": key[1], "object": key[2], "runs": len(rs),
            "best_holds_all_share": float(np.mean([r["best_holds_all"] for r in rs])),
            "population_holds_all_share": float(np.mean([r["population_holds_all"]
                                                         for r in rs])),
            "population_lifts_none_share": float(np.mean([r["population_lifts_none"]
                                                          for r in rs])),
            "mean_best_fitness": float(np.mean([r["best_fitness"] for r in rs])),
            "mean_best_eq3_fitness": float(np.mean([r["best_eq3_fitness"] for r in rs]))})
    totals = []
    for method in sorted({r["method"] for r in rows}):
        rs = [r for r in rows if r["method"] == method]
        totals.append({"method": method, "runs": len(rs),
                       "best_holds_all_share": float(np.mean([r["best_holds_all"] for r in rs])),
                       "population_holds_all_share": float(np.mean(
                           [r["population_holds_all"] for r in rs]))})
    final_classes = {m: class_stats(*(np.concatenate(v[k]) for k in ("fitness", "classes",
                                                                       "unstable")))
                     for m, v in class_rows.items()}
    budget = ({k: rows[0][k] for k in ("population", "generations")} if rows else {})
    result = {"budget": budget, "bonus": BONUS, "runs": rows, "table": table, "totals": totals,
              "final_population_eq3_by_class": final_classes,
              "run_seconds": float(sum(r["seconds"] for r in rows))}
    if a.json:
        Path(a.json).write_text(json.dumps(result, indent=1) + "\n")
    print(markdown(table, totals))
    return 0


def markdown(table: list[dict], totals: list[dict]) -> str:
    lines = ["| object | method | runs | best hand holds in all samples | final-population hands "
             "that hold in all samples | mean best fitness (as scored) | mean best eq. 3 |",
             "|---|---|---|---|---|---|---|"]
    for t in sorted(table, key=lambda t: (t["profile"], t["object"],
                                          list(METHODS).index(t["method"]))):
        lines.append(f"| {t['object']} | {t['method']} | {t['runs']} | "
                     f"{t['best_holds_all_share']:.0%} | {t['population_holds_all_share']:.0%} | "
                     f"{t['mean_best_fitness']:,.0f} | {t['mean_best_eq3_fitness']:,.0f} |")
    for t in sorted(totals, key=lambda t: list(METHODS).index(t["method"])):
        lines.append(f"| all | {t['method']} | {t['runs']} | {t['best_holds_all_share']:.0%} | "
                     f"{t['population_holds_all_share']:.0%} | | |")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("classes")
    c.add_argument("--shapes", nargs="+", default=SHAPES)
    c.add_argument("--size", default="medium")
    c.add_argument("--hands", type=int, default=48, help="of each source, per shape")
    c.add_argument("--seed", type=int, default=0)
    c.add_argument("--json", type=Path)
    r = sub.add_parser("run")
    r.add_argument("--out", type=Path, required=True)
    r.add_argument("--profile", default="default", choices=list(cs.PROFILES))
    r.add_argument("--methods", nargs="+", default=list(METHODS), choices=list(METHODS))
    r.add_argument("--shapes", nargs="+", default=SHAPES)
    r.add_argument("--size", default="medium")
    r.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    r.add_argument("--population", type=int, default=20)
    r.add_argument("--generations", type=int, default=6)
    r.add_argument("--jobs", type=int, default=1)
    s = sub.add_parser("summarise")
    s.add_argument("dir", type=Path)
    s.add_argument("--json", type=Path)
    a = parser.parse_args(argv)
    return {"classes": cmd_classes, "run": cmd_run, "summarise": cmd_summarise}[a.cmd](a)


if __name__ == "__main__":
    sys.exit(main())
