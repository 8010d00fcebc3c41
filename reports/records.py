"""A report as plain JSON, and back: what a study's results.json keeps of its report, so that its
figures and tables are drawn again (``--replot``, the gallery) without the study's runs.

Only the report's own types are encoded and decoded (tables, cells, figure specs): a record names
its type, and decoding refuses any other name, so a results.json file never builds arbitrary
objects. Arrays become lists, non-finite floats (NaN for an undefined value) become strings,
which strict JSON allows, and tuples stay tuples.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from .document import Report
from .figures import (Bar, BarChart, FamilyLines, LinePlot, Path2D, RateGrid, RatePanel, Series, TradeoffLine,
                      TradeoffPanel, TradeoffPlot, TrajectoryFigure, TrajectoryPanel)
from .tables import Interval, MeanStd, Table

RECORD_FORMAT = 1  # raise when a stored record would decode into something else
ARRAY_DTYPES = ("float64", "float32", "int64", "int32", "uint8", "bool")  # what figures draw; nothing else decodes
_TYPES = {cls.__name__: cls for cls in (Bar, BarChart, FamilyLines, LinePlot, Path2D, RateGrid, RatePanel, Series,
                                        TradeoffLine, TradeoffPanel, TradeoffPlot, TrajectoryFigure, TrajectoryPanel,
                                        Interval, MeanStd, Table)}
_TYPE, _ARRAY, _TUPLE, _FLOAT = "__type__", "__array__", "__tuple__", "__float__"


def encode(value: Any) -> Any:
    """``value`` (a report type, array, tuple, number, string, list or dict of them) as JSON data."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        if type(value).__name__ not in _TYPES:
            raise TypeError(f"a report record cannot hold a {type(value).__name__}")
        return {_TYPE: type(value).__name__,
                **{f.name: encode(getattr(value, f.name)) for f in dataclasses.fields(value)}}
    if isinstance(value, np.ndarray):
        if str(value.dtype) not in ARRAY_DTYPES:
            raise TypeError(f"a report record cannot hold an array of {value.dtype}")
        return {_ARRAY: encode(value.ravel().tolist()), "dtype": str(value.dtype), "shape": list(value.shape)}
    if isinstance(value, tuple):
        return {_TUPLE: [encode(v) for v in value]}
    if isinstance(value, list):
        return [encode(v) for v in value]
    if isinstance(value, dict):
        return {str(k): encode(v) for k, v in value.items()}
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else {_FLOAT: repr(float(value))}
    if isinstance(value, (np.integer, np.bool_)):
        return value.item()
    if value is None or isinstance(value, (str, int, bool)):
        return value
    raise TypeError(f"a report record cannot hold a {type(value).__name__}")


def decode(data: Any) -> Any:
    """The inverse of :func:`encode`; a record of any type but the report's raises ``ValueError``."""
    if isinstance(data, list):
        return [decode(v) for v in data]
    if not isinstance(data, dict):
        return data
    if _TYPE in data:
        name = data[_TYPE]
        if name not in _TYPES:
            raise ValueError(f"report record: unknown type {name!r}")
        return _TYPES[name](**{k: decode(v) for k, v in data.items() if k != _TYPE})
    if _ARRAY in data:
        if data.get("dtype") not in ARRAY_DTYPES:
            raise ValueError(f"report record: an array of dtype {data.get('dtype')!r}")
        return np.asarray(decode(data[_ARRAY]), dtype=data["dtype"]).reshape(data["shape"])
    if _TUPLE in data:
        return tuple(decode(v) for v in data[_TUPLE])
    if _FLOAT in data:
        return float(data[_FLOAT])
    return {k: decode(v) for k, v in data.items()}


def report_record(report: Report) -> dict[str, Any]:
    """The whole report (title, facts, tables, figure specs and captions) as JSON data."""
    items = [{"table": encode(item)} if isinstance(item, Table) else
             {"figure": item.name, "spec": encode(item.spec), "caption": item.caption} for item in report.items]
    return {"format": RECORD_FORMAT, "title": report.title, "facts": dict(report.facts), "items": items}


def report_from_record(record: dict[str, Any]) -> Report:
    """The report that :func:`report_record` stored; ``ValueError`` for another format."""
    if record.get("format") != RECORD_FORMAT:
        raise ValueError(f"report record of format {record.get('format')!r}; this version reads {RECORD_FORMAT}")
    report = Report(record["title"], dict(record["facts"]))
    for item in record["items"]:
        if "table" in item:
            report.add_table(decode(item["table"]))
        else:
            report.add_figure(item["figure"], decode(item["spec"]), item["caption"])
    return report
