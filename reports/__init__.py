"""Matplotlib report builders: figures, tables (PDF, LaTeX, CSV) and the multi-page PDF report.

Plots plain numbers; imports no solver or simulator.
"""

from .document import Report
from .figures import Bar, Path2D, Series, TrajectoryPanel, bar_chart, line_plot, trajectory_panels
from .style import METHOD_COLOURS, method_colour, method_label, method_sort_key, report_style
from .tables import Interval, MeanStd, Table, latex_escape

__all__ = [
    "Report", "Bar", "Path2D", "Series", "TrajectoryPanel", "bar_chart", "line_plot", "trajectory_panels",
    "METHOD_COLOURS", "method_colour", "method_label", "method_sort_key", "report_style", "Interval", "MeanStd", "Table", "latex_escape",
]
