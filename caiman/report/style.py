"""The paper's colours and legend labels, per-experiment conventions, task titles."""

from __future__ import annotations

from dataclasses import dataclass

from matplotlib.colors import to_hex

# the colours the paper defines for its figures (its LaTeX \definecolor values)
PAPER_RGB: dict[str, tuple[float, float, float]] = {
    "ourblue": (0.368, 0.507, 0.71),
    "ourorange": (0.881, 0.611, 0.142),
    "ourgreen": (0.56, 0.692, 0.195),
    "ourred": (0.923, 0.386, 0.209),
    "ourviolet": (0.7, 0.471, 0.701),
    "ourbrown": (0.772, 0.432, 0.102),
    "ourlightblue": (0.364, 0.619, 0.782),
    "ourdarkolive": (0.572, 0.586, 0.0),
    "ourdarkred": (0.67, 0.22, 0.07),
    "ourdarkorange": (0.71, 0.49, 0.1),
    "ourdarkblue": (0.27, 0.4, 0.58),
    "ourdarkgreen": (0.41, 0.51, 0.15),
}
PAPER = {name: to_hex(rgb) for name, rgb in PAPER_RGB.items()}

# Fig. 4 / Fig. 7 legend: method label -> colour
METHOD_COLOURS: dict[str, str] = {
    "Heuristics": PAPER["ourblue"],
    "CAI-kinematic": PAPER["ourred"],
    "CAI-learned": PAPER["ourgreen"],
    "RND-full": PAPER["ourbrown"],
    "RND-object": PAPER["ourviolet"],
    "CAIMAN": PAPER["ourorange"],
}
# Fig. 8: variants that are not a method name get their own label and colour
VARIANT_LABELS: dict[str, str] = {
    "caiman-pretrained": "pretrained residual",
    "caiman-scratch": "from scratch",
}
VARIANT_COLOURS: dict[str, str] = {
    "caiman-pretrained": PAPER["ourdarkred"],
    "caiman-scratch": PAPER["ourdarkgreen"],
}
FALLBACK_COLOURS = [PAPER[n] for n in ("ourlightblue", "ourdarkolive", "ourdarkorange", "ourdarkblue")] + [
    "#17becf",
    "#7f7f7f",
    "#bcbd22",
    "#e377c2",
    "#8c564b",
    "#1f77b4",
]
# The variant whose probability of improvement over the others is reported, first one present wins.
REFERENCE_VARIANTS = ("caiman", "caiman-pretrained")
PAPER_EXPERIMENTS = ("paper-fig4", "paper-cart", "paper-transfer", "smoke")
TASK_TITLES = {
    "single_object": "Single-object",
    "single_wall": "Single-wall",
    "multi_wall": "Multi-wall",
    "cart": "Cart",
    "single_wall_random_target": "Single-wall, random target",
}


@dataclass(frozen=True)
class VariantStyle:
    """How one variant is drawn: its legend label and colour (hex)."""

    variant: str
    label: str
    colour: str


def variant_label(variant: str, method_name: str, method_label: str) -> str:
    """The method's own label when the variant is the method; else the variant's label (or its name)."""
    if variant == method_name:
        return method_label or method_name
    return VARIANT_LABELS.get(variant, variant)


def styles(variants: list[tuple[str, str]]) -> list[VariantStyle]:
    """(variant, label) pairs in legend order -> styles; unknown ones take the fallback colours in order."""
    out: list[VariantStyle] = []
    spare = iter(FALLBACK_COLOURS)
    for variant, label in variants:
        colour = VARIANT_COLOURS.get(variant) or METHOD_COLOURS.get(label) or next(spare, "#000000")
        out.append(VariantStyle(variant, label, colour))
    return out


def reference_variant(variants: list[str]) -> str | None:
    """The variant compared against all others (CAIMAN; the pretrained one in the transfer study)."""
    return next((v for v in REFERENCE_VARIANTS if v in variants), None)


def task_title(task: str) -> str:
    return TASK_TITLES.get(task, task.replace("_", "-").capitalize())
