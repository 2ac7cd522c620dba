"""Spec models: the shipped catalog validates, hashes are stable and sensitive, overrides validate."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from caiman.catalog import KINDS, Catalog
from caiman.errors import SpecError
from caiman.orchestrate.expand import expand, select
from caiman.overrides import parse_set_args
from caiman.spec import MethodSpec, RunSpec, TaskSpec

from .conftest import REPO


def _write_catalog(
    root: Path, profiles: dict[str, str], experiments: dict[str, str] | None = None
) -> Catalog:
    """A small user catalog in `root`: profiles/NAME.yaml and experiments/NAME.yaml with the texts given."""
    for folder, files in (("profiles", profiles), ("experiments", experiments or {})):
        (root / folder).mkdir(exist_ok=True)
        for name, text in files.items():
            (root / folder / f"{name}.yaml").write_text(text)
    return Catalog([root])


@pytest.mark.parametrize("kind", KINDS)
def test_every_shipped_yaml_validates(catalog: Catalog, kind: str) -> None:
    names = catalog.names(kind)
    assert names, f"no {kind} shipped"
    for name in names:
        spec = catalog.load(kind, name)
        assert spec is not None


def test_catalog_counts(catalog: Catalog) -> None:
    assert catalog.names("tasks") == sorted(
        ["single_object", "single_wall", "multi_wall", "cart", "single_wall_random_target"]
    )
    assert catalog.names("methods") == sorted(
        ["caiman", "cai_kinematic", "cai_learned", "rnd_full", "rnd_object", "heuristics"]
    )
    assert catalog.names("experiments") == sorted(
        ["calibrate-cai", "paper-fig4", "paper-cart", "paper-go2", "paper-transfer", "smoke"]
    )


def test_cai_ablations_share_every_calibrated_value(catalog: Catalog) -> None:
    """CAI-kinematic and CAI-learned differ from CAIMAN only in the dynamics model, so the calibrated
    CAI parameters (registry/methods/caiman.yaml) must be theirs too."""
    caiman = catalog.method("caiman").model_dump(exclude={"name", "label", "description", "dynamics"})
    for name in ("cai_kinematic", "cai_learned"):
        other = catalog.method(name).model_dump(exclude={"name", "label", "description", "dynamics"})
        assert other == caiman, name


def test_table_ii_coefficients(catalog: Catalog) -> None:
    for name in ("caiman", "cai_kinematic", "cai_learned"):
        m = catalog.method(name)
        assert (m.bonus, m.K, m.action_deviation) == ("cai", 64, (0.3, 0.3, 0.4))
        assert (m.w2b, m.w3, m.alpha1, m.alpha2, m.noise_beta) == (40.0, -5e-3, 12e-5, 1.5e-6, 0.5)
    assert [catalog.method(n).dynamics for n in ("caiman", "cai_kinematic", "cai_learned")] == [
        "residual",
        "kinematic",
        "learned",
    ]
    assert (
        catalog.method("rnd_full").rnd_state == "full" and catalog.method("rnd_object").rnd_state == "object"
    )
    assert catalog.method("rnd_full").w4 == 10.0 and catalog.method("heuristics").w5 == 0.01
    assert catalog.task("single_object").w1 == 15.0
    assert catalog.task("single_wall").w1 == catalog.task("multi_wall").w1 == 40.0


def test_task_w1_flows_into_the_run(catalog: Catalog) -> None:
    runs = expand(catalog, "paper-fig4")
    by_task = {(r.task.name, r.variant): r.method.w1 for r in runs}
    assert by_task[("single_object", "caiman")] == 15.0
    assert by_task[("multi_wall", "heuristics")] == 40.0
    assert expand(catalog, "paper-fig4", cli_sets={"method.w1": 7.0})[0].method.w1 == 7.0


def test_paper_fig4_expands_to_56_distinct_runs(catalog: Catalog) -> None:
    """Six methods x three tasks x seeds 0-2, and single_wall CAIMAN's seeds 3-4 (paper-transfer's
    residual sources) once each."""
    runs = expand(catalog, "paper-fig4")
    assert len(runs) == 56
    assert len({r.hash for r in runs}) == 56
    five = sorted(r.seed for r in runs if (r.task.name, r.variant) == ("single_wall", "caiman"))
    assert five == [0, 1, 2, 3, 4]
    iterations = {r.task.name: r.train.iterations for r in runs}
    assert iterations == {"single_object": 1500, "single_wall": 1500, "multi_wall": 2000}
    assert {r.train.eval_interval for r in runs} == {100} and {r.train.eval_episodes for r in runs} == {800}


def test_other_experiments_expand(catalog: Catalog) -> None:
    assert len(expand(catalog, "paper-cart")) == 18
    transfer = expand(catalog, "paper-transfer")
    assert len(transfer) == 10
    assert sorted({(r.variant, r.residual_from) for r in transfer}) == [
        ("caiman-pretrained", "single_wall"),
        ("caiman-scratch", None),
    ]
    smoke = expand(catalog, "smoke")
    assert len(smoke) == 12 and {r.profile for r in smoke} == {"smoke"}
    assert {r.task.name for r in smoke} == {"single_object", "single_wall"}
    assert all(r.train.iterations < 50 and r.train.num_envs <= 32 for r in smoke)


# the diagnosis rungs, experiments/diagnosis/*.yaml
_RUNGS = sorted((REPO / "experiments" / "diagnosis").glob("*.yaml"))


@pytest.mark.parametrize("rung", _RUNGS, ids=lambda p: p.name)
def test_every_diagnosis_rung_expands_to_three_seeds_per_arm(catalog: Catalog, rung: Path) -> None:
    """A rung is arms x 3 seeds at one budget: distinct runs, every arm with the same seeds and
    iterations per task (the ladder's rule: the same budget for every arm)."""
    runs = expand(catalog, str(rung))
    assert len({r.hash for r in runs}) == len(runs)
    arms: dict[tuple, set] = {}
    for r in runs:
        arms.setdefault((r.task.name, r.variant), set()).add(r.seed)
    assert all(len(seeds) >= 3 for seeds in arms.values()), arms
    for task in {t for t, _ in arms}:
        same = [r for r in runs if r.task.name == task]
        assert len({r.train.iterations for r in same}) == 1
        assert len({(r.train.num_envs, r.train.eval_interval, r.train.eval_episodes) for r in same}) == 1


@pytest.mark.parametrize("rung", _RUNGS, ids=lambda p: p.name)
def test_a_diagnosis_rung_keeps_its_runs_when_the_paper_budget_changes(
    catalog: Catalog, rung: Path, tmp_path: Path
) -> None:
    """A rung states its own env count, so a new `paper` budget (issue 24 took it from 128 to 1024)
    leaves its runs' hashes, and so its committed export, as they were."""
    other = yaml.safe_load(catalog.path("profiles", "paper").read_text())
    other["set"]["train.num_envs"] = 7
    mine = _write_catalog(tmp_path, {"paper": yaml.safe_dump(other)})
    assert [r.hash for r in expand(mine, str(rung))] == [r.hash for r in expand(catalog, str(rung))]


def test_a_groups_seeds_replace_the_experiments_and_a_profiles_replace_both(tmp_path: Path) -> None:
    """A group that adds seeds to another group's task x method lists the shared runs once, keeps
    their hashes (and so the other group's exports), and a profile's seeds replace the group's too."""
    catalog = _write_catalog(
        tmp_path,
        {"one": "extends: paper\nseeds: [0]\n"},
        {
            "more": "seeds: [0, 1]\n"
            "groups:\n"
            "  - {tasks: [single_object, single_wall], methods: [heuristics, caiman]}\n"
            "  - {tasks: [single_wall], methods: [caiman], seeds: [0, 1, 2, 3]}\n",
            "less": "seeds: [0, 1]\n"
            "groups:\n"
            "  - {tasks: [single_object, single_wall], methods: [heuristics, caiman]}\n",
            "twice": "seeds: [0]\ngroups:\n  - {tasks: [single_wall], methods: [caiman], seeds: [2, 2]}\n",
            "clash": "seeds: [0]\n"
            "groups:\n"
            "  - {tasks: [single_wall], methods: [caiman]}\n"
            "  - {tasks: [single_wall], methods: [caiman], seeds: [0, 1], set: {method.w1: 3.0}}\n",
        },
    )
    more, less = expand(catalog, "more"), expand(catalog, "less")
    assert [r.hash for r in more[: len(less)]] == [r.hash for r in less] and len(more) == len(less) + 2
    assert [r.run_name for r in more[len(less) :]] == ["single_wall/caiman/s2", "single_wall/caiman/s3"]
    assert {r.seed for r in expand(catalog, "more", "one")} == {0}
    assert len(expand(catalog, "more", "one")) == 4
    with pytest.raises(SpecError, match=r"seeds must be distinct"):
        expand(catalog, "twice")
    # one name for two specs would mix them in every table
    with pytest.raises(SpecError, match=r"groups\[0\] and groups\[1\] both hold single_wall/caiman/s0"):
        expand(catalog, "clash")
    # a task x method x seed selection that each exist but not together is an error, not an empty sweep
    assert [r.run_name for r in select(more, methods=["caiman"], seeds=[3])] == ["single_wall/caiman/s3"]
    with pytest.raises(SpecError, match=r"--seed: no run .* single_object/heuristics: 0, 1; single_wall"):
        select(more, methods=["heuristics"], seeds=[3])


def test_profiles_change_budgets_not_identity(catalog: Catalog) -> None:
    paper = expand(catalog, "smoke", profile="paper")
    smoke = expand(catalog, "smoke")
    assert paper[0].train.num_envs == 1024 and smoke[0].train.num_envs == 16
    assert {r.hash for r in paper}.isdisjoint({r.hash for r in smoke})


_HASH_SCRIPT = (
    "from caiman.catalog import Catalog; from caiman.orchestrate.expand import expand; "
    "print(','.join(r.hash for r in expand(Catalog([]), 'paper-fig4')))"
)


def test_hashes_are_stable_across_processes(catalog: Catalog) -> None:
    here = [r.hash for r in expand(catalog, "paper-fig4")]
    for seed in ("1", "12345"):
        env = {**os.environ, "PYTHONHASHSEED": seed}
        out = subprocess.run(
            [sys.executable, "-c", _HASH_SCRIPT], env=env, capture_output=True, text=True, check=True, cwd="/"
        )
        assert out.stdout.strip().split(",") == here


def _leaves(data, path=()):
    if isinstance(data, dict):
        for k, v in data.items():
            yield from _leaves(v, (*path, k))
    else:
        yield path, data


def _perturbed(value):
    if isinstance(value, bool):
        return [not value]
    if isinstance(value, int):
        return [value + 1, value * 2 + 3]
    if isinstance(value, float):
        return [value * 1.5 + 0.01, value * 0.5]
    if isinstance(value, str):
        alternatives = [
            "full",
            "object",
            "kinematic",
            "learned",
            "residual",
            "box",
            "cart",
            "go2",
            "planar",
            "fixed",
            "relu",
            "tanh",
            "fixed",
            "latest2",
            "axis_aligned",
            "action",
            "default",
            "clip",
            "warp",
        ]
        return [value + "x", *[a for a in alternatives if a != value]]
    if isinstance(value, list):
        if not value:
            return []
        return [[*value[:-1], _perturbed(value[-1])[0]]] if not isinstance(value[-1], (list, dict)) else []
    return []


def test_hash_changes_with_every_field(catalog: Catalog) -> None:
    base = expand(catalog, "paper-transfer")[-1]
    data = base.model_dump(mode="json")
    unread = set(base.method.unread_fields())  # hashed at their defaults (MethodSpec.bonus_only)
    tried, changed = 0, 0
    for path, value in _leaves(data):
        if path == ("experiment",) or (path[0] == "method" and path[1] in unread):
            continue
        for candidate in _perturbed(value):
            mutated = json.loads(json.dumps(data))
            node = mutated
            for key in path[:-1]:
                node = node[key]
            node[path[-1]] = candidate
            try:
                other = RunSpec.model_validate(mutated)
            except ValueError:
                continue
            tried += 1
            assert other.hash != base.hash, f"hash ignores {'.'.join(path)}"
            changed += 1
            break
    n_leaves = sum(1 for p, _ in _leaves(data) if not (p[0] == "method" and p[1] in unread)) - 1
    print(f"{tried} of {n_leaves} fields perturbed")
    assert tried == changed and tried >= 0.9 * n_leaves, f"only {tried} of {n_leaves} fields exercised"
    same = RunSpec.model_validate({**data, "experiment": "renamed"})
    assert same.hash == base.hash


def test_specs_forbid_unknown_fields_and_are_frozen(catalog: Catalog) -> None:
    task = catalog.task("single_object")
    with pytest.raises(ValueError, match="Extra inputs"):
        TaskSpec.model_validate({**task.model_dump(), "colour": "red"})
    with pytest.raises(ValueError):
        task.w1 = 3.0  # type: ignore[misc]


@pytest.mark.parametrize(
    "update, message",
    [
        ({"bonus": "cai", "dynamics": None}, "needs dynamics"),
        ({"bonus": "rnd", "dynamics": None, "rnd_state": None}, "needs rnd_state"),
        ({"K": 1}, "greater than or equal to 2"),
        ({"sigma": 0.0}, "greater than 0"),
        ({"eps_p": -1.0}, "greater than 0"),
    ],
)
def test_method_validation(catalog: Catalog, update: dict, message: str) -> None:
    data = {**catalog.method("caiman").model_dump(), **update}
    with pytest.raises(ValueError, match=message):
        MethodSpec.model_validate(data)


def test_task_timing_must_divide(catalog: Catalog) -> None:
    data = catalog.task("single_object").model_dump()
    with pytest.raises(ValueError, match="must divide"):
        TaskSpec.model_validate({**data, "ll_dt": 0.03})
    with pytest.raises(ValueError, match="exceeds upper bound"):
        TaskSpec.model_validate({**data, "robot_init": {"x": [1.0, 0.0], "y": [0, 0]}})
    assert catalog.task("single_object").episode_steps == 100


def test_set_overrides_validate_like_yaml(catalog: Catalog) -> None:
    runs = expand(catalog, "smoke", cli_sets=parse_set_args(["train.num_envs=64", "method.sigma=0.05"]))
    assert {r.train.num_envs for r in runs} == {64}
    assert {r.method.sigma for r in runs if r.method.bonus == "cai"} == {0.05}
    for bad, needle in [
        (["train.num_envs=-1"], "train.num_envs"),
        (["train.nope=1"], "unknown field 'nope'"),
        (["train.num_envs=abc"], "valid integer"),
        (["iterations=3"], "must start with"),
    ]:
        with pytest.raises(SpecError, match=needle):
            expand(catalog, "smoke", cli_sets=parse_set_args(bad))
    with pytest.raises(SpecError, match="conflicts"):
        parse_set_args(["train.ppo.gamma=0.9", "train.ppo=1"])
    with pytest.raises(SpecError, match="key=value"):
        parse_set_args(["train.num_envs"])


def test_repo_layout() -> None:
    for path in (
        "pyproject.toml",
        "Makefile",
        "README.md",
        ".ci/run",
        "caiman",
        "experiments",
        "registry",
        "reports",
    ):
        assert (REPO / path).exists(), path


def test_numbers_are_finite_and_not_booleans(catalog: Catalog) -> None:
    """Every int and float field, bare, optional or inside a tuple, list or dict, refuses bools and
    NaN/inf; bool fields keep their bools and YAML's dotless floats (strings such as '1e-3') still read."""
    from caiman.lowlevel_catalog import load_lowlevel
    from caiman.spec import ProfileSpec, TrainSpec

    method = catalog.method("caiman").model_dump()
    task = catalog.task("single_object").model_dump()
    for model, data, where in [
        (MethodSpec, {**method, "K": True}, "K"),
        (MethodSpec, {**method, "w1": False}, "w1"),  # float | None
        (MethodSpec, {**method, "action_deviation": [0.3, True, 0.4]}, "action_deviation[1]"),
        (TaskSpec, {**task, "object": {**task["object"], "friction": True}}, "friction"),
        (ProfileSpec, {"iterations": {"single_object": True}}, "iterations.single_object"),
        (TrainSpec, {"policy": {"actor_hidden_dims": [64, True]}}, "actor_hidden_dims[1]"),
    ]:
        with pytest.raises(ValueError, match=rf"{re.escape(where)}: Input should be a number, not a boolean"):
            model.model_validate(data)
    for bad in (float("nan"), float("inf"), "nan", "-inf"):
        with pytest.raises(ValueError, match="finite number"):
            MethodSpec.model_validate({**method, "alpha1": bad})
    with pytest.raises(SpecError, match=r"rewards.weights.feet_air_time: Input should be a number, not a"):
        load_lowlevel("go2", None, {"rewards.weights.feet_air_time": True})
    assert (
        MethodSpec.model_validate({**method, "sigma": "1e-3", "rnd": {"state_normalization": False}}).sigma
        == 1e-3
    )


def test_shipped_runs_fit_a_small_machine(catalog: Catalog, monkeypatch) -> None:
    """The memory estimate refuses absurd runs, not real ones: every shipped run fits in 1 GiB."""
    from caiman.lowlevel_catalog import load_lowlevel
    from caiman.spec import memory_estimate, memory_problem

    monkeypatch.setenv("CAIMAN_MAX_MEMORY_GB", "1")
    for name in catalog.names("experiments"):
        for profile in ("paper", "smoke"):
            assert expand(catalog, name, profile)
    load_lowlevel("go2")
    run = expand(catalog, "paper-fig4")[0]
    parts = dict((n, b) for n, b, _ in memory_estimate(run.train.model_copy(update={"num_envs": 10**6})))
    assert (
        set(parts) == {"simulation", "rollout", "networks"}
        and parts["simulation"] == 10**6 * 8192 + 200 * 8192
    )
    many = [("a", 2**30, "x=1"), ("b", 3 * 2**30, "y=2"), ("c", 2**20, "z=3")]
    assert memory_problem(many) == (
        "estimated memory 4.0 GiB is above the limit of 1.0 GiB (CAIMAN_MAX_MEMORY_GB=1): "
        "b 3.0 GiB (y=2), a 1.0 GiB (x=1)"
    )
    assert memory_problem(many[2:]) is None


def test_fields_a_bonus_never_reads_are_not_part_of_its_hash(catalog: Catalog) -> None:
    """`--set method.sigma=...` over an experiment retrains the CAI methods only (issue 23)."""
    base = {(s.task.name, s.method.name, s.seed): s for s in expand(catalog, "paper-fig4", "smoke")}
    for key, value in (("method.sigma", 0.3), ("method.w5", 0.02), ("method.rnd.num_outputs", 8)):
        tweaked = expand(catalog, "paper-fig4", "smoke", parse_set_args([f"{key}={value}"]))
        for spec in tweaked:
            old = base[(spec.task.name, spec.method.name, spec.seed)]
            reads = key.split(".")[1] not in spec.method.unread_fields()
            assert (spec.hash != old.hash) == reads, (key, spec.method.name)
            assert spec.method.model_dump() != old.method.model_dump()  # the spec itself keeps the value
    bonuses = {s.method.bonus for s in base.values()}
    assert bonuses == {"cai", "rnd", "heuristic"}


def test_a_profiles_defaults_sit_beneath_the_experiments_set_and_its_budget_above(tmp_path: Path) -> None:
    """A profile's `defaults` (the design choices it adopts) give way to an experiment's and a group's
    `set`, so a diagnosis arm keeps what it pins; its `set` (the budget) wins over both; --set wins over all."""
    catalog = _write_catalog(
        tmp_path,
        {
            "mine": "set: {train.num_envs: 32}\n"
            "defaults: {train.ppo.init_noise_std: 0.5, train.ppo.learning_rate: 3.0e-4, train.action.bound: tanh}\n"
        },
        {
            "arms": "seeds: [0]\n"
            "set: {train.ppo.init_noise_std: 0.7, train.num_envs: 64}\n"
            "groups:\n"
            "  - {tasks: [single_object], methods: [caiman], variant: pinned, set: {train.ppo.learning_rate: 1.0e-4}}\n"
            "  - {tasks: [single_object], methods: [caiman], variant: plain}\n"
        },
    )
    runs = {r.variant: r for r in expand(catalog, "arms", "mine")}
    pinned, plain = runs["pinned"].train, runs["plain"].train
    assert (pinned.ppo.init_noise_std, pinned.ppo.learning_rate, pinned.action.bound) == (0.7, 1e-4, "tanh")
    assert (plain.ppo.init_noise_std, plain.ppo.learning_rate) == (0.7, 3e-4)
    assert pinned.num_envs == plain.num_envs == 32
    over = expand(catalog, "arms", "mine", {"train.num_envs": 8, "train.ppo.learning_rate": 1e-3})
    assert {(r.train.num_envs, r.train.ppo.learning_rate) for r in over} == {(8, 1e-3)}


def test_a_profiles_task_defaults_reach_that_tasks_runs_only_and_give_way_to_an_arms_set(
    tmp_path: Path,
) -> None:
    """`task_defaults` (a design choice the profile adopts for some tasks: the wall tasks' arena)
    applies to the named task's runs after `defaults`, beneath an experiment's or group's `set`; an
    unknown task name is bad input naming the profile file and the field."""
    catalog = _write_catalog(
        tmp_path,
        {
            "mine": "defaults: {train.ppo.learning_rate: 3.0e-4}\n"
            "task_defaults:\n"
            "  single_wall: {task.arena: {x: [-1.0, 6.5], y: [-3.0, 3.0]}, train.ppo.learning_rate: 1.0e-4}\n"
        },
        {
            "arms": "seeds: [0]\n"
            "groups:\n"
            "  - {tasks: [single_object, single_wall], methods: [caiman], variant: plain}\n"
            "  - {tasks: [single_wall], methods: [caiman], variant: open, set: {task.arena: null}}\n"
        },
    )
    runs = {(r.task.name, r.variant): r for r in expand(catalog, "arms", "mine")}
    wall = runs[("single_wall", "plain")]
    assert wall.task.arena is not None and wall.task.arena.x == (-1.0, 6.5)
    assert wall.train.ppo.learning_rate == 1e-4  # after the profile's defaults
    free = runs[("single_object", "plain")]
    assert free.task.arena is None and free.train.ppo.learning_rate == 3e-4
    assert runs[("single_wall", "open")].task.arena is None  # the arm's set wins
    plain = TaskSpec.model_validate(catalog.task("single_wall").model_dump())
    assert runs[("single_wall", "open")].task == plain.model_copy(update={"arena": None})
    with pytest.raises(SpecError) as err:
        expand(
            _write_catalog(tmp_path, {"mine": "task_defaults: {single_wal: {task.arena: null}}\n"}),
            "arms",
            "mine",
        )
    assert (
        "mine.yaml" in str(err.value) and "task_defaults" in str(err.value) and "single_wal" in str(err.value)
    )


def test_a_profile_that_extends_another_starts_from_its_layers_and_wins_over_them(tmp_path: Path) -> None:
    """`extends: base`: the base's defaults, task_defaults, set, seeds and iterations apply first and
    the profile's own entries over them, in a registry profile and in an experiment's entry of
    another name; a profile its registry namesake already bases is refused `extends`."""
    catalog = _write_catalog(
        tmp_path,
        {
            "base": "description: the base\n"
            "seeds: [3]\n"
            "iterations: {single_object: 7, single_wall: 9}\n"
            "defaults: {train.ppo.learning_rate: 3.0e-4, train.ppo.init_noise_std: 0.5}\n"
            "task_defaults: {single_wall: {task.arena: {x: [-1.0, 6.5], y: [-3.0, 3.0]}}}\n"
            "set: {train.num_envs: 64, train.eval_num_envs: 16}\n",
            "child": "extends: base\ndefaults: {train.ppo.learning_rate: 1.0e-4}\nset: {train.num_envs: 32}\n",
        },
        {
            "arms": "seeds: [0]\n"
            "groups: [{tasks: [single_object, single_wall], methods: [caiman]}]\n"
            "profiles:\n"
            "  mine: {extends: child, seeds: [5], set: {train.eval_num_envs: 8}}\n"
        },
    )
    for profile, seeds, envs, eval_envs in (("child", [3], 32, 16), ("mine", [5], 32, 8)):
        runs = {r.task.name: r for r in expand(catalog, "arms", profile)}
        assert sorted({r.seed for r in runs.values()}) == seeds, profile
        wall, free = runs["single_wall"], runs["single_object"]
        assert (wall.train.iterations, free.train.iterations) == (9, 7)
        assert wall.task.arena is not None and wall.task.arena.x == (-1.0, 6.5) and free.task.arena is None
        for run in runs.values():
            ppo = run.train.ppo
            assert (ppo.learning_rate, ppo.init_noise_std) == (1e-4, 0.5), profile  # the child's default wins
            assert (run.train.num_envs, run.train.eval_num_envs) == (envs, eval_envs), profile
    # a child with nothing of its own resolves to its base's runs but for the profile's name
    same = _write_catalog(tmp_path, {"child": "extends: base\n"})
    child, base = (expand(same, "arms", p) for p in ("child", "base"))
    assert {r.profile for r in child} == {"child"}
    assert [r.model_dump(exclude={"profile"}) for r in child] == [
        r.model_dump(exclude={"profile"}) for r in base
    ]


@pytest.mark.parametrize(
    ("child", "experiment_profiles", "expected"),
    [
        ("extends: huge\n", "", ["child.yaml", "extends", "unknown profile 'huge'", "known: base, child"]),
        ("extends: child\n", "", ["child.yaml", "extends", "circle: child -> child"]),
        ("", "  base: {extends: child}\n", ["arms.yaml", "profiles.base.extends", "already builds on"]),
        ("", "  mine: {extends: huge}\n", ["arms.yaml", "profiles.mine.extends", "unknown profile 'huge'"]),
    ],
)
def test_a_bad_extends_is_one_error_naming_the_file_and_the_field(
    tmp_path: Path, child: str, experiment_profiles: str, expected: list[str]
) -> None:
    catalog = _write_catalog(
        tmp_path,
        {"base": "set: {train.num_envs: 64}\n", "child": child or "extends: base\n"},
        {
            "arms": "seeds: [0]\ngroups: [{tasks: [single_object], methods: [caiman]}]\n"
            + (f"profiles:\n{experiment_profiles}" if experiment_profiles else "")
        },
    )
    profile = "child" if child else experiment_profiles.split(":")[0].strip()
    with pytest.raises(SpecError) as err:
        expand(catalog, "arms", profile)
    for part in expected:
        assert part in str(err.value), (part, str(err.value))


_DIAGNOSIS_EXPORTS = sorted((REPO / "reports" / "diagnosis").glob("*/histories.csv"))


@pytest.mark.parametrize("histories", _DIAGNOSIS_EXPORTS, ids=[p.parent.name for p in _DIAGNOSIS_EXPORTS])
def test_every_committed_diagnosis_run_still_resolves_from_its_rung(
    catalog: Catalog, histories: Path
) -> None:
    """A change of a profile or a default must not change what a committed rung's arms are: each
    exported run's hash is one its rung YAML resolves to today, under the export's profile and overrides."""
    import pandas as pd

    from caiman.report.manifest import read_manifest

    manifest = read_manifest(histories)
    rung = REPO / "experiments" / "diagnosis" / f"{histories.parent.name}.yaml"
    runs = expand(catalog, str(rung), manifest.profile, manifest.overrides or None)
    resolved = {r.hash: (r.task.name, r.variant, r.seed) for r in runs}
    exported = pd.read_csv(histories, usecols=["task", "variant", "seed", "hash"], dtype={"hash": str})
    exported = exported.drop_duplicates("hash")
    for row in exported.itertuples():
        assert resolved.get(row.hash) == (row.task, row.variant, row.seed), f"{rung.name}: {row}"
