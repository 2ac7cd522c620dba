"""Figures on matplotlib's Agg canvas (no pyplot state): success curves and the CAI-vs-contact plot."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Patch

from caiman.report.style import VariantStyle, task_title

NO_RUNS_TEXT = "no finished runs"
BAND_ALPHA = 0.2
MAX_FRAMES = 8
CAI_COLOUR, CONTACT_COLOUR = "red", "blue"


def new_figure(**kwargs) -> Figure:
    """A Figure attached to an Agg canvas (safe in threads and without a display)."""
    fig = Figure(**kwargs)
    FigureCanvasAgg(fig)
    return fig


def save(fig: Figure, png: Path) -> list[Path]:
    """PNG and PDF side by side; the PDF without a creation date so it is reproducible."""
    png = Path(png)
    png.parent.mkdir(parents=True, exist_ok=True)
    pdf = png.with_suffix(".pdf")
    fig.savefig(png, dpi=150)
    fig.savefig(pdf, metadata={"CreationDate": None, "ModDate": None})
    return [png, pdf]


def success_figure(
    curves: pd.DataFrame, tasks: list[str], styles: list[VariantStyle], spans: dict[str, int]
) -> Figure:
    """One panel per task: eval success vs training iteration, mean +- std over seeds as a band.

    `curves` has task, variant, iteration, mean, std (stats.mean_curves); `spans` the x range per task.
    A task without finished runs is drawn as an empty panel saying so. The legend lists every style.
    """
    ncols = min(max(len(tasks), 1), 3)
    nrows = max(math.ceil(len(tasks) / ncols), 1)
    fig = new_figure(figsize=(4.3 * ncols, 3.3 * nrows + 0.7), layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False, sharey=True).ravel()
    for ax, task in zip(axes, tasks, strict=False):
        ax.set_title(task_title(task))
        drawn = 0
        for st in styles:
            c = curves[(curves["task"] == task) & (curves["variant"] == st.variant)]
            if c.empty:
                continue
            it = c["iteration"].to_numpy(dtype=float)
            mean, std = c["mean"].to_numpy(dtype=float), c["std"].to_numpy(dtype=float)
            ax.fill_between(
                it,
                np.clip(mean - std, 0, 1),
                np.clip(mean + std, 0, 1),
                color=st.colour,
                alpha=BAND_ALPHA,
                linewidth=0,
            )
            ax.plot(it, mean, color=st.colour, linewidth=1.8, label=st.label)
            drawn += 1
        if not drawn:
            ax.text(0.5, 0.5, NO_RUNS_TEXT, transform=ax.transAxes, ha="center", va="center", color="0.4")
        ax.set_xlim(0, max(spans.get(task, 1), 1))
        ax.set_ylim(-0.02, 1.02)
        ax.set_xlabel("training iteration")
        ax.grid(alpha=0.3, linewidth=0.6)
    for ax in axes[len(tasks) :]:
        ax.set_visible(False)
    for ax in axes[::ncols]:
        ax.set_ylabel("success rate")
    if not tasks:
        axes[0].set_visible(True)
        axes[0].text(0.5, 0.5, NO_RUNS_TEXT, transform=axes[0].transAxes, ha="center", va="center")
    if styles:
        ncol = min(len(styles), 3)
        handles = [Patch(facecolor=st.colour, edgecolor="none", label=st.label) for st in styles]
        fig.legend(handles=row_major(handles, ncol), loc="outside lower center", ncol=ncol, frameon=False)
    return fig


def row_major(items: list, ncol: int) -> list:
    """Reorder so that matplotlib's column-filled legend reads row by row, like the paper's."""
    nrows = math.ceil(len(items) / ncol)
    return [items[r * ncol + c] for c in range(ncol) for r in range(nrows) if r * ncol + c < len(items)]


def cai_contact_figure(trace: dict, frames: list[np.ndarray] | None, out: Path) -> Figure:
    """The paper's Fig. 6: the CAI reward (red dashed) over a blue contact band, one episode.

    `trace` holds arrays over HL steps: "cai" and "contact" (0/1), optionally "hl_dt" (s, for a time
    axis), "frame_steps" (the HL step of each frame), and "cai_scale" with "cai_scale_name": the
    stated constant "cai" was divided by (a trace from caiman.report.trace: the run's alpha1, so 1 is
    the CAI above which the bonus weight grows and an episode without contact stays near 0), then
    drawn with a dotted line at 1 and the contact band over the full height; "title" names the task,
    run and seed. Without "cai_scale" (traces recorded before it) "cai" is drawn as given, on 0..1.
    `frames` (H x W x 3 images) are shown as a strip above (at most 8, evenly chosen). Writes `out`
    (a .png path, or a folder: cai_contact.png in it) and the PDF beside it; returns the Figure.
    """
    cai = np.asarray(trace["cai"], dtype=float).ravel()
    contact = np.asarray(trace["contact"], dtype=float).ravel()
    if cai.shape != contact.shape:
        raise ValueError(f"cai ({cai.size}) and contact ({contact.size}) differ in length")
    dt = float(np.asarray(trace["hl_dt"])) if "hl_dt" in trace else None
    scale = float(np.asarray(trace["cai_scale"])) if "cai_scale" in trace else None
    x = np.arange(cai.size) * (dt or 1.0)
    frames = list(frames) if frames is not None else []
    if len(frames) > MAX_FRAMES:
        frames = [frames[i] for i in np.linspace(0, len(frames) - 1, MAX_FRAMES).round().astype(int)]
    width, plot_h = 7.0, 2.8
    if frames:
        h, w = np.asarray(frames[0]).shape[:2]
        strip_h = width / len(frames) * h / w
        fig = new_figure(figsize=(width, plot_h + strip_h + 0.1), layout="constrained")
        top, bottom = fig.subfigures(2, 1, height_ratios=[strip_h, plot_h])
        for ax, img in zip(top.subplots(1, len(frames), squeeze=False).ravel(), frames, strict=True):
            ax.imshow(np.asarray(img))
            ax.set_axis_off()
        ax = bottom.subplots()
    else:
        fig = new_figure(figsize=(width, plot_h), layout="constrained")
        ax = fig.subplots()
    # step="mid": the band switches halfway between HL steps, where the interpolated CAI line does
    band = ax.fill_between(
        x,
        0,
        contact,
        step="mid",
        color=CONTACT_COLOUR,
        alpha=0.3,
        linewidth=0,
        label="contact",
        **({"transform": ax.get_xaxis_transform()} if scale is not None else {}),  # full height
    )
    (line,) = ax.plot(x, cai, color=CAI_COLOUR, linestyle="--", linewidth=1.2, label="CAI reward")
    for step in np.asarray(trace.get("frame_steps", []), dtype=float).ravel():
        ax.axvline(step * (dt or 1.0), color="0.5", linewidth=0.6, linestyle=":")
    ax.set_xlim(x[0] if x.size else 0, x[-1] if x.size > 1 else 1)
    top_y = float(np.nanmax(cai)) * 1.05 if cai.size else 1.05
    if scale is None:
        ax.set_ylim(-0.02, max(1.05, top_y))
        ax.set_ylabel("scaled CAI / contact")
    else:
        name = str(np.asarray(trace.get("cai_scale_name", "scale")))
        ax.axhline(1.0, color=CAI_COLOUR, linewidth=0.6, linestyle=":")
        ax.set_ylim(0, max(2.0, top_y))
        ax.set_ylabel(f"CAI / {name} ({name} = {scale:.3g})")
    if "title" in trace:
        ax.set_title(str(np.asarray(trace["title"])), fontsize=9, pad=24)  # above the legend
    ax.set_xlabel("time (s)" if dt else "high-level step")
    ax.legend(handles=[line, band], loc="lower center", bbox_to_anchor=(0.5, 1.0), frameon=False, ncol=2)
    out = Path(out)
    save(fig, out if out.suffix == ".png" else out / "cai_contact.png")
    return fig
