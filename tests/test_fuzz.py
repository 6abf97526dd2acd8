"""The front door fuzzed (issue 21): configs and command lines that hypothesis makes up.

Wrong types, out-of-range values, unknown keys and sections, broken files and extreme but legal
budgets give either a Config (a run) or one line naming the field (or the file) and what is
allowed; never a traceback. Any valid Config survives to_toml -> a file -> load_config.

The command lines go through `mjx_gripper.cli.main` in this process. A valid one stops where
the command would import mujoco.mjx and start its work (`cli.quiet_imports`, and the entry
points behind it, raise `Validated`), so nothing is simulated or compiled. The examples are
derandomized (the same ones on every run) and few enough for the core tier: about 4 s in all.
"""

from __future__ import annotations

import contextlib
import functools
import io
import json
import math
import re
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from mjx_gripper import cli
from mjx_gripper.backends import CHOICES as BACKEND_CHOICES
from mjx_gripper.config import (
    CONES,
    CONTACT_MODELS,
    CONTROLLER_KINDS,
    CONTROLLER_STARTS,
    GAP_RULES,
    INT_RANGES,
    SEED_MAX,
    SHAPES,
    SIZES,
    SOLVERS,
    Config,
    ConfigError,
    from_dict,
    load_config,
    show_name,
    to_dict,
    to_toml,
)
from mjx_gripper.io.run_dir import RunDir
from mjx_gripper.trials import SCENARIOS

FUZZ = settings(max_examples=120, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow])

DEFAULTS = to_dict(Config())
DOTTED = [f"{s}.{k}" for s, keys in DEFAULTS.items() for k in keys]


def one_line(message: str) -> str:
    """`message` (an error or stderr) is one non-empty line; returns it."""
    lines = message.rstrip("\n").splitlines()
    assert len(lines) == 1 and lines[0].strip(), repr(message)
    return lines[0]


# ------------------------------------------------------------------------- values

HUGE_INT_TEXT = "9" * 5000  # more digits than Python converts to or from an int
SPECIAL_FLOATS = [math.nan, math.inf, -math.inf, 0.0, -0.0, 1e308, -1e308, 5e-324, 1e-300]
SPECIAL_INTS = [0, 1, 2, -1, 15, 16, 2**31 - 1, 2**31, SEED_MAX, SEED_MAX + 1, 2**63,
                -(2**63) - 1, 10**30]
# ints of 5000 digits, made in the strategy (hypothesis could not repr them in a sampled_from)
huge_ints = st.sampled_from([1, -1]).map(lambda sign: sign * 10**5000)
special_ints = st.sampled_from(SPECIAL_INTS) | huge_ints
NUMERIC_TEXTS = ["0", "1", "2", "-1", "20", "2.5", "20.0", "1e3", "1e400", "-1e400", "nan",
                 "inf", "-inf", "1_000", " 7 ", "0x10", "", " ", "true", "no", "[1, 2]", "1,2",
                 "-45, 90", "[0, 30]", "0,45,90", "4294967296", "99999999999999999999",
                 HUGE_INT_TEXT, "1" + "0" * 400, "\udcff", "a\nb", "1\x00"]

texts = st.text(max_size=8)
scalars = st.one_of(
    st.booleans(), st.integers(-(10**6), 10**6), special_ints,
    st.floats(allow_nan=True, allow_infinity=True), st.sampled_from(SPECIAL_FLOATS),
    texts, st.sampled_from(NUMERIC_TEXTS), st.sampled_from(SHAPES + SIZES + CONES + SOLVERS),
)
junk = st.recursive(scalars, lambda inner: st.lists(inner, max_size=4)
                    | st.dictionaries(texts, inner, max_size=3), max_leaves=6)
override_values = st.one_of(junk, st.none(), st.sampled_from(
    [v for values in DEFAULTS.values() for v in values.values()]))
override_keys = st.one_of(
    st.sampled_from(DOTTED), st.sampled_from(DOTTED), st.sampled_from(DOTTED),
    st.builds(lambda s, k: f"{s}.{k}", st.sampled_from(list(DEFAULTS)), texts),
    st.builds(lambda s, k: f"{s}.{k}", texts, st.sampled_from(DOTTED)),
    texts, st.sampled_from(["ga", "ga.", ".", "", "ga.population_size.x", "GA.population_size",
                            "ga.population_size ", "a\nb.c", "ga.\n"]),
)


def candidates(keys) -> list[str]:
    """How an error message may name one of `keys` (dotted or section/key names)."""
    out = []
    for key in keys:
        key = str(key)
        out += [key, show_name(key)]
        section, _, rest = key.partition(".")
        out += [show_name(section), show_name(rest)] if rest else []
    return [c for c in out if c]


@FUZZ
@given(overrides=st.dictionaries(override_keys, override_values, max_size=4))
def test_any_overrides_give_a_config_or_one_line_naming_the_field(overrides):
    try:
        cfg = load_config(overrides=overrides)
    except ConfigError as e:
        line = one_line(str(e))
        assert any(c in line for c in candidates(overrides)), (line, overrides)
    else:
        assert isinstance(cfg, Config)


# ---------------------------------------------------------------------- TOML files


class Raw(str):
    """A TOML literal written as it is (e.g. an integer of 5000 digits)."""


def toml_key(key: str) -> str:
    return key if re.fullmatch(r"[A-Za-z0-9_-]+", key) else json.dumps(key, ensure_ascii=False)


def toml_value(v) -> str:
    if isinstance(v, Raw):
        return str(v)
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v) if abs(v) < 10**1000 else "9" * 4500
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) \
            else repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{toml_key(k)} = {toml_value(x)}" for k, x in v.items()) + "}"
    return v.isoformat()  # a date or datetime


def toml_document(doc: dict) -> str:
    """TOML text of {section: {key: value}}; a section that is no table becomes a top-level
    key (before the tables, as TOML wants)."""
    lines = [f"{toml_key(s)} = {toml_value(v)}" for s, v in doc.items() if not isinstance(v, dict)]
    for section, table in doc.items():
        if isinstance(table, dict):
            lines.append(f"[{toml_key(section)}]")
            lines += [f"{toml_key(k)} = {toml_value(v)}" for k, v in table.items()]
    return "\n".join(lines) + "\n"


toml_scalars = st.one_of(
    st.booleans(), st.integers(), special_ints,
    st.floats(allow_nan=True, allow_infinity=True), st.sampled_from(SPECIAL_FLOATS),
    texts, st.sampled_from([t for t in NUMERIC_TEXTS if "\udcff" not in t]),
    st.sampled_from(SHAPES + SIZES + CONES + SOLVERS + BACKEND_CHOICES),
    st.dates(), st.datetimes(), st.just(Raw(HUGE_INT_TEXT)), st.just(Raw("[" * 2000 + "]" * 2000)),
)
toml_values = st.recursive(toml_scalars, lambda inner: st.lists(inner, max_size=4)
                           | st.dictionaries(texts, inner, max_size=3), max_leaves=6)


@st.composite
def toml_tables(draw):
    """{section: {key: value}}: mostly the config's own sections and keys, some unknown ones,
    some sections that are no table."""
    doc = {}
    for section in draw(st.lists(st.sampled_from(list(DEFAULTS)) | texts, max_size=3,
                                 unique=True)):
        if draw(st.integers(0, 9)) == 0:
            doc[section] = draw(toml_values)
            continue
        keys = list(DEFAULTS.get(section, {})) or ["x"]
        names = draw(st.lists(st.sampled_from(keys) | texts, max_size=3, unique=True))
        doc[section] = {k: draw(toml_values | st.just(DEFAULTS.get(section, {}).get(k, 0)))
                        for k in names}
    return doc


@pytest.fixture(scope="module")
def root(tmp_path_factory) -> Path:
    """Files and folders the tests point configs and command lines at."""
    root = tmp_path_factory.mktemp("fuzz")
    (root / "dir.toml").mkdir()
    (root / "bad.toml").write_text("[ga\npopulation_size = ")
    (root / "latin1.toml").write_bytes(b'[object]\nshape = "caf\xe9"\n')
    (root / "good.toml").write_text("[ga]\npopulation_size = 20\n")
    (root / "wrong.toml").write_text('[physics]\niterations = "many"\n')
    (root / "table.toml").write_text("ga = 3\n")
    run = RunDir(root / "run")  # what _run_dir_problem asks of a run directory
    run.path.mkdir()
    run.config_path.write_text(to_toml(Config()))
    run.best_genome_path.write_text("{}")
    for name, make in (("run-dirconfig", lambda p: p.mkdir()),
                       ("run-badconfig", lambda p: p.write_text("[world\n"))):
        other = RunDir(root / name)
        other.path.mkdir()
        make(other.config_path)
        other.best_genome_path.write_text("{}")
    (root / "sweep").mkdir()
    (root / "cwd").mkdir()
    return root


@FUZZ
@given(doc=toml_tables(), damage=st.none() | st.tuples(st.integers(0, 10**4), st.binary(
    min_size=1, max_size=2)))
def test_any_toml_file_gives_a_config_or_one_line(root, doc, damage):
    data = toml_document(doc).encode("utf-8", "surrogatepass")
    if damage is not None:  # a byte or two of garbage somewhere: bad TOML, bad UTF-8
        at, garbage = damage
        at %= len(data) + 1
        data = data[:at] + garbage + data[at:]
    path = root / "fuzz.toml"
    path.write_bytes(data)
    try:
        cfg = load_config(path)
    except ConfigError as e:
        line = one_line(str(e))
        names = candidates([str(path), *doc, *(f"{s}.{k}" for s, t in doc.items()
                                               if isinstance(t, dict) for k in t)])
        assert damage is not None or any(c in line for c in names), (line, doc)
    else:
        assert isinstance(cfg, Config)


# ------------------------------------------------------------------ the round trip

finite = {"allow_nan": False, "allow_infinity": False}
positive = st.floats(min_value=5e-324, max_value=1e300, **finite)
non_negative = st.floats(min_value=0.0, max_value=1e300, **finite)
fraction = st.floats(min_value=0.0, max_value=1.0)
any_finite = st.floats(**finite)
folder_names = st.text(st.characters(exclude_categories=["Cs"], exclude_characters="\0"),
                       max_size=12)
VALID = {  # a strategy of valid values per field; the cross-field rules are assumed below
    **{f"world.{k}": positive for k in DEFAULTS["world"]},
    **{f"physics.{k}": positive for k in DEFAULTS["physics"]},
    **{f"controller.{k}": positive for k in DEFAULTS["controller"]},
    **{f"fitness.{k}": non_negative for k in DEFAULTS["fitness"]},
    **{f"ga.{k}": fraction for k in DEFAULTS["ga"]},
    **{dotted: st.integers(lo, hi) for dotted, (lo, hi) in INT_RANGES.items()},
    "world.palm_joint_range": st.tuples(st.floats(-1e6, -1e-9), st.floats(1e-9, 1e6)).map(list),
    "world.block_joint_range": st.tuples(st.floats(-1e6, 0.0), st.floats(1e-9, 1e6)).map(list),
    "world.gap_rule": st.sampled_from(GAP_RULES),
    "object.shape": st.sampled_from(SHAPES),
    "object.size": st.sampled_from(SIZES),
    "object.angles": st.lists(any_finite, min_size=1, max_size=5),
    "physics.condim": st.sampled_from([3, 4, 6]),
    "physics.cone": st.sampled_from(CONES),
    "physics.contact_model": st.sampled_from(CONTACT_MODELS),
    "physics.solver": st.sampled_from(SOLVERS),
    "physics.solref": st.lists(any_finite, min_size=2, max_size=2),
    "physics.solimp": st.lists(any_finite, min_size=5, max_size=5),
    "controller.kind": st.sampled_from(CONTROLLER_KINDS),
    "controller.initial": st.sampled_from(CONTROLLER_STARTS),
    "controller.speed_range": st.tuples(st.floats(1e-6, 10.0), st.floats(10.0, 1e6)).map(list),
    "controller.torque_range": st.tuples(st.floats(1e-6, 0.5), st.floats(0.5, 1.0)).map(list),
    "controller.lift_delay_range": st.tuples(st.floats(0.0, 1.0), st.floats(1.0, 1e6)).map(list),
    "refine.sigma": st.floats(1e-6, 0.5),
    "refine.learning_rate": st.floats(1e-6, 1.0),
    "fitness.ground_free_bonus": any_finite,
    "fitness.unstable_fitness": any_finite,
    "fitness.ground_tolerance": positive,
    "fitness.pull": fraction,
    "fitness.pull_level": positive,
    **{f"grasp_test.{k}": positive for k in DEFAULTS["grasp_test"]},
    "grasp_test.pull_levels": st.lists(st.floats(1e-6, 1e6), min_size=1, max_size=8,
                                       unique=True).map(sorted),
    "grasp_test.pull_hold": non_negative,
    "grasp_test.shake_duration": non_negative,
    "ga.population_size": st.integers(1, 10**6).map(lambda m: 20 * m),
    "ga.elite_fraction": st.sampled_from([0.1, 0.2, 0.25, 0.5, 1.0]),
    "ga.mutation_scale": non_negative,
    "run.backend": st.sampled_from(BACKEND_CHOICES),
    "run.out_dir": folder_names,
    **{f"print.{k}": positive for k in DEFAULTS["print"]},
    **{f"print.{k}": non_negative for k in ("servo_clearance", "pin_clearance",
                                             "hinge_clearance")},
    "print.circular_segments": st.integers(2, 256).map(lambda k: 4 * k),
    **{f"{s}.{k}": st.booleans() for s, t in DEFAULTS.items() for k, v in t.items()
       if isinstance(v, bool)},
}
assert set(VALID) == set(DOTTED)


@st.composite
def valid_configs(draw) -> Config:
    fields = draw(st.lists(st.sampled_from(DOTTED), max_size=6, unique=True))
    overrides = {f: draw(VALID[f]) for f in fields}
    try:
        return Config().with_overrides(overrides)
    except ConfigError:  # a cross-field rule (length_max >= length_min, the ODE cone, ...)
        assume(False)


@FUZZ
@given(cfg=valid_configs())
def test_a_valid_config_round_trips_through_a_toml_file(root, cfg):
    text = to_toml(cfg)
    path = root / "round.toml"
    path.write_bytes(text.encode("utf-8"))
    back = load_config(path)
    assert back == cfg
    assert to_dict(back) == to_dict(cfg) and to_toml(back) == text
    assert from_dict(to_dict(cfg)) == cfg


# ------------------------------------------------------------------ command lines


class Validated(Exception):  # noqa: N818 (not an error: where a valid command line stops)
    """A valid command line reached the point where it imports jax or starts its work."""


def stop(*args, **kwargs):
    raise Validated


@contextlib.contextmanager
def stop_at_imports():
    raise Validated
    yield  # a generator: contextmanager's __enter__ raises


@pytest.fixture(scope="module")
def patched(root):
    """Every command stops at the end of its validation; the working folder is a scratch one."""
    import mjx_gripper.bench
    import mjx_gripper.evaluation
    import mjx_gripper.printing
    import mjx_gripper.render
    import mjx_gripper.reproduce
    import mjx_gripper.scenarios
    import mjx_gripper.sweep

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(cli, "quiet_imports", stop_at_imports)
        # one parser for all the examples (argparse keeps no state between parse_args calls;
        # building it is 3 ms, most of an example's time)
        mp.setattr(cli, "build_parser", functools.cache(cli.build_parser))
        for module, name in ((mjx_gripper.evaluation, "Evaluator"),
                             (mjx_gripper.scenarios, "run_robustness"),
                             (mjx_gripper.render, "render_run"),
                             (mjx_gripper.printing, "export_run"),
                             (mjx_gripper.sweep, "run_sweep"),
                             (mjx_gripper.reproduce, "run_reproduce"),
                             (mjx_gripper.bench, "run_options")):
            mp.setattr(module, name, stop)
        for module, name in (("mjx_gripper.runner", "run"), ("mjx_gripper.report",
                                                              "write_report")):
            if module in sys.modules:  # not imported here (jax): only in a full session
                mp.setattr(sys.modules[module], name, stop)
        mp.chdir(root / "cwd")
        yield root


def run_main(argv: list[str]) -> tuple[str, int | None, str]:
    """('validated' | 'exit' | 'returned', status, stderr) of `mjx-gripper ARGV`; any other
    exception is the traceback the test looks for."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            return "returned", cli.main(argv), err.getvalue()
        except SystemExit as e:
            return "exit", e.code, err.getvalue()
        except Validated:
            return "validated", None, err.getvalue()


def check_outcome(argv: list[str]) -> tuple[str, str]:
    kind, code, err = run_main(argv)
    if kind == "validated":
        assert err == "", (argv, err)
        return kind, ""
    assert code in ((2,) if kind == "exit" else (1, 2)), (argv, kind, code, err)
    return kind, one_line(err)


def is_help(token: str) -> bool:
    """argparse takes -h, -hx and any prefix of --help from --h on as --help."""
    return token.startswith("-h") or (token.startswith("--h")
                                      and "--help".startswith(token.split("=")[0]))


junk_text = st.one_of(texts, st.sampled_from(["", "-", "--", "-1", "\n", "a b", "\udcff",
                                              "x\x00y", "🦾", "x" * 300]))  # 300: too long


def mostly(valid: st.SearchStrategy, *others: st.SearchStrategy) -> st.SearchStrategy:
    """`valid` three times in four, else one of `others` (enough valid command lines get
    through to their end)."""
    return st.one_of(valid, valid, valid, st.one_of(*others))


int_text = mostly(st.integers(1, 40).map(str), st.integers(-3, 0).map(str),
                  st.sampled_from(NUMERIC_TEXTS), junk_text)
float_text = mostly(st.floats(-1e3, 1e3).map(repr), st.sampled_from(
    ["nan", "inf", "-inf", "1e400", "0", "-0", "45", "abc", ""]), junk_text)
set_items = st.one_of(
    st.builds(lambda k, v: f"{k}={v}", st.sampled_from(DOTTED), int_text | float_text),
    st.builds(lambda k, v: f"{k}={v}", override_keys, junk_text),
    junk_text, st.sampled_from(["ga.population_size", "=", "ga.=1", "ga.population_size=",
                                "world.palm_joint_range=-45,90", "object.angles=0,90"]))


def choice_of(values) -> st.SearchStrategy[str]:
    return mostly(st.sampled_from(list(values)), junk_text)


def paths(root: Path, good: str, *bad: str) -> st.SearchStrategy[str]:
    """A good file or folder of `root`, or a bad one, or junk (relative: under the scratch
    cwd)."""
    return mostly(st.just(str(root / good)), st.sampled_from([str(root / n) for n in bad]),
                  junk_text.map(lambda t: t.lstrip("/")))


def some(values) -> st.SearchStrategy[list[str]]:
    return st.lists(choice_of(values), min_size=1, max_size=3)


def printable(token: str) -> str:
    return "".join(ch if ch.isprintable() else "?" for ch in token)


FLAG = None


def options(root: Path) -> dict[str, dict[str, st.SearchStrategy | None]]:
    """Each command's options and a strategy of their values (a list: nargs; None: a flag)."""
    configs = paths(root, "good.toml", "dir.toml", "missing.toml", "bad.toml", "latin1.toml",
                    "wrong.toml", "table.toml", "run/config.toml")
    runs = paths(root, "run", "run-dirconfig", "run-badconfig", "missing", "dir.toml")
    outs = paths(root, "out", "sweep", "dir.toml", "good.toml")
    shapes, sizes, backends = choice_of(SHAPES), choice_of(SIZES), choice_of(BACKEND_CHOICES)
    return {
        "evolve": {"--object": shapes, "--size": sizes, "--seed": int_text,
                   "--generations": int_text, "--population": int_text, "--backend": backends,
                   "--steps": int_text, "--config": configs, "--set": set_items, "--out": outs,
                   "--run-dir": outs, "--resume": FLAG},
        "robustness": {"--run": runs, "--trials": int_text, "--backend": backends,
                       "--seed": int_text, "--scenarios": some(SCENARIOS), "--steps": int_text,
                       "--grasp-trials": mostly(st.sampled_from(["1", "5", "20"]), int_text)},
        "sweep": {"--objects": some(SHAPES), "--sizes": some(SIZES),
                  "--seeds": st.sampled_from(["1", "2", "0", "-1", "1001", "10" * 10])
                  | int_text.filter(lambda t: not t.strip().isdigit() or len(t) > 6),
                  "--generations": int_text, "--population": int_text, "--steps": int_text,
                  "--thesis": FLAG, "--set": set_items, "--config": configs,
                  "--backend": backends, "--robustness": int_text, "--out": outs,
                  "--workers": int_text, "--no-report": FLAG,
                  "--engine": choice_of(["local", "ray"]),
                  "--address": st.sampled_from(["auto", "127.0.0.1:1"]),
                  "--gpus-per-task": float_text, "--cpus-per-task": int_text,
                  "--max-retries": int_text},
        # report_command prints a missing --sweep as it is, so no line break in one here
        "report": {"--sweep": paths(root, "sweep", "missing", "good.toml").map(printable),
                   "--backend": backends},
        "render": {"--run": runs, "--out": outs, "--angle": float_text, "--no-filmstrip": FLAG,
                   "--no-picture": FLAG, "--no-video": FLAG, "--video-out": outs,
                   "--pull": choice_of(["down", "+x", "none", "sideways"]),
                   "--pull-level": float_text, "--fps": float_text, "--max-frames": int_text},
        "export": {"--run": runs},
        "bench": {"--check": FLAG, "--evolve": st.sampled_from(["1:1", "2:3", "0:1", "1", "a:b",
                                                                "1:2:3", "-1:2"]) | junk_text,
                  "--object": shapes, "--size": sizes,
                  "--batches": st.sampled_from(["400", "1,2", "0", "4,-4", ",", "x"]) | junk_text,
                  "--steps": int_text, "--peer": int_text, "--random": int_text,
                  "--peer-threads": st.sampled_from(["1", "1,2", "0", "9999"]) | junk_text,
                  "--backend": choice_of(["auto", "mjx", "warp", "mujoco", "mjx,warp", ","]),
                  "--set": set_items, "--out": outs, "--budget": float_text},
        "reproduce": {"--profile": st.sampled_from(
                          ["default", "thesis", "x=configs/default.toml", "a=b=c", ":",
                           f"d={root / 'dir.toml'}", f"b={root / 'bad.toml'}",
                           "v=configs/default.toml:world.gap_rule=fixed",
                           "v=configs/default.toml:nonsense", "report.md", "../x"]) | junk_text,
                      "--out": outs, "--objects": some(SHAPES), "--sizes": some(SIZES),
                      "--seeds": st.sampled_from(["1", "0", "-2", "5000"]) | junk_text,
                      "--population": int_text, "--generations": int_text, "--steps": int_text,
                      "--fast": configs, "--no-fast": FLAG, "--set": set_items,
                      "--backend": backends, "--workers": int_text, "--report-only": FLAG},
    }


REQUIRED = {"robustness": "--run", "render": "--run", "report": "--sweep", "export": "--run"}
SMALL_GRID = {"sweep": ["--objects", "sphere", "--sizes", "small", "--seeds", "1"],
              "reproduce": ["--objects", "sphere", "--sizes", "small", "--seeds", "1"]}


@st.composite
def command_lines(draw, command: str, root: Path) -> list[str]:
    """`COMMAND OPTION VALUE...`: the command's options in any order, repeated or left out,
    good and bad values, sometimes an unknown option or a stray word between two options.

    argparse prints an unknown option or stray word as it is, so no such word holds a line
    break (cli._Parser.error would need to escape it): a stray word is printable, and so is a
    value that would end up stray (one of nargs='+' after one that starts with '-')."""
    table = options(root)[command]
    groups = [SMALL_GRID[command]] if command in SMALL_GRID and draw(st.booleans()) else []
    names = draw(st.lists(st.sampled_from(sorted(table)), max_size=5))
    if command in REQUIRED and draw(st.integers(0, 9)):
        names.insert(0, REQUIRED[command])
    for name in names:
        values = table[name]
        if values is FLAG:
            groups.append([name])
            continue
        value = draw(values)
        if isinstance(value, list):
            dash = next((i for i, v in enumerate(value) if v.startswith("-")), len(value))
            groups.append([name, *value[:dash], *map(printable, value[dash:])])
        elif draw(st.integers(0, 4)) == 0:
            groups.append([f"{name}={value}"])
        else:
            groups.append([name, value])
    if draw(st.integers(0, 5)) == 0:  # an unknown option or a stray word
        groups.insert(draw(st.integers(0, len(groups))), [draw(
            st.sampled_from(["--nonsense", "--set-x", "-x", "stray", "--objects=box"])
            | junk_text.map(printable))])
    argv = [command, *(t for g in groups for t in g)]
    # an unknown option (a value starting with '-' is one) is echoed too, and so is every
    # word after a '--'
    end = argv.index("--") if "--" in argv else len(argv)
    return [t if i < end and (t.isprintable() or not t.startswith("-")
                              or t.split("=")[0] in table)
            else printable(t) for i, t in enumerate(argv) if not is_help(t)]


@pytest.mark.parametrize("command", sorted(options(Path("/"))))
def test_any_command_line_runs_or_gives_one_line(patched, command):
    seen = set()

    @settings(FUZZ, max_examples=80)
    @given(argv=command_lines(command, patched))
    def fuzz(argv):
        seen.add(check_outcome(argv)[0])

    fuzz()
    assert "validated" in seen, seen  # some were valid, and got through to their work


# ------------------------------------------------------------ the cases of the issue


def file_problems(root: Path) -> list[tuple[Path, list[str]]]:
    return [
        (root / "dir.toml", ["dir.toml: is a directory, expected a TOML config file"]),
        (root / "missing.toml", ["missing.toml does not exist"]),
        (root / "bad.toml", ["bad.toml: not valid TOML", "line"]),
        (root / "latin1.toml", ["latin1.toml: not UTF-8 text", "0xe9", "line 2"]),
        (root / "table.toml", ["ga = 3: expected a [ga] table"]),
        (root / "wrong.toml", ["physics.iterations = 'many': expected an integer"]),
    ]


@pytest.mark.parametrize("case", range(6))
def test_a_bad_config_file_is_one_line_naming_it(patched, case):
    path, words = file_problems(patched)[case]
    with pytest.raises(ConfigError) as err:
        load_config(path)
    assert all(w in one_line(str(err.value)) for w in words), str(err.value)
    for argv in (["evolve", "--config", str(path)],
                 ["sweep", "--config", str(path), "--seeds", "1"],
                 ["reproduce", "--fast", str(path), "--seeds", "1"],
                 ["reproduce", "--profile", f"p={path}", "--seeds", "1"]):
        kind, line = check_outcome(argv)
        assert kind == "returned" and all(w in line for w in words), (argv, line)


def test_an_unreadable_config_file_is_one_line_naming_it(patched, monkeypatch):
    path = patched / "good.toml"
    real = Path.read_bytes

    def denied(self):
        if self == path:  # chmod 0 does not stop root, so the refusal is simulated
            raise PermissionError(13, "Permission denied", str(self))
        return real(self)

    monkeypatch.setattr(Path, "read_bytes", denied)
    kind, line = check_outcome(["evolve", "--config", str(path)])
    assert kind == "returned" and "good.toml: permission denied" in line, line


def test_a_run_directory_with_a_broken_config_is_one_line(patched):
    for name, words in (("run-dirconfig", "is a directory"), ("run-badconfig", "not valid TOML")):
        for command in ("robustness", "render"):
            kind, line = check_outcome([command, "--run", str(patched / name)])
            assert kind == "returned" and words in line and "config.toml" in line, line


EXTREME = [  # (argv, words of the one line; None: valid, it goes on to its work)
    (["evolve", "--population", "2", "--set", "ga.elite_fraction=0.5", "--generations", "1",
      "--steps", "1"], None),
    (["evolve", "--population", "1"], ["ga.population_size = 1", ">= 2"]),
    (["evolve", "--population", "1000000"], None),
    (["evolve", "--population", "2147483640", "--generations", "2147483647",
      "--steps", "2147483647"], None),
    (["evolve", "--population", "2147483648"], ["ga.population_size", "<= 2147483647"]),
    (["evolve", "--steps", "0"], ["world.num_steps = 0", ">= 1"]),
    (["evolve", "--steps", HUGE_INT_TEXT], ["world.num_steps", "<= 2147483647"]),
    (["evolve", "--seed", str(SEED_MAX)], None),
    (["evolve", "--seed", str(SEED_MAX + 1)], ["run.seed = 4294967296", "<= 4294967295"]),
    (["evolve", "--generations", "1e9"], None),
    (["evolve", "--generations", "1e400"], ["ga.num_generations = '1e400'", "integer"]),
    (["evolve", "--set", "world.timestep=nan"], ["world.timestep = 'nan'", "finite number"]),
    (["evolve", "--set", "object.angles=0,inf"], ["object.angles = 'inf'", "finite number"]),
    (["evolve", "--set", "run.out_dir=a\x00b"], ["run.out_dir", "NUL"]),
    (["evolve", "--out", "\udcff"], ["run.out_dir", "UTF-8"]),
    (["evolve", "--set", "a\nb.c=1"], ["'a\\nb.c': unknown setting"]),
    (["sweep", "--seeds", "1000", "--objects", "sphere", "--sizes", "small"], None),
    (["sweep", "--seeds", "1000000"], ["seeds = 1000000", "1..1000"]),
    (["reproduce", "--seeds", "1000000"], ["seeds = 1000000", "1..1000"]),
    (["bench", "--steps", "1", "--peer", "0"], None),
    (["bench", "--evolve", "1:1", "--set", "ga.population_size=1000000"], None),
    (["robustness", "--run", "RUN", "--trials", "1", "--steps", "1"], None),
]


@pytest.mark.parametrize(("argv", "words"), EXTREME, ids=[" ".join(a)[:60] for a, _ in EXTREME])
def test_extreme_budgets_pass_or_give_one_line(patched, argv, words):
    argv = [str(patched / "run") if a == "RUN" else a for a in argv]
    kind, line = check_outcome(argv)
    if words is None:
        assert kind == "validated", line
    else:
        assert kind != "validated" and all(w in line for w in words), line
