"""A sweep's report (docs/design.md, 'Judging an evolved hand', 'Figures and files'; thesis ch. 4).

A sweep directory holds run directories `<shape>-<size>/seed-<k>/` (sweep.py, evolve.py).
`write_report(sweep_dir)`:

1. judges every run's best hand (`RunDir.best_genome_path`) as the thesis's main experiment
   did: on its training samples (the configured angles; the sphere one), with no noise, in the
   run's own world (`RunDir.config_path`), one batched evaluation per object world (also for
   runs evolved with `fitness.replicas` > 1, whose fitness was the mean over noisy replicas:
   the judging stays the thesis's); `judging.py` gives each sample hold / drop / fail and each
   hand a category (held in all samples / lifted in some / never lifted);
2. writes `hands.csv` (one row per run) and `hand_samples.csv` (one row per run x sample);
3. draws the thesis's figures as PNGs: `fitness_curves.png` (per object and size: each seed's
   best fitness per generation, thin, and the mean over seeds, thick), `success_breakdown.png`
   (held in all / some / none, by object, beside the thesis's 120 hands),
   `blocks_by_size.png` (mean number of blocks of the best hands by size),
   `per_angle_success.png` (share of hands holding at each training angle; with the noisy
   trials of robustness scenario 1 where runs have them) and `success_vs_size.png` (robustness
   scenario 4, only where runs have robustness results) and `pull_survival.png` (below);
4. writes `report.md`: our numbers beside the thesis's (28% / 39% / 33% of hands held in all /
   some / no samples; per object, the share of hands held in all samples: spheres 93%,
   capsules 17%, rectangles 3%, cylinders 0%).

The pull test (grasp_tests.py; ours): every hand held in all its training samples is also
pulled (`pull_runs`), in one batched evaluation per object world (held hands x training samples
x the six directions x the ladder `pull_levels`: the run's grasp_test.pull_levels with 1 and 3
added): a force on the object's centre after the episode, ramped to k x the object's weight
and held. A hand **survives a pull of k x its weight** when, in every training sample and every
direction, the object stayed held (class hold at the end) and slipped at most
grasp_test.tolerance in the hand, at k and at every lower level of the ladder. hands.csv gains
`pull_k` (the largest such k; 0: not even the lowest level), `pull_k_<direction>` (the same per
direction), `pull_1x` and `pull_3x` (empty for hands not held in all samples, which are not
pulled); report.md's table per object the share of its held hands surviving 1 x and 3 x; and
`pull_survival.png` the share of held hands surviving each level, one line per object. The cost
is 6 x len(ladder) worlds (48 with the default ladder) per held hand and training sample, each
the run's episode plus the test's 0.5 s; `write_report(pull=False)` (`mjx-gripper report
--no-pull`) skips it.

A run evolved with `controller.kind = "evolved"` has a best hand with its own controller
(`genome.controller`, restored from best_genome.json): its `hand` cell (`genome.describe`) ends
with the controller's one-line summary, and report.md's section 'Evolved controllers' lists
each such hand's genes per block (closing speed, the three torque caps in N m and as a share of
the block's stall cap, press or stop on touch) and its lift rule (`controller_rows`).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from . import controller_genes as cg
from .config import SHAPES, SIZES, Config
from .controller import stall_caps
from .fitness import CLASS_NAMES, HOLD
from .genome import Genome, describe, num_blocks, stack
from .grasp_tests import DIRECTION_NAMES, largest_held, survived
from .io import atomic
from .io.run_dir import RunDir, find_run_dirs, grid_run_dirs
from .judging import (
    ALL,
    CATEGORIES,
    CATEGORY_LABELS,
    NONE,
    SOME,
    THESIS_CATEGORIES,
    THESIS_OBJECT_SUCCESS,
    category_breakdown,
    judge,
    riding_census,
)
from .samples import Samples, training_samples, with_noise
from .scenario_plots import SHAPE_NAMES
from .scenarios import Evaluators, load_run, world_key
from .tables import read_csv, write_csv
from .trials import SCENARIOS, training_angles, with_pulls
from .types import MAX_DEPTH, N_SLOTS

CATEGORY_COLORS = {ALL: "#2e9d4f", SOME: "#f0a030", NONE: "#b8b8b8"}
SIZE_COLORS = {"small": "#8fb3d9", "medium": "#3f7fbf", "large": "#1f3f73"}
SHAPE_COLORS = {"sphere": "#d95f02", "capsule": "#1b9e77", "box": "#7570b3",
                "cylinder": "#e7298a"}
FIGURES = ("fitness_curves.png", "success_breakdown.png", "blocks_by_size.png",
           "per_angle_success.png", "success_vs_size.png", "pull_survival.png")
REPORT_PULLS = (1.0, 3.0)  # x the object's weight: report.md's pull columns (module doc)
PULL_FIELDS = ("pull_k", *(f"pull_k_{d}" for d in DIRECTION_NAMES),
               *(f"pull_{k:g}x" for k in REPORT_PULLS))
ROBUST_REPLICAS, ROBUST_NEED = 10, 8  # a held sample is robust if held in 8 of 10 noisy trials
ROBUST_STREAM = 0x524F4255  # ours: "ROBU", the robust-hold trials' noise stream per seed
ROBUST_FIELDS = ("robust", "robust_share")
HAND_FIELDS = ("shape", "size", "seed", "generations", "num_blocks", "hand", "fitness",
               "judged_fitness", "category", "credit", "success_rate", "drop_rate", "fail_rate",
               "riding", "outcomes", *ROBUST_FIELDS, *PULL_FIELDS, "num_steps", "population",
               "run_dir")


@dataclasses.dataclass
class Run:
    """One run directory of a sweep, as found on disk."""

    path: Path
    cfg: Config
    genome: Genome
    fitness: float  # the best hand's recorded fitness (the evolution's own evaluation)
    metrics: list[dict[str, Any]]
    finished: bool  # the final population written: the evolution reached its last generation

    @property
    def shape(self) -> str:
        return self.cfg.object.shape

    @property
    def size(self) -> str:
        return self.cfg.object.size

    @property
    def seed(self) -> int:
        return self.cfg.run.seed


def find_runs(sweep_dir: str | Path) -> list[Run]:
    """The run directories of a sweep: `sweep_dir/<shape>-<size>/seed-<k>/` (with a config,
    best hand and metrics; not deeper, so a sweep inside it, e.g. `runs/sweep` in `runs`, is
    not counted again), sorted by shape, size and seed."""
    runs = []
    for rd in grid_run_dirs(sweep_dir):
        if not all(p.exists() for p in (rd.config_path, rd.metrics_path, rd.best_genome_path)):
            continue
        cfg, genome, record = load_run(rd.path)
        runs.append(Run(rd.path, cfg, genome, float(record.get("fitness", float("nan"))),
                        rd.read_metrics(), rd.population_path.exists()))
    order = {s: i for i, s in enumerate(SHAPES)}
    sizes = {s: i for i, s in enumerate(SIZES)}
    return sorted(runs, key=lambda r: (order[r.shape], sizes[r.size], r.seed, str(r.path)))


def judge_runs(runs: Sequence[Run], evaluators: Evaluators) -> list[dict[str, Any]]:
    """Judges each run's best hand on its training samples, no noise (one evaluation per
    object world); returns one row per run (HAND_FIELDS, plus 'samples': per-sample rows)."""
    by_world: dict[Config, list[int]] = {}
    for i, r in enumerate(runs):
        by_world.setdefault(world_key(r.cfg), []).append(i)
    rows: list[dict[str, Any] | None] = [None] * len(runs)
    for world, members in by_world.items():
        samples = training_samples(world)
        genomes = stack([runs[i].genome for i in members])
        ev = evaluators.get(world).evaluate(genomes, samples)
        j = judge(ev.outcome, world)
        angles = training_angles(world)
        for k, i in enumerate(members):
            r = runs[i]
            names = [CLASS_NAMES[int(c)] for c in j.classes[k]]
            rows[i] = {
                "shape": r.shape, "size": r.size, "seed": r.seed,
                "generations": len(r.metrics), "num_blocks": int(num_blocks(r.genome)),
                "hand": describe(r.genome), "fitness": r.fitness,
                "judged_fitness": float(ev.fitness[k]), "category": str(j.category[k]),
                "credit": float(j.credit[k]), "success_rate": float(j.success_rate[k]),
                "drop_rate": float(j.drop_rate[k]), "fail_rate": float(j.fail_rate[k]),
                "riding": riding_census(j.classes[k]), "outcomes": "/".join(names),
                "num_steps": r.cfg.world.num_steps,
                "population": r.cfg.ga.population_size, "run_dir": str(r.path),
                "samples": [{"shape": r.shape, "size": r.size, "seed": r.seed,
                             "angle_deg": float(a), "outcome": n,
                             "max_height_cm": float(ev.outcome.max_height[k, s]) * 100,
                             "final_height_cm": float(ev.outcome.final_height[k, s]) * 100,
                             "fitness": float(ev.outcome.fitness[k, s])}
                            for s, (a, n) in enumerate(zip(angles, names, strict=True))],
            }
    return rows  # type: ignore[return-value]


def held_by_world(runs: Sequence[Run], hands: Sequence[dict[str, Any]],
                  fields: Sequence[str]) -> dict[Config, list[int]]:
    """The hands held in all their training samples, by object world (indices into `runs`),
    with `fields` of every hand row set empty first (a test of the held hands fills them)."""
    by_world: dict[Config, list[int]] = {}
    for i, (r, h) in enumerate(zip(runs, hands, strict=True)):
        h.update(dict.fromkeys(fields, ""))
        if h["category"] == ALL:
            by_world.setdefault(world_key(r.cfg), []).append(i)
    return by_world


def robust_runs(runs: Sequence[Run], hands: Sequence[dict[str, Any]], evaluators: Evaluators,
                progress: Callable[[str], None] = print) -> int:
    """Whether each hand held in all its training samples also holds under the thesis's trial
    noise (1 deg about x, none for the sphere; 1 mm): ROBUST_REPLICAS noisy trials of every
    training sample, drawn per seed from ROBUST_STREAM; a sample is robust where it is held in
    at least ROBUST_NEED of them, a hand where every sample is. Fills `robust` (bool) and
    `robust_share` (the share of its noisy trials held) in place, empty for other hands; one
    evaluation per held hand (each seed draws its own noise). Returns the number of worlds
    simulated."""
    total = 0
    for world, members in held_by_world(runs, hands, ROBUST_FIELDS).items():
        start = time.perf_counter()
        base = training_samples(world)
        s, k = base.num_samples, ROBUST_REPLICAS
        held = np.zeros((len(members), s, k), bool)
        for m, i in enumerate(members):  # each seed its own noise: a hand evaluated alone
            rng = np.random.default_rng(np.random.SeedSequence([runs[i].seed, ROBUST_STREAM]))
            rep = Samples(np.repeat(base.angle, k), np.repeat(base.offset, k, axis=0),
                          np.repeat(base.scale, k))
            noisy = with_noise(rep, rng, rotate=world.object.shape != "sphere")
            ev = evaluators.get(world).evaluate(stack([runs[i].genome]), noisy)
            held[m] = (judge(ev.outcome, world).classes[0] == HOLD).reshape(s, k)
        for m, i in enumerate(members):
            hands[i]["robust"] = bool((held[m].sum(-1) >= ROBUST_NEED).all())
            hands[i]["robust_share"] = float(held[m].mean())
        worlds = len(members) * s * k
        total += worlds
        progress(f"robust holds {world.object.size} {world.object.shape}: {len(members)} "
                 f"held hand(s) x {s} sample(s) x {k} noisy trials = {worlds} worlds "
                 f"({time.perf_counter() - start:.1f} s)")
    return total


def pull_levels(cfg: Config) -> np.ndarray:
    """float64[L]: the report's pull ladder for a run, x the object's weight: its
    grasp_test.pull_levels with REPORT_PULLS added, increasing."""
    return np.array(sorted({*map(float, cfg.grasp_test.pull_levels), *REPORT_PULLS}))


def pull_runs(runs: Sequence[Run], hands: Sequence[dict[str, Any]], evaluators: Evaluators,
              progress: Callable[[str], None] = print) -> int:
    """The pull test of every hand held in all its training samples (module doc), one batched
    evaluation per object world: fills each hand row's PULL_FIELDS in place (empty for hands
    not held in all samples). Returns the number of worlds simulated."""
    total = 0
    for world, members in held_by_world(runs, hands, PULL_FIELDS).items():
        start = time.perf_counter()
        levels = pull_levels(world)
        base = training_samples(world)
        s, d, n = base.num_samples, len(DIRECTION_NAMES), len(levels)
        per = d * n  # worlds per training sample: sample-major, then direction, then level
        samples = with_pulls(base, levels)
        genomes = stack([runs[i].genome for i in members])
        ev = evaluators.get(world).evaluate(genomes, samples)
        ok = survived(ev.outcome, world).reshape(len(members), s, d, n)
        largest = largest_held(levels, ok)  # [H, S, D]
        for k, i in enumerate(members):
            h = hands[i]
            per_dir = largest[k].min(0)  # [D]: the weakest training sample
            h["pull_k"] = float(per_dir.min())
            h.update({f"pull_k_{name}": float(v)
                      for name, v in zip(DIRECTION_NAMES, per_dir, strict=True)})
            h.update({f"pull_{lv:g}x": bool(h["pull_k"] >= lv) for lv in REPORT_PULLS})
        worlds = len(members) * s * per
        total += worlds
        progress(f"pull test {world.object.size} {world.object.shape}: {len(members)} held "
                 f"hand(s) x {s} sample(s) x {d} directions x {n} levels = {worlds} worlds "
                 f"({time.perf_counter() - start:.1f} s)")
    return total


def budget(cfg: Config) -> tuple[int, int, int, str, int]:
    """What a run's numbers depend on besides its world: (population, generations, steps per
    sample, backend, noisy replicas), from its config.toml (a resume that extends the run
    updates it)."""
    return (cfg.ga.population_size, cfg.ga.num_generations, cfg.world.num_steps,
            cfg.run.backend, cfg.fitness.replicas)


def budget_text(b: tuple[int, int, int, str, int]) -> str:
    pop, gens, steps, backend, replicas = b
    return (f"{pop} hands x {gens} generations, {steps} steps per sample, backend {backend}"
            + (f", {replicas} noisy replicas" if replicas > 1 else ""))


def stale_robustness(runs: Sequence[Run]) -> list[Run]:
    """Runs whose robustness tables judged another hand than their present best (a resume
    found a better one), or have no summary saying which hand they judged: left out."""
    stale = []
    for r in runs:
        rd = RunDir(r.path)
        if rd.robustness_dir.is_dir() and any(rd.robustness_dir.glob("*.csv")) \
                and rd.current_robustness() is None:
            stale.append(r)
    return stale


def robustness_tables(runs: Sequence[Run]) -> dict[str, list[dict[str, Any]]]:
    """Robustness group rows of every run whose robustness summary judged its present best
    hand (RunDir.current_robustness), by scenario (columns seed added)."""
    out: dict[str, list[dict[str, Any]]] = {}
    for r in runs:
        rd = RunDir(r.path)
        summary = rd.current_robustness()
        for name in SCENARIOS:
            path = rd.robustness_csv(name)
            if summary is not None and name in summary["scenarios"] and path.exists():
                for row in read_csv(path):
                    out.setdefault(name, []).append(
                        {**row, "trained_shape": r.shape, "trained_size": r.size,
                         "seed": r.seed})
    return out


# ---------------------------------------------------------------------------- figures


def _figure(width: float, height: float) -> Figure:
    fig = Figure(figsize=(width, height), dpi=120)
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path: Path) -> Path:
    return atomic.write_with(path, lambda fh: fig.savefig(fh, format="png"))


def _worlds(runs: Sequence[Run]) -> list[tuple[str, str]]:
    return list(dict.fromkeys((r.shape, r.size) for r in runs))


def fitness_curves_figure(runs: Sequence[Run]) -> Figure:
    """Per object and size: each seed's best fitness per generation (thin) and the mean over
    seeds (thick), as the thesis's appendix graphs."""
    worlds = _worlds(runs)
    shapes = list(dict.fromkeys(s for s, _ in worlds))
    sizes = [s for s in SIZES if any(w[1] == s for w in worlds)]
    fig = _figure(max(6.4, 3.6 * len(sizes) + 0.6), 2.7 * len(shapes) + 0.8)
    axes = fig.subplots(len(shapes), len(sizes), squeeze=False)
    for i, shape in enumerate(shapes):
        for k, size in enumerate(sizes):
            ax = axes[i][k]
            group = [r for r in runs if (r.shape, r.size) == (shape, size)]
            if not group:
                ax.set_axis_off()
                continue
            for r in group:
                ax.plot([m["generation"] for m in r.metrics], [m["best"] for m in r.metrics],
                        lw=0.7, alpha=0.6, color=SHAPE_COLORS[shape])
            n = min(len(r.metrics) for r in group)
            if n:
                mean = np.mean([[m["best"] for m in r.metrics[:n]] for r in group], axis=0)
                gens = [m["generation"] for m in group[0].metrics[:n]]
                ax.plot(gens, mean, lw=2.4, color="k",
                        label=f"mean of {len(group)} seed{'s' if len(group) > 1 else ''}")
                if n == 1:
                    ax.set_xlim(gens[0] - 1, gens[0] + 1)
            ax.set_title(f"{size} {SHAPE_NAMES[shape]}", fontsize=9)
            ax.xaxis.set_major_locator(MaxNLocator(integer=True))
            ax.grid(alpha=0.3)
            ax.tick_params(labelsize=7)
            ax.legend(fontsize=7, loc="lower right")
            if i == len(shapes) - 1:
                ax.set_xlabel("generation", fontsize=8)
            if k == 0:
                ax.set_ylabel("best fitness (eq. 3)", fontsize=8)
    fig.suptitle("Best fitness per generation\n(thin: each seed; thick: mean over seeds)",
                 fontsize=10)
    fig.tight_layout()
    return fig


def breakdown_figure(hands: Sequence[dict[str, Any]]) -> Figure:
    """Held in all / some / no samples: stacked shares of hands by object, all objects, and
    the thesis's 120 hands (fig. 4.2)."""
    shapes = [s for s in SHAPES if any(h["shape"] == s for h in hands)]
    groups = [(SHAPE_NAMES[s] + f"\n({sum(h['shape'] == s for h in hands)} hands)",
               category_breakdown(h["category"] for h in hands if h["shape"] == s))
              for s in shapes]
    groups.append((f"all objects\n({len(hands)} hands)",
                   category_breakdown(h["category"] for h in hands)))
    groups.append(("thesis\n(120 hands)", THESIS_CATEGORIES))
    fig = _figure(1.3 * len(groups) + 2.8, 4.2)
    ax = fig.add_subplot()
    x = np.arange(len(groups))
    bottom = np.zeros(len(groups))
    for cat in CATEGORIES:
        frac = np.array([g[1][cat] for g in groups])
        ax.bar(x, frac, 0.65, bottom=bottom, color=CATEGORY_COLORS[cat],
               label=CATEGORY_LABELS[cat], edgecolor="white")
        for xi, f, b in zip(x, frac, bottom, strict=True):
            if f >= 0.06:
                ax.text(xi, b + f / 2, f"{f:.0%}", ha="center", va="center", fontsize=8)
        bottom += frac
    ax.bar(x[-1], 1.0, 0.65, fill=False, hatch="//", edgecolor="0.4", lw=0)
    ax.set_xticks(x, [g[0] for g in groups], fontsize=8)
    ax.set_ylim(0, 1.0)
    ax.set_yticks([0, 0.25, 0.5, 0.75, 1], ["0%", "25%", "50%", "75%", "100%"])
    ax.set_ylabel("share of hands")
    ax.set_title("Best hands judged on their training samples (no noise)", fontsize=10)
    ax.legend(loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize="small", frameon=False)
    fig.tight_layout()
    return fig


def blocks_figure(hands: Sequence[dict[str, Any]]) -> Figure:
    """Mean number of blocks of the best hands by object size (thesis fig. 4.6), one bar per
    object, dots for single hands."""
    shapes = [s for s in SHAPES if any(h["shape"] == s for h in hands)]
    sizes = [s for s in SIZES if any(h["size"] == s for h in hands)]
    fig = _figure(max(5.0, 1.6 * len(sizes) + 2.5), 4.0)
    ax = fig.add_subplot()
    width = 0.8 / max(len(shapes), 1)
    for j, shape in enumerate(shapes):
        for i, size in enumerate(sizes):
            n = [h["num_blocks"] for h in hands if (h["shape"], h["size"]) == (shape, size)]
            if not n:
                continue
            xc = i - 0.4 + width * (j + 0.5)
            ax.bar(xc, np.mean(n), width * 0.9, color=SHAPE_COLORS[shape],
                   label=SHAPE_NAMES[shape] if i == 0 or shape not in
                   ax.get_legend_handles_labels()[1] else None)
            ax.scatter(np.full(len(n), xc), n, s=10, color="k", zorder=3)
    handles, labels = ax.get_legend_handles_labels()
    uniq = dict(zip(labels, handles, strict=True))
    ax.legend(uniq.values(), uniq.keys(), fontsize="small", frameon=False)
    ax.set_xticks(range(len(sizes)), sizes)
    ax.set_ylim(0, 15.5)
    ax.set_ylabel("blocks of the best hand (mean; dots: hands)")
    ax.set_xlabel("object size")
    ax.set_title("Number of blocks by object size", fontsize=10)
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    return fig


def per_angle_figure(samples: Sequence[dict[str, Any]],
                     noisy: Sequence[dict[str, Any]] | None) -> Figure:
    """Share of hands holding the object at each training angle, by object (no noise); with
    robustness scenario 1's noisy trials (pooled over hands) in a second panel if given."""
    panels = [("training samples, no noise (share of hands)", samples, "hands")]
    if noisy:
        panels.append(("robustness scenario 1: noisy trials (share of trials)", noisy,
                       "trials"))
    fig = _figure(5.2 * len(panels) + 0.8, 4.0)
    axes = fig.subplots(1, len(panels), squeeze=False)[0]
    for ax, (title, rows, _unit) in zip(axes, panels, strict=True):
        shapes = [s for s in SHAPES if any(r["shape"] == s for r in rows)]
        angles = sorted({float(r["angle_deg"]) for r in rows})
        width = 0.8 / max(len(shapes), 1)
        for j, shape in enumerate(shapes):
            for i, a in enumerate(angles):
                sel = [r for r in rows if r["shape"] == shape and float(r["angle_deg"]) == a]
                if not sel:
                    continue
                if "trials" in sel[0]:
                    rate = sum(r["hold"] for r in sel) / max(sum(r["trials"] for r in sel), 1)
                else:
                    rate = np.mean([r["outcome"] == "hold" for r in sel])
                xc = i - 0.4 + width * (j + 0.5)
                ax.bar(xc, rate, width * 0.9, color=SHAPE_COLORS[shape],
                       label=SHAPE_NAMES[shape] if i == 0 else None)
                ax.text(xc, rate + 0.01, f"{rate:.0%}", ha="center", va="bottom", fontsize=7)
        handles, labels = ax.get_legend_handles_labels()
        uniq = dict(zip(labels, handles, strict=True))
        ax.legend(uniq.values(), uniq.keys(), fontsize="small", loc="lower right",
                  framealpha=0.95)
        ax.set_xticks(range(len(angles)), [f"{a:g}°" for a in angles])
        ax.set_ylim(0, 1.1)
        ax.set_yticks([0, 0.25, 0.5, 0.75, 1], ["0%", "25%", "50%", "75%", "100%"])
        ax.set_xlabel("object angle about x")
        ax.set_ylabel("held")
        ax.set_title(title, fontsize=9)
        ax.grid(axis="y", alpha=0.3)
    fig.suptitle("Success per angle", fontsize=10)
    fig.tight_layout()
    return fig


def success_vs_size_figure(rows: Sequence[dict[str, Any]]) -> Figure:
    """Robustness scenario 4: share held per size group, mean over seeds, one line per trained
    object and size (thesis figs. 5.5 to 5.8)."""
    fig = _figure(6.8, 4.2)
    ax = fig.add_subplot()
    keys = list(dict.fromkeys((r["trained_shape"], r["trained_size"]) for r in rows))
    for shape, size in keys:
        sel = [r for r in rows if (r["trained_shape"], r["trained_size"]) == (shape, size)]
        groups = sorted({str(r["group"]).zfill(3) for r in sel})
        xs, ys = [], []
        for g in groups:
            gr = [r for r in sel if str(r["group"]).zfill(3) == g]
            xs.append(np.mean([(r["size_lo"] + r["size_hi"]) / 2 for r in gr]))
            ys.append(np.mean([r["success_rate"] for r in gr]))
        seeds = len({r["seed"] for r in sel})
        ax.plot(xs, ys, marker="o", lw=1.6, color=SHAPE_COLORS[shape],
                ls={"small": ":", "medium": "--", "large": "-"}[size],
                label=f"{size} {SHAPE_NAMES[shape]} hands ({seeds} seed{'s' * (seeds > 1)})")
    ax.set_xlabel("object size (x the large object's)")
    ax.set_ylabel("held (share of trials, mean over seeds)")
    ax.set_ylim(-0.02, 1.05)
    ax.set_yticks([0, 0.25, 0.5, 0.75, 1], ["0%", "25%", "50%", "75%", "100%"])
    ax.grid(alpha=0.3)
    ax.legend(fontsize="small", frameon=False)
    ax.set_title("Scenario 4: success against object size", fontsize=10)
    fig.tight_layout()
    return fig


def pull_survival_figure(hands: Sequence[dict[str, Any]],
                         levels: Sequence[float]) -> Figure:
    """The pull test (module doc): the share of each object's held hands surviving each force
    level of the ladder (in every direction and training sample, and every lower level), one
    line per object; levels on a log axis."""
    fig = _figure(6.4, 4.0)
    ax = fig.add_subplot()
    levels = np.asarray(sorted(levels), np.float64)
    drawn = 0
    for shape in SHAPES:
        rated = [h["pull_k"] for h in hands if h["shape"] == shape and h["pull_k"] != ""]
        if not rated:
            continue
        k = np.asarray(rated, np.float64)
        ax.plot(levels, [(k >= lv).mean() for lv in levels], marker="o", lw=1.6,
                color=SHAPE_COLORS[shape],
                label=f"{SHAPE_NAMES[shape]} ({len(k)} held hand{'s' * (len(k) != 1)})")
        drawn += 1
    if not drawn:
        ax.text(0.5, 0.5, "no hand was held in all its training samples", ha="center",
                va="center", transform=ax.transAxes)
    ax.set_xscale("log")
    ax.set_xticks(levels, [f"{lv:g}x" for lv in levels])
    ax.minorticks_off()
    ax.set_xlabel("pull force (x the object's weight)")
    ax.set_ylabel("share of held hands surviving")
    ax.set_ylim(-0.02, 1.05)
    ax.set_yticks([0, 0.25, 0.5, 0.75, 1], ["0%", "25%", "50%", "75%", "100%"])
    ax.grid(alpha=0.3)
    if drawn:
        ax.legend(fontsize="small", frameon=False)
    ax.set_title("Pull test: hands held in all samples that survive each force\n(in all six "
                 "directions and training samples, and every lower force)", fontsize=10)
    fig.tight_layout()
    return fig


# ----------------------------------------------------------------------------- report


def _pct(x: float) -> str:
    return "n/a" if x != x else f"{x:.0%}"


def _count(hands, cat) -> str:
    n = sum(h["category"] == cat for h in hands)
    return f"{_pct(n / len(hands)) if hands else 'n/a'} ({n}/{len(hands)})"


CONTROLLER_HEADER = ["| slot | depth | speed (rad/s) | close cap (N m) | hold cap (N m) | "
                     "lift cap (N m) | on touch |", "|---|---|---|---|---|---|---|"]


def controller_rows(cfg: Config, genome: Genome) -> list[dict[str, Any]]:
    """One row per active block of an evolved hand's controller, slot then depth: speed
    (rad/s), the close / hold / lift torque caps in N m (`<phase>_nm`) and as a fraction of
    the block's stall cap (`<phase>_frac`), on_touch ('press' or 'stop'). Empty under the
    script (genome.controller None)."""
    if genome.controller is None:
        return []
    active = np.asarray(genome.active, bool)
    if active.shape != (N_SLOTS, MAX_DEPTH):
        raise ValueError(f"controller_rows takes one genome [{N_SLOTS}, {MAX_DEPTH}], got "
                         f"{active.shape}")
    genes = genome.controller
    stall = stall_caps(cfg).reshape(N_SLOTS, MAX_DEPTH)
    rows = []
    for s, d in zip(*np.nonzero(active), strict=True):
        frac = {p: float(np.asarray(getattr(genes, p))[s, d]) for p in cg.PHASES}
        rows.append({"slot": int(s), "depth": int(d),
                     "speed": float(np.asarray(genes.speed)[s, d]),
                     **{f"{p}_nm": frac[p] * float(stall[s, d]) for p in cg.PHASES},
                     **{f"{p}_frac": frac[p] for p in cg.PHASES},
                     "on_touch": "press" if bool(np.asarray(genes.press)[s, d]) else "stop"})
    return rows


def controller_markdown(runs: Sequence[Run]) -> list[str]:
    """report.md's 'Evolved controllers' section: per evolved run, its best hand's lift rule
    and a table of its blocks' genes (`controller_rows`); no lines if no run has one."""
    evolved = [r for r in runs if r.genome.controller is not None]
    if not evolved:
        return []
    lines = ["", "## Evolved controllers (`controller.kind = \"evolved\"`)", "",
             "Each best hand's own controller: per block its closing speed, its torque cap "
             "while closing, once it has touched the object (hold) and from the lift on, in "
             "N m (and as a share of the block's stall cap, world.torque / depth), and what it "
             "does once it has touched: press (keeps pushing) or stop (holds its angle)."]
    for r in evolved:
        active = np.asarray(r.genome.active, bool)
        lines += ["", f"### {r.size} {SHAPE_NAMES[r.shape]}, seed {r.seed}", "",
                  f"{cg.describe(r.genome.controller, active)} (`{r.path}`)", "",
                  *CONTROLLER_HEADER]
        for row in controller_rows(r.cfg, r.genome):
            caps = " | ".join(f"{row[f'{p}_nm']:.3f} ({row[f'{p}_frac']:.0%})"
                              for p in cg.PHASES)
            lines.append(f"| {row['slot']} | {row['depth']} | {row['speed']:.2f} | {caps} | "
                         f"{row['on_touch']} |")
    return lines


def _pull_cell(hands: Sequence[dict[str, Any]], level: float) -> str:
    """'share (n/m)' of the held hands among `hands` that survive a pull of `level`."""
    held = [h for h in hands if h["category"] == ALL and h.get("pull_k", "") != ""]
    n = sum(h["pull_k"] >= level for h in held)
    return f"{_pct(n / len(held))} ({n}/{len(held)})" if held else "-"


def _robustness_cell(name: str, sel: Sequence[dict[str, Any]]) -> str:
    """A robustness table cell: the share of trials held; the shake's survived share; the
    pull's share of (placement, direction) pulls surviving 1 x and 3 x."""
    if name == "pull":
        n = sum(r["pulls"] for r in sel)
        if not n:
            return "-"
        parts = [f"{k:g}x {_pct(sum(r[f'survived_{k:g}x'] * r['pulls'] for r in sel) / n)}"
                 for k in REPORT_PULLS if all(f"survived_{k:g}x" in r for r in sel)]
        return (", ".join(parts) or "-") + f" of {n}"
    n = sum(r["trials"] for r in sel)
    if not n:
        return "-"
    if name == "shake":
        return f"survived {_pct(sum(r['survived'] for r in sel) / n)} of {n}"
    return f"{_pct(sum(r['hold'] for r in sel) / n)} of {n}"


def report_markdown(sweep_dir: Path, runs: Sequence[Run], hands: Sequence[dict[str, Any]],
                    robustness: dict[str, list[dict[str, Any]]], figures: Sequence[str],
                    stale: Sequence[Run] = ()) -> str:
    """report.md's text (`stale`: runs whose robustness tables were left out; hands without
    the pull test's fields: its columns say '-')."""
    budgets = sorted({budget(r.cfg) for r in runs})
    lines = [f"# Sweep report: `{sweep_dir}`", ""]
    lines.append(f"{len(runs)} evolved hands: "
                 + ", ".join(f"{size} {SHAPE_NAMES[shape]} x "
                             f"{sum((r.shape, r.size) == (shape, size) for r in runs)} seeds"
                             for shape, size in _worlds(runs)) + ".")
    for b in budgets:
        lines.append(f"- budget: {budget_text(b)} (the thesis: 100 x 250, 4000 steps)")
    if len(budgets) > 1:
        lines.append("- **Mixed budgets**: these runs did not all evolve on the same budget, so "
                     "the shares below pool unlike runs; the table per object and size keeps "
                     "each budget in its own rows. Per budget: " + "; ".join(
                         f"{budget_text(b)}: " + ", ".join(
                             str(r.path) for r in runs if budget(r.cfg) == b)
                         for b in budgets))
    for r in stale:
        lines.append(f"- {r.path}: its robustness tables judged an earlier best hand; left "
                     f"out (run `mjx-gripper robustness --run {r.path}` again)")
    unfinished = [r for r in runs if not r.finished]
    if unfinished:
        lines.append(f"- {len(unfinished)} run(s) not finished yet; their best hand so far is "
                     "judged: " + ", ".join(str(r.path) for r in unfinished))
    small = any(p < 100 or g < 250 or s < 4000 for p, g, s, *_ in budgets)
    lines += ["", "Each run's best hand is judged as in the thesis's main experiment: on its "
              "training samples (0, 45, 90, 135 deg about x; spheres 0 deg), no noise, in its "
              "own world. Per sample: hold (lifted at least `fitness.lifted_height` and still "
              "`fitness.held_height` up, off the ground, within the palm radius at the end) = "
              "full credit, drop (lifted, then not held) = half, fail (never lifted) = none. "
              "Categories: held in all samples; never lifted (fail in every sample); lifted in "
              "some samples (the rest).", ""]
    replicas = sorted({r.cfg.fitness.replicas for r in runs} - {1})
    if replicas:
        lines += [f"Runs evolved with noisy replicas (`fitness.replicas` = "
                  f"{', '.join(map(str, replicas))}): their `fitness` column is the evolution's, "
                  "the mean over every training sample's noisy replicas; the judging above (and "
                  "`judged_fitness`) uses the noise-free samples, as for every run.", ""]
    if small:
        lines += ["**A smaller budget than the thesis's**: these numbers show the pipeline "
                  "works, not the thesis's result; compare at the thesis scale.", ""]
    lines += ["## Hands held in all / some / no samples (thesis fig. 4.2)", "",
              "| category | ours | thesis (120 hands) |", "|---|---|---|"]
    for cat in (ALL, SOME, NONE):
        lines.append(f"| {CATEGORY_LABELS[cat]} | {_count(hands, cat)} | "
                     f"{_pct(THESIS_CATEGORIES[cat])} |")
    pulls = " | ".join(f"held, also survive {k:g} x pull" for k in REPORT_PULLS)
    lines += ["", "## Success per object: share of its hands held in all samples", "",
              "(The thesis's 82% / 15% / 3% / 0% of the 28% of hands held in all samples are "
              "28, 5, 1 and 0 of each object's 30 hands.)", "",
              f"| object | hands | ours | held and robust | thesis | {pulls} | riding samples |",
              "|---|---|---|---|---|" + "---|" * len(REPORT_PULLS) + "---|"]
    for shape in SHAPES:
        sel = [h for h in hands if h["shape"] == shape]
        ours = _count(sel, ALL) if sel else "no runs"
        robust = (f"{sum(h.get('robust') is True for h in sel)} of {len(sel)}" if sel else "-")
        riding = sum(int(h.get("riding") or 0) for h in sel) if sel else "-"
        lines.append(f"| {SHAPE_NAMES[shape]} | {len(sel)} | {ours} | {robust} | "
                     f"{_pct(THESIS_OBJECT_SUCCESS[shape])} | "
                     + " | ".join(_pull_cell(sel, k) for k in REPORT_PULLS) + f" | {riding} |")
    lines += ["", f"Held and robust (ours): of the object's hands held in all samples, those "
              f"that hold each training sample in at least {ROBUST_NEED} of "
              f"{ROBUST_REPLICAS} trials with the thesis's noise (1 deg about x, none for the "
              "sphere; 1 mm); `hands.csv`'s `robust_share` is the share of those trials held. "
              "Riding samples (ours): samples 'held' with the object's centre not below the "
              "palm's underside, or touched by no block at the end: no credit, counted here so "
              "that a loophole shows (docs/physics.md, \"The hand's own collisions\")."]
    pulled = any(h.get("pull_k", "") != "" for h in hands)
    lines += ["", "The pull columns (ours, no thesis number): of the object's hands held in all "
              "samples, the share that also survive a pull of 1 x and 3 x the object's weight. "
              "After the episode a force on the object's centre rises over "
              "`grasp_test.pull_ramp` s to k x the weight and stays `grasp_test.pull_hold` s; "
              "a hand survives k when, in every training sample (no noise) and each of the six "
              "directions (up, down, +x, -x, +y, -y), the object is still held at the end "
              "(class hold) and slipped at most `grasp_test.tolerance` in the hand, at k and at "
              "every lower level of the ladder (the run's `grasp_test.pull_levels`, with 1 and "
              "3). `hands.csv` has each held hand's largest such k (`pull_k`, and per direction "
              "`pull_k_<direction>`)"
              + (";" if pulled else "; no hand was pulled here (none held in all samples, or "
                 "`--no-pull`);")
              + " `pull_survival.png` the share surviving each level."]
    lines += ["", "## Per object and size", "",
              "| object | size | seeds | mean best fitness | mean blocks | all / some / none "
              "| mean credit |", "|---|---|---|---|---|---|---|"]
    mixed = len(budgets) > 1
    if mixed:
        lines[-2:] = ["| object | size | budget | seeds | mean best fitness | mean blocks | "
                      "all / some / none | mean credit |", "|---|---|---|---|---|---|---|---|"]
    for shape, size in _worlds(runs):
        for b in budgets:
            sel = [h for h, r in zip(hands, runs, strict=True)
                   if (r.shape, r.size) == (shape, size) and budget(r.cfg) == b]
            if not sel:
                continue
            cats = " / ".join(str(sum(h["category"] == c for h in sel)) for c in CATEGORIES)
            lines.append(f"| {SHAPE_NAMES[shape]} | {size} | "
                         + (f"{budget_text(b)} | " if mixed else "") + f"{len(sel)} | "
                         f"{np.mean([h['fitness'] for h in sel]):.1f} | "
                         f"{np.mean([h['num_blocks'] for h in sel]):.1f} | {cats} | "
                         f"{np.mean([h['credit'] for h in sel]):.2f} |")
    lines += ["", "## Hands", "", "| object | size | seed | hand | fitness | samples | "
              "category |", "|---|---|---|---|---|---|---|"]
    for h in hands:
        lines.append(f"| {SHAPE_NAMES[h['shape']]} | {h['size']} | {h['seed']} | {h['hand']} | "
                     f"{h['fitness']:.1f} | {h['outcomes']} | {CATEGORY_LABELS[h['category']]} |")
    lines += controller_markdown(runs)
    if robustness:
        lines += ["", "## Robustness (thesis ch. 5): share of trials held", "",
                  "(pull: the share of (placement, direction) pulls surviving 1 x and 3 x the "
                  "object's weight and every lower level; shake: the share of trials that "
                  "survived it; robustness/pull.csv and shake.csv per run have the rest.)", "",
                  "| object | size | seed | " + " | ".join(SCENARIOS) + " |",
                  "|---|---|---|" + "---|" * len(SCENARIOS)]
        keys = list(dict.fromkeys((r["trained_shape"], r["trained_size"], r["seed"])
                                  for rows in robustness.values() for r in rows))
        for shape, size, seed in keys:
            cells = []
            for name in SCENARIOS:
                sel = [r for r in robustness.get(name, [])
                       if (r["trained_shape"], r["trained_size"], r["seed"]) == (shape, size,
                                                                                 seed)]
                cells.append(_robustness_cell(name, sel))
            lines.append(f"| {SHAPE_NAMES[shape]} | {size} | {seed} | " + " | ".join(cells)
                         + " |")
    else:
        lines += ["", "No robustness results yet (`mjx-gripper robustness --run DIR` writes "
                  "them into a run directory); success against size needs them."]
    lines += ["", "## Figures", ""]
    lines += [f"![{f}]({f})" for f in figures]
    lines += ["", "Tables: `hands.csv` (one row per hand), `hand_samples.csv` (one row per "
              "hand and sample)."]
    return "\n".join(lines) + "\n"


def write_report(sweep_dir: str | Path, backend: str | None = None,
                 evaluators: Evaluators | None = None,
                 progress: Callable[[str], None] = print, pull: bool = True) -> Path:
    """Judges the sweep's hands, draws the figures and writes report.md; returns its path
    (`pull`: run the pull test of the held hands, module doc)."""
    sweep_dir = Path(sweep_dir)
    runs = find_runs(sweep_dir)
    if not runs:
        rd = RunDir("<shape>-<size>/seed-<k>")
        deeper = sorted({str(d.path.parent.parent) for d in find_run_dirs(sweep_dir)})
        hint = f"; sweeps found inside it: {', '.join(deeper)}" if deeper else ""
        raise FileNotFoundError(f"{sweep_dir}: no run directories ({rd.path}/ with "
                                f"{rd.config_path.name}, {rd.best_genome_path.name}, "
                                f"{rd.metrics_path.name}){hint}")
    own = evaluators is None
    evaluators = Evaluators(backend) if own else evaluators
    try:
        hands = judge_runs(runs, evaluators)
        robust_runs(runs, hands, evaluators, progress)
        if pull:
            pull_runs(runs, hands, evaluators, progress)
        else:
            for h in hands:
                h.update(dict.fromkeys(PULL_FIELDS, ""))
    finally:
        if own:
            evaluators.close()
    samples = [s for h in hands for s in h.pop("samples")]
    write_csv(sweep_dir / "hands.csv", hands, HAND_FIELDS)
    write_csv(sweep_dir / "hand_samples.csv", samples)
    robustness, stale = robustness_tables(runs), stale_robustness(runs)
    for r in stale:
        progress(f"warning: {r.path}: robustness tables of an earlier best hand; left out "
                 "(run mjx-gripper robustness on it again)")
    if len({budget(r.cfg) for r in runs}) > 1:
        progress("warning: the runs differ in budget (population, generations, steps, "
                 "backend or replicas); report.md lists which run has which")
    figures = ["fitness_curves.png", "success_breakdown.png", "blocks_by_size.png",
               "per_angle_success.png"]
    _save(fitness_curves_figure(runs), sweep_dir / figures[0])
    _save(breakdown_figure(hands), sweep_dir / figures[1])
    _save(blocks_figure(hands), sweep_dir / figures[2])
    noisy = [{**r, "shape": r["trained_shape"]} for r in robustness.get("angles", [])]
    _save(per_angle_figure(samples, noisy), sweep_dir / figures[3])
    if robustness.get("size_increments"):
        figures.append("success_vs_size.png")
        _save(success_vs_size_figure(robustness["size_increments"]), sweep_dir / figures[4])
    else:
        (sweep_dir / "success_vs_size.png").unlink(missing_ok=True)  # stale from an earlier run
    if pull:
        figures.append("pull_survival.png")
        ladder = sorted({float(k) for r in runs for k in pull_levels(r.cfg)})
        _save(pull_survival_figure(hands, ladder), sweep_dir / "pull_survival.png")
    else:
        (sweep_dir / "pull_survival.png").unlink(missing_ok=True)
    path = atomic.write_text(sweep_dir / "report.md",
                             report_markdown(sweep_dir, runs, hands, robustness, figures,
                                             stale))
    held = sum(h["category"] == ALL for h in hands)
    progress(f"report {path}: {len(hands)} hands, {held} held in all samples")
    return path
