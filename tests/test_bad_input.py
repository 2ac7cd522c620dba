"""Bad input through every command that starts work: one line naming the field and what is allowed,
exit 2, no traceback, and nothing created (no store, no run, no file). test_cli.py covers the spec
files' own errors through `show`; this table covers the issue's list through run/sweep/tune/transfer."""

from __future__ import annotations

import os
import re
import subprocess
from pathlib import Path

import pytest
import yaml

from .conftest import REPO
from .tracking import caiman_cmd, free_port, use_store

BAD_SPACE = {"params": {"method.sigma": {"type": "gaussian", "low": 0.1, "high": 1.0}}}

# (id, argv, extra environment, fragments the single stderr line must hold)
CASES = [
    (
        "negative num_envs",
        ["run", "--task", "single_object", "--method", "caiman", "--set", "train.num_envs=-8"],
        {},
        ["train.num_envs", "greater than 0"],
    ),
    (
        "sigma zero",
        ["run", "--task", "single_object", "--method", "caiman", "--set", "method.sigma=0"],
        {},
        ["method.sigma", "greater than 0"],
    ),
    (
        "sigma negative in a sweep",
        ["sweep", "smoke", "--set", "method.sigma=-0.5"],
        {},
        ["method.sigma", "greater than 0"],
    ),
    (
        "K below 2",
        ["run", "--task", "single_object", "--method", "caiman", "--set", "method.K=1"],
        {},
        ["method.K", "greater than or equal to 2"],
    ),
    (
        "eps_p zero",
        ["sweep", "smoke", "--set", "method.eps_p=0"],
        {},
        ["method.eps_p", "greater than 0"],
    ),
    (
        "success threshold zero",
        ["run", "--task", "single_object", "--method", "caiman", "--set", "task.success_threshold=0"],
        {},
        ["task.success_threshold", "greater than 0"],
    ),
    (
        "zero iterations",
        ["sweep", "smoke", "--set", "train.iterations=0"],
        {},
        ["train.iterations", "greater than 0"],
    ),
    (
        "wrong type",
        ["run", "--task", "single_object", "--method", "caiman", "--set", "train.num_envs=many"],
        {},
        ["train.num_envs", "valid integer"],
    ),
    (
        "unknown field",
        ["sweep", "smoke", "--set", "train.num_env=8"],
        {},
        ["train.num_env", "unknown field", "allowed:", "num_envs"],
    ),
    (
        "conflicting overrides",
        ["sweep", "smoke", "--set", "train.num_envs=8", "--set", "train.num_envs=16"],
        {},
        ["train.num_envs", "conflicts with the earlier override"],
    ),
    (
        "conflicting nested overrides",
        [
            "run",
            "--task",
            "cart",
            "--method",
            "caiman",
            "--set",
            "train.ppo={}",
            "--set",
            "train.ppo.gamma=0.9",
        ],
        {},
        ["train.ppo.gamma", "conflicts with the earlier override of 'train.ppo'"],
    ),
    (
        "unknown task",
        ["run", "--task", "single_box", "--method", "caiman"],
        {},
        ["task 'single_box'", "unknown task", "known:", "single_object"],
    ),
    (
        "unknown method",
        ["run", "--task", "single_object", "--method", "caimen"],
        {},
        ["method 'caimen'", "unknown method", "known:", "caiman"],
    ),
    (
        "unknown experiment",
        ["sweep", "paper-fig5"],
        {},
        ["experiment 'paper-fig5'", "unknown experiment", "paper-fig4"],
    ),
    (
        "unknown profile",
        ["sweep", "smoke", "--profile", "quick"],
        {},
        ["--profile", "known: paper, paper-gpu, smoke"],
    ),
    (
        "unknown seed filter",
        ["sweep", "smoke", "--seed", "7"],
        {},
        ["--seed", "7 not in experiment", "has: 0"],
    ),
    (
        "missing export to skip",
        ["sweep", "smoke", "--skip-exported", "reports/nothing/histories.csv"],
        {},
        ["--skip-exported", "no such file: reports/nothing/histories.csv"],
    ),
    (
        "unknown executor",
        ["sweep", "smoke", "--executor", "slurm"],
        {},
        ["--executor", "allowed: local, ray"],
    ),
    (
        "threads with the ray executor",
        ["sweep", "smoke", "--executor", "ray", "--threads", "1"],
        {},
        ["--threads", "only for the local executor"],
    ),
    (
        "invalid distribution",
        ["tune", "smoke", "--space", "@space", "--trials", "2"],
        {},
        ["space.yaml", "params.method.sigma.type", "'float', 'log_float', 'int' or 'categorical'"],
    ),
    ("zero trials", ["tune", "smoke", "--space", "@space-ok", "--trials", "0"], {}, ["--trials", ">= 1"]),
    (
        "transfer without a registered model",
        ["transfer", "--from", "single_wall", "--profile", "smoke"],
        {},
        ["--from", "no registered model residual-single_wall", "caiman sweep"],
    ),
    (
        "transfer seed without a source run",
        ["transfer", "--from", "single_wall", "--seeds", "5"],
        {},
        [
            "--seeds",
            "paper-fig4 has no run single_wall/caiman/s5",
            "its seeds: 0, 1, 2, 3, 4",
            "--alias latest",
        ],
    ),
    (
        "unreachable tracking server",
        ["sweep", "smoke"],
        {"MLFLOW_TRACKING_URI": "http://127.0.0.1:@port"},
        ["MLFLOW_TRACKING_URI", "unreachable", "Connection refused"],
    ),
    (
        "missing sqlite folder",
        ["run", "--task", "single_object", "--method", "caiman", "--profile", "smoke"],
        {"MLFLOW_TRACKING_URI": "sqlite:////nonexistent-caiman/store/mlflow.db"},
        ["MLFLOW_TRACKING_URI", "/nonexistent-caiman/store does not exist"],
    ),
]


def _tree(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob("*"))


@pytest.mark.parametrize("name, argv, env, needles", CASES, ids=[c[0] for c in CASES])
def test_bad_input_starts_nothing(cli, tmp_path: Path, monkeypatch, name, argv, env, needles) -> None:
    use_store(tmp_path, monkeypatch, copy=False)  # the store does not exist yet: nothing may create it
    (tmp_path / "space.yaml").write_text(yaml.safe_dump(BAD_SPACE))
    (tmp_path / "space-ok.yaml").write_text(
        yaml.safe_dump({"params": {"method.sigma": {"type": "float", "low": 0.1, "high": 1.0}}})
    )
    argv = [
        str(tmp_path / "space.yaml")
        if a == "@space"
        else str(tmp_path / "space-ok.yaml")
        if a == "@space-ok"
        else a
        for a in argv
    ]
    for key, value in env.items():
        monkeypatch.setenv(key, value.replace("@port", str(free_port())))
    before = _tree(tmp_path)
    res = cli(*argv)
    assert res.code == 2, (res.out, res.err)
    lines = res.err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in res.err, res.err
    for needle in needles:
        assert needle in lines[0], f"{needle!r} not in {lines[0]!r}"
    assert _tree(tmp_path) == before  # no store, no run folder, no journal, no overlay


def test_bad_input_in_a_real_process_writes_nothing(tmp_path: Path) -> None:
    """The same through the installed entry point: exit 2, one line, no store file."""
    env = {
        **os.environ,
        "MLFLOW_TRACKING_URI": f"sqlite:///{tmp_path / 'mlflow.db'}",
        "CAIMAN_WORKDIR": str(tmp_path / "runs"),
    }
    for argv in (
        ["sweep", "smoke", "--set", "method.K=0"],
        ["run", "--task", "single_object", "--method", "caiman", "--set", "train.iterations=0"],
        ["transfer", "--from", "single_wall", "--profile", "smoke"],
    ):
        res = subprocess.run(
            caiman_cmd(*argv), capture_output=True, text=True, cwd=tmp_path, env=env, timeout=120
        )
        assert res.returncode == 2, res
        assert len(res.stderr.strip().splitlines()) == 1 and "Traceback" not in res.stderr, res.stderr
    assert list(tmp_path.iterdir()) == []


# --------------------------------------------------------------------------- issue 18, item 3

TASK_YAML = (REPO / "registry" / "tasks" / "single_object.yaml").read_text()


def _set_line(text: str, key: str, value: str) -> str:
    """`text` with the top-level line `key: ...` replaced by `key: value`."""
    out, n = re.subn(rf"^{re.escape(key)}:.*$", f"{key}: {value}", text, count=1, flags=re.M)
    assert n == 1, key
    return out


def _user_catalog(root: Path, task_text: str | None = None, experiment: str | None = None) -> list[str]:
    """A user catalog under `root` with task `mine` and experiment `exp` (mine x caiman, or `experiment`):
    the argv prefix that selects it."""
    for kind in ("tasks", "methods", "profiles", "experiments"):
        (root / "catalog" / kind).mkdir(parents=True, exist_ok=True)
    (root / "catalog" / "tasks" / "mine.yaml").write_text(task_text or TASK_YAML)
    (root / "catalog" / "experiments" / "exp.yaml").write_text(
        experiment or "seeds: [0]\ngroups:\n  - {tasks: [mine], methods: [caiman]}\n"
    )
    return ["--catalog", str(root / "catalog")]


def _one_line_error(res, needles: list[str]) -> str:
    """Exit 2, one stderr line holding every needle, no traceback, nothing on stdout; the line."""
    assert res.code == 2, (res.code, res.out, res.err)
    lines = res.err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in res.err and res.out == "", res.err
    for needle in needles:
        assert needle in lines[0], f"{needle!r} not in {lines[0]!r}"
    return lines[0]


def _check(cli, tmp_path: Path, monkeypatch, argv: list[str], needles: list[str], env=None) -> str:
    use_store(tmp_path, monkeypatch, copy=False)  # nothing may create the store
    for key, value in (env or {}).items():
        monkeypatch.setenv(key, value)
    before = _tree(tmp_path)
    line = _one_line_error(cli(*argv), needles)
    assert _tree(tmp_path) == before  # no store, no run folder, no report
    return line


NAN_CASES = [
    ("yaml w1 .nan", _set_line(TASK_YAML, "w1", ".nan"), [], ["mine.yaml", "w1", "finite number"]),
    ("yaml w1 -.inf", _set_line(TASK_YAML, "w1", "-.inf"), [], ["mine.yaml", "w1", "finite number"]),
    (
        "yaml success_threshold 'nan'",
        _set_line(TASK_YAML, "success_threshold", "nan"),
        [],
        ["mine.yaml", "success_threshold", "finite number"],
    ),
    (
        "yaml wall length .inf",
        TASK_YAML + "walls:\n  - {x: 3.0, y: 1.0, length: .inf}\n",
        [],
        ["mine.yaml", "walls[0].length", "finite number"],
    ),
    (
        "yaml target xy .NaN",
        _set_line(TASK_YAML, "target", "{kind: fixed, xy: [4.0, .NaN]}"),
        [],
        ["mine.yaml", "xy[1]", "finite number"],
    ),
    ("--set method.sigma=.nan", None, ["--set", "method.sigma=.nan"], ["--set", "method.sigma", "finite"]),
    ("--set task.w1=.inf", None, ["--set", "task.w1=.inf"], ["--set", "task.w1", "finite number"]),
    ("--set method.alpha1=nan", None, ["--set", "method.alpha1=nan"], ["--set", "method.alpha1", "finite"]),
    (
        "--set train.ppo.entropy_coef=.inf",
        None,
        ["--set", "train.ppo.entropy_coef=.inf"],
        ["--set", "train.ppo.entropy_coef", "finite number"],
    ),
    (
        "--set task.object.mass=.inf",
        None,
        ["--set", "task.object.mass=.inf"],
        ["--set", "task.object.mass", "finite number"],
    ),
]


@pytest.mark.parametrize("name, task_text, sets, needles", NAN_CASES, ids=[c[0] for c in NAN_CASES])
def test_nan_and_inf_are_refused(cli, tmp_path: Path, monkeypatch, name, task_text, sets, needles) -> None:
    argv = [*_user_catalog(tmp_path, task_text), "show", "exp", *sets]
    _check(cli, tmp_path, monkeypatch, argv, needles)


def test_nan_in_a_search_space_and_the_low_level_is_refused(cli, tmp_path: Path, monkeypatch) -> None:
    space = tmp_path / "space.yaml"
    space.write_text("params:\n  method.sigma: {type: float, low: .nan, high: 1.0}\n")
    _check(
        cli,
        tmp_path,
        monkeypatch,
        ["tune", "smoke", "--space", str(space), "--trials", "2"],
        ["space.yaml", "params.method.sigma.low", "finite number"],
    )
    _check(
        cli,
        tmp_path,
        monkeypatch,
        ["lowlevel", "train", "--set", "train.ppo.gamma=.nan"],
        ["--set", "train.ppo.gamma", "finite number"],
    )


SIZE_CASES = [
    (
        ["--set", "train.num_envs=1000000000"],
        {},
        ["--set", "train.num_envs", "less than or equal to 1048576"],
    ),
    (["--set", "train.eval_num_envs=1000000000"], {}, ["train.eval_num_envs", "less than or equal to"]),
    (["--set", "train.steps_per_iteration=1000000000"], {}, ["train.steps_per_iteration", "less than"]),
    (["--set", "train.iterations=1000000000000"], {}, ["train.iterations", "less than or equal to"]),
    (["--set", "train.eval_episodes=1000000000000"], {}, ["train.eval_episodes", "less than or equal to"]),
    (["--set", "train.dynamics.buffer_size=1000000000000"], {}, ["train.dynamics.buffer_size", "less than"]),
    (["--set", "train.policy.actor_hidden_dims=[1000000]"], {}, ["actor_hidden_dims[0]", "less than"]),
    (
        ["--set", "train.policy.critic_hidden_dims=[" + ", ".join(["8"] * 100) + "]"],
        {},
        ["critic_hidden_dims", "at most 16"],
    ),
    (["--set", "method.K=1000000"], {}, ["method.K", "less than or equal to 4096"]),
    (["--set", "method.rnd.num_outputs=1000000"], {}, ["method.rnd.num_outputs", "less than"]),
    (
        ["--set", "train.num_envs=1000000"],
        {"CAIMAN_MAX_MEMORY_GB": "4"},
        ["--set", "train", "estimated memory", "above the limit of 4.0 GiB", "num_envs=1000000"],
    ),
    (
        ["--set", "method.K=4096", "--set", "train.num_envs=1024"],
        {"CAIMAN_MAX_MEMORY_GB": "16"},
        ["mine x caiman", "estimated memory", "above the limit of 16.0 GiB", "CAI ", "1024 x 4096^2"],
    ),
    (["--set", "train.num_envs=64"], {"CAIMAN_MAX_MEMORY_GB": "lots"}, ["CAIMAN_MAX_MEMORY_GB", "GiB"]),
]


@pytest.mark.parametrize(
    "sets, env, needles", SIZE_CASES, ids=[" ".join(c[0][1::2])[:48] for c in SIZE_CASES]
)
def test_absurd_sizes_are_refused_by_show(cli, tmp_path: Path, monkeypatch, sets, env, needles) -> None:
    _check(cli, tmp_path, monkeypatch, [*_user_catalog(tmp_path), "show", "exp", *sets], needles, env)


def test_absurd_num_envs_creates_no_mlflow_run(cli, tmp_path: Path, monkeypatch) -> None:
    """`run` refuses it before any store or MLflow run exists (it used to die in std::bad_alloc)."""
    argv = ["run", "--task", "single_object", "--method", "caiman", "--set", "train.num_envs=1000000000"]
    _check(cli, tmp_path, monkeypatch, argv, ["--set", "train.num_envs", "less than or equal to 1048576"])
    argv = [*argv[:-1], "train.num_envs=1000000"]
    _check(cli, tmp_path, monkeypatch, argv, ["estimated memory"], {"CAIMAN_MAX_MEMORY_GB": "4"})
    assert not (tmp_path / "mlflow.db").exists()


DUPLICATE_CASES = [
    (
        "task top level",
        {"task": TASK_YAML + "w1: 20.0\n"},
        [],
        ["mine.yaml", f"line {TASK_YAML.count(chr(10)) + 1}", "duplicate key 'w1'", "first at line"],
    ),
    (
        "task nested",
        {"task": TASK_YAML.replace("  kind: box\n", "  kind: box\n  mass: 3.0\n")},
        [],
        ["mine.yaml", "duplicate key 'mass'"],
    ),
    (
        "experiment",
        {"experiment": "seeds: [0]\ngroups:\n  - {tasks: [mine], methods: [caiman]}\nseeds: [1]\n"},
        [],
        ["exp.yaml", "line 4, column 1", "duplicate key 'seeds' (first at line 1)"],
    ),
    (
        "--set flow mapping",
        {},
        ["--set", "train.ppo={gamma: 0.9, gamma: 0.8}"],
        ["--set train.ppo=", "train.ppo", "duplicate key 'gamma'"],
    ),
    (
        "--set nested flow mapping",
        {},
        ["--set", "task.object={kind: box, size: [1, 1, 1], mass: 1, friction: 0.1, mass: 2}"],
        ["--set task.object=", "duplicate key 'mass'"],
    ),
]


@pytest.mark.parametrize("name, files, sets, needles", DUPLICATE_CASES, ids=[c[0] for c in DUPLICATE_CASES])
def test_duplicate_yaml_keys_are_refused(
    cli, tmp_path: Path, monkeypatch, name, files, sets, needles
) -> None:
    argv = [*_user_catalog(tmp_path, files.get("task"), files.get("experiment")), "show", "exp", *sets]
    _check(cli, tmp_path, monkeypatch, argv, needles)


def test_duplicate_keys_in_a_search_space_and_yaml_merge_keys(cli, tmp_path: Path, monkeypatch) -> None:
    space = tmp_path / "space.yaml"
    space.write_text(
        "params:\n  method.sigma: {type: float, low: 0.1, high: 1.0}\n  method.sigma: {type: int, low: 1, high: 2}\n"
    )
    _check(
        cli,
        tmp_path,
        monkeypatch,
        ["tune", "smoke", "--space", str(space), "--trials", "2"],
        ["space.yaml", "line 3", "duplicate key 'method.sigma'"],
    )
    from caiman.catalog import parse_yaml

    # a key merged in from an anchor may be overridden: that is what `<<` is for
    assert parse_yaml("a: &d {x: 1, y: 2}\nb:\n  <<: *d\n  x: 3\n")["b"] == {"x": 3, "y": 2}


BOOL_CASES = [
    (
        "--set train.num_envs=true",
        None,
        ["--set", "train.num_envs=true"],
        ["--set", "train.num_envs", "boolean"],
    ),
    ("--set task.w1=yes", None, ["--set", "task.w1=yes"], ["--set", "task.w1", "not a boolean"]),
    ("--set method.K=on", None, ["--set", "method.K=on"], ["--set", "method.K", "not a boolean"]),
    ("--set train.ppo.gamma=false", None, ["--set", "train.ppo.gamma=false"], ["train.ppo.gamma", "boolean"]),
    (
        "--set hidden dims [64, true]",
        None,
        ["--set", "train.policy.actor_hidden_dims=[64, true]"],
        ["--set", "train.policy.actor_hidden_dims[1]", "not a boolean"],
    ),
    ("yaml w1: yes", _set_line(TASK_YAML, "w1", "yes"), [], ["mine.yaml", "w1", "not a boolean"]),
    (
        "yaml object size",
        TASK_YAML.replace("size: [0.55, 0.55, 0.5]", "size: [0.55, on, 0.5]"),
        [],
        ["mine.yaml", "object.size[1]", "not a boolean"],
    ),
    (
        "yaml command limit",
        _set_line(TASK_YAML, "command_limits", "{vx: true, vy: 0.6, wz: 1.2}"),
        [],
        ["mine.yaml", "command_limits.vx", "not a boolean"],
    ),
]


@pytest.mark.parametrize("name, task_text, sets, needles", BOOL_CASES, ids=[c[0] for c in BOOL_CASES])
def test_booleans_are_not_numbers(cli, tmp_path: Path, monkeypatch, name, task_text, sets, needles) -> None:
    argv = [*_user_catalog(tmp_path, task_text), "show", "exp", *sets]
    _check(cli, tmp_path, monkeypatch, argv, needles)


def test_booleans_are_not_numbers_in_experiments_and_the_low_level(cli, tmp_path: Path, monkeypatch) -> None:
    experiment = "seeds: [0]\ngroups:\n  - {tasks: [mine], methods: [caiman]}\nset: {train.num_envs: true}\n"
    _check(
        cli,
        tmp_path,
        monkeypatch,
        [*_user_catalog(tmp_path, experiment=experiment), "show", "exp"],
        ["exp.yaml", "train.num_envs", "not a boolean"],
    )
    _check(
        cli,
        tmp_path,
        monkeypatch,
        [
            *_user_catalog(
                tmp_path, experiment="seeds: [0, true]\ngroups: [{tasks: [mine], methods: [caiman]}]\n"
            )
        ]
        + ["show", "exp"],
        ["exp.yaml", "seeds[1]", "not a boolean"],
    )
    _check(
        cli,
        tmp_path,
        monkeypatch,
        ["lowlevel", "train", "--set", "train.num_envs=true"],
        ["--set", "train.num_envs", "not a boolean"],
    )
    # a YAML float without a dot (1e-3 is a string to YAML) still reads as a number
    res = cli(*_user_catalog(tmp_path), "show", "exp", "--set", "method.sigma=1e-3")
    assert res.code == 0, res.err


MISSPELT_CASES = [
    (
        "task",
        {"task": TASK_YAML.replace("success_threshold:", "succes_threshold:")},
        ["mine.yaml", "succes_threshold", "unknown field", "did you mean 'success_threshold'?"],
    ),
    (
        "task nested",
        {"task": TASK_YAML.replace("  mass: 5.5", "  mas: 5.5")},
        ["mine.yaml", "object.mas", "unknown field", "did you mean 'mass'?"],
    ),
    (
        "experiment",
        {"experiment": "seeds: [0]\ngruops:\n  - {tasks: [mine], methods: [caiman]}\n"},
        ["exp.yaml", "gruops", "unknown field", "did you mean 'groups'?"],
    ),
]


@pytest.mark.parametrize("name, files, needles", MISSPELT_CASES, ids=[c[0] for c in MISSPELT_CASES])
def test_a_misspelt_required_field_is_reported_as_unknown(
    cli, tmp_path: Path, monkeypatch, name, files, needles
) -> None:
    argv = [*_user_catalog(tmp_path, files.get("task"), files.get("experiment")), "show", "exp"]
    line = _check(cli, tmp_path, monkeypatch, argv, needles)
    assert "more error" not in line  # the field it misspells is missing: the same mistake, not another


HEADER = (
    "experiment,profile,task,variant,label,method,seed,hash,status,progress,iteration,success,"
    "final_distance,train_s\n"
)
ROW = (
    "smoke,smoke,single_object,caiman,CAIMAN,caiman,{seed},0123456789ab,FINISHED,30,{it},{success},0.5,3.0\n"
)
CSV_CASES = [
    ("empty", b"", ["histories.csv", "empty file", "not a caiman histories CSV"]),
    ("random bytes", bytes(range(256)) * 8, ["histories.csv", "not a text file"]),
    ("not CSV", b'just "some text\nthat is, not a CSV\n', ["histories.csv", "not a caiman histories CSV"]),
    ("missing columns", b"a,b\n1,2\n", ["histories.csv", "missing columns: experiment, profile"]),
    (
        "a column missing",
        HEADER.replace(",seed", "").encode(),
        ["histories.csv", "missing columns: seed"],
    ),
    (
        "non-integer seed",
        (HEADER + ROW.format(seed="zero", it=10, success=0.5)).encode(),
        ["histories.csv", "seed", "line 2", "expected an integer", "'zero'"],
    ),
    (
        "non-integer iteration",
        (HEADER + ROW.format(seed=0, it="1.5", success=0.5)).encode(),
        ["histories.csv", "iteration", "expected an integer", "'1.5'"],
    ),
    (
        "non-float success",
        (HEADER + ROW.format(seed=0, it=10, success="high")).encode(),
        ["histories.csv", "success", "expected a number", "'high'"],
    ),
    (
        "a row too long",
        (HEADER + ROW.format(seed=0, it=10, success=0.5).replace("\n", ",9\n")).encode(),
        ["histories.csv", "more cells than the header"],
    ),
]


@pytest.mark.parametrize("name, content, needles", CSV_CASES, ids=[c[0] for c in CSV_CASES])
def test_a_bad_export_is_one_line_and_writes_nothing(
    cli, tmp_path: Path, monkeypatch, name, content, needles
) -> None:
    csv = tmp_path / "histories.csv"
    csv.write_bytes(content)
    out = tmp_path / "x"
    _check(
        cli, tmp_path, monkeypatch, ["report", "smoke", "--from-export", str(csv), "--out", str(out)], needles
    )
    assert not out.exists()
