"""Tables: one object rendered as a PDF page, as LaTeX (booktabs) and as CSV.

A cell is a string, a number, a :class:`MeanStd` or an :class:`Interval`. LaTeX and the PDF show
them as ``mean ± std`` and ``mean [low, high]`` (``n/a`` where the std or the interval is
undefined, e.g. over one sample); the CSV keeps numbers machine-readable, with ``COLUMN std`` (or
``COLUMN ci95_low`` and ``COLUMN ci95_high``) columns next to the mean, empty where undefined.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from typing import Any, Mapping, Union

import matplotlib.pyplot as plt
from matplotlib.figure import Figure

from .style import FIGURE_WIDTH_IN

UNDEFINED = "n/a"  # an interval (or std) that the samples do not define, never a zero width


@dataclass(frozen=True)
class MeanStd:
    """A value with its spread, shown as ``mean ± std``; ``std`` None: undefined (one sample)."""

    mean: float
    std: float | None

    @classmethod
    def of(cls, summary: Mapping[str, Any] | None, scale: float = 1.0) -> "MeanStd | None":
        """``mean ± std`` of a summary dict (``mean``, ``std``), scaled; None where the mean is
        undefined, and the std stays undefined (None) over one sample."""
        if summary is None or summary.get("mean") is None:
            return None
        std = summary.get("std")
        return cls(summary["mean"] * scale, None if std is None else std * scale)


@dataclass(frozen=True)
class Interval:
    """A value with its confidence interval, shown as ``mean [low, high]``; ``low`` and ``high``
    None: undefined (fewer than 2 samples), shown as ``mean [n/a]``. ``signed``: a difference,
    shown with its sign (``+1.8 [-0.6, +4.2]``); otherwise a level (``94.4 [81.9, 98.5]``)."""

    mean: float
    low: float | None
    high: float | None
    signed: bool = True

    @classmethod
    def of(cls, summary: Mapping[str, Any] | None, scale: float = 1.0, signed: bool = True) -> "Interval | None":
        """``mean [ci95_low, ci95_high]`` of a summary dict, scaled; None where the mean is
        undefined, and the bounds stay undefined (None) where the interval is."""
        if summary is None or summary.get("mean") is None:
            return None
        low, high = summary.get("ci95_low"), summary.get("ci95_high")
        return cls(summary["mean"] * scale, None if low is None else low * scale, None if high is None else high * scale,
                   signed)


Cell = Union[str, int, float, MeanStd, Interval, None]


@dataclass(frozen=True)
class Table:
    """A captioned table. ``columns`` name the columns (units in brackets, e.g. ``"GRR [%]"``)."""

    name: str  # file stem: tables/NAME.tex, tables/NAME.csv and tables/NAME.md
    caption: str
    columns: tuple[str, ...]
    rows: tuple[tuple[Cell, ...], ...]
    digits: int = 2

    def __post_init__(self) -> None:
        if not self.name or any(c in self.name for c in "/\\ "):
            raise ValueError(f"Table.name must be a plain file stem, got {self.name!r}")
        for row in self.rows:
            if len(row) != len(self.columns):
                raise ValueError(f"Table {self.name!r}: a row has {len(row)} cells for {len(self.columns)} columns")

    def formatted_rows(self) -> list[list[str]]:
        return [[format_cell(cell, self.digits) for cell in row] for row in self.rows]

    def to_latex(self) -> str:
        """A booktabs ``table`` environment with the caption and a ``tab:NAME`` label."""
        spec = "l" + "r" * (len(self.columns) - 1)
        header = " & ".join(latex_escape(c) for c in self.columns) + r" \\"
        body = [" & ".join(latex_escape(c).replace("±", r"$\pm$") for c in row) + r" \\"
                for row in self.formatted_rows()]
        return "\n".join([
            r"\begin{table}[t]", r"\centering", rf"\caption{{{latex_escape(self.caption)}}}",
            rf"\label{{tab:{self.name}}}", rf"\begin{{tabular}}{{{spec}}}", r"\toprule", header, r"\midrule",
            *body, r"\bottomrule", r"\end{tabular}", r"\end{table}", "",
        ])

    def to_markdown(self) -> str:
        """A GitHub-flavoured Markdown table, cells as in the PDF, then the caption as a paragraph
        (what a README or docs/results.md shows verbatim)."""
        def line(cells) -> str:
            return "| " + " | ".join(str(c).replace("|", "\\|") for c in cells) + " |"

        rows = [line(self.columns), "|" + "---|" * len(self.columns), *(line(row) for row in self.formatted_rows())]
        return "\n".join(rows) + f"\n\n{self.caption}\n"

    def to_csv(self) -> str:
        extra = [_extra_columns([row[i] for row in self.rows]) for i in range(len(self.columns))]
        header: list[str] = []
        for column, suffixes in zip(self.columns, extra):
            header += [column] + [f"{column} {suffix}" for suffix in suffixes]
        buffer = io.StringIO()
        writer = csv.writer(buffer, lineterminator="\n")
        writer.writerow(header)
        for row in self.rows:
            line: list[object] = []
            for cell, suffixes in zip(row, extra):
                if isinstance(cell, MeanStd):
                    line += [_number(cell.mean), _number(cell.std)]
                elif isinstance(cell, Interval):
                    line += [_number(cell.mean), _number(cell.low), _number(cell.high)]
                else:
                    line += [_number(cell)] + [""] * len(suffixes)
            writer.writerow(line)
        return buffer.getvalue()

    def figure(self) -> Figure:
        """The table drawn on a figure (for the PDF report)."""
        rows = self.formatted_rows()
        height = 0.6 + 0.25 * (len(rows) + 1)
        figure, axes = plt.subplots(figsize=(FIGURE_WIDTH_IN, height))
        axes.axis("off")
        drawn = axes.table(cellText=rows or [[""] * len(self.columns)], colLabels=list(self.columns),
                           loc="center", cellLoc="right", colLoc="right")
        drawn.auto_set_font_size(False)
        drawn.set_fontsize(7 if len(self.columns) > 7 else 8)
        drawn.auto_set_column_width(list(range(len(self.columns))))
        for (row, _), cell in drawn.get_celld().items():
            cell.set_linewidth(0.0)
            if row == 0:
                cell.set_text_props(weight="bold")
        return figure


def _extra_columns(cells: list[Cell]) -> tuple[str, ...]:
    if any(isinstance(c, Interval) for c in cells):
        return ("ci95_low", "ci95_high")
    if any(isinstance(c, MeanStd) for c in cells):
        return ("std",)
    return ()


def format_cell(cell: Cell, digits: int = 2) -> str:
    if cell is None:
        return "–"
    if isinstance(cell, Interval):
        shown = _signed if cell.signed else _fixed
        if cell.low is None or cell.high is None:
            return f"{shown(cell.mean, digits)} [{UNDEFINED}]"
        return f"{shown(cell.mean, digits)} [{shown(cell.low, digits)}, {shown(cell.high, digits)}]"
    if isinstance(cell, MeanStd):
        return f"{_fixed(cell.mean, digits)} ± {UNDEFINED if cell.std is None else _fixed(cell.std, digits)}"
    if isinstance(cell, bool):
        return "yes" if cell else "no"
    if isinstance(cell, int):
        return str(cell)
    if isinstance(cell, float):
        return _fixed(cell, digits)
    return str(cell)


def _fixed(value: float, digits: int) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "–"
    if math.isinf(value):
        return "∞" if value > 0 else "-∞"
    if value != 0 and abs(value) < 10 ** -digits:
        return f"{value:.1e}"
    return f"{value:.{digits}f}"


def _signed(value: float, digits: int) -> str:
    text = _fixed(value, digits)
    return text if text.startswith("-") or text == "–" else "+" + text


def _number(cell: Cell) -> object:
    if cell is None or (isinstance(cell, float) and math.isnan(cell)):
        return ""
    return repr(cell) if isinstance(cell, float) else cell


_LATEX_SPECIAL = {"&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#", "_": r"\_", "{": r"\{", "}": r"\}",
                  "~": r"\textasciitilde{}", "^": r"\textasciicircum{}", "\\": r"\textbackslash{}",
                  "≤": r"$\leq$", "≥": r"$\geq$", "↑": r"$\uparrow$", "↓": r"$\downarrow$", "–": "--",
                  "∞": r"$\infty$"}


def latex_escape(text: str) -> str:
    """``text`` with LaTeX's special characters escaped (``±`` is left for the caller)."""
    return "".join(_LATEX_SPECIAL.get(c, c) for c in text)
