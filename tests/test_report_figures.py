"""Figures of the paper experiments (panels, lines, paper colours and labels), the CAI-vs-contact
figure, empty stores, build_all and task pictures."""

from __future__ import annotations

import numpy as np
import pytest

from caiman.report import build_all, build_report, cai_contact_figure
from caiman.report.figures import NO_RUNS_TEXT

from .test_report_helpers import eval_steps, specs, use_store, write_run

# the paper's \definecolor values, in Fig. 4's legend order
PAPER_LEGEND = [
    ("Heuristics", (0.368, 0.507, 0.71)),
    ("CAI-kinematic", (0.923, 0.386, 0.209)),
    ("CAI-learned", (0.56, 0.692, 0.195)),
    ("RND-full", (0.772, 0.432, 0.102)),
    ("RND-object", (0.7, 0.471, 0.701)),
    ("CAIMAN", (0.881, 0.611, 0.142)),
]


def hex_of(rgb: tuple[float, float, float]) -> str:
    return "#" + "".join(f"{round(c * 255):02x}" for c in rgb)


def visible_axes(fig):
    return [ax for ax in fig.axes if ax.get_visible()]


def test_fig4_has_three_panels_in_paper_colours(tmp_path, monkeypatch) -> None:
    client = use_store(monkeypatch, tmp_path / "store")
    for i, spec in enumerate(specs("paper-fig4", "smoke")):
        if (spec.task.name, spec.variant) == ("multi_wall", "rnd_full"):
            continue  # one cell absent
        write_run(client, spec, [min(1.0, k * i / 40) for k in range(len(eval_steps(spec)))])
    result = build_report("paper-fig4", None, tmp_path / "out", render_tasks=False)
    assert result.profile == "smoke" and (result.expected, result.finished) == (18, 17)
    axes = visible_axes(result.figure)
    assert [ax.get_title() for ax in axes] == ["Single-object", "Single-wall", "Multi-wall"]
    expected = [(label, hex_of(rgb)) for label, rgb in PAPER_LEGEND]
    for ax in axes[:2]:
        assert [(ln.get_label(), ln.get_color()) for ln in ax.get_lines()] == expected
        assert len(ax.collections) == 6
        assert ax.get_xlim() == (0.0, 6.0) and ax.get_xlabel() == "training iteration"
    assert [ln.get_label() for ln in axes[2].get_lines()] == [
        lab for lab, _ in PAPER_LEGEND if lab != "RND-full"
    ]
    assert axes[0].get_ylabel() == "success rate"
    legend = result.figure.legends[0]
    texts = [t.get_text() for t in legend.get_texts()]
    assert sorted(texts) == sorted(lab for lab, _ in PAPER_LEGEND)
    assert [hex_of(p.get_facecolor()[:3]) for p in legend.get_patches()] == [dict(expected)[t] for t in texts]
    assert any("Multi-wall / RND-full: no finished seeds" in n for n in result.notes)
    assert (tmp_path / "out" / "success.png").stat().st_size > 0 and (
        tmp_path / "out" / "success.pdf"
    ).is_file()


def test_transfer_labels_and_reference(tmp_path, monkeypatch) -> None:
    client = use_store(monkeypatch, tmp_path / "store")
    for spec in specs("paper-transfer", "smoke"):
        good = spec.variant == "caiman-pretrained"
        write_run(client, spec, [0.0, 0.75 if good else 0.25, 1.0 if good else 0.5])
    result = build_report("paper-transfer", None, tmp_path / "out", render_tasks=False)
    (ax,) = visible_axes(result.figure)
    assert ax.get_title() == "Single-wall, random target"
    assert [(ln.get_label(), ln.get_color()) for ln in ax.get_lines()] == [
        ("from scratch", hex_of((0.41, 0.51, 0.15))),
        ("pretrained residual", hex_of((0.67, 0.22, 0.07))),
    ]
    s = result.summary.set_index("variant")
    assert s.loc["caiman-scratch", "poi"] == 1.0 and np.isnan(s.loc["caiman-pretrained", "poi"])
    assert "P(pretrained residual > method)" in (tmp_path / "out" / "summary.md").read_text()


def test_empty_store_gives_a_report_that_says_so(tmp_path, monkeypatch) -> None:
    use_store(monkeypatch, tmp_path / "store")
    result = build_report("smoke", None, tmp_path / "out", render_tasks=False)
    assert (result.expected, result.finished, len(result.missing)) == (12, 0, 12)
    assert "No runs of this experiment were found" in (tmp_path / "out" / "summary.md").read_text()
    assert "No runs of this experiment were found" in (tmp_path / "out" / "README.md").read_text()
    for ax in visible_axes(result.figure):
        assert ax.get_lines() == [] and NO_RUNS_TEXT in [t.get_text() for t in ax.texts]
    assert (tmp_path / "out" / "missing.csv").read_text().count("\n") == 13
    assert build_all(tmp_path / "all", render_tasks=False) == []


def test_build_all_reports_the_experiments_in_the_store(tmp_path, monkeypatch) -> None:
    client = use_store(monkeypatch, tmp_path / "store")
    write_run(client, specs("smoke")[0], [0.0, 0.5, 1.0])
    write_run(client, specs("paper-cart", "smoke")[0], [0.0, 0.25, 0.5])
    results = build_all(tmp_path / "reports", render_tasks=False)
    assert [(r.experiment, r.profile, r.finished) for r in results] == [
        ("paper-cart", "smoke", 1),
        ("smoke", "smoke", 1),
    ]
    for r in results:
        assert (tmp_path / "reports" / r.experiment / "README.md").is_file()
        assert "caiman report --all" in (tmp_path / "reports" / r.experiment / "README.md").read_text()


def test_task_pictures_are_rendered_or_noted(tmp_path, monkeypatch) -> None:
    use_store(monkeypatch, tmp_path / "store")
    result = build_report("smoke", None, tmp_path / "out")
    readme = (tmp_path / "out" / "README.md").read_text()
    for task in ("single_object", "single_wall"):
        picture = tmp_path / "out" / "tasks" / f"{task}.png"
        assert (picture.is_file() and f"(tasks/{task}.png)" in readme) or any(
            "task picture" in n and (task in n or "unavailable" in n) for n in result.notes
        )


def trace(n: int = 50) -> dict:
    steps = np.arange(n)
    contact = ((steps > 10) & (steps < 30)).astype(float)
    return {"cai": contact * 0.8 + 0.05 * np.sin(steps), "contact": contact, "hl_dt": np.float64(0.2)}


def test_cai_contact_figure(tmp_path) -> None:
    t = trace()
    frames = [np.full((24, 32, 3), 40 * i, dtype=np.uint8) for i in range(5)]
    fig = cai_contact_figure(t, frames, tmp_path / "cai.png")
    assert (tmp_path / "cai.png").is_file() and (tmp_path / "cai.pdf").is_file()
    images = [ax for ax in fig.axes if ax.images]
    assert len(images) == 5
    (main,) = [ax for ax in fig.axes if ax.get_lines()]
    (line,) = main.get_lines()
    assert (line.get_label(), line.get_color(), line.get_linestyle()) == ("CAI reward", "red", "--")
    np.testing.assert_allclose(line.get_ydata(), t["cai"])
    np.testing.assert_allclose(line.get_xdata(), np.arange(50) * 0.2)
    (band,) = main.collections
    assert band.get_label() == "contact"
    assert tuple(band.get_facecolor()[0][:3]) == (0.0, 0.0, 1.0)
    assert band.get_paths()[0].vertices[:, 1].max() == 1.0
    assert main.get_xlabel() == "time (s)"
    plain = cai_contact_figure({"cai": [0.1, 0.2], "contact": [0, 1]}, None, tmp_path)
    assert len(plain.axes) == 1 and (tmp_path / "cai_contact.png").is_file()
    with pytest.raises(ValueError, match="differ in length"):
        cai_contact_figure({"cai": [0.1], "contact": [0, 1]}, None, tmp_path / "bad.png")


def test_cai_contact_figure_scaled_by_a_stated_constant(tmp_path) -> None:
    """A trace scaled by alpha1: without contact the CAI stays near 0 (not at its own maximum), the
    contact band spans the axes, 1 (the threshold) is marked, the title names task, run and seed."""
    steps = np.arange(40)
    t = {
        "cai": 0.05 + 0.01 * np.sin(steps),
        "contact": np.zeros(40),
        "hl_dt": np.float64(0.2),
        "cai_scale": np.float64(1.2e-4),
        "cai_scale_name": np.asarray("alpha1"),
        "title": np.asarray("single_object: run single_object-caiman-s0 [abc] (smoke), seed 0"),
    }
    fig = cai_contact_figure(t, None, tmp_path / "cai.png")
    (ax,) = fig.axes
    cai, threshold = ax.get_lines()
    np.testing.assert_allclose(cai.get_ydata(), t["cai"])
    assert list(threshold.get_ydata()) == [1.0, 1.0] and ax.get_ylim() == (0.0, 2.0)
    assert ax.get_ylabel() == "CAI / alpha1 (alpha1 = 0.00012)"
    assert ax.get_title() == "single_object: run single_object-caiman-s0 [abc] (smoke), seed 0"


def test_build_report_includes_a_recorded_trace(tmp_path, monkeypatch) -> None:
    use_store(monkeypatch, tmp_path / "store")
    out = tmp_path / "out"
    out.mkdir()
    np.savez(out / "cai_contact_trace.npz", **trace(), frames=np.zeros((3, 16, 16, 3), dtype=np.uint8))
    result = build_report("smoke", None, out, render_tasks=False)
    assert result.cai_figure is not None and len([ax for ax in result.cai_figure.axes if ax.images]) == 3
    assert "![CAI reward vs contact](cai_contact.png)" in (out / "README.md").read_text()
    (out / "cai_contact_trace.npz").write_bytes(b"not a zip")
    broken = build_report("smoke", None, out, render_tasks=False)
    assert broken.cai_figure is None and any("cai_contact_trace.npz unreadable" in n for n in broken.notes)


def test_a_rebuild_elsewhere_from_an_export_keeps_the_trace_beside_it(tmp_path, monkeypatch) -> None:
    use_store(monkeypatch, tmp_path / "store")
    committed = tmp_path / "committed"
    build_report("smoke", None, committed, render_tasks=False)
    np.savez(committed / "cai_contact_trace.npz", **trace())
    elsewhere = tmp_path / "elsewhere"
    result = build_report("smoke", None, elsewhere, source=committed / "histories.csv", render_tasks=False)
    assert result.cai_figure is not None and (elsewhere / "cai_contact.png").is_file()
    copied = elsewhere / "cai_contact_trace.npz"
    assert copied in result.files
    assert copied.read_bytes() == (committed / "cai_contact_trace.npz").read_bytes()
    assert "![CAI reward vs contact](cai_contact.png)" in (elsewhere / "README.md").read_text()
