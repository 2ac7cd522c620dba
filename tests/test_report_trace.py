"""From a smoke-trained CAIMAN run in a real (temporary) MLflow store: the CAI-vs-contact figure, and
the diagnosis probe experiments/diagnosis/cai_residual.py (the run's model against its prior)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from caiman.catalog import Catalog
from caiman.orchestrate.execute import execute
from caiman.orchestrate.expand import expand

from .conftest import load_script


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """One smoke CAIMAN run on single_object, finished into the module's store."""
    folder = tmp_path_factory.mktemp("trace")
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(folder)
        mp.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{folder}/mlflow.db")
        mp.setenv("CAIMAN_EVAL_GIFS", "0")
        spec = next(
            s
            for s in expand(Catalog([]), "smoke")
            if s.task.name == "single_object" and s.variant == "caiman"
        )
        assert execute(spec, nthread=1).status == "FINISHED"
        yield spec


def test_cai_contact_figure_from_a_smoke_trained_run(trained, tmp_path: Path, cli) -> None:
    spec = trained

    from caiman.report.trace import find_caiman_run, record_cai_trace

    run_id = find_caiman_run("smoke")
    assert run_id is not None
    path = record_cai_trace(run_id, tmp_path / "out")
    with np.load(path) as trace:
        assert trace["cai"].shape == trace["contact"].shape == (spec.task.episode_steps,)
        assert set(np.unique(trace["contact"])) <= {0.0, 1.0}
        assert np.all(trace["cai_raw"] >= 0)
        # scaled by a stated constant (the run's alpha1), not by the episode's own maximum
        assert float(trace["cai_scale"]) == spec.method.alpha1 and str(trace["cai_scale_name"]) == "alpha1"
        np.testing.assert_allclose(trace["cai"], trace["cai_raw"] / spec.method.alpha1)
        assert str(trace["title"]).startswith(
            f"single_object: run {spec.run_name} [{spec.hash}] (smoke), seed 0"
        )
        assert trace["frames"].ndim == 4 and trace["frames"].shape[-1] == 3

    res = cli("report", "smoke", "--out", str(tmp_path / "rep"))
    assert res.code == 0, res.err
    assert (tmp_path / "rep" / "cai_contact.png").is_file() and (tmp_path / "rep" / "success.png").is_file()
    assert "1/12 runs finished" in res.out


def test_the_cai_residual_probe_compares_a_runs_model_with_its_prior_on_the_same_states(trained) -> None:
    from caiman.learn.dynamics import DynamicsModel

    probe, spec = load_script("experiments/diagnosis/cai_residual.py"), trained
    result = probe.measure("smoke", spec.hash, envs=4, episodes=1, seed=0)
    assert (result["hash"], result["dynamics"], result["task"]) == (spec.hash, "residual", "single_object")
    for side in ("scripted", "own"):
        r = result[side]
        assert r["steps"] <= 4 * spec.task.episode_steps and r["steps"] > 0.9 * 4 * spec.task.episode_steps
        for model in ("run", "prior"):
            assert all(v is None or (math.isfinite(v) and v >= 0) for v in r[model].values()), (side, model)
    assert result["scripted"]["contact_share"] > 0.3  # the scripted pusher pushes
    assert result["scripted"]["prior"]["cai_in_contact"] > 0
    # a fresh residual model equals its prior, and both estimators draw the same commands: the two
    # columns agree exactly (with unlike draws or models they would not)
    fresh = DynamicsModel("residual", dt=spec.task.hl_dt, eps_p=spec.method.eps_p)
    prior = DynamicsModel("kinematic", dt=spec.task.hl_dt, eps_p=spec.method.eps_p)
    from caiman.sim.scripted import ScriptedPusher

    same = probe.rollout(spec, ScriptedPusher(spec.task), {"run": fresh, "prior": prior}, 4, 1, 0)
    assert same["ratio_in_contact"] == 1.0 and same["share_of_contact_steps_below_prior"] == 0.0
    assert same["run"] == same["prior"]
