"""The MLflow run tracker on a real sqlite store: find-or-create by hash, batched metric rows that
survive a crash between batches without repeated steps, failing, and idempotent registration."""

from __future__ import annotations

from pathlib import Path

import pytest

from caiman.catalog import Catalog
from caiman.orchestrate.expand import resolve_single
from caiman.track.run import PROGRESS_KEY, RunTracker, flatten

from .tracking import steps, use_store

KEYS = [f"m/{i:02d}" for i in range(29)]  # 30 metrics a row with the progress marker


@pytest.fixture
def store(tmp_path: Path, monkeypatch) -> str:
    return use_store(tmp_path, monkeypatch)


@pytest.fixture
def spec(catalog: Catalog):
    return resolve_single(catalog, "single_object", "caiman", 0, "smoke")


def _rows(first: int, last: int) -> list[tuple[int, dict[str, float]]]:
    return [(it, {k: float(it) for k in KEYS}) for it in range(first, last + 1)]


def test_open_finds_the_run_of_a_hash(store, spec) -> None:
    a = RunTracker.open(spec)
    a.fail("boom")
    assert a.client.get_run(a.run_id).info.status == "FAILED"
    b = RunTracker.open(spec)
    run = b.client.get_run(b.run_id)
    assert b.run_id == a.run_id and run.info.status == "RUNNING"
    assert run.data.params == flatten(spec.model_dump(mode="json"))
    assert run.data.tags["caiman.error"] == "boom" and b.last_step() == -1


def test_a_crash_between_metric_batches_repeats_no_step(store, spec, monkeypatch) -> None:
    """60 rows of 30 metrics need two log_batch calls; the process dies after the first."""
    tracker = RunTracker.open(spec)
    real = tracker.client.log_batch
    calls = []

    def dies_on_second(run_id, metrics=(), **kw):
        calls.append(len(metrics))
        if len(calls) == 2:
            raise KeyboardInterrupt  # not retried, like SIGKILL it ends the flush
        return real(run_id, metrics=metrics, **kw)

    monkeypatch.setattr(tracker.client, "log_batch", dies_on_second)
    with pytest.raises(KeyboardInterrupt):
        tracker.log_metrics(_rows(1, 60))
    assert all(n <= 1000 for n in calls)
    monkeypatch.setattr(tracker.client, "log_batch", real)
    last = tracker.last_step()
    assert 0 < last < 60
    for key in KEYS:  # complete rows only: nothing stored beyond the last marker
        assert steps(tracker.run_id, key) == list(range(1, last + 1))
    # the trainer's resume logs the rows after last_step() again
    tracker.log_metrics([r for r in _rows(1, 60) if r[0] > last])
    for key in [*KEYS, PROGRESS_KEY]:
        assert steps(tracker.run_id, key) == list(range(1, 61)), key


def test_a_row_wider_than_a_batch_ends_with_its_marker(store, spec, monkeypatch) -> None:
    tracker = RunTracker.open(spec)
    real = tracker.client.log_batch
    batches = []

    def record(run_id, metrics=(), **kw):
        batches.append([m.key for m in metrics])
        return real(run_id, metrics=metrics, **kw)

    monkeypatch.setattr(tracker.client, "log_batch", record)
    tracker.log_metrics([(1, {f"w/{i:04d}": 1.0 for i in range(1500)})])
    assert [len(b) for b in batches] == [1000, 501] and batches[-1][-1] == PROGRESS_KEY
    assert PROGRESS_KEY not in batches[0] and tracker.last_step() == 1


def test_registering_twice_keeps_one_version(store, spec) -> None:
    from caiman.track.models import register_residual

    tracker = RunTracker.open(spec)
    v1 = register_residual(tracker.client, tracker.run_id, spec)
    v2 = register_residual(tracker.client, tracker.run_id, spec)
    assert v1 == v2 == "1"
    assert len(tracker.client.search_model_versions("name = 'residual-single_object'")) == 1
    assert tracker.client.get_model_version_by_alias("residual-single_object", "seed0").version == 1


def test_a_resume_elsewhere_takes_the_uploaded_checkpoint(store, spec, tmp_path: Path) -> None:
    from caiman.orchestrate.checkpoints import fetch_checkpoint

    tracker = RunTracker.open(spec)
    local = tmp_path / "here" / "checkpoint.pt"
    local.parent.mkdir()
    local.write_bytes(b"state at iteration 3")
    tracker.log_checkpoint(local, 3)
    assert tracker.client.get_run(tracker.run_id).data.tags["caiman.checkpoint_iteration"] == "3"
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    fetch_checkpoint(tracker, elsewhere)
    assert (elsewhere / "checkpoint.pt").read_bytes() == b"state at iteration 3"
    empty = RunTracker.open(resolve_single(Catalog([]), "single_wall", "caiman", 0, "smoke"))
    fetch_checkpoint(empty, tmp_path / "none")  # nothing uploaded: start from scratch
    assert not (tmp_path / "none" / "checkpoint.pt").exists()


def test_artifacts_live_beside_the_sqlite_store_not_the_working_folder(tmp_path: Path, monkeypatch) -> None:
    """A store outside the work tree (a background queue's) keeps its models with it: a registered
    residual written from one checkout is found from another."""
    from caiman.track.store import client, ensure_experiment

    (tmp_path / "store").mkdir()
    (tmp_path / "checkout").mkdir()
    use_store(tmp_path / "store", monkeypatch)
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path / 'store' / 'mlflow.db'}")
    monkeypatch.chdir(tmp_path / "checkout")
    exp = client().get_experiment(ensure_experiment("elsewhere"))
    assert exp.artifact_location == (tmp_path / "store" / "mlartifacts" / "elsewhere").as_uri()
