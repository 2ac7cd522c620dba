"""Against a real `mlflow server` on 127.0.0.1 (sqlite backend, proxied artifacts) started here: a
local sweep read back through the REST API, and the Ray executor on a local Ray (num_cpus=2)."""

from __future__ import annotations

import os
import signal
import urllib.parse
from pathlib import Path
from types import SimpleNamespace

import pytest
import torch

from caiman.catalog import Catalog
from caiman.orchestrate.expand import expand

from .tracking import mlflow_server, rest, run_checkpoint, use_store, write_experiment

pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("sweep_server")]  # one server per module


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    folder = tmp_path_factory.mktemp("server")
    with mlflow_server(folder) as url:
        yield SimpleNamespace(url=url, folder=folder)


@pytest.fixture
def remote(server, tmp_path: Path, monkeypatch):
    """This test's folder (checkpoints, catalog), logging to the server."""
    use_store(tmp_path, monkeypatch, copy=False)
    monkeypatch.setenv("MLFLOW_TRACKING_URI", server.url)
    return server


@pytest.fixture
def alarm():
    """Fail instead of hanging (a Ray task that can never be scheduled waits forever)."""

    def expire(signum, frame):
        raise TimeoutError("the test ran past its alarm")

    old = signal.signal(signal.SIGALRM, expire)
    # ~26 s on a quiet 2-core machine; 180 s ran out with four training processes beside the suite
    signal.alarm(360)
    yield
    signal.alarm(0)
    signal.signal(signal.SIGALRM, old)


def _search(url: str, experiment: str) -> list[dict]:
    exp = rest(url, f"/api/2.0/mlflow/experiments/get-by-name?experiment_name={experiment}")["experiment"]
    return rest(url, "/api/2.0/mlflow/runs/search", {"experiment_ids": [exp["experiment_id"]]}).get(
        "runs", []
    )


def _history(url: str, run_id: str, key: str) -> list[int]:
    query = urllib.parse.urlencode({"run_id": run_id, "metric_key": key, "max_results": 1000})
    metrics = rest(url, f"/api/2.0/mlflow/metrics/get-history?{query}").get("metrics", [])
    return sorted(int(m.get("step", 0)) for m in metrics)


def _tags(run: dict) -> dict[str, str]:
    return {t["key"]: t["value"] for t in run["data"].get("tags", [])}


def test_rest_api_answers_with_the_sweep(remote, tmp_path: Path, monkeypatch) -> None:
    from caiman.orchestrate.sweep import run_local
    from caiman.track.models import resolve_residual

    monkeypatch.setenv("CAIMAN_EVAL_GIFS", "1")  # the one run here with its evaluation GIFs
    registry = write_experiment(
        tmp_path / "catalog",
        "rest",
        [{"tasks": ["single_object"], "methods": ["caiman"]}],
        profiles={"smoke": {"set": {"train.eval_interval": 6}}},
    )
    (spec,) = expand(Catalog([registry]), "rest")
    result = run_local([spec], workers=1, gifs=True)
    assert result.counts() == {"FINISHED": 1}, [s.error for s in result.states]

    (run,) = _search(remote.url, "rest")
    run_id = run["info"]["run_id"]
    assert run["info"]["status"] == "FINISHED"
    tags = _tags(run)
    assert tags["caiman.hash"] == spec.hash and tags["caiman.task"] == "single_object"
    assert (
        tags["caiman.method"] == "caiman" and tags["caiman.seed"] == "0" and tags["caiman.profile"] == "smoke"
    )
    params = {p["key"]: p["value"] for p in run["data"]["params"]}
    assert params["train.iterations"] == "6" and params["train.eval_interval"] == "6"
    assert _history(remote.url, run_id, "progress/iteration") == list(range(7))
    assert _history(remote.url, run_id, "reward/total") == list(range(1, 7))
    assert _history(remote.url, run_id, "eval/success_rate") == [0, 6]
    filtered = rest(
        remote.url,
        "/api/2.0/mlflow/runs/search",
        {"experiment_ids": [run["info"]["experiment_id"]], "filter": "tags.`caiman.task` = 'single_wall'"},
    )
    assert not filtered.get("runs")
    listing = rest(remote.url, f"/api/2.0/mlflow/artifacts/list?run_id={run_id}&path=eval")
    assert sorted(f["path"] for f in listing["files"]) == ["eval/eval_00000.gif", "eval/eval_00006.gif"]
    # the registered residual, through the server's registry and artifact proxy
    alias = rest(
        remote.url, "/api/2.0/mlflow/registered-models/alias?name=residual-single_object&alias=seed0"
    )
    assert alias["model_version"]["run_id"] == run_id
    _, path = resolve_residual("single_object", "seed0")
    state = torch.load(run_checkpoint(tmp_path / ".caiman" / "runs", spec.hash), weights_only=False)
    saved = torch.load(path, weights_only=True)["state_dict"]
    assert all(torch.equal(saved[k], v) for k, v in state["dynamics"]["model"].items())


def test_ray_executor_on_a_local_ray(remote, tmp_path: Path, alarm, monkeypatch) -> None:
    ray = pytest.importorskip("ray")
    from caiman.orchestrate.ray_executor import run_ray

    # a driver with more cores than the Ray it starts: tasks must ask for Ray's CPUs, not the host's
    monkeypatch.setattr(os, "cpu_count", lambda: 16)

    registry = write_experiment(
        tmp_path / "catalog",
        "cluster",
        [{"tasks": ["single_object"], "methods": ["heuristics", "cai_kinematic"]}],
    )
    specs = expand(Catalog([registry]), "cluster")
    try:
        result = run_ray(specs, workers=2, retries=0, gifs=False, num_cpus=2)
        assert result.counts() == {"FINISHED": 2}, [s.error for s in result.states]
        again = run_ray(specs, workers=2, retries=0, gifs=False, num_cpus=2)
        assert again.counts() == {"SKIPPED": 2}
    finally:
        ray.shutdown()
    runs = _search(remote.url, "cluster")
    assert sorted(_tags(r)["caiman.hash"] for r in runs) == sorted(s.hash for s in specs)
    for run in runs:
        assert run["info"]["status"] == "FINISHED"
        assert _history(remote.url, run["info"]["run_id"], "reward/total") == list(range(1, 7))
        assert _history(remote.url, run["info"]["run_id"], "eval/success_rate") == [0, 3, 6]
    for spec in specs:  # the workers wrote where the driver told them
        assert run_checkpoint(tmp_path / ".caiman" / "runs", spec.hash).is_file()
