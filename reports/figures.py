"""Figure builders from plain numbers: bar charts with error bars, line plots (violation over
time, training curves, success vs offset) and top-down trajectory panels.

Every builder returns a Matplotlib :class:`~matplotlib.figure.Figure` made of vector artists
only (no images), with units on the axes; the colour of a line or bar comes from its method.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.collections import PatchCollection
from matplotlib.figure import Figure
from matplotlib.patches import Circle

from .style import FIGURE_WIDTH_IN, VARIANT_HATCHES, VARIANT_LINESTYLES, method_colour


@dataclass(frozen=True)
class Bar:
    label: str  # x tick label
    method: str  # decides the colour (a "method/variant" name decides the hatch too)
    value: float
    # Half-length of the error bar (e.g. one std), or its (below, above) lengths for an interval
    # that is not symmetric about the value (Wilson's); NaN: no error bar (an undefined interval).
    error: float | tuple[float, float] = float("nan")


@dataclass(frozen=True)
class Series:
    label: str
    method: str
    x: np.ndarray
    y: np.ndarray
    band: tuple[np.ndarray, np.ndarray] | None = None  # shaded [low, high] around y
    marker: str | None = None


def _variant(method: str) -> str:
    return method.split("/")[1] if "/" in method else ""


def _error_lengths(error: float | tuple[float, float]) -> tuple[float, float]:
    below, above = error if isinstance(error, tuple) else (error, error)
    return float(below), float(above)


def bar_chart(panels: Sequence[tuple[str, Sequence[Bar]]], ylabel: str, ylim: tuple[float, float] | None = None) -> Figure:
    """One bar chart per ``(title, bars)`` panel, side by side, sharing ``ylabel``; a bar whose
    error is NaN is drawn without an error bar."""
    figure, axes = plt.subplots(1, len(panels), figsize=(FIGURE_WIDTH_IN, 2.6), squeeze=False)
    for axis, (title, bars) in zip(axes[0], panels):
        x = np.arange(len(bars))
        values = np.array([b.value if np.isfinite(b.value) else 0.0 for b in bars])
        errors = np.array([_error_lengths(b.error) for b in bars]).reshape(-1, 2).T
        axis.bar(x, values, color=[method_colour(b.method) for b in bars], hatch=None, edgecolor="black",
                 linewidth=0.4)
        # Only defined errors are drawn: a zero-length bar would read as an exact value.
        shown = np.isfinite([b.value for b in bars]) & np.isfinite(errors).all(axis=0)
        if shown.any():
            axis.errorbar(x[shown], values[shown], yerr=errors[:, shown], fmt="none", ecolor="black",
                          capsize=2, linewidth=0.8)
        for patch, bar in zip(axis.patches, bars):
            patch.set_hatch(VARIANT_HATCHES.get(_variant(bar.method), ""))
        axis.set_xticks(x, [b.label for b in bars], rotation=45, ha="right")
        axis.set_title(title)
        if ylim is not None:
            axis.set_ylim(*ylim)
        for position, bar in zip(x, bars):
            if not np.isfinite(bar.value):
                axis.annotate("n/a", (position, 0), ha="center", va="bottom", fontsize=7)
    axes[0][0].set_ylabel(ylabel)
    figure.tight_layout()
    return figure


def line_plot(panels: Sequence[tuple[str, Sequence[Series]]], xlabel: str | Sequence[str],
              ylabel: str | Sequence[str], logy: bool = False, ylim: tuple[float, float] | None = None) -> Figure:
    """One line plot per ``(title, series)`` panel, side by side, one legend for all. ``xlabel``
    and ``ylabel`` are shared, or one per panel."""
    figure, axes = plt.subplots(1, len(panels), figsize=(FIGURE_WIDTH_IN, 2.6), squeeze=False)
    xlabels = [xlabel] * len(panels) if isinstance(xlabel, str) else list(xlabel)
    ylabels = [ylabel] + [""] * (len(panels) - 1) if isinstance(ylabel, str) else list(ylabel)
    handles: dict[str, object] = {}
    for axis, (title, series), x_text, y_text in zip(axes[0], panels, xlabels, ylabels):
        for s in series:
            colour = method_colour(s.method)
            (line,) = axis.plot(s.x, s.y, color=colour, linestyle=VARIANT_LINESTYLES.get(_variant(s.method), "-"),
                                marker=s.marker, markersize=3, linewidth=1.2, label=s.label)
            if s.band is not None:
                axis.fill_between(s.x, s.band[0], s.band[1], color=colour, alpha=0.15, linewidth=0)
            handles.setdefault(s.label, line)
        axis.set_title(title)
        axis.set_xlabel(x_text)
        axis.set_ylabel(y_text)
        if logy:
            axis.set_yscale("symlog", linthresh=1e-3)
        if ylim is not None:
            axis.set_ylim(*ylim)
    if handles:
        figure.legend(list(handles.values()), list(handles), loc="upper center", ncol=min(len(handles), 6),
                      frameon=False, bbox_to_anchor=(0.5, 1.12))
    figure.tight_layout()
    return figure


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


def trajectory_panels(panels: Sequence[TrajectoryPanel], rows: int = 1) -> Figure:
    """Top-down panels in the style of the paper's robustness figure."""
    columns = int(np.ceil(len(panels) / rows))
    figure, axes = plt.subplots(rows, columns, figsize=(FIGURE_WIDTH_IN, 2.8 * rows), squeeze=False)
    handles: dict[str, object] = {}
    for axis, panel in zip(axes.ravel(), panels):
        for boundary in panel.boundaries:
            axis.plot(boundary[:, 0], boundary[:, 1], color="0.35", linewidth=1.0)
        if len(panel.obstacles):
            axis.add_collection(PatchCollection([Circle(o[:2], o[2]) for o in panel.obstacles],
                                                facecolor="0.75", edgecolor="0.3", linewidth=0.5))
        for centres, radius, method in panel.footprints:
            axis.add_collection(PatchCollection([Circle(c, radius) for c in centres], facecolor="none",
                                                edgecolor=method_colour(method), linewidth=0.8))
        for path in panel.paths:
            colour = "0.5" if path.method is None else method_colour(path.method)
            (line,) = axis.plot(path.points[:, 0], path.points[:, 1], path.style, color=colour,
                                linewidth=path.width, label=path.label)
            if not path.label.startswith("_"):  # Matplotlib's convention: "_..." stays out of the legend
                handles.setdefault(path.label, line)
        axis.set_aspect("equal", adjustable="box" if panel.window is not None else "datalim")
        if panel.window is not None:
            axis.set_xlim(panel.window[0], panel.window[1])
            axis.set_ylim(panel.window[2], panel.window[3])
        axis.set_title(panel.title)
        axis.set_xlabel("x [m]")
        axis.set_ylabel("y [m]")
    for axis in axes.ravel()[len(panels):]:
        axis.axis("off")
    if handles:
        figure.legend(list(handles.values()), list(handles), loc="upper center", ncol=min(len(handles), 4),
                      frameon=False, bbox_to_anchor=(0.5, 1.08))
    figure.tight_layout()
    return figure
