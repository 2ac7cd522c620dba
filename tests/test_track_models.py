"""The Model Registry side of transfer: a clean error without a registered residual, and the
transfer command's runs being exactly paper-transfer's. (Loading a registered residual is tested on a
real sweep in test_sweep.py.)"""

from __future__ import annotations

from pathlib import Path

import pytest

from caiman.catalog import Catalog
from caiman.errors import SpecError
from caiman.orchestrate.expand import expand
from caiman.orchestrate.transfer import PAPER_EXPERIMENT, transfer_specs

from .tracking import run_cli, use_store


@pytest.fixture
def store(tmp_path: Path, monkeypatch) -> str:
    return use_store(tmp_path, monkeypatch)


def _all_runs() -> list:
    from caiman.track.store import client

    c = client()
    ids = [e.experiment_id for e in c.search_experiments()]
    return c.search_runs(ids) if ids else []


def _fig4_source(profile: str = "smoke", seed: int = 0) -> str:
    """Hash of paper-fig4's single_wall CAIMAN run: the one paper-transfer's pretrained seed pins."""
    runs = expand(Catalog.from_env(), "paper-fig4", profile)
    return next(
        r.hash for r in runs if (r.task.name, r.method.name, r.seed) == ("single_wall", "caiman", seed)
    )


def test_paper_transfer_pins_each_seed_to_its_fig4_residual(catalog: Catalog) -> None:
    for spec in expand(catalog, PAPER_EXPERIMENT, "paper"):
        expected = f"run:{_fig4_source('paper', spec.seed)}" if spec.residual_from else "latest"
        assert spec.residual_alias == expected, spec.run_name
    runs = expand(catalog, PAPER_EXPERIMENT, "paper")
    assert len({s.residual_alias for s in runs}) == 1 + len({s.seed for s in runs}) == 6  # scratch's latest


def test_transfer_without_a_registered_residual_exits_2(store) -> None:
    res = run_cli("transfer", "--from", "single_wall", "--profile", "smoke", "--no-gifs")
    assert res.code == 2
    lines = res.err.strip().splitlines()
    assert len(lines) == 1, res.err
    assert lines[0].startswith("error: --from") and f"residual-single_wall@run:{_fig4_source()}" in lines[0]
    trains = "`caiman sweep paper-fig4 --task single_wall --method caiman --seed 0 --profile smoke`"
    assert trains in lines[0] and "--alias latest" in lines[0] and "Traceback" not in res.out + res.err
    assert _all_runs() == []


def test_execute_without_a_registered_residual_creates_no_run(store, catalog: Catalog) -> None:
    from caiman.orchestrate.execute import execute

    pretrained = next(s for s in expand(catalog, PAPER_EXPERIMENT, "smoke") if s.residual_from)
    with pytest.raises(SpecError, match=f"residual-single_wall@run:{_fig4_source()}"):
        execute(pretrained, nthread=1, gifs=False)
    assert _all_runs() == []


def test_sweep_worker_reports_a_missing_residual(store, catalog: Catalog) -> None:
    """The error of a worker failing before training reaches the sweep's summary, not an exit code."""
    from caiman.orchestrate.sweep import run_local

    pretrained = next(s for s in expand(catalog, PAPER_EXPERIMENT, "smoke") if s.residual_from)
    (state,) = run_local([pretrained], workers=1, retries=0, gifs=False).states
    assert state.status == "FAILED" and state.attempts == 1
    assert state.error.startswith("SpecError: --from")
    assert f"residual-single_wall@run:{_fig4_source()}" in state.error
    assert _all_runs() == []


def test_resolve_residual_with_an_unknown_alias(store) -> None:
    from caiman.track.models import resolve_residual

    with pytest.raises(SpecError, match="residual-single_object@seed7"):
        resolve_residual("single_object", "seed7")


@pytest.mark.parametrize("profile", ["smoke", "paper"])
def test_transfer_specs_are_paper_transfer(catalog: Catalog, profile: str) -> None:
    mine = transfer_specs(catalog, "single_wall", "single_wall_random_target", profile)
    paper = expand(catalog, PAPER_EXPERIMENT, profile)
    assert sorted(s.hash for s in mine) == sorted(s.hash for s in paper)
    assert {s.experiment for s in mine} == {PAPER_EXPERIMENT}
    assert {(s.variant, s.residual_from) for s in mine} == {(s.variant, s.residual_from) for s in paper}
    other = transfer_specs(catalog, "single_object", "single_wall", profile, scratch=False)
    assert {s.experiment for s in other} == {"transfer-single_object-to-single_wall"}
    assert {s.residual_from for s in other} == {"single_object"}
