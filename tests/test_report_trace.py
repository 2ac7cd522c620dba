"""The CAI-vs-contact figure from a smoke-trained CAIMAN run in a real (temporary) MLflow store."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from caiman.catalog import Catalog
from caiman.orchestrate.execute import execute
from caiman.orchestrate.expand import expand


def test_cai_contact_figure_from_a_smoke_trained_run(tmp_path: Path, monkeypatch, cli) -> None:
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path}/mlflow.db")
    monkeypatch.setenv("CAIMAN_EVAL_GIFS", "0")
    spec = next(
        s for s in expand(Catalog([]), "smoke") if s.task.name == "single_object" and s.variant == "caiman"
    )
    assert execute(spec, nthread=1).status == "FINISHED"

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
