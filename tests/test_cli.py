"""The CLI: list, show, --version, user catalogs, and one-line errors with exit code 2."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from caiman import __version__

from .conftest import REPO


def test_version(cli) -> None:
    res = cli("--version")
    assert res.code == 0 and res.out.strip() == f"caiman {__version__}"


def test_list_shows_the_catalog(cli) -> None:
    res = cli("list")
    assert res.code == 0
    kinds = [line.split()[0] for line in res.out.splitlines()]
    assert kinds.count("task") == 5 and kinds.count("method") == 6 and kinds.count("experiment") == 6


def test_show_paper_fig4(cli) -> None:
    res = cli("show", "paper-fig4")
    assert res.code == 0, res.err
    rows = [line for line in res.out.splitlines() if line.startswith("│")]
    assert len(rows) == 56
    hashes = {row.split("│")[-2].strip() for row in rows}
    assert len(hashes) == 56 and all(len(h) == 12 for h in hashes)


def test_show_with_profile_and_set(cli) -> None:
    res = cli("show", "paper-fig4", "--profile", "smoke", "--set", "train.num_envs=32")
    rows = [line.split("│") for line in res.out.splitlines() if line.startswith("│")]
    assert res.code == 0 and len(rows) == 18  # the smoke profile has one seed
    assert {r[6].strip() for r in rows} == {"32"}


def _write(path: Path, data) -> Path:
    path.write_text(data if isinstance(data, str) else yaml.safe_dump(data))
    return path


def test_user_registry_adds_and_shadows(cli, user_registry: Path, monkeypatch) -> None:
    task = yaml.safe_load((REPO / "registry/tasks/single_object.yaml").read_text())
    _write(
        user_registry / "tasks" / "near_target.yaml", {**task, "target": {"kind": "fixed", "xy": [2.5, 0.0]}}
    )
    _write(
        user_registry / "experiments" / "mine.yaml",
        {
            "seeds": [3],
            "groups": [{"tasks": ["near_target"], "methods": ["caiman"]}],
        },
    )
    res = cli("--catalog", str(user_registry), "show", "mine")
    assert res.code == 0, res.err
    assert "near_target" in res.out
    monkeypatch.setenv("CAIMAN_CATALOG", str(user_registry))
    res = cli("list")
    assert "near_target" in res.out and "mine" in res.out
    # a path to an experiment YAML works too
    res = cli("show", str(user_registry / "experiments" / "mine.yaml"))
    assert res.code == 0 and "near_target" in res.out
    # a user task named like a built-in one shadows it, in built-in experiments too
    monkeypatch.delenv("CAIMAN_CATALOG")
    builtin = _hashes(cli("show", "paper-fig4", "--task", "single_object", "--profile", "smoke"))
    _write(
        user_registry / "tasks" / "single_object.yaml",
        {**task, "description": "mine, shadowing", "target": {"kind": "fixed", "xy": [2.5, 0.0]}},
    )
    shadowed = _hashes(
        cli(
            "--catalog",
            str(user_registry),
            "show",
            "paper-fig4",
            "--task",
            "single_object",
            "--profile",
            "smoke",
        )
    )
    assert len(builtin) == len(shadowed) == 6 and not set(builtin) & set(shadowed)
    listed = cli("--catalog", str(user_registry), "list").out.splitlines()
    # the old names of the option and the variable still work
    assert cli("--registry", str(user_registry), "list").out.splitlines() == listed
    monkeypatch.setenv("CAIMAN_REGISTRY", str(user_registry))
    assert cli("list").out.splitlines() == listed
    monkeypatch.delenv("CAIMAN_REGISTRY")
    assert [line.split()[1:] for line in listed if line.split()[:2] == ["task", "single_object"]] == [
        ["single_object", "mine,", "shadowing"]
    ]
    from caiman.catalog import Catalog

    assert Catalog([user_registry]).task("single_object").target.xy == (2.5, 0.0)
    assert Catalog([]).task("single_object").target.xy != (2.5, 0.0)


def _hashes(res) -> list[str]:
    assert res.code == 0, res.err
    return [line.split("│")[7].strip() for line in res.out.splitlines() if line.startswith("│")]


PINNED = "seeds: [0]\ngroups:\n  - {{tasks: [single_wall_random_target], methods: [caiman], {pin}}}\n"

BAD_CASES = [
    (
        "malformed YAML",
        {"tasks/broken.yaml": "object: [1, 2\n"},
        ["show", "exp.yaml"],
        ["broken.yaml", "malformed YAML", "line"],
    ),
    (
        "wrong type",
        {"tasks/broken.yaml": "@task:success_threshold=abc"},
        ["show", "exp.yaml"],
        ["broken.yaml", "success_threshold", "valid number"],
    ),
    (
        "unknown field",
        {"tasks/broken.yaml": "@task:colour=red"},
        ["show", "exp.yaml"],
        ["broken.yaml", "colour", "unknown field", "allowed:"],
    ),
    (
        "nested unknown field",
        {"tasks/broken.yaml": "@task:object.colour=red"},
        ["show", "exp.yaml"],
        ["broken.yaml", "object.colour", "allowed: friction, ground_friction, kind, mass"],
    ),
    (
        "out of range",
        {"tasks/broken.yaml": "@task:object.mass=-1"},
        ["show", "exp.yaml"],
        ["broken.yaml", "object.mass", "greater than 0"],
    ),
    (
        "unknown task",
        {},
        ["show", "exp-unknown-task.yaml"],
        ["exp-unknown-task.yaml", "groups[0].tasks[0]", "unknown task 'nope'", "known: cart"],
    ),
    (
        "unknown method",
        {},
        ["show", "exp-unknown-method.yaml"],
        ["groups[0].methods[0]", "unknown method 'magic'", "known: cai_kinematic"],
    ),
    (
        "unknown experiment",
        {},
        ["show", "no-such-experiment"],
        ["unknown experiment", "known: calibrate-cai, paper-cart"],
    ),
    ("missing experiment file", {}, ["show", "does/not/exist.yaml"], ["does/not/exist.yaml", "no such file"]),
    (
        "bad --set value",
        {},
        ["show", "smoke", "--set", "train.num_envs=-4"],
        ["--set", "train.num_envs", "greater than 0"],
    ),
    (
        "bad --set field",
        {},
        ["show", "smoke", "--set", "method.sigmaa=1"],
        ["--set", "method.sigmaa", "unknown field", "allowed:"],
    ),
    ("bad --set syntax", {}, ["show", "smoke", "--set", "train.num_envs"], ["--set", "key=value"]),
    (
        "unknown profile",
        {},
        ["show", "smoke", "--profile", "huge"],
        ["--profile", "unknown profile 'huge'", "known: paper, paper-gpu, smoke"],
    ),
    ("unknown option", {}, ["show", "smoke", "--frobnicate"], ["No such option"]),
    (
        "residual pinned to an unknown experiment",
        {"exp-pin.yaml": PINNED.format(pin="residual_from: single_wall, residual_run_in: paper-fig5")},
        ["show", "exp-pin.yaml"],
        ["exp-pin.yaml", "groups[0].residual_run_in", "unknown experiment 'paper-fig5'", "paper-fig4"],
    ),
    (
        "residual pinned without a source task",
        {"exp-pin.yaml": PINNED.format(pin="residual_run_in: paper-fig4")},
        ["show", "exp-pin.yaml"],
        ["exp-pin.yaml", "groups[0]", "residual_run_in needs residual_from"],
    ),
    (
        "residual pinned to an experiment that pins",
        {"exp-pin.yaml": PINNED.format(pin="residual_from: single_wall, residual_run_in: paper-transfer")},
        ["show", "exp-pin.yaml"],
        ["exp-pin.yaml", "groups[0].residual_run_in", "paper-transfer pins residuals itself"],
    ),
    (
        "residual pinned under a profile the source lacks",
        {
            "exp-pin.yaml": PINNED.format(pin="residual_from: single_wall, residual_run_in: paper-fig4")
            + "profiles: {mine: {seeds: [0]}}\n"
        },
        ["show", "exp-pin.yaml", "--profile", "mine"],
        ["exp-pin.yaml", "groups[0].residual_run_in", "paper-fig4 under profile 'mine'", "unknown profile"],
    ),
    (
        "residual pinned to an experiment without the run",
        {"exp-pin.yaml": PINNED.format(pin="residual_from: single_wall, residual_run_in: paper-cart")},
        ["show", "exp-pin.yaml"],
        ["exp-pin.yaml", "groups[0].residual_run_in", "paper-cart has no run single_wall/caiman/s0"],
    ),
]


def _materialise(user_registry: Path, files: dict[str, str]) -> None:
    base_task = yaml.safe_load((REPO / "registry/tasks/single_object.yaml").read_text())
    for rel, content in files.items():
        if content.startswith("@task:"):
            key, _, value = content[len("@task:") :].partition("=")
            data = yaml.safe_load(yaml.safe_dump(base_task))
            node = data
            *parents, leaf = key.split(".")
            for p in parents:
                node = node[p]
            node[leaf] = yaml.safe_load(value)
            content = yaml.safe_dump(data)
        (user_registry / rel).write_text(content)
    _write(
        user_registry / "exp.yaml", {"seeds": [0], "groups": [{"tasks": ["broken"], "methods": ["caiman"]}]}
    )
    _write(
        user_registry / "exp-unknown-task.yaml",
        {"seeds": [0], "groups": [{"tasks": ["nope"], "methods": ["caiman"]}]},
    )
    _write(
        user_registry / "exp-unknown-method.yaml",
        {"seeds": [0], "groups": [{"tasks": ["cart"], "methods": ["magic"]}]},
    )


@pytest.mark.parametrize("name, files, args, needles", BAD_CASES, ids=[c[0] for c in BAD_CASES])
def test_bad_input_is_one_line_exit_2(
    cli, user_registry: Path, monkeypatch, name, files, args, needles
) -> None:
    _materialise(user_registry, files)
    monkeypatch.chdir(user_registry)
    before = sorted(p.name for p in user_registry.rglob("*"))
    res = cli("--catalog", str(user_registry), *args)
    assert res.code == 2, (res.out, res.err)
    lines = res.err.strip().splitlines()
    assert len(lines) == 1, res.err
    assert "Traceback" not in res.err and res.out == ""
    for needle in needles:
        assert needle in lines[0], f"{needle!r} not in {lines[0]!r}"
    assert sorted(p.name for p in user_registry.rglob("*")) == before  # nothing written


def test_errors_have_no_traceback_in_a_real_process(user_registry: Path) -> None:
    (user_registry / "tasks" / "broken.yaml").write_text("object: [1, 2\n")
    exe = Path(sys.executable).with_name("caiman")
    env = {**os.environ, "CAIMAN_CATALOG": str(user_registry)}
    for args in (["show", "nope"], ["show", "smoke", "--set", "train.num_envs=0"], ["list"]):
        res = subprocess.run([str(exe), *args], capture_output=True, text=True, env=env)
        assert res.returncode == 2, res
        assert len(res.stderr.strip().splitlines()) == 1 and "Traceback" not in res.stderr


def test_yaml_is_loaded_safely(cli, user_registry: Path, tmp_path: Path) -> None:
    """A python-object tag is refused as malformed YAML, and nothing it names is run."""
    marker = tmp_path / "pwned"
    (user_registry / "tasks" / "evil.yaml").write_text(
        f"object: !!python/object/apply:os.system ['touch {marker}']\n"
    )
    _write(user_registry / "exp.yaml", {"seeds": [0], "groups": [{"tasks": ["evil"], "methods": ["caiman"]}]})
    res = cli("--catalog", str(user_registry), "show", str(user_registry / "exp.yaml"))
    assert res.code == 2 and "evil.yaml" in res.err and "malformed YAML" in res.err
    assert not marker.exists()
    res = cli("show", "smoke", "--set", f"train.num_envs=!!python/object/apply:os.system ['touch {marker}']")
    assert res.code == 2 and not marker.exists()
