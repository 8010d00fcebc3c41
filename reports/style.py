"""One colour and label per method in every figure, and the Matplotlib settings of a vector report.

Colours, labels and the report order come from the method catalogue (:mod:`dcil_opt.methods`),
so that a method keeps its colour across figures, studies and papers.
"""

from __future__ import annotations

import contextlib
from typing import Iterator

import matplotlib

matplotlib.use("Agg")  # reports are files; never open a window
import matplotlib.pyplot as plt  # noqa: E402

from dcil_opt.methods import METHODS  # noqa: E402

METHOD_ORDER = tuple(METHODS)
METHOD_COLOURS = {name: spec.colour for name, spec in METHODS.items()}
_PALETTE = tuple(METHOD_COLOURS.values())
# Variants (e.g. the loss ablation's norms) keep the method's colour and differ by line or hatch.
VARIANT_LINESTYLES = {"unsquared": "-", "squared": "--"}
VARIANT_HATCHES = {"unsquared": "", "squared": "//"}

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
    """The colour of ``method`` (a name such as ``"dcil"``, or ``"dcil/squared"`` for a variant)."""
    base = method.split("/")[0]
    if base in METHOD_COLOURS:
        return METHOD_COLOURS[base]
    # Methods a user adds get a stable colour from the same palette.
    return _PALETTE[sum(map(ord, base)) % len(_PALETTE)]


def method_label(method: str) -> str:
    """The report label of ``method`` (``"dkm-corr"`` is ``"DKM≤"``; a variant keeps its suffix:
    ``"dcil/squared"`` is ``"DCIL/squared"``); methods a user adds keep their name."""
    base, _, variant = method.partition("/")
    label = METHODS[base].label if base in METHODS else base
    return f"{label}/{variant}" if variant else label


def method_sort_key(method: str) -> tuple[int, str]:
    """Methods in the fixed report order; unknown ones last, alphabetically."""
    base = method.split("/")[0]
    return (METHOD_ORDER.index(base) if base in METHOD_ORDER else len(METHOD_ORDER), method)


@contextlib.contextmanager
def report_style() -> Iterator[None]:
    """The report's Matplotlib settings, restored afterwards."""
    with plt.rc_context(RC):
        yield
