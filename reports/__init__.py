"""Matplotlib report builders: figures, tables (PDF, LaTeX, CSV) and the multi-page PDF report.

Plots plain numbers; imports no solver or simulator.
"""

from .document import FigureItem, Report
from .figures import (Bar, BarChart, FamilyLines, FigureSpec, LinePlot, Path2D, RateGrid, RatePanel, Series,
                      TradeoffLine, TradeoffPanel, TradeoffPlot, TrajectoryFigure, TrajectoryPanel)
from .records import report_from_record, report_record
from .style import METHOD_COLOURS, MethodStyle, method_colour, method_label, method_sort_key, method_style, report_style
from .tables import Interval, MeanStd, Table, latex_escape

__all__ = [
    "FigureItem", "Report", "Bar", "BarChart", "FamilyLines", "FigureSpec", "LinePlot", "Path2D", "RateGrid",
    "RatePanel", "Series", "TradeoffLine", "TradeoffPanel", "TradeoffPlot", "TrajectoryFigure", "TrajectoryPanel",
    "report_from_record", "report_record", "METHOD_COLOURS", "MethodStyle", "method_colour", "method_label",
    "method_sort_key", "method_style", "report_style", "Interval", "MeanStd", "Table", "latex_escape",
]
