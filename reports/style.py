"""One colour per method in every figure, and the Matplotlib settings of a vector report.

Colours are Paul Tol's colour-blind-safe "muted" scheme (plus black for the expert), assigned
in a fixed order so that a method keeps its colour across figures, studies and papers.
"""

from __future__ import annotations

import contextlib
from typing import Iterator

import matplotlib

matplotlib.use("Agg")  # reports are files; never open a window
import matplotlib.pyplot as plt  # noqa: E402

METHOD_ORDER = ("expert", "ipopt", "ipopt-soft", "qp", "il", "sl", "dkm", "dkm-corr", "dcil", "hybrid",
                "hybrid-soft")
_PALETTE = ("#000000", "#332288", "#88CCEE", "#DDCC77", "#CC6677", "#AA4499", "#999933", "#44AA99",
            "#117733", "#882255", "#BBBBBB")
METHOD_COLOURS = dict(zip(METHOD_ORDER, _PALETTE))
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


def method_sort_key(method: str) -> tuple[int, str]:
    """Methods in the fixed report order; unknown ones last, alphabetically."""
    base = method.split("/")[0]
    return (METHOD_ORDER.index(base) if base in METHOD_ORDER else len(METHOD_ORDER), method)


@contextlib.contextmanager
def report_style() -> Iterator[None]:
    """The report's Matplotlib settings, restored afterwards."""
    with plt.rc_context(RC):
        yield
