"""build_report on real sqlite MLflow stores with synthetic runs: exact CSV values, missing runs,
determinism, and the rebuild from the exported histories.csv."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy import stats as sps

from caiman.catalog import Catalog
from caiman.report import build_report, read_histories
from caiman.report.figures import NO_RUNS_TEXT
from caiman.report.manifest import read_manifest

from .conftest import REPO
from .test_report_helpers import PHASE_SECONDS, specs, use_registry, use_store, write_run

CSVS = ("summary.csv", "aggregate.csv", "missing.csv", "histories.csv")

# report-tiny (tests/test_report_helpers.py): evaluations at iterations 0, 2, 4; seeds 0-3.
CURVES = {
    ("single_object", "heuristics"): {0: [0, 0, 0.25], 1: [0, 0.25, 0.25], 2: [0, 0, 0], 3: [0, 0.25, 0.5]},
    ("single_object", "caiman"): {0: [0, 0.5, 1], 1: [0, 0.25, 0.75], 2: [0.25, 0.75, 1], 3: [0, 0.5, 0.5]},
    ("single_wall", "caiman"): {0: [0, 0.25, 0.5], 1: [0.25, 0.5, 0.75]},
}
UNFINISHED = {  # (task, variant, seed): (curve, status, progress)
    ("single_wall", "heuristics", 0): ([0, 0], "FAILED", None),
    ("single_wall", "caiman", 2): ([0, 0.25], "RUNNING", 3),
}


def write_tiny(client) -> None:
    for spec in specs("report-tiny"):
        key = (spec.task.name, spec.variant)
        if spec.seed in CURVES.get(key, {}):
            write_run(client, spec, CURVES[key][spec.seed])
        elif (*key, spec.seed) in UNFINISHED:
            curve, status, progress = UNFINISHED[(*key, spec.seed)]
            write_run(client, spec, curve, status=status, progress=progress)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """A store holding the report-tiny runs above, and a report built from it (no task pictures)."""
    root = tmp_path_factory.mktemp("tiny")
    with pytest.MonkeyPatch.context() as mp:
        use_registry(mp, root / "registry")
        write_tiny(use_store(mp, root / "store"))
        result = build_report("report-tiny", None, root / "report", render_tasks=False)
        yield root, result


def read_csv(path: Path) -> pd.DataFrame:
    return pd.read_csv(path, dtype=str, keep_default_na=False)


def f4(x: float) -> str:
    return f"{x:.4f}"


def test_summary_values_are_exact(tiny) -> None:
    root, result = tiny
    assert result.profile == "tiny" and result.expected == 24 and result.finished == 10
    s = read_csv(root / "report" / "summary.csv").set_index(["task", "variant"])
    assert list(s.index) == [
        (t, v) for t in ("single_object", "single_wall", "multi_wall") for v in ("heuristics", "caiman")
    ]
    # single_object / CAIMAN: finals 1, 0.75, 1, 0.5; mean curve 0.0625, 0.5, 0.8125 at 0, 2, 4
    row = s.loc[("single_object", "caiman")]
    assert (row.label, row.seeds, row.seeds_expected) == ("CAIMAN", "4", "4")
    assert row.final_mean == "0.8125"
    assert row.final_std == f4(math.sqrt(((0.1875**2) * 2 + 0.0625**2 + 0.3125**2) / 4))
    assert (row.iter_50, row.iter_80) == ("2", "4")
    assert row.auc == f4(((0.0625 + 0.5) / 2 * 2 + (0.5 + 0.8125) / 2 * 2) / 4)
    assert row.iqm == "0.8750"  # mean of 0.75 and 1 (drops 0.5 and one 1)
    assert row.poi == ""  # the reference itself
    # single_object / Heuristics: finals 0.25, 0.25, 0, 0.5; mean curve 0, 0.125, 0.25
    row = s.loc[("single_object", "heuristics")]
    assert (row.final_mean, row.final_std) == ("0.2500", f4(math.sqrt(0.125 / 4)))
    assert (row.iter_50, row.iter_80, row.auc, row.iqm) == ("", "", "0.1250", "0.2500")
    assert row.poi == f4(15.5 / 16)  # P(CAIMAN > Heuristics): 15 wins, one tie (0.5 vs 0.5)
    # single_wall / CAIMAN: seeds 0 and 1 only (seed 2 RUNNING, seed 3 missing)
    row = s.loc[("single_wall", "caiman")]
    assert (row.seeds, row.final_mean, row.final_std) == ("2", "0.6250", "0.1250")
    assert (row.iter_50, row.iter_80, row.auc, row.iqm) == ("4", "", "0.3750", "0.6250")
    # nothing finished: empty statistics
    for key in [("single_wall", "heuristics"), ("multi_wall", "heuristics"), ("multi_wall", "caiman")]:
        row = s.loc[key]
        assert row.seeds == "0" and row.seeds_expected == "4"
        assert (row.final_mean, row.iter_50, row.auc, row.iqm, row.iqm_lo, row.poi) == ("",) * 6


def test_bootstrap_columns_match_the_exact_bootstrap(tiny) -> None:
    root, _ = tiny
    s = read_csv(root / "report" / "summary.csv").set_index(["task", "variant"])
    finals = np.array([1, 0.75, 1, 0.5])
    dist = np.sort([sps.trim_mean(finals[list(i)], 0.25) for i in itertools.product(range(4), repeat=4)])
    lo, hi = (
        float(s.loc[("single_object", "caiman")].iqm_lo),
        float(s.loc[("single_object", "caiman")].iqm_hi),
    )
    assert np.quantile(dist, 0.02) - 1e-4 <= lo <= np.quantile(dist, 0.03) + 1e-4
    assert np.quantile(dist, 0.97) - 1e-4 <= hi <= np.quantile(dist, 0.98) + 1e-4
    assert (
        float(s.loc[("single_object", "heuristics")].poi_lo)
        <= 15.5 / 16
        <= float(s.loc[("single_object", "heuristics")].poi_hi)
    )

    agg = read_csv(root / "report" / "aggregate.csv").set_index("variant")
    assert agg.loc["caiman"].tolist()[:4] == ["CAIMAN", "2", "6", "0.7500"]  # IQM of 0.5 .5 .75 .75 1 1
    assert agg.loc["caiman"].poi == ""
    assert agg.loc["heuristics"].tolist()[:4] == ["Heuristics", "1", "4", "0.2500"]
    assert agg.loc["heuristics"].poi == f4(15.5 / 16)  # only single_object has both


def test_missing_and_unfinished_runs_are_listed(tiny) -> None:
    root, result = tiny
    m = read_csv(root / "report" / "missing.csv")
    assert len(m) == 14 and len(result.missing) == 14
    rows = {(r.task, r.variant, r.seed): (r.status, r.progress) for r in m.itertuples()}
    assert rows[("single_wall", "heuristics", "0")] == ("FAILED", "2")
    assert rows[("single_wall", "caiman", "2")] == ("RUNNING", "3")
    assert rows[("single_wall", "caiman", "3")] == ("missing", "")
    assert sum(1 for k in rows if k[0] == "multi_wall") == 8
    md = (root / "report" / "summary.md").read_text()
    assert "| single_wall | CAIMAN | 2 |" in md and "RUNNING | 3/4 |" in md
    assert any("Multi-wall: no finished runs" in n for n in result.notes)
    assert any("Single-wall / Heuristics: no finished seeds" in n for n in result.notes)
    # the RUNNING run's partial curve is exported but not used
    h = read_histories(root / "report" / "histories.csv")
    running = h[(h["task"] == "single_wall") & (h["seed"] == 2) & (h["variant"] == "caiman")]
    assert running["status"].unique().tolist() == ["RUNNING"] and running["iteration"].tolist() == [0, 2]


def test_figure_panels_lines_and_colours(tiny) -> None:
    _, result = tiny
    axes = [ax for ax in result.figure.axes if ax.get_visible()]
    assert [ax.get_title() for ax in axes] == ["Single-object", "Single-wall", "Multi-wall"]
    so, sw, mw = axes
    assert [ln.get_label() for ln in so.get_lines()] == ["Heuristics", "CAIMAN"]
    assert [ln.get_color() for ln in so.get_lines()] == ["#5e81b5", "#e19c24"]
    np.testing.assert_allclose(so.get_lines()[1].get_ydata(), [0.0625, 0.5, 0.8125])
    np.testing.assert_allclose(so.get_lines()[1].get_xdata(), [0, 2, 4])
    assert len(so.collections) == 2  # one std band per line
    band = so.collections[1].get_paths()[0].vertices[:, 1]
    std_final = math.sqrt(0.04296875)
    assert band.max() == pytest.approx(min(1.0, 0.8125 + std_final)) and band.min() == pytest.approx(0.0)
    assert [ln.get_label() for ln in sw.get_lines()] == ["CAIMAN"]
    assert mw.get_lines() == [] and NO_RUNS_TEXT in [t.get_text() for t in mw.texts]
    legend = result.figure.legends[0]
    assert sorted(t.get_text() for t in legend.get_texts()) == ["CAIMAN", "Heuristics"]


def test_same_store_gives_byte_identical_files(tiny, tmp_path, monkeypatch) -> None:
    root, _ = tiny
    build_report("report-tiny", None, tmp_path / "again", render_tasks=False)
    for name in (*CSVS, "summary.md", "success.pdf", "success.png"):
        assert (tmp_path / "again" / name).read_bytes() == (root / "report" / name).read_bytes(), name


def test_rebuild_from_exported_histories_equals_mlflow_report(tiny, tmp_path, monkeypatch) -> None:
    root, result = tiny
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path / 'nothing-here.db'}")  # not used
    rebuilt = build_report(
        "report-tiny",
        None,
        tmp_path / "rebuilt",
        source=root / "report" / "histories.csv",
        render_tasks=False,
    )
    assert not (tmp_path / "nothing-here.db").exists()
    for name in CSVS:
        assert (tmp_path / "rebuilt" / name).read_bytes() == (root / "report" / name).read_bytes(), name

    def without_source(text: str) -> list[str]:
        return [line for line in text.splitlines() if "source:" not in line]

    assert without_source((tmp_path / "rebuilt" / "summary.md").read_text()) == without_source(
        (root / "report" / "summary.md").read_text()
    )
    assert rebuilt.notes == result.notes and rebuilt.profile == "tiny"
    for a, b in zip(rebuilt.figure.axes, result.figure.axes, strict=True):
        assert [(ln.get_label(), ln.get_color(), list(ln.get_ydata())) for ln in a.get_lines()] == [
            (ln.get_label(), ln.get_color(), list(ln.get_ydata())) for ln in b.get_lines()
        ]
    readme = (tmp_path / "rebuilt" / "README.md").read_text()
    assert "--from-export" in readme and "histories.csv" in readme
    # rebuilding in place (reading and rewriting out/histories.csv) keeps the bytes
    before = (tmp_path / "rebuilt" / "histories.csv").read_bytes()
    build_report(
        "report-tiny",
        None,
        tmp_path / "rebuilt",
        source=tmp_path / "rebuilt" / "histories.csv",
        render_tasks=False,
    )
    assert (tmp_path / "rebuilt" / "histories.csv").read_bytes() == before


def test_a_store_missing_exported_runs_never_overwrites_them(tiny, tmp_path, monkeypatch, cli) -> None:
    """A store that lacks finished runs the folder's export holds (a lost store, started again):
    the report refuses (exit 2, nothing written) unless told to keep them (the export's rows, so the
    files equal the report from the full store) or to drop them."""
    root, _ = tiny
    use_registry(monkeypatch, tmp_path / "registry")
    client = use_store(monkeypatch, tmp_path / "partial")
    lost = {0, 1}  # single_object CAIMAN seeds written only in the first store
    for spec in specs("report-tiny"):
        key = (spec.task.name, spec.variant)
        if spec.seed in CURVES.get(key, {}) and not (
            key == ("single_object", "caiman") and spec.seed in lost
        ):
            write_run(client, spec, CURVES[key][spec.seed])
        elif (*key, spec.seed) in UNFINISHED:
            curve, status, progress = UNFINISHED[(*key, spec.seed)]
            write_run(client, spec, curve, status=status, progress=progress)
    out = tmp_path / "out"
    out.mkdir()
    for name in CSVS:
        (out / name).write_bytes((root / "report" / name).read_bytes())
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    res = cli("report", "report-tiny", "--out", str(out))
    assert res.code == 2, res
    error = res.err.splitlines()[-1]  # after the store line
    assert error.startswith("error: ") and "Traceback" not in res.err
    assert str(out / "histories.csv") in error and "holds 2 finished run(s) of report-tiny" in error
    assert "--keep-exported" in error and "--drop-exported" in error
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before

    kept = build_report("report-tiny", None, out, render_tasks=False, keep_exported=True)
    assert kept.finished == 10 and "2 finished runs kept from exported histories" in kept.source
    for name in CSVS:
        assert (out / name).read_bytes() == (root / "report" / name).read_bytes(), name

    dropped = build_report("report-tiny", None, out, render_tasks=False, keep_exported=False)
    assert dropped.finished == 8
    h = read_histories(out / "histories.csv")
    assert not ((h["variant"] == "caiman") & (h["task"] == "single_object") & h["seed"].isin(lost)).any()


def test_a_run_whose_curve_changed_since_its_export_is_named(tiny, tmp_path, monkeypatch) -> None:
    """The same spec hashes written again into another store: the nine equal curves give no note, the
    changed one is named (hash, iteration, new and old values) in the notes and summary.md."""
    root, _ = tiny
    use_registry(monkeypatch, tmp_path / "registry")
    client = use_store(monkeypatch, tmp_path / "again")
    changed = next(
        s for s in specs("report-tiny") if (s.task.name, s.variant, s.seed) == ("single_wall", "caiman", 1)
    )
    for spec in specs("report-tiny"):
        key = (spec.task.name, spec.variant)
        if spec.seed in CURVES.get(key, {}):
            curve = CURVES[key][spec.seed]
            write_run(client, spec, [0.25, 0.625, 0.75] if spec.hash == changed.hash else curve)
    out = tmp_path / "out"
    out.mkdir()
    (out / "histories.csv").write_bytes((root / "report" / "histories.csv").read_bytes())

    result = build_report("report-tiny", None, out, render_tasks=False)
    notes = [n for n in result.notes if "differs from the export" in n]
    assert len(notes) == 1 and changed.hash in notes[0], result.notes
    assert "first at iteration 2 (success 0.625 vs 0.5" in notes[0]
    assert changed.hash in (out / "summary.md").read_text()

    # the written export now holds the new curve: rebuilding from the same store says nothing more
    again = build_report("report-tiny", None, out, render_tasks=False)
    assert not [n for n in again.notes if "differs from the export" in n]


def test_readme_embeds_figures_command_and_hashes(tiny) -> None:
    root, _ = tiny
    readme = (root / "report" / "README.md").read_text()
    assert "![Success rate](success.png)" in readme
    assert "caiman report report-tiny --profile tiny --out" in readme
    for spec in specs("report-tiny"):
        assert f"`{spec.hash}`" in readme


def test_compute_time_and_budget(tiny, tmp_path) -> None:
    """Each run's compute time (the sum of its timed phases) is exported and shown per run and in
    total; the README states the budget per task and the sweep command."""
    root, _ = tiny
    h = read_histories(root / "report" / "histories.csv").drop_duplicates("hash").set_index("hash")
    per_eval = sum(PHASE_SECONDS.values())
    for spec in specs("report-tiny"):
        key = (spec.task.name, spec.variant)
        if spec.seed in CURVES.get(key, {}):
            assert h.loc[spec.hash, "train_s"] == per_eval * len(CURVES[key][spec.seed])
    readme = (root / "report" / "README.md").read_text()
    assert "Profile `tiny`: Four iterations, evaluations every two." in readme
    assert "| single_wall | 4 | 128 | 10 | 2 | 800 | 0.2 / 0.01 |" in readme
    assert "`caiman sweep report-tiny --profile tiny`" in readme
    finished = [len(c) for curves in CURVES.values() for c in curves.values()]
    assert (
        f"Compute: {per_eval * sum(finished) / 3600:.1f} h summed over {len(finished)} finished runs"
        in readme
    )
    assert f"| FINISHED | {per_eval * 3 / 60:.1f} |" in readme
    # an export written before train_s existed still reads (its compute time unknown)
    old = read_csv(root / "report" / "histories.csv").drop(columns=["train_s"])
    old.to_csv(tmp_path / "old.csv", index=False)
    assert read_histories(tmp_path / "old.csv")["train_s"].isna().all()


def test_other_profiles_runs_are_ignored_with_a_note(tmp_path, monkeypatch) -> None:
    use_registry(monkeypatch, tmp_path / "registry")
    client = use_store(monkeypatch, tmp_path / "store")
    write_tiny(client)
    stray = specs("report-tiny", "smoke")[0]  # same experiment, another profile: another hash
    write_run(client, stray, [0.0, 1.0, 1.0])
    result = build_report("report-tiny", None, tmp_path / "out", render_tasks=False)
    assert result.profile == "tiny" and result.finished == 10
    assert any("1 run(s)" in n and "smoke" in n for n in result.notes)
    # asking for the other profile reports that one instead
    other = build_report("report-tiny", "smoke", tmp_path / "out-smoke", render_tasks=False)
    assert other.profile == "smoke" and other.finished == 1 and other.expected == 6


def test_duplicate_runs_of_a_hash_prefer_the_finished_one(tmp_path, monkeypatch) -> None:
    client = use_store(monkeypatch, tmp_path / "store")
    spec = specs("smoke")[0]
    write_run(client, spec, [0.0], status="FAILED")
    write_run(client, spec, [0.0, 0.5, 1.0])
    result = build_report("smoke", None, tmp_path / "out", render_tasks=False)
    assert result.finished == 1
    row = result.summary.iloc[0]
    assert (row.task, row.variant, row.final_mean) == (spec.task.name, spec.variant, 1.0)


# runs today's experiments hold beyond the archived ones: single_wall CAIMAN's and paper-transfer's seeds 3-4
ADDED_SEEDS = {"paper-fig4": 2, "paper-cart": 0, "paper-transfer": 4}


@pytest.mark.parametrize("experiment", ["paper-fig4", "paper-cart", "paper-transfer"])
def test_committed_reports_rebuild_with_their_physics(experiment: str, tmp_path, monkeypatch) -> None:
    """The archived first-reproduction exports were made with 128 envs, the axis-aligned box friction,
    the cart's rolling friction 0.03, the unbounded action mean with std 1.0 and PPO's adaptive learning
    rate from 1e-3 with normalised inputs: with those overrides (their export.json's) every
    run matches its spec and the tables come out byte-identical; under the current paper profile and
    physics none does (a new sweep retrains every run)."""
    monkeypatch.delenv("CAIMAN_CATALOG", raising=False)
    archive = REPO / "reports" / "archive" / "first-reproduction"
    committed = archive / experiment
    # the experiments as these runs were made (3 seeds each); today's paper-fig4 and paper-transfer add seeds
    then = Catalog([archive])
    # and the cart's rolling friction before the coasting rule (a box's default, so no-op on boxes)
    legacy = {
        "train.num_envs": 128,
        "task.object.ground_friction": "axis_aligned",
        "task.object.rolling_friction": 0.03,
        "train.action.bound": "clip",
        "train.ppo.init_noise_std": 1.0,
        "train.ppo.schedule": "adaptive",
        "train.ppo.learning_rate": 1e-3,
        "train.policy.obs_normalization": True,
        "task.arena": None,  # the wall tasks' arena the paper profile adopted from E10
    }
    # what `caiman report --from-export` is told to apply is what the export says its runs were made with
    assert read_manifest(committed / "histories.csv").overrides.items() <= legacy.items()
    res = build_report(
        experiment,
        None,
        tmp_path / "old",
        committed / "histories.csv",
        render_tasks=False,
        overrides=legacy,
        catalog=then,
    )
    assert res.finished == res.expected
    for name in ("summary.csv", "aggregate.csv", "missing.csv", "histories.csv"):
        assert (tmp_path / "old" / name).read_bytes() == (committed / name).read_bytes(), name
    now = build_report(experiment, None, tmp_path / "new", committed / "histories.csv", render_tasks=False)
    assert now.finished == 0
    # today's experiment holds every archived run under the same hash, and its added seeds as missing
    grown = build_report(
        experiment,
        None,
        tmp_path / "grown",
        committed / "histories.csv",
        render_tasks=False,
        overrides=legacy,
    )
    assert grown.finished == res.finished and grown.expected - res.expected == ADDED_SEEDS[experiment]


# the rerun's exports (issue 24), committed as its runs finish; paper-fig4's runs come first
_RERUN = [
    e
    for e in ("paper-fig4", "paper-cart", "paper-transfer")
    if (REPO / "reports" / e / "histories.csv").is_file()
]


def test_the_rerun_has_an_export() -> None:
    assert "paper-fig4" in _RERUN


@pytest.mark.parametrize("experiment", _RERUN)
def test_the_rerun_reports_rebuild_from_their_exports(experiment: str, tmp_path, monkeypatch) -> None:
    """The rerun's committed reports were written from the store under today's paper profile, with no
    overrides: rebuilt from their export they give the same tables byte for byte, and every run the
    summary counts as finished matches its spec today (a changed profile or physics would miss them)."""
    monkeypatch.delenv("CAIMAN_CATALOG", raising=False)
    committed = REPO / "reports" / experiment
    assert read_manifest(committed / "histories.csv").overrides == {}
    res = build_report(experiment, None, tmp_path / "again", committed / "histories.csv", render_tasks=False)
    for name in ("summary.csv", "aggregate.csv", "missing.csv", "histories.csv"):
        assert (tmp_path / "again" / name).read_bytes() == (committed / name).read_bytes(), name
    finished = pd.read_csv(committed / "histories.csv").query("status == 'FINISHED'")["hash"].nunique()
    assert res.finished == finished > 0


_NO_ARENA = sorted((REPO / "reports" / "archive" / "rerun-no-arena").glob("*/histories.csv"))


@pytest.mark.parametrize("histories", _NO_ARENA, ids=[p.parent.name for p in _NO_ARENA])
def test_the_rerun_without_the_arena_rebuilds_with_its_override(
    histories: Path, tmp_path, monkeypatch
) -> None:
    """The rerun's wall runs made before the paper profile adopted E10's arena keep their identity
    under `task.arena: null`, the override their export.json records: rebuilt with it, the tables
    come out byte-identical; without it no wall run matches (a new sweep trains them with the arena)."""
    monkeypatch.delenv("CAIMAN_CATALOG", raising=False)
    committed = histories.parent
    manifest = read_manifest(histories)
    assert manifest.overrides == {"task.arena": None}
    res = build_report(
        manifest.experiment,
        None,
        tmp_path / "again",
        histories,
        render_tasks=False,
        overrides=manifest.overrides,
        catalog=Catalog([committed.parent]),  # the experiment as these runs were made
    )
    for name in ("summary.csv", "aggregate.csv", "missing.csv", "histories.csv"):
        assert (tmp_path / "again" / name).read_bytes() == (committed / name).read_bytes(), name
    frame = pd.read_csv(histories).query("status == 'FINISHED'")
    assert res.finished == frame["hash"].nunique() > 0
    now = build_report(manifest.experiment, None, tmp_path / "now", histories, render_tasks=False)
    walls = frame[frame["task"] != "single_object"]["hash"].nunique()
    assert now.finished == res.finished - walls
