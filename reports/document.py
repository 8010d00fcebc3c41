"""The multi-page PDF report and its loose files.

``Report.write(out)`` writes ``out/report.pdf`` (a title page with the study's configuration,
then every table and figure with its caption underneath), ``out/figures/NAME.pdf`` (one vector
file per figure, for papers) and ``out/tables/NAME.tex`` / ``NAME.csv``. Every file is written
under a temporary name and renamed, so a partial file never carries a final name.
"""

from __future__ import annotations

import textwrap
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

import matplotlib.pyplot as plt
from matplotlib.backends.backend_pdf import PdfPages
from matplotlib.figure import Figure
from matplotlib.transforms import Bbox

from dcil_opt.atomic import atomic_path, write_atomic

from .figures import FigureSpec
from .style import report_style
from .tables import Table

PAGE_SIZE_IN = (8.27, 11.69)  # A4 portrait
FIGURE_PAD_IN = 0.1  # white space around a loose figure file (Matplotlib's own for "tight")
PAGE_PAD_IN = 0.3  # and around a report page


@dataclass(frozen=True)
class FigureItem:
    """A figure of the report: its file stem, its spec (drawn when the report is written) and its
    caption."""

    name: str
    spec: FigureSpec
    caption: str


@dataclass
class Report:
    """A study's report: a title, title-page facts, then tables and figures in the order added."""

    title: str
    facts: Mapping[str, str]  # e.g. study, profile, seeds, date, versions, git commit
    items: list[Table | FigureItem] = field(default_factory=list)

    def add_table(self, table: Table) -> None:
        self.items.append(table)

    def add_figure(self, name: str, spec: FigureSpec, caption: str) -> None:
        """Add a figure, drawn from ``spec`` (:mod:`reports.figures`) when the report is written."""
        if not caption.strip():
            raise ValueError(f"figure {name!r}: every figure needs a caption")
        if not callable(getattr(spec, "draw", None)):
            raise TypeError(f"figure {name!r}: expected a figure spec of reports.figures, got {type(spec).__name__}")
        self.items.append(FigureItem(name, spec, caption))

    @property
    def figures(self) -> list[FigureItem]:
        return [item for item in self.items if isinstance(item, FigureItem)]

    @property
    def page_count(self) -> int:
        return 1 + len(self.items)

    def write(self, out: str | Path) -> list[Path]:
        """Write the PDF report, the figure files and the table files; returns their paths.

        Each figure is drawn once per file: its tight bounding box is computed once, before its
        two saves (the loose file and the report page), and handed to both, where
        ``bbox_inches="tight"`` would lay it out again for each save."""
        out = Path(out)
        written: list[Path] = []
        with report_style():
            drawn = {item.name: item.spec.draw() for item in self.figures}
            content_boxes: list[Bbox | None] = []
            for item in self.items:
                if isinstance(item, Table):
                    written.append(write_atomic(out / "tables" / f"{item.name}.tex", item.to_latex()))
                    written.append(write_atomic(out / "tables" / f"{item.name}.csv", item.to_csv()))
                    written.append(write_atomic(out / "tables" / f"{item.name}.md", item.to_markdown()))
                    content_boxes.append(None)  # a table's page is drawn afresh
                else:
                    figure = drawn[item.name]
                    # Figure.tight_layout() leaves a placeholder layout engine behind, and with any
                    # engine set, each save draws the whole figure once more before drawing it.
                    figure.set_layout_engine(None)
                    content_boxes.append(figure.get_tightbbox())
                    written.append(_atomic_figure(out / "figures" / f"{item.name}.pdf", figure,
                                                  content_boxes[-1].padded(FIGURE_PAD_IN)))
            target = out / "report.pdf"
            with atomic_path(target) as temporary:
                with PdfPages(temporary, metadata={"Title": self.title, "Creator": "dcil-opt reports"}) as pdf:
                    title_page = self._title_page()
                    pdf.savefig(title_page)
                    plt.close(title_page)
                    for item, box in zip(self.items, content_boxes):
                        content = item.figure() if isinstance(item, Table) else drawn[item.name]
                        page, page_box = _page(content, box or content.get_tightbbox(), item.caption, item.name)
                        pdf.savefig(page, bbox_inches=page_box)
                        plt.close(page)
            written.append(target)
        for figure in drawn.values():
            plt.close(figure)
        return written

    def _title_page(self) -> Figure:
        page = plt.figure(figsize=PAGE_SIZE_IN)
        page.text(0.1, 0.9, self.title, fontsize=16, weight="bold", va="top")
        y = 0.84
        for key, value in self.facts.items():
            lines = textwrap.wrap(str(value), 80) or [""]
            page.text(0.1, y, f"{key}:", fontsize=9, weight="bold", va="top")
            for line in lines:
                page.text(0.32, y, line, fontsize=9, va="top", family="monospace")
                y -= 0.022
            y -= 0.006
        return page


def _page(content: Figure, content_box: Bbox, caption: str, name: str) -> tuple[Figure, Bbox]:
    """``content`` with its caption underneath, and the box (inches) the page is cropped to: the
    content's tight box (``content_box``) and the caption's (the loose figure file was written
    before, without the caption)."""
    width, _ = content.get_size_inches()
    lines = textwrap.wrap((f"{name}: " if name else "") + caption, int(width * 15))
    text = content.text(0.0, -0.03, "\n".join(lines), fontsize=8, va="top", ha="left",
                        transform=content.transFigure)
    caption_box = text.get_window_extent().transformed(content.dpi_scale_trans.inverted())
    return content, Bbox.union([content_box, caption_box]).padded(PAGE_PAD_IN)


def _atomic_figure(target: Path, figure: Figure, box: Bbox) -> Path:
    with atomic_path(target) as temporary:
        figure.savefig(temporary, format="pdf", bbox_inches=box)
    return target
