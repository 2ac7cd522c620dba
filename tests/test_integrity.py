"""No result may be silently wrong: a run's local state belongs to one MLflow run, a resume never
skips iterations, hollow histories are flagged, and damaged checkpoints or work folders are handled.
Real MuJoCo training at the smoke budget against a sqlite MLflow store in a temp folder."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from caiman.catalog import Catalog
from caiman.orchestrate.expand import resolve_single

from .tracking import run_checkpoint, steps, use_store, write_experiment

RUN = ("run", "--task", "single_object", "--method", "heuristics", "--profile", "smoke", "--no-gifs")


def _runs(experiment: str) -> list:
    from caiman.track.store import client

    c = client()
    exp = c.get_experiment_by_name(experiment)
    return [] if exp is None else c.search_runs([exp.experiment_id])


def _assert_complete(run_id: str, iterations: int = 6, evals: tuple[int, ...] = (0, 3, 6)) -> None:
    assert steps(run_id, "progress/iteration") == list(range(iterations + 1))
    assert steps(run_id, "eval/success_rate") == list(evals)
    assert steps(run_id, "reward/total") == list(range(1, iterations + 1))


@pytest.fixture
def store(tmp_path: Path, monkeypatch) -> Path:
    use_store(tmp_path, monkeypatch)
    return tmp_path


def test_the_same_spec_in_a_second_experiment_trains_afresh(cli, store: Path) -> None:
    """`caiman run` (experiment adhoc) and then a sweep holding the same spec: the sweep's run is a
    full run of its own (before: it adopted adhoc's finished checkpoint and ended hollow in 0.6 s)."""
    first = cli(*RUN)
    assert first.code == 0, first.out + first.err
    registry = write_experiment(
        store / "cat", "again", [{"tasks": ["single_object"], "methods": ["heuristics"]}]
    )
    second = cli("--catalog", str(registry), "sweep", "again", "--no-gifs")
    assert second.code == 0, second.out + second.err
    (adhoc,), (again,) = _runs("adhoc"), _runs("again")
    assert adhoc.data.tags["caiman.hash"] == again.data.tags["caiman.hash"]
    for run in (adhoc, again):
        assert run.info.status == "FINISHED"
        _assert_complete(run.info.run_id)
    folders = sorted(p.name for p in (store / ".caiman" / "runs" / adhoc.data.tags["caiman.hash"]).iterdir())
    assert folders == sorted([adhoc.info.run_id, again.info.run_id])  # one work folder per MLflow run
    # a report named by the experiment's YAML path reads the store's runs of that experiment
    path = registry / "experiments" / "again.yaml"
    rep = cli("report", str(path), "--out", str(store / "rep"))
    assert rep.code == 0, rep.out + rep.err
    assert f"{path}: from the runs in" in rep.out and "again [smoke]: 1/1 runs finished" in rep.out


def test_a_checkpoint_of_another_run_is_refused(store: Path) -> None:
    """A checkpoint carries its owner's run id; a trainer for another run does not adopt it, and a
    checkpoint without an owner (older layout) cannot resume past iterations the new run never logged."""
    from caiman.learn.loop import ResumeGapError
    from caiman.learn.trainer import Trainer
    from caiman.track.run import RunTracker

    spec = resolve_single(Catalog([]), "single_object", "heuristics", 0, "smoke")
    owner = RunTracker.open(spec)
    folder = store / "work"
    Trainer(spec, folder, sink=owner, nthread=1, owner=owner.run_id).train()
    other = RunTracker.open(spec.model_copy(update={"experiment": "elsewhere"}))
    with pytest.raises(ValueError, match="belongs to tracked run"):
        Trainer(spec, folder, sink=other, nthread=1, owner=other.run_id).train()
    state = torch.load(folder / "checkpoint.pt", weights_only=False)
    state.pop("owner")
    torch.save(state, folder / "checkpoint.pt")
    with pytest.raises(ResumeGapError, match="untrained in this run"):
        Trainer(spec, folder, sink=other, nthread=1, owner=other.run_id).train()
    assert steps(other.run_id, "progress/iteration") == []  # nothing was logged into the new run


def test_status_and_report_flag_a_hollow_finished_run(cli, store: Path) -> None:
    """A run FINISHED in MLflow with metrics at iterations 4-6 only (what the old layout produced):
    `status` marks it INCOMPLETE and `report` does not count it as finished."""
    from caiman.track.run import RunTracker

    registry = write_experiment(
        store / "cat", "hollow", [{"tasks": ["single_object"], "methods": ["heuristics"]}]
    )
    (spec,) = [
        s.model_copy(update={"experiment": "hollow"})
        for s in [resolve_single(Catalog([registry]), "single_object", "heuristics", 0, "smoke")]
    ]
    tracker = RunTracker.open(spec)
    tracker.log_metrics([(4, {"reward/total": 0.0}), (5, {}), (6, {"eval/success_rate": 0.0})])
    tracker.client.set_terminated(tracker.run_id, "FINISHED")
    status = cli("--catalog", str(registry), "status", "hollow")
    assert status.code == 0, status.out + status.err
    assert "INCOMPLETE" in status.out and "evaluations 1/3, iterations logged 3/7" in status.out
    report = cli("--catalog", str(registry), "report", "hollow", "--out", str(store / "rep"))
    assert report.code == 0, report.out + report.err
    assert "0/1 runs finished" in report.out and "history is short" in report.out


@pytest.mark.parametrize("damage", ["empty", "truncated", "garbage"])
def test_a_damaged_checkpoint_resumes_from_the_uploaded_copy(
    cli, store: Path, monkeypatch, damage: str
) -> None:
    """A run that failed at iteration 4 after its checkpoint at 3; its local checkpoint is then
    damaged. The rerun says so in one line, resumes from the copy in its MLflow artifacts and ends
    with every step exactly once (before: every rerun failed until the file was deleted by hand)."""
    monkeypatch.setenv("CAIMAN_FAULT", "raise@4")
    monkeypatch.setenv("CAIMAN_FAULT_ONCE", str(store / "once"))
    failed = cli(*RUN)
    assert failed.code == 1, failed.out + failed.err
    (run,) = _runs("adhoc")
    path = run_checkpoint(store / ".caiman" / "runs", run.data.tags["caiman.hash"])
    good = path.read_bytes()
    path.write_bytes(
        {"empty": b"", "truncated": good[: len(good) // 2], "garbage": b"\x80\x02junk" * 99}[damage]
    )
    again = cli(*RUN)
    assert again.code == 0, again.out + again.err
    warnings = [line for line in again.err.splitlines() if "damaged checkpoint" in line]
    assert len(warnings) == 1 and str(path) in warnings[0], again.err
    assert "resuming from the checkpoint uploaded" in again.err and "Traceback" not in again.err
    assert (path.parent / "checkpoint.pt.damaged").is_file()
    (run,) = _runs("adhoc")
    assert run.info.status == "FINISHED"
    _assert_complete(run.info.run_id)


@pytest.mark.parametrize("command", ["run", "sweep"])
def test_an_unwritable_workdir_is_one_line_and_leaves_no_run(
    cli, store: Path, monkeypatch, command: str
) -> None:
    blocker = store / "a-file"
    blocker.write_text("not a folder")
    monkeypatch.setenv("CAIMAN_WORKDIR", str(blocker / "runs"))
    args = (
        RUN if command == "run" else ("sweep", "smoke", "--task", "single_object", "--method", "heuristics")
    )
    res = cli(*args)
    assert res.code == 2, res.out + res.err
    lines = res.err.strip().splitlines()
    assert len(lines) == 1 and "CAIMAN_WORKDIR" in lines[0] and "cannot write checkpoints" in lines[0]
    assert not _runs("adhoc") and not _runs("smoke")


def test_report_honours_the_registry_flag(cli, store: Path) -> None:
    """`caiman --catalog DIR report EXP` finds EXP in DIR (before: "unknown experiment")."""
    registry = write_experiment(
        store / "cat", "mine", [{"tasks": ["single_object"], "methods": ["heuristics"]}]
    )
    res = cli("--catalog", str(registry), "report", "mine", "--out", str(store / "rep"))
    assert res.code == 0, res.out + res.err
    assert "mine [smoke]: 0/1 runs finished" in res.out
