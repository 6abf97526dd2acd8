"""The thesis's results table (ch. 4), reproduced side by side by one command (issue 19).

`mjx-gripper reproduce` (`make reproduce`) runs the thesis's grid (4 objects x 3 sizes x N
seeds) once per **profile**, a config file with optional overrides of its own, each into
`OUT/<profile>/` through the sweep machinery (sweep.run_sweep: finished runs are skipped and
partial ones resumed, so a larger budget can be built up in pieces), judges each profile's hands
there (report.write_report: hands.csv, hand_samples.csv, figures, report.md), then writes
`OUT/report.md`: the thesis's numbers, then one column per profile.

Every run gets, on top of its profile's file: with `--fast`, configs/fast.toml's keys (twice
the thesis's timestep: it changes 11-23% of the default profile's outcome classes, so kept
results run at the thesis's 0.9 ms, the default; never for a profile of ODE's contacts,
`ode_slip`: `profile_common`), then the budget (`DEFAULT_BUDGET`: 30 hands x 20
generations), then any common overrides, then the profile's own overrides.

A profile is written `NAME=PATH[:KEY=VALUE,...]` (`parse_profile`), e.g.
`fixed-gap=configs/default.toml:world.gap_rule=fixed`; a bare `NAME` is `NAME=configs/NAME.toml`,
and a PATH without a folder or `.toml` names a file of configs/ the same way.

The top-level report's numbers come from each profile's hands.csv and hand_samples.csv only
(`profile_numbers`): no judging is repeated here.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import re
import time
from collections import Counter
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

from .config import (
    CONFIG_DIR,
    SHAPES,
    SIZES,
    Config,
    ConfigError,
    parse_sets,
    read_toml,
    show,
    show_name,
    to_dict,
)
from .io import atomic
from .io.run_dir import RunDir, default_run_dir, grid_run_dirs
from .judging import (
    ALL,
    CATEGORY_LABELS,
    NONE,
    SOME,
    THESIS_CATEGORIES,
    THESIS_OBJECT_SUCCESS,
)
from .sweep import run_status, run_worlds, seed_list, sweep_configs
from .types import N_SLOTS

DEFAULT_PROFILES = ("default", "thesis")
DEFAULT_OUT = "runs/reproduce"
DEFAULT_SEEDS = 3
DEFAULT_BUDGET = {"ga.population_size": 30, "ga.num_generations": 20}  # ours: an hour on a GPU
FAST_CONFIG = CONFIG_DIR / "fast.toml"
REPORT = "report.md"
PROFILE_FILE = "profile.json"  # OUT/<profile>/profile.json: what the profile ran with
NAME_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*")

# The thesis's budget (ch. 3-4): 100 hands x 250 generations, 4000 steps of 0.9 ms, 10 seeds.
THESIS_POPULATION, THESIS_GENERATIONS, THESIS_STEPS = 100, 250, 4000
THESIS_TIMESTEP, THESIS_SEEDS = 0.0009, 10
# Its order of the objects by the share of hands held in all samples (fig. 4.3).
THESIS_ORDER = ("sphere", "capsule", "box", "cylinder")
PLURAL = {"sphere": "spheres", "capsule": "capsules", "box": "rectangles",
          "cylinder": "cylinders"}
# Fig. 4.4 / ch. 4.1: the never-lifted hands (33% of 120) were 45% rectangle hands, 43%
# cylinder, 12% capsule and no sphere hands: shares of that group, not of each object's hands.
THESIS_NEVER_LIFTED_SHARE = {"box": 0.45, "cylinder": 0.43, "capsule": 0.12, "sphere": 0.0}
# Held in all samples per size, capsule + cylinder + box hands (30 per size), derived from ch.
# 4.2-4.4: large capsules 4 (5 capsule hands held in all, 1 of them small, no medium one),
# one large rectangle, no cylinder; "no hand with the exception of those evolved to grab medium
# spheres, managed to grab and lift medium objects in all samples".
THESIS_SIZE_NON_SPHERE = {"small": (1, 30), "medium": (0, 30), "large": (5, 30)}
THESIS_HARDEST_SIZE, THESIS_HARDEST_ANGLE = "medium", 90.0
# Blocks of the thesis's best hand per object and size, from the text of ch. 4.2-4.5.
THESIS_BLOCKS = {
    ("capsule", "small"): "not given", ("capsule", "medium"): "3 (mostly)",
    ("capsule", "large"): "15",
    ("cylinder", "small"): "not given", ("cylinder", "medium"): "at most 3",
    ("cylinder", "large"): "6 (every seed)",
    ("box", "small"): "2", ("box", "medium"): "10", ("box", "large"): "12 (most seeds)",
    ("sphere", "small"): "8", ("sphere", "medium"): "12", ("sphere", "large"): "15",
}
SPHERE_MIN_BLOCKS = 5  # ch. 4.1: sphere hands "have no fewer than five blocks across all sizes"
# Settings that tell runs of one grid apart rather than profiles apart.
GRID_KEYS = ("object.shape", "object.size", "run.seed", "run.out_dir")
FINGERS = re.compile(r"fingers \[([0-9, ]*)\]")


class ProfileError(ValueError):
    """A bad profile spec or profile directory (one line saying why)."""


@dataclasses.dataclass(frozen=True)
class Profile:
    """One column of the comparison: a config file and overrides of its own."""

    name: str  # the directory OUT/<name>/ and the report's column
    config: Path  # the TOML file the runs start from
    label: str  # the config as the report shows it, e.g. configs/default.toml
    overrides: dict[str, str]  # the profile's own dotted overrides, applied last
    spec: str  # as given on the command line

    def record(self, common: dict[str, Any]) -> dict[str, Any]:
        """profile.json's contents: the profile and the overrides every profile got."""
        return {"name": self.name, "spec": self.spec, "config": self.label,
                "overrides": self.overrides,
                "common_overrides": {k: str(v) for k, v in common.items()}}


def _config_path(text: str) -> tuple[Path, str]:
    """(path, label) of a profile's PATH: a name without a folder or .toml is configs/NAME.toml."""
    if "/" not in text and not text.endswith(".toml"):
        return CONFIG_DIR / f"{text}.toml", f"configs/{text}.toml"
    return Path(text), text


def parse_profile(spec: str) -> Profile:
    """A Profile from `NAME`, `NAME=PATH` or `NAME=PATH:KEY=VALUE,...` (ProfileError if bad).

    An override's value may hold commas (a list: `object.angles=0,90`): a piece without `=`
    continues the previous override.
    """
    usage = "expected NAME=PATH[:KEY=VALUE,...], e.g. fixed-gap=configs/default.toml:" \
            "world.gap_rule=fixed"
    name, sep, rest = spec.partition("=")
    if not sep and ":" not in spec:
        rest = name
    elif ":" in name:
        raise ProfileError(f"--profile {spec!r}: {usage}")
    if not NAME_PATTERN.fullmatch(name) or name == REPORT:
        raise ProfileError(f"--profile {spec!r}: the name {name!r} must be letters, digits, "
                           f"'_', '-' or '.' (it names the directory OUT/<name>/); {usage}")
    path_text, colon, sets_text = rest.partition(":")
    if not path_text:
        raise ProfileError(f"--profile {spec!r}: no config file; {usage}")
    items: list[str] = []
    if colon:
        for piece in sets_text.split(","):
            if "=" not in piece and items:
                items[-1] += "," + piece
            else:
                items.append(piece)
    try:
        overrides = parse_sets(items)
    except ConfigError as e:
        raise ProfileError(f"--profile {spec!r}: {e}") from None
    path, label = _config_path(path_text)
    return Profile(name, path, label, overrides, spec)


def parse_profiles(specs: Sequence[str] | None) -> list[Profile]:
    """The profiles of the command line (DEFAULT_PROFILES if none); names must differ."""
    profiles = [parse_profile(s) for s in (specs or DEFAULT_PROFILES)]
    names = [p.name for p in profiles]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ProfileError(f"--profile: the name {dup[0]!r} is given twice; each profile needs "
                           "its own name (its directory)")
    return profiles


def toml_overrides(path: str | Path) -> dict[str, Any]:
    """A TOML config file as dotted overrides ({'world.timestep': 0.0018, ...})."""
    path = Path(path)
    raw = read_toml(path)  # one line naming the file if missing, a folder, unreadable, bad
    out = {}
    for section, values in raw.items():
        if not isinstance(values, dict):
            raise ConfigError(f"{show_name(path)}: {show_name(section)} = {show(values)}: "
                              f"expected a [{show_name(section)}] table")
        out.update({f"{section}.{key}": value for key, value in values.items()})
    return out


def common_overrides(fast: str | Path | None = None,
                     budget: dict[str, Any] | None = None,
                     sets: dict[str, Any] | None = None) -> dict[str, Any]:
    """The overrides every profile's runs get: a fast config's keys (None: none, the thesis's
    timestep), then the budget, then `sets`."""
    return {**(toml_overrides(fast) if fast is not None else {}),
            **(DEFAULT_BUDGET if budget is None else budget), **(sets or {})}


def profile_common(profile: Profile, common: dict[str, Any]) -> dict[str, Any]:
    """A profile's overrides: `common`, less configs/fast.toml's keys where the profile's contact
    model is ODE's (`ode_slip`: MuJoCo's impedance cap binds at fast.toml's 1.8 ms, so its
    runs keep the thesis's 0.9 ms; docs/physics.md), then the profile's own."""
    from .config import load_config

    merged = {**common, **profile.overrides}
    if load_config(profile.config, overrides=merged).physics.contact_model == "ode_slip":
        fast = toml_overrides(FAST_CONFIG)
        merged = {k: v for k, v in common.items()
                  if not (k in fast and str(v) == str(fast[k]))}
        merged.update(profile.overrides)
    return merged


def plan(profiles: Sequence[Profile], objects: Sequence[str], sizes: Sequence[str],
         seeds: Sequence[int], common: dict[str, Any], out_dir: str | Path,
         backend: str | None) -> dict[str, list[Config]]:
    """Every profile's validated run configs (no jax import): ConfigError names the profile."""
    for name, values, allowed in (("objects", objects, SHAPES), ("sizes", sizes, SIZES)):
        bad = [v for v in values if v not in allowed]
        if bad or not values:
            raise ConfigError(f"{name} = {list(values)}: expected some of {', '.join(allowed)}")
    out: dict[str, list[Config]] = {}
    for p in profiles:
        try:
            out[p.name] = sweep_configs(objects, sizes, seeds, profile_common(p, common),
                                        Path(out_dir) / p.name, backend, p.config)
        except ConfigError as e:
            raise ConfigError(f"profile {p.name} ({p.label}): {e}") from None
    return out


# -------------------------------------------------------------------------- running


def pending_env_steps(cfgs: Sequence[Config]) -> tuple[int, int]:
    """(runs to evolve, env-steps they have left at most: generations x hands x samples x
    steps; repeated hands that are not simulated again make it fewer). SweepError if a run
    directory holds a run with other settings."""
    from .io import checkpoint  # jax: imported on use

    runs = steps = 0
    for cfg in cfgs:
        run_dir = default_run_dir(cfg)
        status = run_status(run_dir, cfg)
        if status == "finished":
            continue
        done = 0
        if status == "partial":
            done = checkpoint.read_info(RunDir(run_dir).checkpoint_dir)["generation"] + 1
        runs += 1
        steps += (max(cfg.ga.num_generations - done, 0) * run_worlds(cfg)
                  * cfg.world.num_steps)
    return runs, steps


def _steps(n: float) -> str:
    return f"{n / 1e9:.2f} G" if n >= 1e9 else f"{n / 1e6:.1f} M" if n >= 1e5 else f"{n:.0f}"


def _duration(seconds: float) -> str:
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"


def _budget_words(cfg: Config) -> str:
    replicas = cfg.fitness.replicas
    return (f"{cfg.ga.population_size} hands x {cfg.ga.num_generations} generations x "
            f"{cfg.world.num_steps} steps of {cfg.world.timestep * 1000:g} ms"
            + (f" x {replicas} noisy replicas" if replicas > 1 else ""))


def run_reproduce(profiles: Sequence[Profile], objects: Sequence[str] = SHAPES,
                  sizes: Sequence[str] = SIZES, seeds: int | Iterable[int] = DEFAULT_SEEDS,
                  common: dict[str, Any] | None = None, out_dir: str | Path = DEFAULT_OUT,
                  backend: str | None = None, workers: int = 1, report_only: bool = False,
                  progress: Callable[[str], None] = print,
                  deadline=None) -> Path:
    """Evolves every profile's grid into out_dir/<profile>/, judges it there, and writes
    out_dir/report.md (returned).

    Args:
      profiles: the columns (parse_profiles).
      objects, sizes, seeds: the grid of every profile (seeds: N = 0..N-1, or the seeds).
      common: overrides of every run (common_overrides(); None = DEFAULT_BUDGET).
      backend: simulator of the evolution and the judging; None = each config's run.backend.
      workers: evolve each profile in this many processes (sweep.run_workers).
      report_only: evolve nothing: judge the runs already in out_dir/<profile>/ again (with
        `backend`, else each run's) and rebuild every report.
      progress: called with progress lines.
      deadline: a runner.Deadline (sweep.run_sweep): where it stops a profile's runs,
        runner.TimeLimitError is raised with them checkpointed, before that profile's report
        and the comparison; the same call continues them.
    """
    from .report import write_report

    out_dir = Path(out_dir)
    if report_only:
        for p in profiles:
            check_profile_dir(out_dir / p.name)
        for p in profiles:
            progress(f"profile {p.name}: judging the runs in {out_dir / p.name}")
            write_report(out_dir / p.name, backend=backend, progress=progress)
        return write_comparison(out_dir, profiles)

    from .sweep import run_sweep

    common = common_overrides() if common is None else common
    seeds = seed_list(seeds)
    cfgs = plan(profiles, objects, sizes, seeds, common, out_dir, backend)
    pending = {p.name: pending_env_steps(cfgs[p.name]) for p in profiles}  # SweepError first
    progress(f"reproduce: {len(profiles)} profile(s) ({', '.join(p.name for p in profiles)}) x "
             f"{len(cfgs[profiles[0].name])} runs ({len(objects)} objects x {len(sizes)} sizes x "
             f"{len(seeds)} seeds) into {out_dir}")
    rate = None  # env-steps per second of the last profile that evolved anything
    for p in profiles:
        runs, steps = pending[p.name]
        first = cfgs[p.name][0]
        total = len(cfgs[p.name])
        eta = (f"eta ~{_duration(steps / rate)} at the last profile's pace" if rate and steps
               else "no estimate before a profile has evolved" if steps else "nothing to evolve")
        progress(f"profile {p.name} ({p.label}"
                 + (", " + ", ".join(f"{k}={v}" for k, v in p.overrides.items())
                    if p.overrides else "")
                 + f"): {runs} of {total} runs to evolve, {_budget_words(first)}; "
                 f"{_steps(steps)} env-steps at most; {eta}")
        pdir = out_dir / p.name
        pdir.mkdir(parents=True, exist_ok=True)
        mine = profile_common(p, common)
        record = p.record({k: v for k, v in mine.items() if k in common})
        atomic.write_text(pdir / PROFILE_FILE, json.dumps(record, indent=1) + "\n")
        start = time.perf_counter()
        run_sweep(objects, sizes, seeds, mine, pdir, backend, p.config,
                  progress=lambda line, name=p.name: progress(f"[{name}] {line}"),
                  workers=workers, deadline=deadline)  # a time limit: TimeLimitError
        elapsed = time.perf_counter() - start
        if steps and elapsed > 0:
            rate = steps / elapsed
            progress(f"profile {p.name}: done in {_duration(elapsed)} "
                     f"({_steps(rate)} env-steps/s at most)")
    return write_comparison(out_dir, profiles)


def check_profile_dir(pdir: Path) -> None:
    """ProfileError unless `pdir` holds judged-or-judgeable runs (no jax import)."""
    if not pdir.is_dir():
        raise ProfileError(f"{show_name(pdir)}: no such profile directory (evolve it first, "
                           "without --report-only)")
    if not any(rd.best_genome_path.exists() for rd in grid_run_dirs(pdir)):
        raise ProfileError(f"{show_name(pdir)}: no run directories (<shape>-<size>/seed-<k>/)")


# ------------------------------------------------------------------------ the numbers


def _frac(hits: int, n: int) -> tuple[int, int]:
    return (int(hits), int(n))


def _rate(f: tuple[int, int]) -> float:
    return f[0] / f[1] if f[1] else float("nan")


def finger_depths(hand: str) -> list[int]:
    """Blocks per slot from hands.csv's `hand` column ('6 blocks, fingers [0, 2, 2, 2, 0]')."""
    m = FINGERS.search(str(hand))
    if m is None:
        raise ValueError(f"hand {hand!r}: expected '..., fingers [d0, d1, d2, d3, d4]'")
    return [int(x) for x in m.group(1).split(",") if x.strip()]


def positions(hand: str) -> frozenset[tuple[int, int]]:
    """The (slot, depth) positions holding a block: a finger's blocks are its first depths."""
    return frozenset((s, d) for s, depth in enumerate(finger_depths(hand)) for d in range(depth))


@dataclasses.dataclass(frozen=True)
class Homogeneity:
    """How alike the best hands of one object and size are across seeds."""

    seeds: int
    shared: int  # positions holding a block in every seed's best hand
    used: int  # positions holding a block in any seed's best hand
    modal_blocks: tuple[int, ...]  # the most common block count(s)
    modal_seeds: int  # seeds whose best hand has a modal block count


def rotated(pos: frozenset[tuple[int, int]], r: int) -> frozenset[tuple[int, int]]:
    """Positions turned by r slots (72 deg x r) about the palm's axis."""
    return frozenset(((s + r) % N_SLOTS, d) for s, d in pos)


def aligned(sets: Sequence[frozenset]) -> list[frozenset]:
    """The hands' positions, each turned by the palm's rotation that makes the most positions
    shared by all of them over the fewest used (the first hand fixed): every combination of
    turns for up to 7 hands, else each hand turned to match the first best."""
    sets = list(sets)
    if len(sets) < 2:
        return sets

    def score(group):
        return (len(frozenset.intersection(*group)) / max(len(frozenset().union(*group)), 1),
                len(frozenset.intersection(*group)))

    if len(sets) <= 7:
        best = max(itertools.product(range(N_SLOTS), repeat=len(sets) - 1),
                   key=lambda turns: score([sets[0]] + [rotated(p, r) for p, r in
                                                        zip(sets[1:], turns, strict=True)]))
        return [sets[0]] + [rotated(p, r) for p, r in zip(sets[1:], best, strict=True)]
    return [sets[0]] + [max((rotated(p, r) for r in range(N_SLOTS)),
                            key=lambda q: score([sets[0], q])) for p in sets[1:]]


def homogeneity(hands: Sequence[dict[str, Any]]) -> Homogeneity:
    """Shared positions (up to the palm's 5-fold rotation: `aligned`) and modal block count of
    one object and size's best hands."""
    sets = aligned([positions(h["hand"]) for h in hands])
    shared = frozenset.intersection(*sets) if sets else frozenset()
    used = frozenset().union(*sets)
    counts = Counter(int(h["num_blocks"]) for h in hands)
    top = max(counts.values()) if counts else 0
    return Homogeneity(len(hands), len(shared), len(used),
                       tuple(sorted(k for k, v in counts.items() if v == top)), top)


def _credit(outcome: str) -> float:
    from .fitness import CLASS_NAMES, CREDIT

    return {CLASS_NAMES[c]: CREDIT[c] for c in CREDIT}[outcome]


@dataclasses.dataclass
class Numbers:
    """One profile's numbers for the comparison, all from hands.csv / hand_samples.csv."""

    hands: int
    categories: dict[str, tuple[int, int]]  # category -> (hands, all hands)
    object_all: dict[str, tuple[int, int]]  # shape -> (held in all, its hands)
    object_robust: dict[str, tuple[int, int]]  # shape -> (held in all and robust, its hands)
    object_riding: dict[str, tuple[int, int]]  # shape -> (riding samples, its samples)
    object_none: dict[str, tuple[int, int]]  # shape -> (never lifted, its hands)
    never_share: dict[str, tuple[int, int]]  # shape -> (its never-lifted hands, all never)
    size_all: dict[str, tuple[int, int]]  # size -> (held in all, hands), every object
    size_non_sphere: dict[str, tuple[int, int]]  # the same, capsule + cylinder + box
    size_credit: dict[str, float]  # size -> mean hand credit (ties of size_all)
    angle_held: dict[float, tuple[int, int]]  # angle deg -> (samples held, samples), no sphere
    angle_credit: dict[float, float]  # angle -> mean sample credit (ties of angle_held)
    blocks: dict[tuple[str, str], list[int]]  # (shape, size) -> blocks of each seed's hand
    homogeneity: dict[tuple[str, str], Homogeneity]


def profile_numbers(hands: Sequence[dict[str, Any]], samples: Sequence[dict[str, Any]]
                    ) -> Numbers:
    """The comparison's numbers from one profile's hands.csv and hand_samples.csv rows."""
    from .judging import CATEGORIES

    n = len(hands)
    shapes = [s for s in SHAPES if any(h["shape"] == s for h in hands)]
    sizes = [s for s in SIZES if any(h["size"] == s for h in hands)]
    worlds = [(shape, size) for shape in SHAPES for size in SIZES
              if any((h["shape"], h["size"]) == (shape, size) for h in hands)]

    def count(rows, cat):
        return _frac(sum(h["category"] == cat for h in rows), len(rows))

    never = [h for h in hands if h["category"] == NONE]
    non_sphere = [s for s in samples if s["shape"] != "sphere"]
    angles = sorted({float(s["angle_deg"]) for s in non_sphere})
    by_size = {size: [h for h in hands if h["size"] == size] for size in sizes}
    by_world = {w: [h for h in hands if (h["shape"], h["size"]) == w] for w in worlds}
    by_angle = {a: [s for s in non_sphere if float(s["angle_deg"]) == a] for a in angles}
    return Numbers(
        hands=n,
        categories={c: count(hands, c) for c in CATEGORIES},
        object_all={s: count([h for h in hands if h["shape"] == s], ALL) for s in shapes},
        object_robust={s: _frac(sum(h.get("robust") is True for h in hands if h["shape"] == s),
                                sum(h["shape"] == s for h in hands)) for s in shapes},
        object_riding={s: _frac(sum(x["outcome"] == "riding" for x in samples
                                    if x["shape"] == s),
                                sum(x["shape"] == s for x in samples)) for s in shapes},
        object_none={s: count([h for h in hands if h["shape"] == s], NONE) for s in shapes},
        never_share={s: _frac(sum(h["shape"] == s for h in never), len(never))
                     for s in shapes},
        size_all={s: count(rows, ALL) for s, rows in by_size.items()},
        size_non_sphere={s: count([h for h in rows if h["shape"] != "sphere"], ALL)
                         for s, rows in by_size.items()},
        size_credit={s: sum(float(h["credit"]) for h in rows) / len(rows)
                     for s, rows in by_size.items()},
        angle_held={a: _frac(sum(s["outcome"] == "hold" for s in rows), len(rows))
                    for a, rows in by_angle.items()},
        angle_credit={a: sum(_credit(s["outcome"]) for s in rows) / len(rows)
                      for a, rows in by_angle.items()},
        blocks={w: [int(h["num_blocks"]) for h in rows] for w, rows in by_world.items()},
        homogeneity={w: homogeneity(rows) for w, rows in by_world.items()},
    )


def ordering_verdict(rates: dict[str, float]) -> tuple[str, str]:
    """('yes' | 'with ties' | 'no', words) for the thesis's order spheres > capsules >
    rectangles > cylinders of held-in-all shares: 'yes' if strictly in that order, 'with ties'
    if never reversed but some equal (not all), 'no' otherwise or if an object is missing."""
    missing = [s for s in THESIS_ORDER if s not in rates or rates[s] != rates[s]]
    if missing:
        return "no", "not comparable: no " + ", ".join(PLURAL[s] for s in missing)
    values = [rates[s] for s in THESIS_ORDER]
    pairs = list(zip(THESIS_ORDER, THESIS_ORDER[1:], strict=False))
    reversed_ = [(a, b) for a, b in pairs if rates[a] < rates[b]]

    def sign(a: str, b: str) -> str:
        return ">" if rates[a] > rates[b] else "=" if rates[a] == rates[b] else "<"

    chain = " ".join(f"{PLURAL[a]} {rates[a]:.0%} {sign(a, b)}" for a, b in pairs) \
        + f" {PLURAL[THESIS_ORDER[-1]]} {values[-1]:.0%}"
    if reversed_:
        return "no", chain
    if all(rates[a] > rates[b] for a, b in pairs):
        return "yes", chain
    if len(set(values)) == 1:
        return "no", chain + " (all equal)"
    return "with ties", chain


def _lowest(rates: dict[Any, tuple[int, int]], credit: dict[Any, float]) -> list[Any]:
    """Keys with the lowest rate, ties broken by the lowest mean credit (several if still
    tied)."""
    if not rates:
        return []
    key = {k: (_rate(v), credit.get(k, 0.0)) for k, v in rates.items()}
    low = min(key.values())
    return [k for k, v in key.items() if v == low]


def hardest(rates: dict[Any, tuple[int, int]], credit: dict[Any, float], thesis: Any,
            label: Callable[[Any], str] = str) -> tuple[str, bool | None]:
    """(words, whether it is the thesis's alone) for the hardest of `rates`' keys (_lowest);
    None when nothing can be told apart (fewer than 2 keys, or all tied)."""
    low = _lowest(rates, credit)
    if len(rates) < 2:
        return (f"only {label(next(iter(rates)))} was run" if rates else "nothing judged"), None
    if len(low) == len(rates):
        return f"none: all tied at {_cell(next(iter(rates.values())))}", None
    return " and ".join(map(label, low)), low == [thesis]


def rises_with_size(blocks: dict[tuple[str, str], list[int]], shape: str) -> str | None:
    """'yes' if the mean blocks rise strictly small -> medium -> large, 'no' if not; None if
    fewer than 2 sizes."""
    means = [sum(b) / len(b) for size in SIZES if (b := blocks.get((shape, size)))]
    if len(means) < 2:
        return None
    return "yes" if all(x < y for x, y in zip(means, means[1:], strict=False)) else "no"


# ------------------------------------------------------------------------------ reading


def read_profile(pdir: Path) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """(hands.csv rows, hand_samples.csv rows) of a judged profile directory."""
    from .tables import read_csv

    for name in ("hands.csv", "hand_samples.csv"):
        if not (pdir / name).exists():
            raise ProfileError(f"{pdir / name}: missing; judge the profile first "
                               f"(mjx-gripper report --sweep {pdir})")
    return read_csv(pdir / "hands.csv"), read_csv(pdir / "hand_samples.csv")


@dataclasses.dataclass(frozen=True)
class Budget:
    """What one group of a profile's runs ran with."""

    population: int
    generations: int  # generations done (metrics rows)
    steps: int
    timestep: float
    replicas: int
    backend: str

    def words(self) -> str:
        return (f"{self.population} hands x {self.generations} generations x {self.steps} steps "
                f"of {self.timestep * 1000:g} ms ({self.steps * self.timestep:.2f} s per sample)"
                + (f" x {self.replicas} noisy replicas" if self.replicas > 1 else "")
                + f", backend {self.backend}")

    def smaller_than_thesis(self) -> bool:
        return (self.population < THESIS_POPULATION or self.generations < THESIS_GENERATIONS
                or self.steps * self.timestep < THESIS_STEPS * THESIS_TIMESTEP - 1e-9)


def run_configs(pdir: Path) -> dict[tuple[str, str, int], tuple[Config, str]]:
    """(config, backend that ran it) of each run directory of a profile, by (shape, size,
    seed); the backend from its meta, else the config's."""
    out = {}
    for rd in grid_run_dirs(pdir):
        if not rd.config_path.exists():
            continue
        cfg = rd.read_config()
        backend = cfg.run.backend
        if rd.meta_path.exists():
            backend = rd.read_meta().get("backend", backend)
        out[(cfg.object.shape, cfg.object.size, cfg.run.seed)] = (cfg, backend)
    return out


MADE_WITH = ("mujoco", "mujoco-mjx", "warp-lang", "jax")  # the versions report.md states


def made_with(pdirs: Sequence[Path]) -> tuple[list[str], dict[str, list[str]]]:
    """(the commits, the versions of MADE_WITH) that the runs' meta.json record, each sorted
    and unique: a run records the checkout's commit and versions when it started."""
    commits, versions = set(), {k: set() for k in MADE_WITH}
    for pdir in pdirs:
        for rd in grid_run_dirs(pdir):
            if not rd.meta_path.exists():
                continue
            meta = rd.read_meta()
            commits.add(str(meta.get("git_sha") or "unknown")[:7])
            for k in MADE_WITH:
                versions[k].add(str((meta.get("versions") or {}).get(k) or "none"))
    return sorted(commits), {k: sorted(v) for k, v in versions.items()}


def profile_budgets(hands: Sequence[dict[str, Any]],
                    configs: dict[tuple[str, str, int], tuple[Config, str]]) -> dict[Budget, int]:
    """Budget -> number of hands judged with it."""
    out: Counter = Counter()
    for h in hands:
        cfg, backend = configs[(h["shape"], h["size"], int(h["seed"]))]
        out[Budget(int(h["population"]), int(h["generations"]), int(h["num_steps"]),
                   cfg.world.timestep, getattr(cfg.fitness, "replicas", 1), backend)] += 1
    return dict(out)


def flat_settings(cfg: Config) -> dict[str, Any]:
    """The config's dotted settings, the grid's own (shape, size, seed, out_dir) left out."""
    return {f"{s}.{k}": v for s, values in to_dict(cfg).items() for k, v in values.items()
            if f"{s}.{k}" not in GRID_KEYS}


def differing_settings(configs: dict[str, list[Config]]) -> dict[str, dict[str, str]]:
    """Setting -> {profile: value(s)} for the settings whose values differ between profiles
    (or within one)."""
    values: dict[str, dict[str, list[str]]] = {}
    for name, cfgs in configs.items():
        for cfg in cfgs:
            for key, v in flat_settings(cfg).items():
                seen = values.setdefault(key, {}).setdefault(name, [])
                text = v if isinstance(v, str) else repr(v)
                if text not in seen:
                    seen.append(text)
    return {key: {name: " / ".join(v) for name, v in per.items()}
            for key, per in values.items()
            if len({tuple(v) for v in per.values()}) > 1 or any(len(v) > 1 for v in per.values())
            or len(per) < len(configs)}


# ------------------------------------------------------------------------------- report


def _cell(f: tuple[int, int] | None) -> str:
    from .report import _pct

    if f is None or f[1] == 0:
        return "no hands"
    return f"{_pct(_rate(f))} ({f[0]}/{f[1]})"


def _points(x: float) -> str:
    return f"{x * 100:+.0f} points"


def _angle(a: float) -> str:
    return f"{a:g}°"


def _cells(blocks: dict[tuple[str, str], list[int]]) -> str:
    """The objects and sizes a profile has hands of: 'all 12', or each shape's sizes."""
    if len(blocks) == len(SHAPES) * len(SIZES):
        return f"all {len(blocks)}"
    return "; ".join(f"{shape} " + ", ".join(z for z in SIZES if (shape, z) in blocks)
                     for shape in SHAPES if any((shape, z) in blocks for z in SIZES))


def per_object_rows(numbers: dict[str, Numbers], names: Sequence[str], field: str) -> list[str]:
    """One table row per object (the thesis's order): each profile's `Numbers.<field>` cell."""
    from .scenario_plots import SHAPE_NAMES

    return [f"| {SHAPE_NAMES[shape]} | "
            + " | ".join(_cell(getattr(numbers[n], field).get(shape)) for n in names) + " |"
            for shape in THESIS_ORDER]


def comparison_markdown(out_dir: Path, profiles: Sequence[dict[str, Any]],
                        numbers: dict[str, Numbers], budgets: dict[str, dict[Budget, int]],
                        settings: dict[str, dict[str, str]], seeds: dict[str, int],
                        made: tuple[list[str], dict[str, list[str]]] = ([], {})) -> str:
    """OUT/report.md's text. `profiles`: profile.json records (name, config, overrides,
    common_overrides); `seeds`: the most seeds of an object and size, per profile; `made`:
    `made_with`'s commits and versions."""
    from .report import ROBUST_NEED, ROBUST_REPLICAS, _pct
    from .scenario_plots import SHAPE_NAMES

    names = [p["name"] for p in profiles]
    head = "| " + " | ".join(f"`{n}`" for n in names) + " |"
    sep = "---|" * len(names)
    lines = [f"# The thesis's results beside ours: {', '.join(f'`{n}`' for n in names)}", "",
             f"Run directories: `{out_dir}/<profile>/<shape>-<size>/seed-<k>/`.", ""]

    # ---- budget
    all_budgets = {b for per in budgets.values() for b in per}
    lines.append("**Budget**" + (" (every profile)" if len(all_budgets) == 1 else "") + ":")
    if len(all_budgets) == 1:
        (b,) = all_budgets
        seed_words = sorted(set(seeds.values()))
        lines.append(f"- {b.words()}; {' / '.join(map(str, seed_words))} seed(s) per object "
                     "and size")
    else:
        for name in names:
            for b, n in budgets[name].items():
                lines.append(f"- `{name}`: {b.words()}; {seeds[name]} seed(s) per object and "
                             f"size ({n} hands)")
    commits, versions = made
    if commits or versions:
        lines.append("- made with: " + ", ".join(f"{k} {'/'.join(v)}" for k, v in
                                                 versions.items())
                     + f"; the runs started at commit(s) {', '.join(commits) or 'unknown'}")
    most = max([*seeds.values(), 1])
    small = (any(b.smaller_than_thesis() for b in all_budgets)
             or any(s < THESIS_SEEDS for s in seeds.values()))
    lines += ["- the thesis: 100 hands x 250 generations x 4000 steps of 0.9 ms (3.6 s per "
              "sample) x 10 seeds per object and size (120 hands), ODE", ""]
    if small:
        coarse = (f"one hand of {most} is {100 / most:.0f} points" if most > 1
                  else "one seed per object and size")
        lines += ["> **Warning: this budget is smaller than the thesis's 100 hands x 250 "
                  "generations x 10 seeds.** Fewer generations and hands leave the evolution "
                  "short of where the thesis's ended, and a few seeds per object and size make "
                  f"every share below coarse ({coarse}). Read the columns against each other "
                  "more than against the thesis.", ""]
    for ts in sorted({b.timestep for b in all_budgets} - {THESIS_TIMESTEP}):
        fast = (" (configs/fast.toml: twice it, with the same simulated time and control "
                "period; that file's header says what was checked)"
                if ts == 2 * THESIS_TIMESTEP else "")
        lines += [f"The timestep, {ts * 1000:g} ms, is not the thesis's 0.9 ms{fast}.", ""]

    # ---- headline
    lines += ["## Headline", "", "Computed from the tables below.", "",
              headline(names, numbers), ""]

    # ---- profiles
    lines += ["## Profiles", "", "| profile | config | its own overrides | objects and sizes "
              "| hands | its report |", "|---|---|---|---|---|---|"]
    for p in profiles:
        own = ", ".join(f"`{k}={v}`" for k, v in p["overrides"].items()) or "none"
        lines.append(f"| `{p['name']}` | `{p['config']}` | {own} | "
                     f"{_cells(numbers[p['name']].blocks)} | {numbers[p['name']].hands} "
                     f"| [{p['name']}/report.md]({p['name']}/report.md) |")
    commons = {json.dumps(p.get("common_overrides"), sort_keys=True) for p in profiles}
    if len(commons) == 1 and profiles[0].get("common_overrides"):
        lines += ["", "Every profile's runs also got, before their own overrides: "
                  + ", ".join(f"`{k}={v}`" for k, v in profiles[0]["common_overrides"].items())
                  + "."]
    if settings:
        lines += ["", "Settings that differ between the profiles' runs (their config.toml):", "",
                  "| setting " + head, "|---|" + sep]
        for key, per in sorted(settings.items()):
            lines.append(f"| `{key}` | " + " | ".join(per.get(n, "-") for n in names) + " |")
    lines.append("")

    # ---- categories
    lines += ["## Hands held in all / lifted in some / never lifted (thesis fig. 4.2)", "",
              "Each profile's best hands judged on their training samples, no noise, in their "
              "own world (report.py): hold, drop (lifted, then lost), riding (no credit) or "
              "fail (never lifted) per sample; 'lifted in 2+ samples' as the thesis's section "
              "4.1 counts it (at least two of the four).", "",
              "| category | thesis (120 hands) " + head, "|---|---|" + sep]
    for cat in (ALL, SOME, NONE):
        lines.append(f"| {CATEGORY_LABELS[cat]} | {_pct(THESIS_CATEGORIES[cat])} | "
                     + " | ".join(_cell(numbers[n].categories[cat]) for n in names) + " |")

    # ---- per object
    lines += ["", "## Per object: share of its hands held in all samples (thesis fig. 4.3)", "",
              "(The thesis's 82% / 15% / 3% / 0% of the hands held in all samples are 28, 5, 1 "
              "and 0 of each object's 30 hands.)", "",
              "| object | thesis " + head, "|---|---|" + sep]
    for shape in THESIS_ORDER:
        lines.append(f"| {SHAPE_NAMES[shape]} | {_pct(THESIS_OBJECT_SUCCESS[shape])} | "
                     + " | ".join(_cell(numbers[n].object_all.get(shape)) for n in names)
                     + " |")
    lines += ["", "Of those, held and robust (ours): every training sample also held in at least "
              f"{ROBUST_NEED} of {ROBUST_REPLICAS} trials with the thesis's noise (1 deg, 1 mm; "
              "report.py's robust_runs):",
              "", "| object " + head, "|---|" + sep]
    lines += per_object_rows(numbers, names, "object_robust")
    lines += ["", "Riding samples (ours): 'held' with the object's centre not below the palm's "
              "underside, or touched by no block at the end; no credit (docs/physics.md, "
              "\"The hand's own collisions\"). Share of each object's training samples:", "",
              "| object " + head, "|---|" + sep]
    lines += per_object_rows(numbers, names, "object_riding")
    lines += ["", "The thesis's order, spheres > capsules > rectangles > cylinders:"]
    for n in names:
        verdict, chain = ordering_verdict({s: _rate(f) for s, f in
                                           numbers[n].object_all.items()})
        words = {"yes": "brings it back", "with ties": "brings it back only with ties",
                 "no": "does not bring it back"}[verdict]
        lines.append(f"- `{n}` {words}: {chain}.")

    lines += ["", "## Per object: never lifted (thesis fig. 4.4)", "",
              "The thesis gives the never-lifted group's make-up: of its never-lifted hands "
              "(33% of 120), 45% were rectangle hands, 43% cylinder, 12% capsule, none sphere. "
              "Share of the never-lifted hands by object:", "",
              "| object | thesis " + head, "|---|---|" + sep]
    for shape in THESIS_ORDER:
        lines.append(f"| {SHAPE_NAMES[shape]} | {_pct(THESIS_NEVER_LIFTED_SHARE[shape])} | "
                     + " | ".join(_cell(numbers[n].never_share.get(shape)) for n in names)
                     + " |")
    lines += ["", "Share of each object's own hands never lifted (the thesis's derived: its "
              "share of the group x 33% x 120 / 30):", "",
              "| object | thesis (derived) " + head, "|---|---|" + sep]
    for shape in THESIS_ORDER:
        derived = THESIS_NEVER_LIFTED_SHARE[shape] * THESIS_CATEGORIES[NONE] * 120 / 30
        lines.append(f"| {SHAPE_NAMES[shape]} | ≈{_pct(derived)} | "
                     + " | ".join(_cell(numbers[n].object_none.get(shape)) for n in names)
                     + " |")

    # ---- per size
    lines += ["", "## Per size: share of hands held in all samples (thesis: medium objects the "
              "hardest)", "",
              "The thesis: \"no hand with the exception of those evolved to grab medium spheres, "
              "managed to grab and lift medium objects in all samples\". Its per-size shares "
              "for capsule + cylinder + rectangle hands are derived from ch. 4.2-4.4; it does "
              "not give them for every object (the sizes of its 2 sphere hands not held in all "
              "are not given).", "",
              "| size | objects | thesis " + head, "|---|---|---|" + sep]
    for size in [s for s in SIZES if any(s in numbers[n].size_all for n in names)]:
        lines.append(f"| {size} | all | not given | "
                     + " | ".join(_cell(numbers[n].size_all.get(size)) for n in names) + " |")
        t = THESIS_SIZE_NON_SPHERE[size]
        lines.append(f"| {size} | capsule, cylinder, box | ≈{_cell(t)} | "
                     + " | ".join(_cell(numbers[n].size_non_sphere.get(size)) for n in names)
                     + " |")
    lines += ["", "Hardest size (lowest share held in all samples, every object; ties broken by "
              "the lowest mean credit, hold 1 / drop 0.5 / fail 0):"]
    for n in names:
        words, same = hardest(numbers[n].size_all, numbers[n].size_credit,
                              THESIS_HARDEST_SIZE)
        lines.append(f"- `{n}`: {words} ({'as the thesis' if same else 'the thesis: medium'}).")

    # ---- per angle
    lines += ["", "## Per training angle: share of samples held (capsule, cylinder, box hands)",
              "", "The thesis: 90° (the object lying across the palm) is the hardest sample "
              "(ch. 4.1); it gives no shares.", "",
              "| angle | thesis " + head, "|---|---|" + sep]
    angles = sorted({a for n in names for a in numbers[n].angle_held})
    for a in angles:
        lines.append(f"| {_angle(a)} | {'the hardest' if a == THESIS_HARDEST_ANGLE else '-'} | "
                     + " | ".join(_cell(numbers[n].angle_held.get(a)) for n in names) + " |")
    lines += ["", "Hardest angle (lowest share held; ties broken by the lowest mean credit):"]
    for n in names:
        words, same = hardest(numbers[n].angle_held, numbers[n].angle_credit,
                              THESIS_HARDEST_ANGLE, _angle)
        lines.append(f"- `{n}`: {words} ({'as the thesis' if same else 'the thesis: 90°'}).")

    # ---- blocks
    lines += ["", "## Blocks of the best hands (thesis fig. 4.6, ch. 4.2-4.5)", "",
              "The thesis: larger objects led to more blocks, except spheres, whose hands never "
              "had fewer than 5 at any size. Its column is the block count of its best hand of "
              "each object and size (from the text); ours, the mean over seeds (min-max).", "",
              "| object | size | thesis " + head, "|---|---|---|" + sep]
    worlds = [(shape, size) for shape in THESIS_ORDER for size in SIZES
              if any((shape, size) in numbers[n].blocks for n in names)]
    for shape, size in worlds:
        cells = []
        for n in names:
            b = numbers[n].blocks.get((shape, size))
            cells.append(f"{sum(b) / len(b):.1f} ({min(b)}-{max(b)})" if b else "no hands")
        lines.append(f"| {SHAPE_NAMES[shape]} | {size} | {THESIS_BLOCKS[(shape, size)]} | "
                     + " | ".join(cells) + " |")
    lines += ["", "Blocks rise with size (mean, small < medium < large; the thesis: yes for "
              "every object):"]
    for n in names:
        words = []
        for shape in THESIS_ORDER:
            r = rises_with_size(numbers[n].blocks, shape)
            if r is not None:
                words.append(f"{PLURAL[shape]} {r}")
        sphere = [b for (s, _), bs in numbers[n].blocks.items() if s == "sphere" for b in bs]
        tail = (f"; sphere hands with at least {SPHERE_MIN_BLOCKS} blocks: "
                f"{_cell(_frac(sum(b >= SPHERE_MIN_BLOCKS for b in sphere), len(sphere)))} "
                "(the thesis: all)") if sphere else ""
        lines.append(f"- `{n}`: {', '.join(words) or 'fewer than 2 sizes'}{tail}.")

    # ---- homogeneity
    lines += ["", "## Homogeneity across seeds (thesis ch. 4.1)", "",
              "The thesis: \"at least 50% of the positions used are shared across all seeds\" "
              "and \"a tendency across all seeds for the best hands to use the same number of "
              "blocks\". Per object and size, over the best hands of its seeds:", "",
              "- **shared positions** = the positions (palm slot 0-4 x depth 0-2, each hand "
              "turned by the palm's 72 deg rotation that matches the others best: a hand and "
              "its turn are one design) holding a block in *every* seed's best hand, divided by "
              "the positions holding a block in *any* of them;",
              "- **modal count** = the share of seeds whose best hand has the most common "
              "number of blocks (that number in brackets; several if tied).", "",
              "With one seed both are 100% by definition and are left out (-).", "",
              "| object | size | thesis | "
              + " | ".join(f"`{n}` shared positions | `{n}` modal count" for n in names) + " |",
              "|---|---|---|" + "---|---|" * len(names)]
    for shape, size in worlds:
        cells = []
        for n in names:
            h = numbers[n].homogeneity.get((shape, size))
            if h is None:
                cells += ["no hands", "no hands"]
            elif h.seeds < 2:
                cells += ["-", "-"]
            else:
                cells += [_cell((h.shared, h.used)),
                          f"{_cell((h.modal_seeds, h.seeds))} "
                          f"[{'/'.join(map(str, h.modal_blocks))}]"]
        lines.append(f"| {SHAPE_NAMES[shape]} | {size} | ≥ 50%, same count | "
                     + " | ".join(cells) + " |")
    lines += ["", "Objects and sizes with at least half their used positions shared by every "
              "seed (the thesis: all):"]
    for n in names:
        hs = [h for h in numbers[n].homogeneity.values() if h.seeds >= 2 and h.used]
        lines.append(f"- `{n}`: " + (_cell(_frac(sum(2 * h.shared >= h.used for h in hs),
                                                 len(hs))) if hs else "fewer than 2 seeds")
                     + ".")
    lines += ["", "Numbers from each profile's `hands.csv` and `hand_samples.csv`; "
              "`mjx-gripper reproduce --report-only` rebuilds this report from the run "
              "directories."]
    return "\n".join(lines) + "\n"


def headline(names: Sequence[str], numbers: dict[str, Numbers]) -> str:
    """The headline paragraph: per profile, the breakdown, the per-object order, the largest
    difference from the thesis, the hardest size and angle; then which profile is closest."""
    out = []
    distance = {}
    for n in names:
        num = numbers[n]
        diffs = [(f"'{CATEGORY_LABELS[c]}'", _rate(num.categories[c]), THESIS_CATEGORIES[c])
                 for c in (ALL, SOME, NONE)]
        diffs += [(f"{PLURAL[s]} held in all", _rate(f), THESIS_OBJECT_SUCCESS[s])
                  for s, f in num.object_all.items()]
        diffs = [d for d in diffs if d[1] == d[1]]
        if not diffs:
            out.append(f"- `{n}`: no hands judged.")
            continue
        distance[n] = sum(abs(a - b) for _, a, b in diffs) / len(diffs)
        what, ours, theirs = max(diffs, key=lambda d: abs(d[1] - d[2]))
        verdict, chain = ordering_verdict({s: _rate(f) for s, f in num.object_all.items()})
        order = ("cannot be set against the thesis's order (" + chain + ")"
                 if chain.startswith("not comparable") else
                 {"yes": "brings back", "with ties": "brings back only with ties",
                  "no": "does not bring back"}[verdict]
                 + " the thesis's order spheres > capsules > rectangles > cylinders")
        size, _ = hardest(num.size_all, num.size_credit, THESIS_HARDEST_SIZE)
        angle, _ = hardest(num.angle_held, num.angle_credit, THESIS_HARDEST_ANGLE, _angle)
        out.append(f"- `{n}`: {_cell(num.categories[ALL])} of its hands held in all samples "
                   f"(thesis 28%), {_cell(num.categories[NONE])} never lifted (thesis 33%); it "
                   f"{order}; its largest difference from the thesis is {what}: {ours:.0%} "
                   f"against {theirs:.0%} ({_points(ours - theirs)}); hardest size: {size} "
                   f"(thesis medium); hardest angle: {angle} (thesis 90°).")
    if len(distance) > 1:
        ranked = sorted(distance, key=distance.get)
        out.append("- Closest to the thesis over the 3 category shares and the per-object "
                   "shares held in all samples (mean absolute difference): "
                   + ", then ".join(f"`{n}` ({distance[n] * 100:.0f} points)" for n in ranked)
                   + ".")
    return "\n".join(out)


def write_comparison(out_dir: str | Path, profiles: Sequence[Profile]) -> Path:
    """Writes out_dir/report.md from the judged profile directories; returns its path."""
    out_dir = Path(out_dir)
    records, numbers, budgets, configs, seeds = [], {}, {}, {}, {}
    for p in profiles:
        pdir = out_dir / p.name
        check_profile_dir(pdir)
        record = p.record({})
        stored = pdir / PROFILE_FILE
        if stored.exists():
            record = json.loads(stored.read_text())  # what the profile was evolved with
            record["name"] = p.name
        records.append(record)
        hands, samples = read_profile(pdir)
        numbers[p.name] = profile_numbers(hands, samples)
        cfgs = run_configs(pdir)
        budgets[p.name] = profile_budgets(hands, cfgs)
        configs[p.name] = [cfgs[(h["shape"], h["size"], int(h["seed"]))][0] for h in hands]
        per_world = Counter((h["shape"], h["size"]) for h in hands)
        seeds[p.name] = max(per_world.values()) if per_world else 0
    text = comparison_markdown(out_dir, records, numbers, budgets,
                               differing_settings(configs), seeds,
                               made_with([out_dir / p.name for p in profiles]))
    return atomic.write_text(out_dir / REPORT, text)
