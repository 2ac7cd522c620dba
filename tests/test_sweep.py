"""A real sweep into a real sqlite MLflow store, at the smoke budget.

One module-scoped sweep (4 runs, 2 parallel workers, through the CLI) is checked from several sides:
`caiman status` before and after, what MLflow holds for every run, the registered residuals, and a
second invocation that runs nothing. Tests that write to the store work on a copy of it.
"""

from __future__ import annotations

import shutil
from pathlib import Path
from types import SimpleNamespace

import pytest
import torch

from caiman.catalog import Catalog
from caiman.orchestrate.expand import expand
from caiman.track.run import HASH_TAG, flatten

from .tracking import run_checkpoint, run_cli, steps, use_store, write_experiment

# one xdist worker for the module, so the module-scoped sweep runs once (two workers would each run it)
pytestmark = pytest.mark.xdist_group("sweep")

EXPERIMENT = "quad"
GROUPS = [{"tasks": ["single_object"], "methods": ["caiman", "heuristics"]}]


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    """status; sweep --workers 2 (2 methods x 2 seeds); status; the same sweep again."""
    folder = tmp_path_factory.mktemp("sweep")
    with pytest.MonkeyPatch.context() as mp:
        use_store(folder, mp)
        registry = write_experiment(
            folder / "catalog", EXPERIMENT, GROUPS, seeds=[0, 1], profiles={"smoke": {"seeds": [0, 1]}}
        )
        reg = ("--catalog", str(registry))
        before = run_cli(*reg, "status", EXPERIMENT)
        first = run_cli(*reg, "sweep", EXPERIMENT, "--workers", "2", "--no-gifs")
        after = run_cli(*reg, "status", EXPERIMENT)
        mtimes = {p: p.stat().st_mtime_ns for p in (folder / ".caiman" / "runs").rglob("*") if p.is_file()}
        second = run_cli(*reg, "sweep", EXPERIMENT, "--workers", "2", "--no-gifs")
        yield SimpleNamespace(
            folder=folder,
            registry=registry,
            specs=expand(Catalog([registry]), EXPERIMENT),
            before=before,
            first=first,
            after=after,
            second=second,
            mtimes=mtimes,
        )


@pytest.fixture
def store(swept, monkeypatch):
    """The swept store, read-only."""
    use_store(swept.folder, monkeypatch, copy=False)
    return swept


def _runs():
    from caiman.track.query import experiment_runs

    return experiment_runs(EXPERIMENT)


def _status_rows(out: str) -> dict[str, list[str]]:
    """hash -> [task, method, seed, hash, status, iteration, last success, duration]."""
    rows = [[c.strip() for c in line.split("│")[1:-1]] for line in out.splitlines() if line.startswith("│")]
    return {r[3]: r for r in rows if len(r) == 8 and r[3] != "hash"}


def test_status_lists_missing_runs_then_finished(store) -> None:
    hashes = {s.hash for s in store.specs}
    assert store.before.code == 0, store.before.err
    before = _status_rows(store.before.out)
    assert set(before) == hashes and {r[4] for r in before.values()} == {"MISSING"}
    assert store.before.out.strip().endswith("4 missing")
    assert store.after.code == 0, store.after.err
    after = _status_rows(store.after.out)
    assert set(after) == hashes and {r[4] for r in after.values()} == {"FINISHED"}
    assert {r[5] for r in after.values()} == {"6/6"}
    assert store.after.out.strip().endswith("4 finished")


def test_parallel_sweep_records_every_run(store) -> None:
    from caiman.track.store import client

    assert store.first.code == 0, store.first.err
    assert "4 runs: 4 finished" in store.first.out
    runs = _runs()
    assert sorted(runs.hash) == sorted(s.hash for s in store.specs)  # one MLflow run per hash
    assert set(runs.status) == {"FINISHED"}
    c = client()
    by_hash = {s.hash: s for s in store.specs}
    for row in runs.itertuples():
        spec = by_hash[row.hash]
        run = c.get_run(row.run_id)
        assert run.info.run_name == f"single_object-{spec.variant}-s{spec.seed}"
        assert run.data.params == flatten(spec.model_dump(mode="json"))
        tags = run.data.tags
        expected = {
            HASH_TAG: spec.hash,
            "caiman.experiment": EXPERIMENT,
            "caiman.task": "single_object",
            "caiman.method": spec.method.name,
            "caiman.variant": spec.variant,
            "caiman.seed": str(spec.seed),
            "caiman.profile": "smoke",
            "caiman.checkpoint_iteration": "6",
        }
        assert {k: tags.get(k) for k in expected} == expected
        assert len(tags["caiman.git_commit"]) == 40 and '"mlflow"' in tags["caiman.versions"]
        # every history complete: each training metric at 1..6, evaluations at 0, 3, 6, no repeats
        assert steps(row.run_id, "progress/iteration") == list(range(7))
        for key in ("reward/total", "loss/surrogate", "perf/steps_per_s", "policy/action_std"):
            assert steps(row.run_id, key) == list(range(1, 7)), key
        assert steps(row.run_id, "eval/success_rate") == [0, 3, 6]
        if spec.method.name == "caiman":
            assert steps(row.run_id, "cai/mean") == list(range(1, 7))
        artifacts = {
            a.path for folder in ("", "checkpoints", "policy") for a in c.list_artifacts(row.run_id, folder)
        }
        assert {"spec.json", "checkpoints/checkpoint.pt", "policy/policy.pt"} <= artifacts
        dynamics = {a.path for a in c.list_artifacts(row.run_id, "dynamics")}
        assert dynamics == ({"dynamics/model.pt"} if spec.method.name == "caiman" else set())
    # the driver had two runs in flight at once: two RUNNING lines before the first FINISHED one (the
    # runs' MLflow times are not used: on a loaded machine one worker's imports can outlast the other's
    # whole smoke run, so their overlap in time says nothing about the scheduler)
    changes = [ln.rsplit(" at ", 1)[0].split()[-1] for ln in store.first.out.splitlines() if " at " in ln]
    changes = [c for c in changes if c in ("RUNNING", "FINISHED")]
    assert changes.index("FINISHED") >= 2 and changes[:2] == ["RUNNING", "RUNNING"], changes


def test_off_a_terminal_each_status_change_is_one_line(store) -> None:
    """A sweep whose output goes to a file (nohup) logs every run's start and end as it happens."""
    import re

    lines = store.first.out.splitlines()
    for spec in store.specs:
        mine = [ln for ln in lines if f"{spec.run_name} [{spec.hash}]" in ln]
        pattern = r"\d{4}-\d\d-\d\d \d\d:\d\d:\d\d .+ (\w+) at (\d+)/(\d+)"
        parsed = [re.match(pattern, ln).groups() for ln in mine]
        assert [p[0] for p in parsed][-2:] == ["RUNNING", "FINISHED"], mine
        assert parsed[-1][1] == parsed[-1][2] == str(spec.train.iterations)


def test_second_invocation_runs_nothing(store) -> None:
    assert store.second.code == 0, store.second.err
    assert "4 runs: 4 skipped" in store.second.out
    assert len(_runs()) == 4
    now = {p: p.stat().st_mtime_ns for p in store.mtimes}
    assert now == store.mtimes  # no worker touched a checkpoint


def test_a_lost_store_skips_the_runs_its_export_holds(store, tmp_path: Path, monkeypatch) -> None:
    """After the store is lost, --skip-exported trains only what the committed export lacks: here
    heuristics seed 0, marked unfinished in the export, is trained; CAIMAN seed 0 is not."""
    from caiman.report import build_report, read_histories
    from caiman.report.export import write_histories

    reg = ("--catalog", str(store.registry))
    monkeypatch.setenv("CAIMAN_CATALOG", str(store.registry))
    export = build_report(EXPERIMENT, None, tmp_path / "export", render_tasks=False).out / "histories.csv"
    monkeypatch.delenv("CAIMAN_CATALOG")
    frame = read_histories(export)
    by = {(s.method.name, s.seed): s.hash for s in store.specs}
    frame.loc[frame["hash"] == by[("heuristics", 0)], "status"] = "RUNNING"
    write_histories(frame, export)
    (tmp_path / "fresh").mkdir()
    use_store(tmp_path / "fresh", monkeypatch)

    res = run_cli(*reg, "sweep", EXPERIMENT, "--seed", "0", "--no-gifs", "--skip-exported", str(export))
    assert res.code == 0, res.err
    assert f"1 of 2 runs finished in {export}: not trained again" in res.out
    assert _runs()["hash"].tolist() == [by[("heuristics", 0)]]
    again = run_cli(*reg, "sweep", EXPERIMENT, "--seed", "1", "--skip-exported", str(export))
    assert again.code == 0 and f"2 of 2 runs finished in {export}" in again.out
    assert len(_runs()) == 1


def test_finished_caiman_runs_register_their_residual(store) -> None:
    from caiman.track.store import client

    c = client()
    runs = _runs().set_index("hash")
    caiman = {s.seed: runs.loc[s.hash, "run_id"] for s in store.specs if s.method.name == "caiman"}
    versions = c.search_model_versions("name = 'residual-single_object'")
    assert sorted(v.run_id for v in versions) == sorted(caiman.values())  # one version per run
    for seed, run_id in caiman.items():
        mv = c.get_model_version_by_alias("residual-single_object", f"seed{seed}")
        assert mv.run_id == run_id and mv.tags["caiman.seed"] == str(seed)
    assert not c.search_model_versions("name = 'residual-single_object' and run_id = 'x'")


def test_an_export_carries_the_residuals_a_lost_store_gets_back(store, tmp_path: Path, monkeypatch) -> None:
    """The report exports each finished CAIMAN run's registered residual byte for byte, and a rebuild
    elsewhere carries them. After the store is lost, `restore-residuals` registers them again: `run:<hash>`
    and `seed<k>` resolve to the trained weights (what transfer pins), in no training run; a second
    restore adds nothing; a damaged file or a folder without residuals is refused, exit 2, nothing written."""
    from caiman.report import build_report
    from caiman.report.residuals import MANIFEST, MODEL_FILE
    from caiman.spec import run_alias
    from caiman.track.models import RESTORED_TAG, resolve_residual
    from caiman.track.store import client

    monkeypatch.setenv("CAIMAN_CATALOG", str(store.registry))
    out = build_report(EXPERIMENT, None, tmp_path / "export", render_tasks=False).out
    caiman = {s.hash: s for s in store.specs if s.method.name == "caiman"}
    assert sorted(p.name for p in (out / "residuals").iterdir()) == sorted(caiman)
    for spec_hash in caiman:
        _, registered = resolve_residual("single_object", run_alias(spec_hash))
        assert (out / "residuals" / spec_hash / MODEL_FILE).read_bytes() == registered.read_bytes()
    rebuilt = build_report(
        EXPERIMENT, None, tmp_path / "rebuilt", source=out / "histories.csv", render_tasks=False
    ).out
    for spec_hash in caiman:
        for name in (MODEL_FILE, MANIFEST):
            assert (rebuilt / "residuals" / spec_hash / name).read_bytes() == (
                out / "residuals" / spec_hash / name
            ).read_bytes()
    monkeypatch.delenv("CAIMAN_CATALOG")

    damaged = tmp_path / "damaged"
    shutil.copytree(out, damaged)
    first = sorted(caiman)[0]
    with open(damaged / "residuals" / first / MODEL_FILE, "ab") as f:
        f.write(b"\0")
    (tmp_path / "fresh").mkdir()
    use_store(tmp_path / "fresh", monkeypatch)
    c = client()
    for folder, says in ((damaged, "sha256"), (tmp_path / "fresh", "no exported residuals")):
        bad = run_cli("restore-residuals", str(folder))
        assert bad.code == 2 and len(bad.err.strip().splitlines()) == 1 and says in bad.err, bad.err
        assert "Traceback" not in bad.out + bad.err
    assert c.search_registered_models() == [] and [e.name for e in c.search_experiments()] == ["Default"]

    res = run_cli("restore-residuals", str(out))
    assert res.code == 0, res.err
    assert f"2 of 2 residuals restored from {out}" in res.out
    for spec_hash, spec in caiman.items():
        for alias in (run_alias(spec_hash), f"seed{spec.seed}"):
            version, path = resolve_residual("single_object", alias)
            _assert_same_weights(
                torch.load(path, weights_only=False)["state_dict"], _final_dynamics(store.folder, spec)
            )
        mv = c.get_model_version("residual-single_object", version)
        assert mv.tags["caiman.hash"] == spec_hash and spec_hash in mv.tags[RESTORED_TAG]
    assert _runs().empty  # the restored models' runs are not runs of the experiment
    again = run_cli("restore-residuals", str(out / "residuals"))
    assert (
        again.code == 0 and "0 of 2 residuals restored" in again.out and "in the store already" in again.out
    )
    assert len(c.search_model_versions("name = 'residual-single_object'")) == 2


def _final_dynamics(folder: Path, spec) -> dict[str, torch.Tensor]:
    state = torch.load(run_checkpoint(folder / ".caiman" / "runs", spec.hash), weights_only=False)
    assert state["iteration"] == spec.train.iterations
    return state["dynamics"]["model"]


def _assert_same_weights(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for key in a:
        assert torch.equal(a[key], b[key]), key


def test_transfer_loads_the_registered_residual(store, tmp_path: Path, monkeypatch) -> None:
    from caiman.learn.trainer import Trainer
    from caiman.orchestrate.transfer import transfer_specs
    from caiman.track.models import resolve_residual

    catalog = Catalog([store.registry])
    source = {s.seed: s for s in store.specs if s.method.name == "caiman"}
    pins = [(f"run:{source[k].hash}", k) for k in source]  # each seed's own version, newer ones or not
    for alias, seed in (("seed0", 0), ("seed1", 1), ("latest", None), *pins):
        version, path = resolve_residual("single_object", alias)
        if seed is None:  # latest: the newest version, whichever seed finished last
            versions = {s: resolve_residual("single_object", f"seed{s}")[0] for s in source}
            seed = max(versions, key=lambda s: int(versions[s]))
            assert version == versions[seed]
        spec = transfer_specs(catalog, "single_object", "single_wall", "smoke", [seed], alias, scratch=False)[
            0
        ]
        trainer = Trainer(spec, tmp_path / alias, nthread=1, residual_init=path)
        _assert_same_weights(trainer.dynamics.model.state_dict(), _final_dynamics(store.folder, source[seed]))
    fresh = Trainer(spec, tmp_path / "fresh", nthread=1).dynamics.model.state_dict()
    assert any(not torch.equal(fresh[k], trainer.dynamics.model.state_dict()[k]) for k in fresh)


def test_execute_starts_a_transfer_run_from_the_registered_residual(
    store, tmp_path: Path, monkeypatch
) -> None:
    """`execute` of a residual_from spec: the trainer starts from the registered weights and the run
    records which version it took (on a copy of the store: this writes a run)."""
    from caiman.learn import trainer as trainer_module
    from caiman.orchestrate.execute import execute
    from caiman.orchestrate.transfer import transfer_specs
    from caiman.track.store import client

    shutil.copyfile(store.folder / "mlflow.db", tmp_path / "mlflow.db")
    use_store(tmp_path, monkeypatch, copy=False)
    spec = transfer_specs(
        Catalog([store.registry]), "single_object", "single_wall", "smoke", [1], "seed1", False
    )[0]
    seen = {}

    class Stop(Exception):
        pass

    def train(self):
        seen["weights"] = {k: v.clone() for k, v in self.dynamics.model.state_dict().items()}
        raise Stop("stop before training")

    monkeypatch.setattr(trainer_module.Trainer, "train", train)
    outcome = execute(spec, nthread=1, gifs=False)
    assert outcome.status == "FAILED" and "Stop" in outcome.error
    source = next(s for s in store.specs if s.method.name == "caiman" and s.seed == 1)
    _assert_same_weights(seen["weights"], _final_dynamics(store.folder, source))
    tags = client().get_run(outcome.run_id).data.tags
    assert tags["caiman.residual_from"] == "single_object" and tags["caiman.residual_alias"] == "seed1"
    mv = client().get_model_version_by_alias("residual-single_object", "seed1")
    assert tags["caiman.residual_version"] == str(mv.version)


def test_ray_workers_get_an_absolute_store(tmp_path: Path, monkeypatch) -> None:
    from caiman.orchestrate.ray_executor import absolute_uri

    monkeypatch.chdir(tmp_path)
    assert absolute_uri("sqlite:///mlflow.db") == f"sqlite:///{tmp_path.resolve()}/mlflow.db"
    assert absolute_uri(f"sqlite:///{tmp_path}/x.db") == f"sqlite:///{tmp_path}/x.db"
    assert absolute_uri("http://127.0.0.1:5000") == "http://127.0.0.1:5000"


def test_copy_from_takes_another_experiments_finished_runs_instead_of_training(
    swept, tmp_path: Path, monkeypatch
) -> None:
    """`--copy-from`: an experiment whose runs resolve to two of the swept ones' hashes gets them as
    FINISHED copies (every metric history, the policy and residual artifacts, a new registered
    residual version, the training's provenance, tagged with their source) without training; a
    second sweep copies nothing more. A missing source experiment is bad input, refused before the
    experiment is created."""
    from caiman.track.query import experiment_runs
    from caiman.track.run import COPIED_TAG
    from caiman.track.store import client

    folder = tmp_path / "store"
    shutil.copytree(swept.folder, folder)
    use_store(folder, monkeypatch, copy=False)
    write_experiment(swept.registry, "twin", GROUPS, seeds=[0], profiles={"smoke": {"seeds": [0]}})
    reg = ("--catalog", str(swept.registry))
    bad = run_cli(*reg, "sweep", "twin", "--copy-from", "nope", "--no-gifs")
    assert bad.code == 2 and "--copy-from" in bad.err and "nope" in bad.err
    assert client().get_experiment_by_name("twin") is None  # refused before anything was created

    res = run_cli(*reg, "sweep", "twin", "--copy-from", EXPERIMENT, "--no-gifs")
    assert res.code == 0, res.err
    assert "2 runs copied from quad" in res.out
    assert "sweep twin [smoke]: 2 runs: 2 skipped" in res.out  # the copies listed as finished
    c = client()
    twin = experiment_runs("twin").set_index("hash")
    quad = experiment_runs(EXPERIMENT).set_index("hash")
    seed0 = [s for s in swept.specs if s.seed == 0]
    assert set(twin.index) == {s.hash for s in seed0} and set(twin["status"]) == {"FINISHED"}
    for spec in seed0:
        new, old = c.get_run(twin.loc[spec.hash, "run_id"]), c.get_run(quad.loc[spec.hash, "run_id"])
        assert new.data.tags[COPIED_TAG] == f"{EXPERIMENT}/{old.info.run_id}"
        assert new.data.tags["caiman.experiment"] == "twin"
        assert new.data.tags["caiman.git_commit"] == old.data.tags["caiman.git_commit"]
        assert set(new.data.metrics) == set(old.data.metrics)
        for key in ("eval/success_rate", "progress/iteration"):
            assert steps(new.info.run_id, key) == steps(old.info.run_id, key)
            assert [m.value for m in c.get_metric_history(new.info.run_id, key)] == [
                m.value for m in c.get_metric_history(old.info.run_id, key)
            ]
        names = {a.path for a in c.list_artifacts(new.info.run_id)}
        assert {"policy", "spec.json"} <= names
        if spec.method.name == "caiman":
            assert "dynamics" in names
            versions = c.search_model_versions(f"run_id = '{new.info.run_id}'")
            assert [v.tags["caiman.hash"] for v in versions] == [spec.hash]
    # no run of twin was trained: its work folder root has no folder of twin's run ids
    trained = {p.name for p in (folder / ".caiman" / "runs").glob("*/*")}
    assert not trained & set(twin["run_id"])
    again = run_cli(*reg, "sweep", "twin", "--copy-from", EXPERIMENT, "--no-gifs")
    assert again.code == 0 and "0 runs copied" in again.out  # FINISHED here: skipped, not copied twice
    assert len(experiment_runs("twin")) == 2
