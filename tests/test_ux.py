"""What a new user meets on a fresh clone (issue 23): `caiman report --all` without runs rebuilds the
committed reports from their exports, read-only commands create no store, and the CLI says which
store it reads."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from .conftest import REPO
from .tracking import run_cli

COMMITTED = ("paper-fig4", "paper-cart", "paper-transfer")
# the first reproduction's exports: complete, with the overrides of their time (the rerun's reports/paper-*
# fill as its runs finish)
ARCHIVE = REPO / "reports" / "archive" / "first-reproduction"
CSVS = ("summary.csv", "aggregate.csv", "missing.csv", "histories.csv", "export.json")
_FRICTION = "--set task.object.ground_friction=axis_aligned"
_ACTION = (
    "--set train.action.bound=clip --set train.num_envs=128 --set train.policy.obs_normalization=True "
    "--set train.ppo.init_noise_std=1.0 --set train.ppo.learning_rate=0.001 --set train.ppo.schedule=adaptive"
)
# the overrides each committed export records (export.json): the physics, action handling, env count and PPO
# of its time
LEGACY = {
    "paper-fig4": f"--set task.arena=null {_FRICTION} {_ACTION}",
    "paper-cart": f"{_FRICTION} --set task.object.rolling_friction=0.03 {_ACTION}",
    "paper-transfer": f"--set task.arena=null {_FRICTION} {_ACTION}",
}


def fresh_clone(folder: Path, monkeypatch) -> Path:
    """`folder` holding the archived first reproduction's exports (histories.csv, export.json, the CAI
    trace) in reports/<name> as a fresh clone of their time holds its exports (the archive's experiments
    on the catalog path), with no MLflow store: the default sqlite file mlflow.db in the working folder."""
    for name in COMMITTED:
        src, dst = ARCHIVE / name, folder / "reports" / name
        dst.mkdir(parents=True)
        for item in ("histories.csv", "export.json", "cai_contact_trace.npz"):
            if (src / item).is_file():
                shutil.copyfile(src / item, dst / item)
    monkeypatch.chdir(folder)
    for var in ("MLFLOW_TRACKING_URI", "CAIMAN_WORKDIR"):
        monkeypatch.delenv(var, raising=False)
    # the experiments as those runs were made (3 seeds each: today's paper-fig4 and paper-transfer add seeds)
    monkeypatch.setenv("CAIMAN_CATALOG", str(ARCHIVE))
    return folder


@pytest.mark.slow
def test_report_all_on_a_fresh_clone_rebuilds_the_committed_reports(tmp_path, monkeypatch) -> None:
    fresh_clone(tmp_path, monkeypatch)
    res = run_cli("report", "--all")
    assert res.code == 0, res.err
    store = f"sqlite:///{tmp_path / 'mlflow.db'}"
    assert f"store: {store} (no such file: read as empty, not created)" in res.err
    lines = res.out.splitlines()
    for name in COMMITTED:
        assert f"{name}: from the export reports/{name}/histories.csv with {LEGACY[name]}" in lines, res.out
        built = next(line for line in lines if line.startswith(f"{name} [paper]: "))
        done, expected = built.split(": ")[1].split()[0].split("/")
        assert done == expected, built
        for item in CSVS:
            got = (tmp_path / "reports" / name / item).read_bytes()
            assert got == (ARCHIVE / name / item).read_bytes(), f"{name}/{item}"
        readme = (tmp_path / "reports" / name / "README.md").read_text()
        assert f"--from-export reports/{name}/histories.csv {LEGACY[name]}" in readme
        assert f"source: exported histories reports/{name}/histories.csv." in readme
    assert f"smoke: no runs in {store} and no histories.csv to rebuild from" in lines
    assert (tmp_path / "reports" / "paper-fig4" / "cai_contact.png").is_file()
    assert not (tmp_path / "mlflow.db").exists() and not (tmp_path / "mlflow.db.lock").exists()


def test_report_all_with_neither_runs_nor_exports_fails_in_one_line(tmp_path, monkeypatch) -> None:
    fresh_clone(tmp_path, monkeypatch)
    shutil.rmtree(tmp_path / "reports")
    res = run_cli("report", "--all")
    assert res.code == 2
    assert res.err.splitlines()[-1].startswith("error: report --all: no runs of paper-fig4, paper-cart")
    assert "no reports/<experiment>/histories.csv to rebuild from" in res.err
    assert list(tmp_path.iterdir()) == []


def test_from_export_without_the_recorded_overrides_says_so(tmp_path, monkeypatch) -> None:
    fresh_clone(tmp_path, monkeypatch)
    export = tmp_path / "reports" / "paper-transfer" / "histories.csv"
    res = run_cli("report", "paper-transfer", "--from-export", str(export), "--out", "plain")
    assert res.code == 0, res.err
    assert "paper-transfer [paper]: 0/6 runs finished -> plain" in res.out
    assert f"export.json beside the export records {LEGACY['paper-transfer']}" in res.out
    assert "store:" not in res.err  # it read no store
    assert not (tmp_path / "mlflow.db").exists()


def test_status_in_an_empty_folder_creates_nothing(tmp_path, monkeypatch) -> None:
    fresh_clone(tmp_path, monkeypatch)
    shutil.rmtree(tmp_path / "reports")
    res = run_cli("status", "smoke")
    assert res.code == 0, res.err
    assert res.err.splitlines()[0] == (
        f"store: sqlite:///{tmp_path / 'mlflow.db'} (no such file: read as empty, not created)"
    )
    assert res.out.splitlines()[-1] == "12 missing"
    assert list(tmp_path.iterdir()) == []


def test_store_label_names_no_absolute_path(tmp_path, monkeypatch) -> None:
    from caiman.track.store import store_label

    monkeypatch.chdir(tmp_path)
    assert store_label(f"sqlite:///{tmp_path / 'mlflow.db'}") == "MLflow store (sqlite, mlflow.db)"
    assert store_label("sqlite:////root/caiman-store/mlflow.db") == (
        "MLflow store (sqlite, .../caiman-store/mlflow.db)"
    )
    assert store_label("https://me:secret@mlflow.example.org:8443/some/path") == (
        "MLflow store (server, https://mlflow.example.org:8443)"
    )


def test_experiments_get_their_yaml_description(tmp_path, monkeypatch) -> None:
    from caiman.catalog import Catalog
    from caiman.track.store import NOTE_TAG, client, ensure_experiment

    from .tracking import use_store

    use_store(tmp_path, monkeypatch)
    c = client()
    smoke = c.get_experiment(ensure_experiment("smoke"))
    assert smoke.tags[NOTE_TAG] == Catalog([]).experiment("smoke").description != ""
    bare = c.create_experiment("paper-cart")  # made before descriptions existed: filled in on next use
    assert NOTE_TAG not in c.get_experiment(bare).tags
    assert ensure_experiment("paper-cart") == bare
    assert c.get_experiment(bare).tags[NOTE_TAG] == Catalog([]).experiment("paper-cart").description
    assert NOTE_TAG not in c.get_experiment(ensure_experiment("adhoc")).tags  # not a catalog experiment
    mine = c.get_experiment(ensure_experiment("mine", description="my own words"))
    assert mine.tags[NOTE_TAG] == "my own words"


def test_stored_runs_show_their_stored_success_and_iteration(tmp_path, monkeypatch) -> None:
    from caiman.orchestrate.sweep import initial_states

    from .test_report_helpers import eval_steps, specs, use_store, write_run

    client = use_store(monkeypatch, tmp_path)
    done, unfinished, fresh = specs("smoke")[:3]
    write_run(client, done, [0.25 * i for i in range(len(eval_steps(done)))])
    write_run(client, unfinished, [0.0, 0.5], status="FAILED")
    states = initial_states([done, unfinished, fresh])
    assert [(s.status, s.iteration, s.last_success) for s in states] == [
        ("SKIPPED", done.train.iterations, 0.25 * (len(eval_steps(done)) - 1)),
        ("PENDING", eval_steps(unfinished)[1], 0.5),  # a resume starts near here, not at 0
        ("PENDING", 0, None),
    ]


def test_a_resumed_runs_eta_counts_only_this_attempts_pace() -> None:
    import time

    from caiman.orchestrate.sweep import RunState, _apply

    from .test_report_helpers import specs

    smoke = specs("smoke")[0]
    spec = smoke.model_copy(update={"train": smoke.train.model_copy(update={"iterations": 1500})})
    st = RunState(spec, status="RUNNING", started=time.time())
    by_hash = {spec.hash: st}
    _apply(("progress", spec.hash, 600, None), by_hash)  # resumed from a checkpoint at 600
    assert st.eta_s is None  # no pace yet
    time.sleep(0.2)
    _apply(("progress", spec.hash, 601, 0.5), by_hash)
    # ~0.2 s per iteration: the 600 of an earlier attempt do not make it look 600x faster
    assert st.eta_s is not None and 0.2 * 899 <= st.eta_s < 2 * 899
    assert (st.iteration, st.last_success) == (601, 0.5)


def test_transfer_compares_its_arms(tmp_path, monkeypatch, catalog) -> None:
    from caiman.orchestrate.transfer import transfer_specs
    from caiman.report.compare import arms, format_arms

    from .test_report_helpers import eval_steps, use_store, write_run

    client = use_store(monkeypatch, tmp_path)
    specs = transfer_specs(
        catalog, "single_wall", "single_wall_random_target", "smoke", [0, 1], "latest", True, {}
    )
    curves = {("caiman-pretrained", 0): [0.5, 1.0], ("caiman-pretrained", 1): [0.0, 0.5]}
    for spec in specs:
        if (spec.variant, spec.seed) in curves:
            success = curves[(spec.variant, spec.seed)]
            write_run(client, spec, success, iterations=[0, spec.train.iterations])
        elif spec.seed == 0:
            write_run(client, spec, [0.0] * len(eval_steps(spec)))
    assert format_arms(arms(specs)) == [
        "variant            seeds  final success  AUC",
        "caiman-pretrained  2/2    0.750          0.500",
        "caiman-scratch     1/2    0.000          0.000",
    ]


def test_version_is_a_flag_and_help_shows_no_bool(cli) -> None:
    assert cli("--version").out.strip().startswith("caiman ")
    res = cli("--version", "true")
    assert res.code == 2 and res.err.strip() == "error: No such command 'true'. Did you mean 'tune'?"
    res = cli("--catalog", ".")
    assert res.code == 2 and res.err.strip() == "error: Missing command."
    for args in (["--help"], ["run", "--help"], ["report", "--help"]):
        text = cli(*args).out
        assert "<bool>" not in text and "--help" in text
    assert "<int>" in cli("run", "--help").out  # options with a value keep their type


@pytest.mark.slow
def test_run_progress_starts_with_the_iteration_0_eval(tmp_path, monkeypatch, catalog) -> None:
    from caiman.orchestrate.execute import LAST_SUCCESS_KEY, execute
    from caiman.orchestrate.expand import resolve_single
    from caiman.track.query import metric_history
    from caiman.track.store import client

    from .tracking import use_store

    use_store(tmp_path, monkeypatch)
    spec = resolve_single(catalog, "single_object", "heuristics", 0, "smoke", {})
    seen: list[tuple[int, dict]] = []
    outcome = execute(spec, nthread=1, progress=lambda it, m: seen.append((it, dict(m))), gifs=False)
    assert outcome.status == "FINISHED"
    first_it, first = seen[0]
    stored = metric_history(outcome.run_id, "eval/success_rate")
    assert first_it == 1 and "eval/success_rate" not in first
    assert first[LAST_SUCCESS_KEY] == stored["value"].iloc[0] and stored["step"].iloc[0] == 0
    assert LAST_SUCCESS_KEY not in client().get_run(outcome.run_id).data.metrics  # never logged


@pytest.mark.slow
def test_play_writes_a_gif_of_the_final_policy(tmp_path, monkeypatch, catalog) -> None:
    from PIL import Image

    from caiman.orchestrate.expand import resolve_single
    from caiman.track.store import client

    from .tracking import use_store

    use_store(tmp_path, monkeypatch)
    trained = run_cli(
        "run", "--task", "single_object", "--method", "heuristics", "--profile", "smoke", "--no-gifs"
    )
    assert trained.code == 0, trained.err
    assert "success nan" not in trained.out
    words = dict(w.split("=", 1) for w in trained.out.split() if "=" in w)
    spec = resolve_single(catalog, "single_object", "heuristics", 0, "smoke", {})
    assert words["hash"] == spec.hash
    res = run_cli("play", spec.hash, "--out", "episode.gif")
    assert res.code == 0, res.err
    frames = int(res.out.split(": ")[1].split()[0])
    with Image.open(tmp_path / "episode.gif") as gif:
        assert gif.n_frames == frames
        assert gif.info["duration"] == int(round(1000 * spec.task.hl_dt))
    assert frames == spec.task.episode_steps  # the start, then every HL step but the one that resets
    assert f"{spec.run_name} (run {words['run_id']}) at iteration {spec.train.iterations}" in res.out
    # the same run by its MLflow run id and as the source of a registered model version
    c = client()
    c.create_registered_model("played")
    run = c.get_run(words["run_id"])
    c.create_model_version("played", f"{run.info.artifact_uri}/policy", run_id=run.info.run_id)
    from caiman.track.lookup import find_tracked_run

    for ref in (words["run_id"], "models:/played/1"):  # play resolves RUN with find_tracked_run
        assert find_tracked_run(ref).info.run_id == words["run_id"], ref
    bad = run_cli("play", spec.hash, "--out", "x.gif", "--iteration", "1")
    assert bad.code == 2 and "stores only its final policy (iteration" in bad.err
    bad = run_cli("play", "0123456789ab", "--out", "x.gif")
    assert bad.code == 2 and bad.err.splitlines()[-1].startswith(
        "error: RUN: no run with spec hash 0123456789ab"
    )
    assert run_cli("play", spec.hash, "--out", "x.mp4").code == 2
    # a PNG strip of chosen frames, with the camera that follows the robot and the object
    last = spec.task.episode_steps - 1
    strip = run_cli("play", spec.hash, "--out", "strip.png", "--frames", f"0,10,{last}", "--camera", "follow")
    assert strip.code == 0 and ": 3 frames" in strip.out, strip.err
    scene = run_cli("play", spec.hash, "--out", "scene.png", "--frames", "0")
    assert scene.code == 0 and ": 1 frames" in scene.out, scene.err
    with Image.open(tmp_path / "strip.png") as png, Image.open(tmp_path / "scene.png") as one:
        assert png.size == (3 * one.size[0], one.size[1])
        first = np.asarray(png.convert("RGB"))[:, : one.size[0]]
        assert not np.array_equal(first, np.asarray(one.convert("RGB")))  # follow != scene camera
    for bad_args in (["--frames", "1"], ["--camera", "drone"], ["--frames", str(last + 1)]):
        out = "x.gif" if bad_args[0] == "--frames" and bad_args[1] == "1" else "x.png"
        res = run_cli("play", spec.hash, "--out", out, *bad_args)
        assert res.code == 2 and res.err.splitlines()[-1].startswith("error: --"), (bad_args, res.err)
    # `caiman plot` of the same run, by hash and by run id (two lines), named metrics
    from caiman.track.query import metric_history

    evals, rewards = (len(metric_history(words["run_id"], k)) for k in ("eval/success_rate", "reward/total"))
    assert evals == 3 and rewards == spec.train.iterations  # one row per trained iteration
    drawn = run_cli(
        "plot", spec.hash, words["run_id"], "--out", "curves.png",
        "--metric", "eval/success_rate", "--metric", "reward/total", "--smooth", "3",
    )  # fmt: skip
    assert drawn.code == 0, drawn.err
    assert drawn.out.count(f"eval/success_rate {evals} points, reward/total {rewards} points") == 2
    default = run_cli("plot", spec.hash, "--out", "default.png")  # heuristics log no cai/mean
    assert default.code == 0 and "eval/success_rate" in default.out and "cai/mean" not in default.out
    with Image.open(tmp_path / "curves.png") as two, Image.open(tmp_path / "default.png") as one:
        assert two.format == one.format == "PNG"
        assert two.size[0] == one.size[0] and two.size[1] > 1.5 * one.size[1]  # a panel per metric
    bad = run_cli("plot", spec.hash, "--out", "x.png", "--metric", "no/such")
    assert bad.code == 2 and "no run has metric 'no/such'" in bad.err.splitlines()[-1]
    assert run_cli("plot", spec.hash, "--out", "x.svg").code == 2


def test_sweep_and_transfer_exit_non_zero_for_killed_failed_or_interrupted_runs(capsys) -> None:
    import typer

    from caiman.cli.runs import _exit_for
    from caiman.orchestrate.sweep import RunState, SweepResult

    from .test_report_helpers import specs

    a, b = specs("smoke")[:2]

    def code(statuses: list[str], interrupted: bool = False, sigterm: bool = False) -> int:
        states = [RunState(s, status=st, error="interrupted") for s, st in zip((a, b), statuses, strict=True)]
        try:
            _exit_for(SweepResult(states, interrupted=interrupted), "transfer", sigterm=sigterm)
        except typer.Exit as stop:
            return stop.exit_code
        return 0

    assert code(["FINISHED", "SKIPPED"]) == 0
    assert code(["FINISHED", "BUSY"]) == 0  # another process trains it: not this command's failure
    assert code(["FINISHED", "KILLED"]) == 1
    assert f"KILLED {b.run_name} [{b.hash}]: interrupted" in capsys.readouterr().err
    assert code(["FAILED", "FINISHED"]) == 1
    assert code(["KILLED", "KILLED"], interrupted=True) == 130
    assert "transfer interrupted by SIGINT" in capsys.readouterr().err
    assert code(["KILLED", "KILLED"], interrupted=True, sigterm=True) == 143
