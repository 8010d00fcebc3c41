"""Readers for user-supplied fields (instance JSON): each failure names the offending field."""

from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np


class InstanceError(ValueError):
    """A malformed instance; ``field`` is the JSON path of the offending value."""

    def __init__(self, field: str, message: str):
        super().__init__(f"{field}: {message}")
        self.field = field
        self.message = message


def _number(value: Any, field: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InstanceError(field, f"must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise InstanceError(field, f"must be finite, got {value!r}")
    return value


def read_number(
    data: Mapping[str, Any],
    field: str,
    default: float | None = None,
    *,
    positive: bool = False,
    nonnegative: bool = False,
) -> float:
    """A finite number; ``default`` when absent (absent and no default is an error)."""
    if field not in data or data[field] is None:
        if default is None:
            raise InstanceError(field, "is required")
        return float(default)
    value = _number(data[field], field)
    if positive and value <= 0:
        raise InstanceError(field, f"must be > 0, got {value!r}")
    if nonnegative and value < 0:
        raise InstanceError(field, f"must be >= 0, got {value!r}")
    return value


def read_integer(data: Mapping[str, Any], field: str, default: int, *, minimum: int) -> int:
    if field not in data or data[field] is None:
        return default
    value = data[field]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or value != int(value):
        raise InstanceError(field, f"must be an integer, got {value!r}")
    if value < minimum:
        raise InstanceError(field, f"must be >= {minimum}, got {value!r}")
    return int(value)


def read_vector(value: Any, field: str, length: int) -> np.ndarray:
    """A list of ``length`` finite numbers."""
    if not isinstance(value, (list, tuple)):
        raise InstanceError(field, f"must be a list of {length} numbers, got {value!r}")
    if len(value) != length:
        raise InstanceError(field, f"must have {length} entries, got {len(value)}")
    return np.array([_number(v, f"{field}[{i}]") for i, v in enumerate(value)])


def read_rows(value: Any, field: str, n_columns: int, *, min_rows: int = 0) -> np.ndarray:
    """A list of rows of ``n_columns`` finite numbers, shape ``(n, n_columns)``."""
    if not isinstance(value, (list, tuple)):
        raise InstanceError(field, f"must be a list of [{n_columns} numbers] rows, got {value!r}")
    if len(value) < min_rows:
        raise InstanceError(field, f"must have at least {min_rows} rows, got {len(value)}")
    rows = [read_vector(row, f"{field}[{i}]", n_columns) for i, row in enumerate(value)]
    return np.array(rows).reshape(len(rows), n_columns)


def read_polyline(value: Any, field: str) -> np.ndarray:
    """At least two [x, y] points with no zero-length segment."""
    points = read_rows(value, field, 2, min_rows=2)
    lengths = np.hypot(*np.diff(points, axis=0).T)
    short = np.flatnonzero(lengths < 1e-6)
    if short.size:
        raise InstanceError(f"{field}[{short[0] + 1}]", "repeats the previous point (zero-length segment)")
    return points


def read_obstacles(data: Mapping[str, Any], field: str = "obstacles") -> np.ndarray:
    """Optional circles ``[x, y, radius]`` (m) with radius >= 0, shape ``(n, 3)``."""
    obstacles = read_rows(data.get(field, []), field, 3)
    negative = np.flatnonzero(obstacles[:, 2] < 0)
    if negative.size:
        i = int(negative[0])
        raise InstanceError(f"{field}[{i}][2]", f"radius must be >= 0 m, got {obstacles[i, 2]}")
    return obstacles


def read_image(value: Any, field: str) -> np.ndarray:
    """An observation image (C, S, S): a path to a ``.npy`` file or nested lists of finite numbers."""
    if isinstance(value, str):
        try:
            image = np.load(value, allow_pickle=False)
        except (OSError, ValueError) as error:
            raise InstanceError(field, f"cannot read {value!r} as a .npy array: {error}") from None
    elif isinstance(value, list):
        try:
            image = np.array(value, dtype=float)
        except (TypeError, ValueError):
            raise InstanceError(field, "must be nested lists of numbers (C x S x S)") from None
    else:
        raise InstanceError(field, f"must be a .npy path or nested lists, got {type(value).__name__}")
    if image.ndim != 3 or image.shape[1] != image.shape[2] or not np.all(np.isfinite(image)):
        raise InstanceError(field, f"must be a finite C x S x S array, got shape {image.shape}")
    return image


def check_known_fields(data: Mapping[str, Any], known: set[str], where: str = "") -> None:
    unknown = sorted(set(data) - known)
    if unknown:
        raise InstanceError(f"{where}{unknown[0]}", f"unknown field; expected one of {sorted(known)}")
