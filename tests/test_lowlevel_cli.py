"""`caiman lowlevel train/eval` through the real entry point, on a temporary sqlite store."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest

from caiman.faults import InjectedFault

from .tracking import use_store


def test_eval_without_a_registered_policy_names_the_training_command(
    cli, tmp_path: Path, monkeypatch
) -> None:
    use_store(tmp_path, monkeypatch, copy=False)
    res = cli("lowlevel", "eval", "--robot", "go2")
    assert res.code == 2 and len(res.err.strip().splitlines()) == 1
    assert "lowlevel-go2@latest" in res.err and "caiman lowlevel train --robot go2" in res.err
    assert not (tmp_path / "mlflow.db").exists()
    res = cli("lowlevel", "train", "--robot", "spot")
    assert res.code == 2 and "no low-level spec; known: go2" in res.err


def test_a_lowlevel_run_resumes_from_its_uploaded_checkpoint_on_another_machine(
    cli, tmp_path, monkeypatch
) -> None:
    """The checkpoint uploaded to the MLflow run resumes it in an empty work folder (another machine),
    as an HL run resumes, and the result is the run trained straight through."""
    from caiman.track.query import metric_history
    from caiman.track.store import client

    def lowlevel_runs() -> list:
        c = client()
        return c.search_runs([c.get_experiment_by_name("lowlevel").experiment_id])

    use_store(tmp_path, monkeypatch)
    short = ("--profile", "smoke", "--set", "train.eval_episodes=0")
    monkeypatch.setenv("CAIMAN_WORKDIR", str(tmp_path / "machine-a"))
    assert cli("lowlevel", "train", *short, "--set", "train.iterations=2").code == 0
    monkeypatch.setenv("CAIMAN_WORKDIR", str(tmp_path / "machine-b"))
    res = cli("lowlevel", "train", *short, "--set", "train.iterations=4")
    assert res.code == 0, res.err
    assert f"resuming from the checkpoint in {tmp_path / 'machine-b'}" in res.out
    (run,) = lowlevel_runs()
    resumed = metric_history(run.info.run_id, "reward/total")
    assert list(resumed["step"]) == [1, 2, 3, 4]

    (tmp_path / "straight").mkdir()
    use_store(tmp_path / "straight", monkeypatch)
    monkeypatch.setenv("CAIMAN_WORKDIR", str(tmp_path / "machine-c"))
    assert cli("lowlevel", "train", *short, "--set", "train.iterations=4").code == 0
    (straight,) = lowlevel_runs()
    assert list(metric_history(straight.info.run_id, "reward/total")["value"]) == list(resumed["value"])


def test_a_fault_fails_the_lowlevel_run_and_a_rerun_resumes_it(cli, tmp_path, monkeypatch) -> None:
    """CAIMAN_FAULT reaches LL runs as it reaches HL runs: an exception inside training fails the
    MLflow run with the error kept, and a rerun resumes it from its checkpoint to the run trained
    straight through; a NaN fault resets the envs it hit as unstable."""
    from caiman.track.query import metric_history
    from caiman.track.store import client

    def lowlevel_runs() -> list:
        c = client()
        return c.search_runs([c.get_experiment_by_name("lowlevel").experiment_id])

    use_store(tmp_path, monkeypatch)
    short = ("--profile", "smoke", "--set", "train.eval_episodes=0", "--set", "train.iterations=4")
    short += ("--set", "train.checkpoint_interval=2")
    monkeypatch.setenv("CAIMAN_WORKDIR", str(tmp_path / "work"))
    monkeypatch.setenv("CAIMAN_FAULT", "raise@3")
    monkeypatch.setenv("CAIMAN_FAULT_ONCE", str(tmp_path / "fired"))
    with pytest.raises(InjectedFault, match="iteration 3"):  # the command exits 1 with its traceback
        cli("lowlevel", "train", *short)
    (run,) = lowlevel_runs()
    assert run.info.status == "FAILED"
    assert "InjectedFault: injected fault at iteration 3" in run.data.tags["caiman.error"]
    second = cli("lowlevel", "train", *short)
    assert second.code == 0, second.err
    assert "resuming from the checkpoint" in second.out
    (run,) = lowlevel_runs()
    assert run.info.status == "FINISHED"
    faulted = metric_history(run.info.run_id, "reward/total")

    (tmp_path / "straight").mkdir()
    use_store(tmp_path / "straight", monkeypatch)
    monkeypatch.setenv("CAIMAN_WORKDIR", str(tmp_path / "straight-work"))
    monkeypatch.delenv("CAIMAN_FAULT")
    assert cli("lowlevel", "train", *short).code == 0
    (straight,) = lowlevel_runs()
    assert list(metric_history(straight.info.run_id, "reward/total")["value"]) == list(faulted["value"])

    (tmp_path / "nan").mkdir()
    use_store(tmp_path / "nan", monkeypatch)
    monkeypatch.setenv("CAIMAN_WORKDIR", str(tmp_path / "nan-work"))
    monkeypatch.setenv("CAIMAN_FAULT", "nan@2:3")  # after 2 iterations: logged at step 3, as in HL runs
    assert cli("lowlevel", "train", *short).code == 0
    (hit,) = lowlevel_runs()
    assert list(metric_history(hit.info.run_id, "env/unstable_resets")["value"]) == [0.0, 0.0, 3.0, 0.0]


def test_train_registers_the_policy_and_eval_reads_it(cli, tmp_path: Path, monkeypatch) -> None:
    from mlflow.tracking import MlflowClient

    uri = use_store(tmp_path, monkeypatch)
    res = cli("lowlevel", "train", "--profile", "smoke", "--set", "train.iterations=3")
    assert res.code == 0, res.err
    assert "FINISHED lowlevel-go2-smoke " in res.out and "falls" in res.out
    c = MlflowClient(tracking_uri=uri, registry_uri=uri)
    # a smoke policy has its own registered model: lowlevel-go2, what a Go2 run loads, stays empty
    (version,) = c.search_model_versions("name = 'lowlevel-go2-smoke'")
    assert int(version.version) == 1 and c.search_model_versions("name = 'lowlevel-go2'") == []
    assert int(c.get_model_version_by_alias("lowlevel-go2-smoke", "seed0").version) == 1
    res = cli("lowlevel", "eval", "--episodes", "4", "--seconds", "2")
    assert res.code == 2 and "no registered model lowlevel-go2@latest" in res.err
    res = cli("lowlevel", "eval", "--profile", "smoke", "--episodes", "4", "--seconds", "2")
    assert res.code == 0, res.err
    assert "lowlevel-go2-smoke version 1: 4 episodes of 2 s" in res.out
    assert all(f"{axis}: tracking RMS" in res.out for axis in ("vx", "vy", "wz"))

    # the README's order: train at the smoke profile, then `caiman lowlevel report --robot go2`
    # leaves the committed-report folder alone
    res = cli("lowlevel", "report", "--episodes", "4", "--seconds", "2")
    assert res.code == 2 and "no registered model lowlevel-go2@latest" in res.err
    assert not (tmp_path / "reports").exists()
    # the report: the registered policy and its spec, the history, a fresh evaluation, the README
    res = cli("lowlevel", "report", "--profile", "smoke", "--episodes", "4", "--seconds", "2", "--out", "rep")
    assert res.code == 0, res.err
    rep = tmp_path / "rep"
    assert {p.name for p in rep.iterdir()} == {
        "README.md",
        "policy.pt",
        "spec.json",
        "history.csv",
        "eval.json",
        "curves.png",
        "curves.pdf",
    }
    registered = Path(c.download_artifacts(version.run_id, "policy/policy.pt", str(tmp_path / "dl")))
    assert (rep / "policy.pt").read_bytes() == registered.read_bytes()
    spec = json.loads((rep / "spec.json").read_text())
    assert spec["profile"] == "smoke" and spec["train"]["iterations"] == 3
    history = pd.read_csv(rep / "history.csv")
    assert list(history["iteration"]) == [1, 2, 3] and "tracking/rms_vx" in history
    result = json.loads((rep / "eval.json").read_text())
    assert result["evaluation"]["episodes"] == 4 and result["training"]["iterations"] == 3
    # history.csv keeps 6 significant digits, so its sum matches to ~5e-6 relative
    assert result["training"]["compute_s"] == pytest.approx(
        (history["perf/collect_s"] + history["perf/learn_s"]).sum(), rel=1e-5
    )
    readme = (rep / "README.md").read_text()
    assert readme.startswith("# lowlevel-go2-smoke version 1\n")
    assert f"{result['evaluation']['rms']['vx']:.3f}" in readme
    # a report of another profile's policy is refused in one line, and replaces it with --force
    before = {p.name: p.read_bytes() for p in rep.iterdir()}
    spec_json = json.loads((rep / "spec.json").read_text())
    (rep / "spec.json").write_text(json.dumps({**spec_json, "profile": "default"}))
    before["spec.json"] = (rep / "spec.json").read_bytes()
    args = ("lowlevel", "report", "--profile", "smoke", "--episodes", "4", "--seconds", "2", "--out", "rep")
    res = cli(*args)
    assert res.code == 2 and len(res.err.strip().splitlines()) == 1, res.err
    assert "holds the report of a go2 default-profile policy" in res.err and "--force" in res.err
    assert {p.name: p.read_bytes() for p in rep.iterdir()} == before
    res = cli(*args, "--force")
    assert res.code == 0, res.err
    assert json.loads((rep / "spec.json").read_text()) == spec_json
    # without --out: reports/lowlevel-go2-smoke, never the committed reports/lowlevel-go2
    res = cli("lowlevel", "report", "--profile", "smoke", "--episodes", "2", "--seconds", "2")
    assert res.code == 0, res.err
    assert [p.name for p in (tmp_path / "reports").iterdir()] == ["lowlevel-go2-smoke"]
    # the folder's policy runs the Go2 without the store
    from caiman.catalog import Catalog
    from caiman.orchestrate.lowlevel_policy import lowlevel_policy_for
    from caiman.sim import scene
    from caiman.sim.lowlevel.factory import make_lowlevel

    monkeypatch.setenv("CAIMAN_LOWLEVEL_POLICY", str(rep / "policy.pt"))
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path / 'gone' / 'mlflow.db'}")
    task = Catalog().task("single_object").model_copy(update={"robot": "go2"})
    ll = make_lowlevel(task, scene.build_model(task), lowlevel_policy_for(task))
    assert ll.spec.model_dump(mode="json") == spec


def test_bench_robot_compares_the_go2_with_the_planar_base(cli, tmp_path: Path, monkeypatch) -> None:
    import torch

    use_store(tmp_path, monkeypatch, copy=False)
    res = cli("bench", "robot", "--num-envs", "4")
    assert res.code == 2 and "caiman lowlevel train --robot go2" in res.err
    assert len(res.err.strip().splitlines()) == 1

    class Zeros(torch.nn.Module):
        def forward(self, obs: torch.Tensor) -> torch.Tensor:
            return torch.zeros(obs.shape[0], 12)

    policy = tmp_path / "zeros.pt"
    torch.jit.script(Zeros()).save(str(policy))
    monkeypatch.setenv("CAIMAN_LOWLEVEL_POLICY", str(policy))
    res = cli("bench", "robot", "--num-envs", "4", "--json")
    assert res.code == 0, res.err
    (row,) = json.loads(res.out).values()
    assert row["planar_hl_steps_per_s"] > 0 and row["go2_hl_steps_per_s"] > 0
    assert row["go2_over_planar"] == row["go2_hl_steps_per_s"] / row["planar_hl_steps_per_s"]
    # 10 policy inferences and 40 physics steps of a 12-joint robot per HL step, against 20 planar ones
    assert row["go2_over_planar"] < 1.0
