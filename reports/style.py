"""One colour and label per method in every figure, and the Matplotlib settings of a vector report.

Colours, labels, families and the report order come from the method catalogue
(:mod:`dcil_opt.methods`), so that a method keeps its colour, line style and marker across figures,
studies and papers.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass
from typing import Iterator

import matplotlib

matplotlib.use("Agg")  # reports are files; never open a window
import matplotlib.pyplot as plt  # noqa: E402

from dcil_opt.methods import METHODS, Family, method_spec  # noqa: E402

METHOD_ORDER = tuple(METHODS)
METHOD_COLOURS = {name: spec.colour for name, spec in METHODS.items()}
# Colour alone cannot tell eleven series apart at print size (nor in grey): each family also has its
# line style and marker, so a method's family reads at a glance and no two methods share all three.
FAMILY_LINESTYLES = {Family.EXPERT: ":", Family.DIRECT: "-", Family.SAFETY_LAYER: "-.", Family.LEARNED: "--",
                     Family.HYBRID: (0, (5, 1, 1, 1, 1, 1))}
FAMILY_MARKERS = {Family.EXPERT: "*", Family.DIRECT: "s", Family.SAFETY_LAYER: "D", Family.LEARNED: "o",
                  Family.HYBRID: "^"}
FAMILY_ORDER = (Family.EXPERT, Family.DIRECT, Family.SAFETY_LAYER, Family.LEARNED, Family.HYBRID)  # the catalogue's
# Variants (e.g. the loss ablation's norms) keep the method's colour and marker and differ by line
# style (lines) or hatch (bars).
VARIANT_LINESTYLES = {"squared": ":"}
VARIANT_HATCHES = {"squared": "//"}


@dataclass(frozen=True)
class MethodStyle:
    """How every figure draws one method: from the catalogue row of its base name."""

    method: str  # e.g. "dcil", or "dcil/squared" for a variant
    label: str
    family: Family
    colour: str
    linestyle: str | tuple[int, tuple[int, ...]]
    marker: str
    hatch: str

    @property
    def encoding(self) -> tuple[str, str, str, str]:
        """What tells it apart from another method in one figure."""
        return self.colour, str(self.linestyle), self.marker, self.hatch


def method_style(method: str) -> MethodStyle:
    """The style of ``method`` (``"dcil"``, or ``"dcil/squared"`` for a variant). An unknown base
    name raises ``ValueError`` naming the catalogue's: a method is added by its row in
    :mod:`dcil_opt.methods`, colour and label included, never drawn with a made-up colour."""
    base, _, variant = method.partition("/")
    spec = method_spec(base)
    if variant and variant not in VARIANT_LINESTYLES and variant != "unsquared":
        raise ValueError(f"unknown variant {variant!r} of method {base!r}; expected unsquared or squared")
    return MethodStyle(method, f"{spec.label}/{variant}" if variant else spec.label, spec.family, spec.colour,
                       VARIANT_LINESTYLES.get(variant, FAMILY_LINESTYLES[spec.family]), FAMILY_MARKERS[spec.family],
                       VARIANT_HATCHES.get(variant, ""))


FIGURE_WIDTH_IN = 6.3  # a single column of A4/letter text, so figures drop into a paper as they are
RC = {
    "pdf.fonttype": 42,  # embed TrueType: text stays text (searchable, editable) in the PDF
    "font.size": 9,
    "axes.titlesize": 9,
    "axes.labelsize": 9,
    "legend.fontsize": 8,
    "xtick.labelsize": 8,
    "ytick.labelsize": 8,
    "axes.spines.top": False,
    "axes.spines.right": False,
}


def method_colour(method: str) -> str:
    """The catalogue colour of ``method`` (see :func:`method_style`; unknown names raise)."""
    return method_style(method).colour


def method_label(method: str) -> str:
    """The report label of ``method`` (``"dkm-corr"`` is ``"DKM≤"``; a variant keeps its suffix:
    ``"dcil/squared"`` is ``"DCIL/squared"``); unknown names raise ``ValueError``."""
    return method_style(method).label


def method_sort_key(method: str) -> tuple[int, str]:
    """Methods in the fixed report order; unknown ones last, alphabetically."""
    base = method.split("/")[0]
    return (METHOD_ORDER.index(base) if base in METHOD_ORDER else len(METHOD_ORDER), method)


@contextlib.contextmanager
def report_style() -> Iterator[None]:
    """The report's Matplotlib settings, restored afterwards."""
    with plt.rc_context(RC):
        yield
