"""Bad input through every command that starts work: one line naming the field and what is allowed,
exit 2, no traceback, and nothing created (no store, no run, no file). test_cli.py covers the spec
files' own errors through `show`; this table covers the issue's list through run/sweep/tune/transfer."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest
import yaml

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
    ("unknown profile", ["sweep", "smoke", "--profile", "quick"], {}, ["--profile", "known: paper, smoke"]),
    (
        "unknown seed filter",
        ["sweep", "smoke", "--seed", "7"],
        {},
        ["--seed", "7 not in experiment", "has: 0"],
    ),
    (
        "unknown executor",
        ["sweep", "smoke", "--executor", "slurm"],
        {},
        ["--executor", "allowed: local, ray"],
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
        ["--seeds", "paper-fig4 has no run single_wall/caiman/s5", "its seeds: 0, 1, 2", "--alias latest"],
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
