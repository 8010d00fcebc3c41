"""Figures from plain numbers: bar charts with error bars, line plots, violation over time in small
multiples by method family, rate grids (method × bin, with counts), top-down trajectory panels and
quality-against-cost trade-offs with their Pareto front.

Each figure is a frozen dataclass of numbers (a *figure spec*) whose :meth:`draw` returns a
Matplotlib :class:`~matplotlib.figure.Figure` of vector artists only (no images), with units on
the axes. A spec names methods, never colours or labels: those come from the method catalogue
(:func:`~reports.style.method_style`), so that a method cannot be drawn in another's colour. Every
artist drawn for a method carries the method's name as its ``gid``, so a test (or a reader of the
SVG) can tell which method an artist shows. Specs are what results.json keeps of a report
(:mod:`reports.records`), so a report is drawn again without the study's runs.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.collections import PatchCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle
from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

from .style import FAMILY_ORDER, FIGURE_WIDTH_IN, method_label, method_style

MARKERS_PER_LINE = 8  # markers along a long line: enough to read its family, not a beaded band


@dataclass(frozen=True)
class Bar:
    """One method's bar: ``value`` with an error bar of half-length ``error`` (e.g. one std) or
    (below, above) lengths for an interval that is not symmetric about the value (Wilson's); NaN:
    no error bar (an undefined interval), a NaN value: no bar ("n/a")."""

    method: str  # decides colour, hatch and the tick label (a "method/variant" name too)
    value: float
    error: float | tuple[float, float] = float("nan")


@dataclass(frozen=True)
class Series:
    """One method's line through (x, y), with an optional shaded [low, high] band."""

    method: str
    x: np.ndarray
    y: np.ndarray
    band: tuple[np.ndarray, np.ndarray] | None = None


def _error_lengths(error: float | tuple[float, float]) -> tuple[float, float]:
    below, above = error if isinstance(error, (tuple, list)) else (error, error)
    return float(below), float(above)


def _legend(figure: Figure, handles: dict[str, object], columns: int, above: float) -> None:
    if handles:
        figure.legend(list(handles.values()), list(handles), loc="lower center", ncol=min(len(handles), columns),
                      frameon=False, bbox_to_anchor=(0.5, above), handlelength=3.0)


def _plot_series(axis: Axes, series: Series, handles: dict[str, object]) -> None:
    style = method_style(series.method)
    x, y = np.asarray(series.x, dtype=float), np.asarray(series.y, dtype=float)
    (line,) = axis.plot(x, y, color=style.colour, linestyle=style.linestyle, marker=style.marker, markersize=3.5,
                        markevery=max(1, len(x) // MARKERS_PER_LINE), linewidth=1.2, label=style.label,
                        gid=series.method)
    if series.band is not None:
        band = axis.fill_between(x, np.asarray(series.band[0], dtype=float), np.asarray(series.band[1], dtype=float),
                                 color=style.colour, alpha=0.15, linewidth=0)
        band.set_gid(series.method)
    handles.setdefault(style.label, line)


@dataclass(frozen=True)
class BarChart:
    """One bar chart per ``(title, bars)`` panel, side by side, sharing ``ylabel``."""

    panels: Sequence[tuple[str, Sequence[Bar]]]
    ylabel: str
    ylim: tuple[float, float] | None = None

    def draw(self) -> Figure:
        figure, axes = plt.subplots(1, len(self.panels), figsize=(FIGURE_WIDTH_IN, 2.6), squeeze=False)
        for axis, (title, bars) in zip(axes[0], self.panels):
            x = np.arange(len(bars))
            values = np.array([b.value if np.isfinite(b.value) else 0.0 for b in bars])
            errors = np.array([_error_lengths(b.error) for b in bars]).reshape(-1, 2).T
            styles = [method_style(b.method) for b in bars]
            drawn = axis.bar(x, values, color=[s.colour for s in styles], edgecolor="black", linewidth=0.4)
            for patch, style in zip(drawn.patches, styles):
                patch.set_hatch(style.hatch)
                patch.set_gid(style.method)
            # Only defined errors are drawn: a zero-length bar would read as an exact value.
            shown = np.isfinite([b.value for b in bars]) & np.isfinite(errors).all(axis=0)
            if shown.any():
                axis.errorbar(x[shown], values[shown], yerr=errors[:, shown], fmt="none", ecolor="black",
                              capsize=2, linewidth=0.8)
            axis.set_xticks(x, [s.label for s in styles], rotation=45, ha="right")
            for tick, style in zip(axis.get_xticklabels(), styles):
                tick.set_gid(style.method)
            axis.set_title(title)
            if self.ylim is not None:
                axis.set_ylim(*self.ylim)
            for position, bar in zip(x, bars):
                if not np.isfinite(bar.value):
                    axis.annotate("n/a", (position, 0), ha="center", va="bottom", fontsize=7)
        axes[0][0].set_ylabel(self.ylabel)
        figure.tight_layout()
        return figure


@dataclass(frozen=True)
class LinePlot:
    """One line plot per ``(title, series)`` panel, side by side, one legend for all. ``xlabel``
    and ``ylabel`` are shared, or one per panel."""

    panels: Sequence[tuple[str, Sequence[Series]]]
    xlabel: str | Sequence[str]
    ylabel: str | Sequence[str]
    logy: bool = False
    ylim: tuple[float, float] | None = None

    def draw(self) -> Figure:
        figure, axes = plt.subplots(1, len(self.panels), figsize=(FIGURE_WIDTH_IN, 2.6), squeeze=False)
        count = len(self.panels)
        xlabels = [self.xlabel] * count if isinstance(self.xlabel, str) else list(self.xlabel)
        ylabels = [self.ylabel] + [""] * (count - 1) if isinstance(self.ylabel, str) else list(self.ylabel)
        handles: dict[str, object] = {}
        for axis, (title, series), x_text, y_text in zip(axes[0], self.panels, xlabels, ylabels):
            for s in series:
                _plot_series(axis, s, handles)
            axis.set(title=title, xlabel=x_text, ylabel=y_text)
            if self.logy:
                axis.set_yscale("symlog", linthresh=1e-3)
            if self.ylim is not None:
                axis.set_ylim(*self.ylim)
        figure.tight_layout()
        _legend(figure, handles, columns=4, above=1.0)
        return figure


@dataclass(frozen=True)
class FamilyLines:
    """Small multiples: one row per ``(title, series)`` panel (a world), one column per method
    family, so that no axis holds more than one family's lines; y shared along a row."""

    panels: Sequence[tuple[str, Sequence[Series]]]
    xlabel: str
    ylabel: str

    def draw(self) -> Figure:
        families = [f for f in FAMILY_ORDER
                    if any(method_style(s.method).family is f for _, series in self.panels for s in series)]
        rows, columns = len(self.panels), max(1, len(families))
        figure, axes = plt.subplots(rows, columns, figsize=(FIGURE_WIDTH_IN, 1.75 * rows + 0.4), squeeze=False,
                                    sharex="row", sharey="row")
        handles: dict[str, object] = {}
        for row, (title, series) in enumerate(self.panels):
            for column, family in enumerate(families):
                axis = axes[row][column]
                for s in series:
                    if method_style(s.method).family is family:
                        _plot_series(axis, s, handles)
                axis.set_title(f"{title}: {family.value}")
                axis.set_xlabel(self.xlabel if row == rows - 1 else "")
            axes[row][0].set_ylabel(self.ylabel)
        figure.tight_layout()
        _legend(figure, handles, columns=5, above=1.0)
        return figure


@dataclass(frozen=True)
class RateGrid:
    """One panel per world: methods (rows) × bins (columns), each cell coloured by its success rate
    and showing ``successes/count``; an empty cell (count 0) is left blank."""

    panels: Sequence[tuple[str, "RatePanel"]]
    colorbar_label: str

    def draw(self) -> Figure:
        height = max(1.2 + 0.22 * len(panel.methods) for _, panel in self.panels)
        figure, axes = plt.subplots(1, len(self.panels), figsize=(FIGURE_WIDTH_IN, height), squeeze=False)
        mesh = None
        for axis, (title, panel) in zip(axes[0], self.panels):
            successes, counts = np.asarray(panel.successes, float), np.asarray(panel.counts, float)
            rates = np.where(counts > 0, 100.0 * successes / np.maximum(counts, 1.0), np.nan)
            mesh = axis.pcolormesh(np.ma.masked_invalid(rates), cmap="viridis", vmin=0.0, vmax=100.0,
                                   edgecolors="white", linewidth=0.5)
            for (i, j), count in np.ndenumerate(counts):
                if count > 0:
                    light = rates[i, j] < 55.0  # white text on viridis' dark end
                    axis.text(j + 0.5, i + 0.5, f"{int(successes[i, j])}/{int(count)}", ha="center", va="center",
                              fontsize=6, color="white" if light else "black")
            long_labels = any(len(label) > 5 for label in panel.bins)  # ranges ("0.5-1.0") slant to fit
            axis.set_xticks(np.arange(len(panel.bins)) + 0.5, list(panel.bins), rotation=30 if long_labels else 0,
                            ha="right" if long_labels else "center")
            axis.set_yticks(np.arange(len(panel.methods)) + 0.5, [method_label(m) for m in panel.methods])
            for tick, method in zip(axis.get_yticklabels(), panel.methods):
                tick.set_gid(method)
            axis.invert_yaxis()  # the catalogue's order from the top
            axis.set(title=title, xlabel=panel.xlabel)
            axis.tick_params(length=0)
        figure.tight_layout()
        if mesh is not None:
            bar = figure.colorbar(mesh, ax=list(axes[0]), label=self.colorbar_label, fraction=0.04, pad=0.02)
            bar.solids.set_rasterized(False)  # Matplotlib rasterises a long colour ramp; figures stay vector
        return figure


@dataclass(frozen=True)
class RatePanel:
    """A rate grid's panel: ``successes[i][j]`` of ``counts[i][j]`` for method i in bin j."""

    methods: Sequence[str]
    bins: Sequence[str]  # column labels, e.g. "0.5-1.0"
    successes: Sequence[Sequence[int]]
    counts: Sequence[Sequence[int]]
    xlabel: str


@dataclass(frozen=True)
class Path2D:
    """A polyline to draw: ``points`` (n, 2) in m."""

    points: np.ndarray
    label: str
    method: str | None = None  # colour of the method; None: grey
    style: str = "-"
    width: float = 1.0


@dataclass(frozen=True)
class TrajectoryPanel:
    """One top-down view: boundaries, obstacles, footprint circles and paths (all in m)."""

    title: str
    boundaries: Sequence[np.ndarray] = ()  # lane boundaries (polylines)
    obstacles: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # [x, y, r]
    footprints: Sequence[tuple[np.ndarray, float, str]] = ()  # (circle centres (c, 2), radius, method)
    paths: Sequence[Path2D] = ()
    window: tuple[float, float, float, float] | None = None  # x_min, x_max, y_min, y_max


@dataclass(frozen=True)
class TrajectoryFigure:
    """Top-down panels in the style of the paper's robustness figure."""

    panels: Sequence[TrajectoryPanel]
    rows: int = 1

    def draw(self) -> Figure:
        columns = int(np.ceil(len(self.panels) / self.rows))
        figure, axes = plt.subplots(self.rows, columns, figsize=(FIGURE_WIDTH_IN, 2.8 * self.rows), squeeze=False)
        handles: dict[str, object] = {}
        for axis, panel in zip(axes.ravel(), self.panels):
            _draw_panel(axis, panel, handles)
        for axis in axes.ravel()[len(self.panels):]:
            axis.axis("off")
        figure.tight_layout()
        _legend(figure, handles, columns=4, above=1.0)
        return figure


def _draw_panel(axis: Axes, panel: TrajectoryPanel, handles: dict[str, object]) -> None:
    for boundary in panel.boundaries:
        boundary = np.asarray(boundary, dtype=float)
        axis.plot(boundary[:, 0], boundary[:, 1], color="0.35", linewidth=1.0)
    obstacles = np.asarray(panel.obstacles, dtype=float).reshape(-1, 3)
    if len(obstacles):
        axis.add_collection(PatchCollection([Circle(o[:2], o[2]) for o in obstacles],
                                            facecolor="0.75", edgecolor="0.3", linewidth=0.5))
    for centres, radius, method in panel.footprints:
        circles = PatchCollection([Circle(c, radius) for c in np.asarray(centres, dtype=float)], facecolor="none",
                                  edgecolor=method_style(method).colour, linewidth=0.8)
        circles.set_gid(method)
        axis.add_collection(circles)
    for path in panel.paths:
        points = np.asarray(path.points, dtype=float)
        colour = "0.5" if path.method is None else method_style(path.method).colour
        (line,) = axis.plot(points[:, 0], points[:, 1], path.style, color=colour, linewidth=path.width,
                            label=path.label, gid=path.method)
        if not path.label.startswith("_"):  # Matplotlib's convention: "_..." stays out of the legend
            # A method's path is a role ("executed", "planned") in the legend, drawn neutral: the
            # panel's title names the method, and one method's colour must not stand for all.
            handles.setdefault(path.label, line if path.method is None else
                               Line2D([], [], color="0.3", linestyle=path.style, linewidth=path.width))
    axis.set_aspect("equal", adjustable="box" if panel.window is not None else "datalim")
    if panel.window is not None:
        axis.set_xlim(panel.window[0], panel.window[1])
        axis.set_ylim(panel.window[2], panel.window[3])
    axis.set(title=panel.title, xlabel="x [m]", ylabel="y [m]")


@dataclass(frozen=True)
class TradeoffLine:
    """One method through its budget levels: ``x`` (e.g. the p50 step time) against ``y`` with its
    interval [``low``, ``high``] (NaN: undefined, no bar). One point for a method without a knob."""

    method: str
    x: np.ndarray
    y: np.ndarray
    low: np.ndarray
    high: np.ndarray


@dataclass(frozen=True)
class TradeoffPanel:
    """A quality metric against cost: every method's line, and the Pareto front (the points no
    other point beats in both cost and quality), as (x, y, level label) triples in x order."""

    title: str
    ylabel: str
    lines: Sequence[TradeoffLine]
    front: Sequence[tuple[float, float, str]] = ()


@dataclass(frozen=True)
class TradeoffPlot:
    """Quality against cost, one panel per metric side by side, x on a log scale; the Pareto front
    a grey staircase through ringed points, each labelled with its level."""

    panels: Sequence[TradeoffPanel]
    xlabel: str
    ylim: tuple[float, float] | None = None

    def draw(self) -> Figure:
        figure, axes = plt.subplots(1, len(self.panels), figsize=(FIGURE_WIDTH_IN, 3.0), squeeze=False)
        handles: dict[str, object] = {}
        for axis, panel in zip(axes[0], self.panels):
            for line in panel.lines:
                _plot_tradeoff_line(axis, line, handles)
            if panel.front:
                x, y, labels = zip(*panel.front)
                # Grey and black, no method's gid: the front is no method's artist.
                axis.step(x, y, where="post", color="0.55", linewidth=0.8, zorder=0)
                axis.scatter(x, y, s=40, facecolors="none", edgecolors="black", linewidths=0.7, zorder=3)
                for xi, yi, label in panel.front:
                    axis.annotate(label, (xi, yi), textcoords="offset points", xytext=(3, 3), fontsize=5.5)
                handles.setdefault("Pareto front", Line2D([], [], color="0.55", linewidth=0.8, marker="o",
                                                          markerfacecolor="none", markeredgecolor="black"))
            axis.set_xscale("log")
            # Plain numbers at 1-2-5 steps: the log axis' own minor labels (2×10⁰, 3×10⁰, ...) run together.
            axis.xaxis.set_major_locator(LogLocator(base=10.0, subs=(1.0, 2.0, 5.0)))
            axis.xaxis.set_major_formatter(FuncFormatter(lambda value, _: f"{value:g}"))
            axis.xaxis.set_minor_formatter(NullFormatter())
            axis.set(title=panel.title, xlabel=self.xlabel, ylabel=panel.ylabel)
            if self.ylim is not None:
                axis.set_ylim(*self.ylim)
        figure.tight_layout()
        _legend(figure, handles, columns=5, above=1.0)
        return figure


def _plot_tradeoff_line(axis: Axes, line: TradeoffLine, handles: dict[str, object]) -> None:
    style = method_style(line.method)
    x, y = np.asarray(line.x, dtype=float), np.asarray(line.y, dtype=float)
    shown = np.isfinite(x) & np.isfinite(y)
    if not shown.any():
        return
    x, y = x[shown], y[shown]
    low, high = np.asarray(line.low, dtype=float)[shown], np.asarray(line.high, dtype=float)[shown]
    (drawn,) = axis.plot(x, y, color=style.colour, linestyle=style.linestyle, marker=style.marker, markersize=3.5,
                         linewidth=1.0, label=style.label, gid=line.method)
    defined = np.isfinite(low) & np.isfinite(high)
    if defined.any():  # only defined intervals: a zero-length bar would read as an exact value
        axis.errorbar(x[defined], y[defined], yerr=np.vstack([y[defined] - low[defined], high[defined] - y[defined]]),
                      fmt="none", ecolor=style.colour, elinewidth=0.6, capsize=1.5, alpha=0.8)
    handles.setdefault(style.label, drawn)


FigureSpec = BarChart | LinePlot | FamilyLines | RateGrid | TrajectoryFigure | TradeoffPlot
