"""Generated bad input (hypothesis): command lines, user config directories, ``reset(options={"scenario": ...})``.

The bulk of the command lines goes through :func:`uavexp.cli.check_command_line`
in-process, the check every console script runs before Hydra starts; a fixed
sample runs as real console scripts. A rejected command line exits with status
2 and one line naming the key, without a traceback, a run, or an output folder.
The env rejects a bad scenario with a ValueError naming the field, and with
nothing else.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import math
import tempfile
import time
import typing
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from conftest import make_env, scenario
from hypothesis import HealthCheck, Phase, assume, given, settings
from hypothesis import strategies as st
from omegaconf._utils import get_yaml_loader
from runner_helpers import run_cli, runs_of, uri_of

from uavexp import tracking
from uavexp.agents import registry
from uavexp.cli import check_command_line
from uavexp.config import ExperimentConfig
from uavexp.sim.fields import Spec, specs
from uavexp.sim.world import ALL_SCENARIO_KEYS, SCENARIO_KEYS


def fuzz(examples: int) -> settings:
    """``examples`` generated inputs, however slow each; no shrinking (minutes here): a failure shows as found."""
    return settings(
        max_examples=examples,
        deadline=None,
        phases=[Phase.explicit, Phase.reuse, Phase.generate],
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
    )


# ------------------------------------------------------------------------------------ the config keys
def declared() -> dict[str, Spec]:
    """Every declared config field (:mod:`uavexp.sim.fields`) by its key: a new field is fuzzed as it is added."""
    hints = typing.get_type_hints(ExperimentConfig)
    out = dict(specs(ExperimentConfig))  # the top level: seed
    for f in dataclasses.fields(ExperimentConfig):
        if dataclasses.is_dataclass(hints[f.name]):
            out.update({f"{f.name}.{k}": v for k, v in specs(hints[f.name]).items()})
    return out


SPECS = declared()
#: Integer keys and their lowest valid value.
INT_KEYS = {k: s.lowest for k, s in SPECS.items() if s.kind == "integer"}
#: Number keys (their bounds in SPECS).
NUMBER_KEYS = sorted(k for k, s in SPECS.items() if s.kind == "number")
BOOL_KEYS = sorted(k for k, s in SPECS.items() if s.kind == "flag")
CHOICE_KEYS = {
    **{k: s.choices for k, s in SPECS.items() if s.kind == "choice"},
    "algo.name": tuple(registry.ALGOS),
    "policy": ("random", "heuristic", "oracle"),
}
LIST_KEYS = ["eval.obstacles", "train.obstacles"]
#: Keys where null is valid.
OPTIONAL = {k for k, s in SPECS.items() if s.optional} | {"train.obstacles", "policy"}
GROUPS = ("world", "energy", "reward", "selector", "algo", "train", "eval", "tracking")
STRUCTURED = ("world", "energy", "selector", "train", "eval", "tracking")
#: Words Hydra or OmegaConf read as something other than a string.
SPECIAL_WORDS = {"true", "false", "null", "inf", "nan", "yes", "no", "on", "off", "y", "n", "infinity"}

words = st.from_regex(r"[A-Za-z][A-Za-z0-9_]{0,11}", fullmatch=True).filter(lambda w: w.lower() not in SPECIAL_WORDS)
#: Names no config uses.
new_names = st.from_regex(r"zz[a-z0-9_]{0,10}", fullmatch=True)
fractions = st.floats(allow_nan=False, allow_infinity=False).filter(lambda f: not f.is_integer())
nonfinite = st.sampled_from(["nan", "inf", "-inf"])
containers = st.sampled_from(["[1,2]", "[]", "{a:1}", "{}", "[[0]]", "[a,b]"])


@pytest.fixture(scope="module")
def store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The SQLite file every in-process command line points at: it must never come into being."""
    return tmp_path_factory.mktemp("fuzz-store") / "mlflow.db"


def rejects(store: Path, argv: list[str], *named: str, prog: str = "uavexp-train") -> str:
    """``argv`` fails the pre-check: exit status 2, one line, every string of ``named`` in it, no store."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err), pytest.raises(SystemExit) as exited:
        check_command_line(prog, "config", [*argv, f"tracking.uri=sqlite:///{store}"])
    assert exited.value.code == 2, (argv, err.getvalue())
    lines = [line for line in err.getvalue().splitlines() if line.strip()]
    assert len(lines) == 1, (argv, err.getvalue())
    assert lines[0].startswith(f"{prog}: error: ") and "Traceback" not in lines[0]
    for name in named:
        assert name in lines[0], (argv, name, lines[0])
    assert not store.exists()
    return lines[0]


# ------------------------------------------------------------------------------------ command lines
@st.composite
def wrong_types(draw: st.DrawFn) -> tuple[str, str]:
    """(key, value): a value of the wrong type for the key."""
    kind = draw(st.sampled_from(["int", "number", "bool", "choice", "list"]))
    if kind == "int":
        key = draw(st.sampled_from(sorted(INT_KEYS)))
        value = draw(st.one_of(words, fractions.map(repr), st.sampled_from(["true", "false"]), containers))
    elif kind == "number":
        key = draw(st.sampled_from(NUMBER_KEYS))
        value = draw(st.one_of(words, st.sampled_from(["true", "false"]), containers))
    elif kind == "bool":
        key = draw(st.sampled_from(BOOL_KEYS))
        value = draw(st.one_of(words, fractions.map(repr), containers))
    elif kind == "choice":
        key = draw(st.sampled_from(sorted(CHOICE_KEYS)))
        value = draw(st.sampled_from(["[1,2]", "[]", "{a:1}", "{}", "[ppo]"]))
    else:
        key = draw(st.sampled_from(LIST_KEYS))
        element = st.one_of(words, fractions.map(repr), st.sampled_from(["true", "[1]", "{a:1}"]))
        value = draw(
            st.one_of(
                words,
                st.integers(0, 9).map(str),
                st.sampled_from(["{a:1}", "{}"]),
                st.lists(element, min_size=1, max_size=3).map(lambda xs: f"[{','.join(xs)}]"),
            )
        )
    if key not in OPTIONAL and draw(st.integers(0, 9)) == 0:
        value = "null"
    return key, value


@st.composite
def out_of_range(draw: st.DrawFn) -> tuple[str, str]:
    """(key, value): a value of the right type outside the valid range."""
    kind = draw(st.sampled_from(["int", "number", "choice", "list", "too_many"]))
    if kind == "int":
        key = draw(st.sampled_from(sorted(INT_KEYS)))
        return key, str(draw(st.integers(min_value=-(10**30), max_value=INT_KEYS[key] - 1)))
    if kind == "number":  # below its lower bound (at it, where that is excluded), above its upper one, or not finite
        key = draw(st.sampled_from(NUMBER_KEYS))
        spec, finite = SPECS[key], {"allow_nan": False, "allow_infinity": False}
        outside = [nonfinite]
        if spec.low is not None:
            outside.append(st.floats(max_value=spec.low, exclude_max=not spec.open_low, **finite).map(repr))
        if spec.high is not None:
            outside.append(st.floats(min_value=spec.high, exclude_min=True, **finite).map(repr))
        return key, draw(st.one_of(outside))
    if kind == "choice":
        key = draw(st.sampled_from(sorted(CHOICE_KEYS)))
        return key, draw(words.filter(lambda w: w not in CHOICE_KEYS[key]))
    if kind == "list":
        key = draw(st.sampled_from(LIST_KEYS))
        good = st.integers(0, 10).map(str)
        bad = st.integers(max_value=-1).map(str)
        items = [*draw(st.lists(good, max_size=3)), draw(bad)]
        items = draw(st.permutations(items))
        return key, f"[{','.join(items)}]" if draw(st.integers(0, 4)) else "[]"
    # more obstacles than fit in the default 1 km world (at most 750)
    key = draw(st.sampled_from(["world.n_obstacles", "eval.obstacles", "train.obstacles"]))
    n = draw(st.integers(751, 10**9))
    return key, str(n) if key == "world.n_obstacles" else f"[{n}]"


@pytest.mark.e2e
@fuzz(25)
@given(case=wrong_types())
def test_a_value_of_the_wrong_type_is_rejected_naming_the_key(store, case):
    key, value = case
    rejects(store, [f"{key}={value}"], key)


@pytest.mark.e2e
@fuzz(25)
@given(case=out_of_range())
def test_a_value_out_of_range_is_rejected_naming_the_key(store, case):
    key, value = case
    rejects(store, [f"{key}={value}"], key)


@pytest.mark.e2e
@fuzz(20)
@given(
    where=st.sampled_from(["group", "top", "terms", "kwargs", "deep"]),
    group=st.sampled_from(STRUCTURED),
    name=new_names,
    plus=st.booleans(),
    value=st.one_of(st.integers(-5, 5).map(str), words),
)
def test_an_unknown_key_is_rejected_naming_it(store, where, group, name, plus, value):
    key = {
        "group": f"{group}.{name}",
        "top": name,
        "terms": f"reward.terms.{name}",
        "kwargs": f"algo.kwargs.{name}",
        "deep": f"{group}.{name}.x",
    }[where]
    rejects(store, [f"{'+' if plus else ''}{key}={value}"], name)


@fuzz(15)
@given(group=st.sampled_from([*GROUPS, "experiment"]), option=new_names)
def test_an_unknown_group_option_is_rejected_naming_group_and_option(store, group, option):
    plus = "+" if group == "experiment" else ""
    rejects(store, [f"{plus}{group}={option}"], f"{group}/{option}")


#: Keys of a sweep, with a valid value and bad ones.
SWEEPABLE = {
    "train.timesteps": ("5", words | st.integers(max_value=0).map(str)),
    "eval.episodes": ("3", words | st.integers(max_value=0).map(str) | fractions.map(repr)),
    "world.n_obstacles": ("3", words | st.integers(max_value=-1).map(str) | st.integers(751, 10**6).map(str)),
    "seed": ("1", words | st.integers(max_value=-1).map(str)),
    "world.observation": ("paper", words.filter(lambda w: w not in CHOICE_KEYS["world.observation"])),
    "eval.deterministic": ("false", words | fractions.map(repr)),
    "selector.delta": ("0.2", words | st.floats(max_value=-1e-9, allow_nan=False).map(repr) | nonfinite),
    "reward.progress_gamma": ("0.9", words | st.floats(min_value=1.0, exclude_min=True).map(repr)),
}


@st.composite
def sweeps(draw: st.DrawFn) -> tuple[str, str]:
    key = draw(st.sampled_from(sorted(SWEEPABLE)))
    good, bad = SWEEPABLE[key]
    values = [good] * draw(st.integers(1, 3))
    values.insert(draw(st.integers(0, len(values))), draw(bad))
    return key, ",".join(values)


@pytest.mark.e2e
@fuzz(8)
@given(case=sweeps())
def test_every_job_of_a_sweep_is_checked(store, case):
    """The bad value in one job of ``-m`` only: still rejected before anything runs."""
    key, values = case
    rejects(store, ["-m", "eval.trajectories=0,1", f"{key}={values}"], key)


@fuzz(15)
@given(
    key=st.sampled_from(["train.timesteps", "world.size_m", "eval.obstacles", "seed", "tracking.experiment"]),
    value=st.sampled_from(["[1,", "{a:", "'abc", '"abc', "a=b", "=1", "${", "[1]]", "{a:1}}", "(1", "a b"])
    | st.text(alphabet="[]{}()=,'\"$:\\ ", min_size=1, max_size=6),
)
def test_a_value_that_breaks_the_override_grammar_is_rejected_naming_the_key(store, key, value):
    from hydra.core.override_parser.overrides_parser import OverridesParser

    try:
        OverridesParser.create().parse_overrides([f"{key}={value}"])
    except Exception:
        pass
    else:
        assume(False)  # parses: not this test's input
    rejects(store, [f"{key}={value}"], key)


# --------------------------------------------------------------------------- user config directories
def _yaml_fails(text: str) -> bool:
    try:
        yaml.load(text, Loader=get_yaml_loader())
    except yaml.YAMLError:
        return True
    return False


ident = st.from_regex(r"[a-z][a-z_]{0,8}", fullmatch=True)
scalar = st.one_of(st.integers(-9, 99).map(str), ident)
BROKEN = [
    "{k}: [{v}, {v2}",  # unclosed flow sequence
    "{k}: {{{k2}: {v}",  # unclosed flow mapping
    '{k}: "{v}',  # unterminated quote
    "{k}: {v}\n  {k2}: {v2}",  # a mapping inside a scalar
    "{k}:\n\t{k2}: {v}",  # tab indentation
    "- {v}\n{k}: {v2}",  # a sequence, then a mapping
    "{k}: @{v}",  # a reserved indicator
    "{k}: *{k2}",  # an undefined alias
    "{k}: {v}\n{k}: {v2}",  # a duplicate key
    "{k}: {k2}: {v}",  # two colons
    "{k}: !!binary {v}!",  # bad base64
    "%YAML 9.{v2}\n---\n{k}: {v}",  # an unknown YAML version
]


@st.composite
def malformed_yaml(draw: st.DrawFn) -> str:
    good = draw(st.lists(st.tuples(ident, scalar), max_size=3, unique_by=lambda kv: kv[0]))
    k, k2 = draw(ident), draw(ident)
    assume(k != k2)
    v, v2 = draw(st.integers(0, 99)), draw(st.integers(0, 99))
    broken = draw(st.sampled_from(BROKEN)).format(k=k, k2=k2, v=v, v2=v2)
    lines = [f"{a}: {b}" for a, b in good if a not in (k, k2)]
    lines.insert(draw(st.integers(0, len(lines))), broken)
    text = "\n".join(lines) + "\n"
    assume(_yaml_fails(text))
    return text


@pytest.mark.e2e
@fuzz(20)
@given(group=st.sampled_from(GROUPS), option=new_names, text=malformed_yaml(), multirun=st.booleans())
def test_malformed_yaml_in_a_user_config_dir_is_rejected_naming_the_file(store, group, option, text, multirun):
    with tempfile.TemporaryDirectory() as d:
        (Path(d) / group).mkdir()
        (Path(d) / group / f"{option}.yaml").write_text(text)
        argv = ["--config-dir", d, f"{group}={option}", *(["-m", "seed=0,1"] if multirun else [])]
        rejects(store, argv, f"{group}/{option}.yaml")


yaml_words = words.filter(lambda w: w.lower() not in {"yes", "no", "on", "off", "y", "n", "true", "false", "null"})
#: (group, key) in a user's config file, and bad YAML values for it.
BAD_IN_FILE = {
    ("world", "n_obstacles"): yaml_words | st.integers(max_value=-1).map(str) | st.sampled_from(["[1, 2]", "1.5"]),
    ("world", "size_m"): yaml_words | st.floats(max_value=0.0, allow_nan=False).map(repr) | st.just("{a: 1}"),
    ("world", "n_rays"): yaml_words | st.integers(max_value=0).map(str) | st.just("2.5"),
    ("train", "timesteps"): yaml_words | st.integers(max_value=0).map(str) | st.just("[]"),
    ("eval", "obstacles"): st.sampled_from(["5", "[a]", "[-1]", "[]", "[1.5]"]),  # {a: 1}: see the xfail below
    ("energy", "battery_preset"): yaml_words.filter(lambda w: w not in CHOICE_KEYS["energy.battery_preset"]),
    ("selector", "delta"): yaml_words | st.floats(max_value=-1e-9, allow_nan=False).map(repr),
}


@st.composite
def bad_config_files(draw: st.DrawFn) -> tuple[str, str, str]:
    """(group, the key the error must name, file text): valid YAML, a bad value or an unknown key."""
    group, key = draw(st.sampled_from(sorted(BAD_IN_FILE)))
    if draw(st.integers(0, 3)) == 0:
        key = draw(new_names)
        value = draw(st.integers(0, 9).map(str) | yaml_words)
    else:
        value = draw(BAD_IN_FILE[(group, key)])
    return group, key, f"{key}: {value}\n"


@pytest.mark.e2e
@fuzz(12)
@given(case=bad_config_files(), option=new_names)
def test_bad_values_in_a_user_config_file_are_rejected_naming_the_key(store, case, option):
    group, key, text = case
    with tempfile.TemporaryDirectory() as d:
        (Path(d) / group).mkdir()
        (Path(d) / group / f"{option}.yaml").write_text(text)
        rejects(store, ["--config-dir", d, f"{group}={option}"], key)


@pytest.mark.xfail(strict=True, reason="OmegaConf's 'Cannot merge DictConfig with ListConfig' names no key")
def test_a_mapping_for_a_list_in_a_user_config_file_is_rejected_naming_the_key(store, tmp_path):
    (tmp_path / "eval").mkdir()
    (tmp_path / "eval" / "mine.yaml").write_text("obstacles: {a: 1}\n")
    line = rejects(store, ["--config-dir", str(tmp_path), "eval=mine"], "eval/mine")  # the file is named
    assert "obstacles" in line


@pytest.mark.e2e
@fuzz(8)
@given(
    uri=st.one_of(
        st.builds(lambda p: f"file://{p}", st.sampled_from(["/tmp/x", "/tmp/mlruns", "", "/"])),
        st.builds(lambda p: f"file:{p}", st.sampled_from(["./mlruns", "mlruns", "/tmp/y"])),
        words.map(lambda w: f"{w}://host"),
        st.sampled_from(["5", "mlruns", "./mlruns", "/tmp/mlruns", "''"]),
    ),
    prog=st.sampled_from(["uavexp-train", "uavexp-eval"]),
)
def test_a_store_mlflow_refuses_is_rejected_naming_tracking_uri(uri, prog):
    assume(not uri.startswith(("http://", "https://", "sqlite://", "postgresql", "mysql", "databricks")))
    err = io.StringIO()
    with contextlib.redirect_stderr(err), pytest.raises(SystemExit) as exited:
        check_command_line(prog, "config", ["policy=heuristic", f"tracking.uri={uri}"])
    assert exited.value.code == 2
    (line,) = [line for line in err.getvalue().splitlines() if line.strip()]
    assert line.startswith(f"{prog}: error: invalid tracking.uri=") and "Traceback" not in line


@pytest.mark.e2e
def test_valid_command_lines_pass_the_check(tmp_path, store):
    """The control: the checks above reject bad input, not every input."""
    (tmp_path / "world").mkdir()
    (tmp_path / "world" / "mine.yaml").write_text("n_obstacles: 3\nsize_m: 500.0\n")
    for argv in (
        [],
        ["train.timesteps=5", "world.size_m=300.5", "eval.obstacles=[0,1]", "selector.latch=false"],
        ["--config-dir", str(tmp_path), "world=mine", "eval.obstacles=[0,3]"],
        [f"--config-dir={tmp_path}", "world=mine"],
        ["-m", "seed=0,1", "reward=paper,shaped", "hydra/launcher=joblib"],
        ["+experiment=paper_table2"],
        ["policy=heuristic", "algo.kwargs.n_steps=64"],
    ):
        err = io.StringIO()
        with contextlib.redirect_stderr(err):
            check_command_line("uavexp-train", "config", [*argv, f"tracking.uri=sqlite:///{store}"])
        assert err.getvalue() == "", (argv, err.getvalue())


def test_file_store_is_refused_unless_mlflow_is_told_to_allow_it(tmp_path, monkeypatch):
    uri = (tmp_path / "mlruns").as_uri()
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("MLFLOW_ALLOW_FILE_STORE", raising=False)
    for u in (uri, "file:./mlruns", str(tmp_path / "mlruns")):
        with pytest.raises(ValueError, match=r"invalid tracking\.uri=.*sqlite:///.*http://127\.0\.0\.1"):
            tracking.connect(u)
    assert not (tmp_path / "mlruns").exists()
    monkeypatch.setenv("MLFLOW_ALLOW_FILE_STORE", "true")
    assert tracking.check_uri(uri) == uri  # MLflow's own switch still works
    assert tracking.check_uri(uri_of(tmp_path)) == uri_of(tmp_path)
    assert tracking.check_uri("databricks") == "databricks"  # a name, not a path


def test_a_sqlite_uri_that_is_no_database_fails_in_seconds(tmp_path):
    """A folder or a text file where the database should be: MLflow itself retries for minutes."""
    (tmp_path / "folder.db").mkdir()
    (tmp_path / "notes.db").write_text("not a database\n")
    for name, what in (("folder.db", "is not a file"), ("notes.db", "is not a SQLite database")):
        t0 = time.time()
        with pytest.raises(ValueError, match=f"invalid tracking.uri=.*{name}.*{what}"):
            tracking.connect(f"sqlite:///{tmp_path / name}")
        assert time.time() - t0 < 60  # not MLflow's minutes of retries (a bound far from any machine's speed)
    assert (tmp_path / "notes.db").read_text() == "not a database\n"


# --------------------------------------------------------------------------- real console scripts
def _broken_config_dir(root: Path) -> Path:
    d = root / "userconf"
    (d / "world").mkdir(parents=True)
    (d / "world" / "broken.yaml").write_text("n_obstacles: [1,\nsize_m: 500\n")
    return d


#: (script, arguments, what the line must name); {confdir} is a user config dir with a malformed world/broken.yaml.
SAMPLE = {
    "wrong-type": ("uavexp-train", ["train.timesteps=lots"], "train.timesteps"),
    "out-of-range": ("uavexp-train", ["world.n_obstacles=-3"], "world.n_obstacles"),
    "unknown-key": ("uavexp-train", ["train.zzbogus=1"], "zzbogus"),
    "unknown-appended-key": ("uavexp-eval", ["+eval.zzbogus=1", "policy=random"], "zzbogus"),
    "unknown-option": ("uavexp-train", ["world=zzbogus"], "world/zzbogus"),
    "unknown-term": ("uavexp-train", ["reward.terms.zzterm=1"], "zzterm"),
    "grammar": ("uavexp-eval", ["policy=random", "eval.episodes=[1,"], "eval.episodes"),
    "malformed-yaml": ("uavexp-train", ["--config-dir", "{confdir}", "world=broken"], "world/broken.yaml"),
    "sweep-job": ("uavexp-train", ["-m", "seed=0,1", "eval.episodes=5,0"], "eval.episodes"),
    "file-store": ("uavexp-eval", ["policy=heuristic", "tracking.uri=file:///tmp/uavexp-fuzz-x"], "tracking.uri"),
}


@pytest.fixture(scope="module")
def sample_runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[Path, Any]]:
    """Every SAMPLE command line run once, three at a time, each in its own directory with its own store."""

    dirs = {name: tmp_path_factory.mktemp(name) for name in SAMPLE}

    def one(name: str) -> tuple[Path, Any]:
        prog, args, _ = SAMPLE[name]
        cwd = dirs[name]
        if "{confdir}" in args:
            args = [str(_broken_config_dir(cwd)) if a == "{confdir}" else a for a in args]
        if not any(a.startswith("tracking.uri=") for a in args):
            args = [*args, f"tracking.uri={uri_of(cwd, fresh=True)}"]
        return cwd, run_cli(prog, args, cwd, timeout=120)

    with ThreadPoolExecutor(max_workers=3) as pool:
        return dict(zip(SAMPLE, pool.map(one, SAMPLE)))


#: The tests of ``sample_runs`` go to one worker of ``--dist loadgroup``: the ten command lines run once.
SAMPLE_RUNS_ONCE = pytest.mark.xdist_group("fuzz_sample_runs")


@pytest.mark.e2e
@SAMPLE_RUNS_ONCE
@pytest.mark.parametrize("name", list(SAMPLE))
def test_bad_command_lines_fail_in_one_line_before_anything_runs(sample_runs, name):
    cwd, proc = sample_runs[name]
    prog, _, key = SAMPLE[name]
    assert proc.returncode == 2, proc.stderr[-2000:]
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith(f"{prog}: error: ") and key in lines[0]
    assert "Traceback" not in proc.stderr and proc.stdout == ""
    assert not (cwd / "mlflow.db").exists() or runs_of(uri_of(cwd, fresh=True)) == []
    assert not (cwd / "outputs").exists()  # Hydra never started a job


@pytest.mark.e2e
@SAMPLE_RUNS_ONCE
def test_eval_with_a_file_store_uri_says_what_would_be_valid(sample_runs):
    """``uavexp-eval policy=heuristic tracking.uri=file:///...`` once died with MLflow's traceback."""
    _, proc = sample_runs["file-store"]
    line = proc.stderr.strip()
    assert proc.returncode == 2 and "\n" not in line and "Traceback" not in proc.stderr
    assert "invalid tracking.uri='file:///tmp/uavexp-fuzz-x'" in line
    assert "sqlite:///" in line and "http://127.0.0.1:" in line and "MLFLOW_ALLOW_FILE_STORE" in line
    assert not Path("/tmp/uavexp-fuzz-x").exists()


# --------------------------------------------------------------------------- env.reset(scenario=...)
WORLD_SIZE, H_MAX = 1000.0, 160.0
POINTS = ("start", "target", "charging_station")


@pytest.fixture(scope="module")
def env():
    e = make_env()
    assert (e.config.world.size_m, e.config.world.h_min_m, e.config.world.h_max_m) == (WORLD_SIZE, 0.0, H_MAX)
    yield e
    e.close()


finite = st.floats(allow_nan=False, allow_infinity=False)
json_like = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=5),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=3), inner, max_size=3),
    max_leaves=8,
)
not_a_number = st.one_of(
    st.none(),
    st.text(max_size=4).filter(lambda s: not _is_number(s)),
    st.dictionaries(st.text(max_size=2), st.integers(), max_size=2),
    st.lists(st.integers(), min_size=2, max_size=2),
    st.builds(object),
)


def _is_number(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def _outside(draw: st.DrawFn) -> list[float]:
    p = [draw(st.floats(0, WORLD_SIZE)), draw(st.floats(0, WORLD_SIZE)), draw(st.floats(0, H_MAX))]
    axis = draw(st.integers(0, 2))
    hi = WORLD_SIZE if axis < 2 else H_MAX
    p[axis] = draw(st.floats(max_value=-1e-6, allow_nan=False) | st.floats(min_value=hi + 1e-6, allow_nan=False))
    return p


@st.composite
def bad_points(draw: st.DrawFn) -> Any:
    kind = draw(st.sampled_from(["type", "shape", "element", "nonfinite", "outside", "array"]))
    if kind == "type":
        return draw(st.one_of(st.none(), st.text(max_size=6), st.dictionaries(st.text(max_size=2), finite), finite))
    if kind == "shape":
        n = draw(st.integers(0, 6).filter(lambda n: n != 3))
        return draw(st.lists(finite, min_size=n, max_size=n))
    if kind == "element":
        p = draw(st.lists(st.floats(0, 100), min_size=3, max_size=3))
        p[draw(st.integers(0, 2))] = draw(not_a_number)
        return p
    if kind == "nonfinite":
        p = draw(st.lists(st.floats(0, 100), min_size=3, max_size=3))
        p[draw(st.integers(0, 2))] = draw(st.sampled_from([math.nan, math.inf, -math.inf, 10**400]))
        return p
    if kind == "array":
        return np.asarray(draw(st.lists(finite, min_size=3, max_size=3))).reshape(
            draw(st.sampled_from([(1, 3), (3, 1)]))
        )
    return _outside(draw)


@st.composite
def bad_obstacles(draw: st.DrawFn) -> Any:
    kind = draw(st.sampled_from(["type", "row_type", "row_shape", "nonfinite", "size", "footprint"]))
    if kind == "type":
        return draw(
            st.one_of(
                st.text(max_size=5),
                st.binary(max_size=5),
                finite,
                st.booleans(),
                st.dictionaries(st.text(max_size=2), finite),
            )
        )
    good = [10.0, 10.0, 20.0, 20.0, 30.0]
    if kind == "row_type":
        row = draw(st.one_of(not_a_number, st.text(max_size=3)))
    elif kind == "row_shape":
        n = draw(st.integers(0, 8).filter(lambda n: n != 5))
        row = draw(st.lists(st.floats(1, 50), min_size=n, max_size=n))
    elif kind == "nonfinite":
        row = list(good)
        row[draw(st.integers(0, 4))] = draw(st.sampled_from([math.nan, math.inf, -math.inf]))
    elif kind == "size":
        row = list(good)
        row[draw(st.integers(2, 4))] = draw(st.floats(max_value=0.0, allow_nan=False, allow_infinity=False))
    else:
        x, y = draw(st.floats(-500, 1500)), draw(st.floats(-500, 1500))
        lx, wy = draw(st.floats(1, 500)), draw(st.floats(1, 500))
        assume(x < 0 or y < 0 or x + lx > WORLD_SIZE or y + wy > WORLD_SIZE)
        row = [x, y, lx, wy, 30.0]
    rows = [list(good)] * draw(st.integers(0, 2))
    rows.insert(draw(st.integers(0, len(rows))), row)
    return rows


@st.composite
def bad_scenarios(draw: st.DrawFn) -> tuple[Any, str]:
    """(spec, the field the error must name): a valid scenario with exactly one thing wrong."""
    spec = scenario()
    kind = draw(st.sampled_from(["not_a_dict", "unknown", "missing", "point", "inside", "obstacles", "battery"]))
    if kind == "not_a_dict":
        value = draw(
            st.one_of(st.lists(st.integers(), max_size=3), st.text(max_size=5), st.integers(), finite, st.booleans())
        )
        assume(value is not None)
        return value, "scenario="
    if kind == "unknown":
        key = draw(
            st.one_of(st.text(max_size=8), st.integers(), st.tuples(st.integers())).filter(
                lambda k: k not in ALL_SCENARIO_KEYS
            )
        )
        spec[key] = draw(json_like)
        return spec, f"scenario.{key}"
    if kind == "missing":
        key = draw(st.sampled_from(SCENARIO_KEYS))
        del spec[key]
        return spec, f"scenario.{key}"
    if kind in ("point", "inside"):
        key = draw(st.sampled_from(POINTS))
        if kind == "point":
            spec[key] = draw(bad_points())
        else:  # a box around the point
            x, y, z = spec[key]
            a, b, c, d = (draw(st.floats(0.5, 50)) for _ in range(4))
            spec["obstacles"] = [[x - a, y - b, a + c, b + d, z + draw(st.floats(0.5, 50))]]
        return spec, f"scenario.{key}"
    if kind == "obstacles":
        spec["obstacles"] = draw(bad_obstacles())
        return spec, "scenario.obstacles"
    spec["battery"] = draw(
        st.one_of(
            st.booleans(),
            st.none(),
            st.text(max_size=4),
            st.lists(st.floats(0, 1), max_size=2),
            st.floats(max_value=-1e-300),
            st.floats(min_value=1.0, exclude_min=True),
            st.sampled_from([math.nan, math.inf, -math.inf, 10**400, -1, 2, np.float64(1.5), np.array([0.5])]),
        )
    )
    return spec, "scenario.battery"


@fuzz(300)
@given(case=bad_scenarios())
def test_a_bad_scenario_is_a_value_error_naming_the_field(env, case):
    spec, field = case
    with pytest.raises(ValueError) as e:  # any other exception fails the test
        env.reset(options={"scenario": spec})
    assert field in str(e.value), (field, str(e.value))
    # the env is still usable
    obs, _ = env.reset(options={"scenario": scenario()})
    assert np.all(np.isfinite(obs))


@fuzz(300)
@given(
    fields=st.dictionaries(
        st.sampled_from(SCENARIO_KEYS) | st.text(max_size=4),
        json_like | st.builds(np.asarray, st.lists(st.floats(), max_size=6)),
        max_size=6,
    ),
    keep=st.sets(st.sampled_from(SCENARIO_KEYS)),
    extra_option=st.booleans(),
)
def test_garbage_scenarios_raise_value_error_or_nothing(env, fields, keep, extra_option):
    spec = {k: v for k, v in scenario().items() if k in keep}
    spec.update(fields)
    options = {"scenario": spec, **({"zz": 1} if extra_option else {})}
    try:
        obs, _ = env.reset(options=options)
    except ValueError as e:
        if extra_option:
            assert "zz" in str(e), str(e)
        else:  # names one of its fields, or one it lacks
            assert any(f"scenario.{k}" in str(e) for k in [*spec, *SCENARIO_KEYS]), str(e)
    else:
        assert not extra_option
        assert np.all(np.isfinite(obs))


@pytest.mark.parametrize(
    ("field", "value"),
    [("start", ["500", "500", "80"]), ("target", [True, 900.0, 80.0]), ("obstacles", [["10", 10, 20, 20, 30]])],
)
def test_numbers_given_as_strings_or_booleans_are_rejected(env, field, value):
    with pytest.raises(ValueError, match=f"scenario.{field}"):
        env.reset(options={"scenario": scenario(**{field: value})})


#: Text fields no declaration can bound: names, URIs, ids, free text; and the algorithm's (the registry checks it).
FREE_TEXT = {
    "tracking.uri",
    "tracking.experiment",
    "tracking.run_name",
    "tracking.parent_run",
    "tracking.description",
    "train.leave_out",  # a family of train.worlds, checked against that mapping
    "algo.name",
    "algo.policy",
    "model",
    "run",
    "policy",
    "resume",
}


def test_every_scalar_config_field_is_declared_and_so_fuzzed():
    """A new number, integer, flag or choice field of any group is in SPECS, hence in the generated inputs above,
    only by its declaration (:mod:`uavexp.sim.fields`); nothing here lists it."""
    hints = typing.get_type_hints(ExperimentConfig)
    scalars = {int, float, bool, str, int | None, float | None, str | None}
    fields = {f.name: hints[f.name] for f in dataclasses.fields(ExperimentConfig)}
    for name, cls in list(fields.items()):
        if dataclasses.is_dataclass(cls):
            del fields[name]
            fields.update({f"{name}.{k}": t for k, t in typing.get_type_hints(cls).items()})
    undeclared = {k for k, t in fields.items() if t in scalars and k not in SPECS and k not in FREE_TEXT}
    assert undeclared == set()
    assert {"world.wind_gust_time_s", "selector.margin", "resources.mem_gb", "seed"} <= set(SPECS)
