"""`mjx-gripper reproduce` (reproduce.py): the thesis's table beside one column per profile, end
to end on a tiny MuJoCo C budget (2 objects x 1 size x 2 seeds, 10 hands x 2 generations x 200
steps, two profiles), its numbers against the CSVs they come from, --report-only, bad input."""

from __future__ import annotations

import contextlib
import io
import itertools
import json
import os
import shutil
import subprocess
import sys
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from cli_probe import PROBE

from mjx_gripper.cli import main
from mjx_gripper.reproduce import (
    FAST_CONFIG,
    Homogeneity,
    ProfileError,
    common_overrides,
    homogeneity,
    ordering_verdict,
    parse_profile,
    parse_profiles,
    profile_numbers,
    write_comparison,
)
from mjx_gripper.tables import read_csv, write_csv

REPO = Path(__file__).resolve().parent.parent
VARIANT = "strict=configs/default.toml:fitness.held_height=0.03"
TINY = ["--objects", "sphere", "capsule", "--sizes", "medium", "--seeds", "2",
        "--population", "10", "--generations", "2", "--steps", "200",
        "--set", "ga.elite_fraction=0.2", "--backend", "mujoco", "--fast", "configs/fast.toml",
        "--profile", "default", "--profile", VARIANT]
SECTIONS = ["## Headline", "## Profiles", "## Hands held in all / lifted in some / never lifted",
            "## Per object: share of its hands held in all samples",
            "## Per object: never lifted", "## Per size", "## Per training angle",
            "## Blocks of the best hands", "## Homogeneity across seeds"]
NAMES = {"sphere": "sphere", "capsule": "capsule", "box": "rectangle (box)",
         "cylinder": "cylinder"}


def run_main(args: list[str]) -> tuple[int, str]:
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = main(args)
    return code, out.getvalue()


@pytest.fixture(scope="module")
def repro(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce") / "out"
    code, stdout = run_main(["reproduce", *TINY, "--out", str(out)])
    return {"out": out, "code": code, "stdout": stdout}


def table(text: str, heading: str, which: int = 0) -> list[list[str]]:
    """The rows (cells, header included) of the which-th table after the heading `heading`."""
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(heading))
    tables, rows = [], []
    for line in lines[start + 1:]:
        if line.startswith("## "):
            break
        if line.startswith("|"):
            rows.append([c.strip() for c in line.strip("|").split("|")])
        elif rows:
            tables.append(rows)
            rows = []
    if rows:
        tables.append(rows)
    return [r for r in tables[which] if not set(r[0]) <= {"-"}]


def cell(k: int, n: int) -> str:
    return f"{k / n:.0%} ({k}/{n})"


def fingers_positions(run_dir: Path) -> set[tuple[int, int]]:
    """(slot, depth) of every block of a run's best hand, from best_genome.json itself."""
    record = json.loads((run_dir / "best_genome.json").read_text())
    return {(f["slot"], d) for f in record["fingers"] for d in range(len(f["blocks"]))}


def expected(pdir: Path) -> dict[str, dict]:
    """The report's cells for one profile, computed here from its CSVs and run directories."""
    hands = read_csv(pdir / "hands.csv")
    samples = read_csv(pdir / "hand_samples.csv")
    out: dict[str, dict] = {"category": {}, "object": {}, "never": {}, "angle": {},
                            "blocks": {}, "shared": {}, "modal": {}}
    for cat, label in (("all", "held in all samples"), ("some", "lifted in 2+ samples"),
                       ("none", "lifted in under 2 samples")):
        out["category"][label] = cell(sum(h["category"] == cat for h in hands), len(hands))
    never = [h for h in hands if h["category"] == "none"]
    for shape in ("sphere", "capsule"):
        mine = [h for h in hands if h["shape"] == shape]
        out["object"][NAMES[shape]] = cell(sum(h["category"] == "all" for h in mine), len(mine))
        if never:
            out["never"][NAMES[shape]] = cell(sum(h["shape"] == shape for h in never),
                                              len(never))
        blocks = [h["num_blocks"] for h in mine]
        out["blocks"][NAMES[shape]] = f"{np.mean(blocks):.1f} ({min(blocks)}-{max(blocks)})"
        sets = [fingers_positions(Path(h["run_dir"])) for h in mine]
        turn = lambda pos, r: {((s + r) % 5, d) for s, d in pos}  # noqa: E731
        best = max(itertools.product(range(5), repeat=len(sets) - 1), key=lambda rs: (
            len(set.intersection(sets[0], *map(turn, sets[1:], rs)))
            / len(set.union(sets[0], *map(turn, sets[1:], rs)))))
        sets = [sets[0], *map(turn, sets[1:], best)]
        shared, used = set.intersection(*sets), set.union(*sets)
        out["shared"][NAMES[shape]] = cell(len(shared), len(used))
        counts = Counter(blocks)
        top = max(counts.values())
        modal = "/".join(str(k) for k in sorted(k for k, v in counts.items() if v == top))
        out["modal"][NAMES[shape]] = f"{cell(top, len(mine))} [{modal}]"
    for angle in (0, 45, 90, 135):
        sel = [s for s in samples if s["shape"] != "sphere" and s["angle_deg"] == angle]
        out["angle"][f"{angle}°"] = cell(sum(s["outcome"] == "hold" for s in sel), len(sel))
    return out


def check_numbers(text: str, out: Path, profiles: list[str]) -> None:
    """Every per-category, per-object, per-angle, blocks and homogeneity cell of the report
    equals the one computed from the profile's CSVs."""
    for k, name in enumerate(profiles):
        want = expected(out / name)
        col = 2 + k
        rows = {r[0]: r for r in table(text, "## Hands held in all")[1:]}
        for label, value in want["category"].items():
            assert rows[label][col] == value, (name, label)
        rows = {r[0]: r for r in table(text, "## Per object: share")[1:]}
        for shape, value in want["object"].items():
            assert rows[shape][col] == value, (name, shape)
        rows = {r[0]: r for r in table(text, "## Per object: never lifted")[1:]}
        for shape, value in want["never"].items():
            assert rows[shape][col] == value, (name, shape)
        rows = {r[0]: r for r in table(text, "## Per training angle")[1:]}
        assert set(rows) == set(want["angle"])
        for angle, value in want["angle"].items():
            assert rows[angle][col] == value, (name, angle)
        rows = {(r[0], r[1]): r for r in table(text, "## Blocks of the best hands")[1:]}
        for shape, value in want["blocks"].items():
            assert rows[(shape, "medium")][3 + k] == value, (name, shape)
        rows = {(r[0], r[1]): r for r in table(text, "## Homogeneity")[1:]}
        for shape in want["shared"]:
            row = rows[(shape, "medium")]
            assert row[3 + 2 * k] == want["shared"][shape], (name, shape)
            assert row[4 + 2 * k] == want["modal"][shape], (name, shape)


@pytest.mark.slow  # evolves two profiles' grids: the slower tier
def test_reproduce_runs_every_profile_and_writes_the_report(repro):
    assert repro["code"] == 0, repro["stdout"]
    out = repro["out"]
    for name in ("default", "strict"):
        pdir = out / name
        for f in ("hands.csv", "hand_samples.csv", "report.md", "profile.json",
                  "success_breakdown.png"):
            assert (pdir / f).exists(), (name, f)
        runs = sorted(p.parent.relative_to(pdir).as_posix()
                      for p in pdir.glob("*/seed-*/best_genome.json"))
        assert runs == ["capsule-medium/seed-0", "capsule-medium/seed-1",
                        "sphere-medium/seed-0", "sphere-medium/seed-1"]
        assert len(read_csv(pdir / "hands.csv")) == 4
    record = json.loads((out / "strict" / "profile.json").read_text())
    assert record["overrides"] == {"fitness.held_height": "0.03"}
    assert record["common_overrides"]["world.timestep"] == "0.0018"  # --fast's keys
    text = (out / "report.md").read_text()
    pos = [text.index(s) for s in SECTIONS]
    assert pos == sorted(pos)  # every section, in order
    budget = text[:text.index("## Headline")]
    assert ("10 hands x 2 generations x 200 steps of 1.8 ms (0.36 s per sample), backend "
            "mujoco; 2 seed(s) per object and size") in budget
    assert "**Warning: this budget is smaller than the thesis's 100 hands x 250" in budget
    assert "twice it" in budget  # the fast timestep is said
    # the thesis's numbers, then one column per profile
    header = table(text, "## Hands held in all")[0]
    assert header == ["category", "thesis (120 hands)", "`default`", "`strict`"]
    rows = {r[0]: r for r in table(text, "## Per object: share")[1:]}
    assert [rows[n][1] for n in ("sphere", "capsule", "rectangle (box)", "cylinder")] == [
        "93%", "17%", "3%", "0%"]
    assert "| `fitness.held_height` | 0.02 | 0.03 |" in text  # what the variant changes
    assert "- `default` does not bring it back: not comparable: no rectangles, cylinders." in text
    stdout = repro["stdout"]
    assert ("profile default (configs/default.toml): 4 of 4 runs to evolve, 10 hands x 2 "
            "generations x 200 steps of 1.8 ms;") in stdout
    assert "profile strict (configs/default.toml, fitness.held_height=0.03): 4 of 4" in stdout
    assert "at the last profile's pace" in stdout  # the second profile gets an estimate
    assert "[strict] [medium capsule seed 1] gen 1/2" in stdout
    assert stdout.splitlines()[-1] == f"wrote {out / 'report.md'}"


@pytest.mark.slow  # evolves two profiles' grids: the slower tier
def test_report_numbers_equal_those_from_the_csvs(repro):
    check_numbers((repro["out"] / "report.md").read_text(), repro["out"], ["default", "strict"])


@pytest.mark.slow  # evolves two profiles' grids: the slower tier
def test_report_follows_the_csvs_it_is_built_from(repro, tmp_path):
    """With other outcomes written into the CSVs, the top-level report's numbers follow them
    (the report judges nothing itself)."""
    out = tmp_path / "out"
    shutil.copytree(repro["out"], out)
    rng = np.random.default_rng(0)
    for name in ("default", "strict"):
        pdir = out / name
        samples = read_csv(pdir / "hand_samples.csv")
        for s in samples:
            s["outcome"] = str(rng.choice(["hold", "drop", "fail"]))
        hands = read_csv(pdir / "hands.csv")
        for h in hands:
            mine = [s["outcome"] for s in samples
                    if (s["shape"], s["size"], s["seed"]) == (h["shape"], h["size"], h["seed"])]
            h["category"] = ("all" if all(o == "hold" for o in mine) else
                             "none" if all(o == "fail" for o in mine) else "some")
            h["run_dir"] = str(pdir / f"{h['shape']}-{h['size']}" / f"seed-{h['seed']}")
        write_csv(pdir / "hands.csv", hands)
        write_csv(pdir / "hand_samples.csv", samples)
    profiles = parse_profiles(["default", VARIANT])
    text = write_comparison(out, profiles).read_text()
    assert text != (repro["out"] / "report.md").read_text()
    check_numbers(text, out, ["default", "strict"])
    held = [s for s in read_csv(out / "default" / "hand_samples.csv")
            if s["shape"] == "capsule" and s["outcome"] == "hold"]
    assert held  # the rewritten outcomes do hold somewhere: the check above saw non-zeros


@pytest.mark.slow  # evolves two profiles' grids: the slower tier
def test_report_only_rebuilds_the_same_report_without_evolving(repro):
    out = repro["out"]
    text = (out / "report.md").read_text()
    metrics = {p: p.read_bytes() for p in out.rglob("metrics.csv")}
    code, stdout = run_main(["reproduce", *TINY, "--out", str(out), "--report-only"])
    assert code == 0, stdout
    assert "profile default: judging the runs in" in stdout
    assert not [line for line in stdout.splitlines() if " gen " in line]
    assert (out / "report.md").read_text() == text
    assert {p: p.read_bytes() for p in out.rglob("metrics.csv")} == metrics
    # the same command without --report-only skips the finished runs
    code, stdout = run_main(["reproduce", *TINY, "--out", str(out)])
    assert code == 0, stdout
    assert stdout.count("finished already") == 8
    assert "0 of 4 runs to evolve" in stdout and "nothing to evolve" in stdout
    assert (out / "report.md").read_text() == text
    assert {p: p.read_bytes() for p in out.rglob("metrics.csv")} == metrics


def probe(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}
    return subprocess.run([sys.executable, "-c", PROBE, "reproduce", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize(("args", "words"), [
    (["--profile", "a b=configs/default.toml"], ["--profile 'a b=configs/default.toml'",
                                                 "NAME=PATH[:KEY=VALUE,...]"]),
    (["--profile", "x=configs/default.toml:ga.mutation_rate"],
     ["--profile", "--set 'ga.mutation_rate'", "SECTION.KEY=VALUE"]),
    (["--profile", "x=configs/default.toml:ga.population_size=abc"],
     ["profile x (configs/default.toml)", "ga.population_size = 'abc'", "integer"]),
    (["--profile", "x=configs/default.toml:world.nope=1"],
     ["profile x", "world.nope", "unknown key"]),
    (["--profile", "x=configs/missing.toml"], ["profile x", "configs/missing.toml",
                                               "does not exist"]),
    (["--profile", "default", "--profile", "default"], ["given twice"]),
    (["--profile", "default", "--set", "ga.population_size=15"],
     ["ga.population_size = 15", "multiple"]),
    (["--profile", "default", "--report-only"], ["no such profile directory"]),
])
def test_bad_profile_or_override_exits_with_one_line_before_any_run(tmp_path, args, words):
    result = probe(*args, "--out", str(tmp_path / "out"), cwd=REPO)
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("mjx-gripper reproduce: error: ")
    for word in words:
        assert word in lines[0], lines[0]
    assert "jax imported: False" in result.stdout
    assert not (tmp_path / "out").exists()


def test_help_names_the_profile_spec():
    result = subprocess.run([sys.executable, "-m", "mjx_gripper", "reproduce", "--help"],
                            cwd=REPO, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0
    for option in ("--profile", "--report-only", "--no-fast", "--seeds", "--population",
                   "--generations", "NAME=PATH[:KEY=VALUE,...]"):
        assert option in result.stdout, option


def test_parse_profile_forms():
    p = parse_profile("default")
    assert (p.name, p.label, p.overrides) == ("default", "configs/default.toml", {})
    assert p.config == REPO / "configs" / "default.toml"
    p = parse_profile("fixed-gap=configs/default.toml:world.gap_rule=fixed,ga.mutation_rate=0.2")
    assert (p.name, p.config, p.label) == ("fixed-gap", Path("configs/default.toml"),
                                           "configs/default.toml")
    assert p.overrides == {"world.gap_rule": "fixed", "ga.mutation_rate": "0.2"}
    p = parse_profile("two=default:object.angles=0,90,ga.mutation_rate=0.2")  # a list value
    assert p.overrides == {"object.angles": "0,90", "ga.mutation_rate": "0.2"}
    assert p.config == REPO / "configs" / "default.toml"
    for bad in ("default:world.gap_rule=fixed", "=configs/default.toml", "x=", "report.md",
                "x=default:=3"):
        with pytest.raises(ProfileError):
            parse_profile(bad)
    assert [p.name for p in parse_profiles(None)] == ["default", "thesis"]
    assert common_overrides() == {"ga.population_size": 30, "ga.num_generations": 20}
    fast = common_overrides(FAST_CONFIG)
    assert fast == {"world.timestep": 0.0018, "world.num_steps": 2000,
                    "controller.control_substeps": 5, "ga.population_size": 30,
                    "ga.num_generations": 20}
    assert common_overrides(None, {}, {"a.b": "1"}) == {"a.b": "1"}


def hand(shape, size, seed, category, fingers, credit=0.0):
    return {"shape": shape, "size": size, "seed": seed, "category": category,
            "num_blocks": sum(fingers), "hand": f"{sum(fingers)} blocks, fingers {fingers}",
            "credit": credit}


def test_profile_numbers_on_known_rows():
    hands = [
        hand("sphere", "medium", 0, "all", [1, 1, 1, 1, 1], 1.0),
        hand("sphere", "medium", 1, "all", [1, 1, 1, 1, 2], 1.0),
        hand("sphere", "large", 0, "some", [2, 2, 2, 2, 2], 0.5),
        hand("capsule", "medium", 0, "some", [3, 0, 0, 0, 0], 0.25),
        hand("capsule", "medium", 1, "none", [2, 0, 1, 0, 0]),
        hand("capsule", "medium", 2, "all", [0, 0, 0, 0, 3], 1.0),
        hand("box", "large", 0, "none", [1, 1, 0, 0, 0]),
    ]
    samples = [{"shape": "sphere", "size": "medium", "seed": 0, "angle_deg": 0.0,
                "outcome": "hold"}]
    for seed, outcomes in ((0, "hold fail fail fail"), (1, "fail fail fail fail"),
                           (2, "hold hold hold hold")):
        samples += [{"shape": "capsule", "size": "medium", "seed": seed, "angle_deg": a,
                     "outcome": o} for a, o in zip((0.0, 45.0, 90.0, 135.0), outcomes.split(),
                                                   strict=True)]
    samples += [{"shape": "box", "size": "large", "seed": 0, "angle_deg": a, "outcome": o}
                for a, o in zip((0.0, 45.0, 90.0, 135.0), ("drop", "fail", "fail", "hold"),
                                strict=True)]
    num = profile_numbers(hands, samples)
    assert num.hands == 7
    assert num.categories == {"all": (3, 7), "some": (2, 7), "none": (2, 7)}
    assert num.object_all == {"capsule": (1, 3), "box": (0, 1), "sphere": (2, 3)}
    assert num.never_share == {"capsule": (1, 2), "box": (1, 2), "sphere": (0, 2)}
    assert num.size_all == {"medium": (3, 5), "large": (0, 2)}
    assert num.size_non_sphere == {"medium": (1, 3), "large": (0, 1)}
    # non-sphere samples only: the sphere's 0 deg hold does not count
    assert num.angle_held == {0.0: (2, 4), 45.0: (1, 4), 90.0: (1, 4), 135.0: (2, 4)}
    assert num.angle_credit[0.0] == pytest.approx((1 + 0 + 1 + 0.5) / 4)
    assert num.blocks[("capsule", "medium")] == [3, 3, 3]
    # capsule: {(0,0),(0,1),(0,2)}, {(0,0),(0,1),(2,0)}, {(4,0),(4,1),(4,2)}: as stored none
    # shared of 7; up to the palm's rotation the third is the first turned by one slot, so
    # (0,0) and (0,1) are shared of the 4 used
    assert num.homogeneity[("capsule", "medium")] == Homogeneity(3, 2, 4, (3,), 3)
    # sphere medium: 5 shared of 6 used; counts 5 and 6 tie
    assert num.homogeneity[("sphere", "medium")] == Homogeneity(2, 5, 6, (5, 6), 1)
    assert homogeneity([hand("box", "small", 0, "all", [1, 0, 0, 0, 0])]) == Homogeneity(
        1, 1, 1, (1,), 1)


def test_ordering_verdict():
    assert ordering_verdict({"sphere": 0.9, "capsule": 0.2, "box": 0.1, "cylinder": 0.0})[0] \
        == "yes"
    verdict, words = ordering_verdict({"sphere": 0.9, "capsule": 0.1, "box": 0.1,
                                       "cylinder": 0.0})
    assert verdict == "with ties" and "capsules 10% = rectangles 10%" in words
    verdict, words = ordering_verdict({"sphere": 0.9, "capsule": 0.0, "box": 0.3,
                                       "cylinder": 0.0})
    assert verdict == "no" and "capsules 0% < rectangles 30%" in words
    assert ordering_verdict({s: 0.0 for s in ("sphere", "capsule", "box", "cylinder")})[0] \
        == "no"
    assert ordering_verdict({"sphere": 1.0})[0] == "no"
