"""`caiman tune`: a tiny Optuna study on the smoke experiment (heuristics on one task, 3 iterations)."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from caiman.errors import SpecError

FAST = {
    "train.iterations": 2,
    "train.eval_interval": 1,
    "train.num_envs": 8,
    "train.eval_episodes": 8,
    "train.eval_num_envs": 8,
    "train.checkpoint_interval": 2,
}


@pytest.fixture
def isolated(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path / 'mlflow.db'}")
    monkeypatch.setenv("CAIMAN_EVAL_GIFS", "0")
    return tmp_path


def space(path, pruner="none", **extra):
    data = {
        "tasks": ["single_object"],
        "methods": ["heuristics"],
        "seeds": [0],
        "pruner": pruner,
        "params": {
            "method.w5": {"type": "log_float", "low": 0.001, "high": 0.1},
            "method.noise_beta": {"type": "float", "low": 0.0, "high": 1.0},
        },
        **extra,
    }
    path.write_text(yaml.safe_dump(data))
    return path


def _trial_runs(study):
    from caiman.track.store import client

    c = client()
    exp = c.get_experiment_by_name("tune-smoke")
    return c.search_runs([exp.experiment_id], filter_string="tags.`caiman.kind` = 'trial'")


def test_study_finishes_and_a_rerun_continues(isolated):
    from caiman.tune import tune

    sp = space(isolated / "space.yaml")
    res = tune("smoke", sp, trials=3, cli_sets=FAST, echo=None)
    assert (res.complete, res.pruned, res.failed) == (3, 0, 0)
    assert res.study == "smoke-smoke-tune"
    assert (isolated / ".caiman/tune/smoke-smoke-tune.journal").is_file()
    overlay = yaml.safe_load(res.overlay.read_text())
    assert set(overlay) == {"method.w5", "method.noise_beta"} and overlay == res.best_params
    assert 0.0 <= res.best_value <= 1.0

    res2 = tune("smoke", sp, trials=4, cli_sets=FAST, echo=None)
    assert res2.complete == 4 and len(res2.trials) == 4
    runs = _trial_runs(res2.study)
    assert sorted(int(r.data.tags["caiman.trial"]) for r in runs) == [0, 1, 2, 3]
    parents = {r.data.tags["mlflow.parentRunId"] for r in runs}
    assert len(parents) == 1
    assert all(r.data.tags["caiman.state"] == "COMPLETE" for r in runs)
    assert all("tune/objective" in r.data.metrics and "method.w5" in r.data.params for r in runs)


def test_a_line_per_trial_as_it_finishes(isolated):
    from caiman.tune import tune

    sp = space(isolated / "space.yaml")
    lines: list[str] = []
    tune("smoke", sp, trials=2, cli_sets=FAST, echo=lines.append)
    assert [line.split(":")[0] for line in lines[:2]] == ["trial 0 complete", "trial 1 complete"]
    assert "method.noise_beta=" in lines[0] and "method.w5=" in lines[0]
    assert lines[2].startswith("study smoke-smoke-tune: 2 complete")
    lines.clear()
    tune("smoke", sp, trials=3, cli_sets=FAST, echo=lines.append)  # a rerun repeats no earlier trial
    assert [line.split(":")[0] for line in lines if line.startswith("trial ")] == ["trial 2 complete"]


def test_pruned_trial_is_recorded(isolated):
    from caiman.tune import tune

    sp = space(isolated / "space.yaml", pruner="threshold", threshold=2.0)  # success <= 1 < 2: prune
    res = tune("smoke", sp, trials=1, cli_sets=FAST, echo=None)
    assert (res.complete, res.pruned, res.failed) == (0, 1, 0)
    assert res.trials[0]["state"] == "PRUNED" and res.overlay is None
    (run,) = _trial_runs(res.study)
    assert run.data.tags["caiman.state"] == "PRUNED"


def test_rdb_url_storage_and_rerun_counts_pruned(isolated):
    from caiman.tune import tune

    sp = space(isolated / "space.yaml", pruner="threshold", threshold=2.0)
    url = f"sqlite:///{isolated / 'optuna.db'}"
    res = tune("smoke", sp, trials=1, storage=url, study="s", cli_sets=FAST, echo=None)
    assert res.pruned == 1 and res.storage == url
    again = tune("smoke", sp, trials=1, storage=url, study="s", cli_sets=FAST, echo=None)
    assert len(again.trials) == 1  # the pruned trial counts toward N: nothing new ran


def test_two_workers_share_the_journal(isolated):
    from caiman.tune import tune

    sp = space(isolated / "space.yaml", sampler_seed=0)
    lines: list[str] = []
    res = tune("smoke", sp, trials=3, workers=2, cli_sets={**FAST, "train.iterations": 1}, echo=lines.append)
    assert (res.complete, res.pruned, res.failed) == (3, 0, 0)
    per_trial = [line for line in lines if line.startswith("trial ")]
    assert sorted(line.split()[1] for line in per_trial) == ["0", "1", "2"], lines
    assert lines.index(per_trial[-1]) < next(i for i, x in enumerate(lines) if x.startswith("study "))
    assert sorted(t["number"] for t in res.trials) == [0, 1, 2]
    assert len(_trial_runs(res.study)) == 3
    points = [tuple(sorted(t["params"].items())) for t in res.trials]
    assert len(set(points)) == 3  # a seeded sampler still gives each worker its own points
    more = tune("smoke", sp, trials=4, workers=1, cli_sets={**FAST, "train.iterations": 1}, echo=None)
    assert len({tuple(sorted(t["params"].items())) for t in more.trials}) == 4  # so does a later invocation


@pytest.mark.parametrize(
    ("params", "field"),
    [
        ({"method.w5": {"type": "gaussian", "low": 0, "high": 1}}, "params.method.w5.type"),
        ({"method.w5": {"type": "float", "low": 1, "high": 0.5}}, "params.method.w5"),
        ({"method.w5": {"type": "log_float", "low": 0, "high": 1}}, "params.method.w5"),
        (
            {"train.policy.activation": {"type": "categorical", "choices": []}},
            "params.train.policy.activation",
        ),
        ({"policy.w5": {"type": "float", "low": 0, "high": 1}}, "params.policy.w5"),
        ({"method.nope": {"type": "float", "low": 0, "high": 1}}, "params.method.nope"),
    ],
)
def test_bad_space_file_names_the_field(isolated, params, field):
    from caiman.tune import tune

    sp = isolated / "bad.yaml"
    sp.write_text(yaml.safe_dump({"params": params}))
    with pytest.raises(SpecError) as exc:
        tune("smoke", sp, trials=1, cli_sets=FAST, echo=None)
    assert exc.value.source == str(sp)
    assert field in str(exc.value) and "\n" not in str(exc.value)


def test_bad_space_file_through_the_cli_is_one_line_exit_2(cli, tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    bad = tmp_path / "space.yaml"
    bad.write_text("params:\n  method.sigma: {type: gaussian, low: 0.1, high: 1.0}\n")
    res = cli("tune", "smoke", "--space", str(bad), "--trials", "2")
    assert res.code == 2 and len(res.err.strip().splitlines()) == 1, res.err
    assert "space.yaml" in res.err and "method.sigma" in res.err
    assert not (tmp_path / ".caiman").exists() and not (tmp_path / "mlflow.db").exists()
    res = cli("tune", "smoke", "--space", str(tmp_path / "missing.yaml"), "--trials", "2")
    assert res.code == 2 and "--space" in res.err


def test_enqueued_point_first_and_a_seeded_sampler_repeats(isolated):
    from caiman.tune import tune

    sp = space(
        isolated / "space.yaml", sampler_seed=7, enqueue=[{"method.w5": 0.01, "method.noise_beta": 0.5}]
    )
    a = tune("smoke", sp, trials=2, study="a", cli_sets=FAST, echo=None)
    b = tune("smoke", sp, trials=2, study="b", cli_sets=FAST, echo=None)
    assert a.trials[0]["params"] == {"method.w5": 0.01, "method.noise_beta": 0.5}
    assert [t["params"] for t in a.trials] == [t["params"] for t in b.trials]  # same seed, same points
    again = tune("smoke", sp, trials=3, study="a", cli_sets=FAST, echo=None)  # not enqueued twice
    assert sum(t["params"] == a.trials[0]["params"] for t in again.trials) == 1


def test_enqueued_point_must_name_known_params(isolated):
    from caiman.tune import tune

    sp = space(isolated / "space.yaml", enqueue=[{"method.sigma": 0.5}])
    with pytest.raises(SpecError, match=r"enqueue\[0\] names method.sigma, not in params"):
        tune("smoke", sp, trials=1, cli_sets=FAST, echo=None)


def test_a_trial_left_running_by_a_dead_worker_is_failed_and_refilled(isolated):
    """A worker SIGKILLed mid-trial leaves it RUNNING; the next invocation marks it FAIL (this host,
    dead pid), keeps a live worker's trial, and tops the study up with a new trial."""
    import os
    import socket
    import subprocess
    import sys

    import optuna

    from caiman.tune import _storage, fail_stale_trials, tune

    sp = space(isolated / "space.yaml")
    journal = str(isolated / "j.journal")
    study = optuna.create_study(study_name="s", storage=_storage(journal), direction="maximize")
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    for pid in (dead.pid, os.getpid()):
        trial = study.ask()
        trial.set_user_attr("host", socket.gethostname())
        trial.set_user_attr("pid", pid)
    assert fail_stale_trials(study) == [0]
    states = [t.state.name for t in study.get_trials()]
    assert states == ["FAIL", "RUNNING"]
    res = tune("smoke", sp, trials=1, study="s", storage=journal, cli_sets=FAST, echo=None)
    assert (res.complete, res.failed) == (1, 1)
