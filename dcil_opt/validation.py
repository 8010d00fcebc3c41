"""Readers for user-supplied fields (instance JSON): each failure names the offending field."""

from __future__ import annotations

import argparse
import math
from pathlib import Path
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
        raise InstanceError(field, f"must be a number, got {_shown(value)}")
    try:
        value = float(value)
    except OverflowError:  # an integer beyond float's range
        raise InstanceError(field, "must be finite, got an integer beyond 1.8e308") from None
    if not math.isfinite(value):
        raise InstanceError(field, f"must be finite, got {value!r}")
    return value


def _shown(value: Any, limit: int = 60) -> str:
    """``repr(value)``, cut to ``limit`` characters (a hostile value may be megabytes long)."""
    if isinstance(value, (list, tuple, dict)) and len(value) > 8:
        return f"a {type(value).__name__} of {len(value)} entries"
    text = repr(value)
    return text if len(text) <= limit else text[:limit] + "..."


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


def read_integer(data: Mapping[str, Any], field: str, default: int, *, minimum: int,
                 maximum: int | None = None) -> int:
    """An integer in ``[minimum, maximum]`` (a float with an integral value counts); ``default``
    when absent."""
    if field not in data or data[field] is None:
        return default
    value = data[field]
    if (isinstance(value, bool) or not isinstance(value, (int, float))
            or (isinstance(value, float) and not (math.isfinite(value) and value.is_integer()))):
        raise InstanceError(field, f"must be an integer, got {_shown(value)}")
    if value < minimum:
        raise InstanceError(field, f"must be >= {minimum}, got {_shown(value)}")
    if maximum is not None and value > maximum:
        raise InstanceError(field, f"must be <= {maximum} (size limits: docs/design.md §9), got {_shown(value)}")
    return int(value)


def read_vector(value: Any, field: str, length: int) -> np.ndarray:
    """A list of ``length`` finite numbers."""
    if not isinstance(value, (list, tuple)):
        raise InstanceError(field, f"must be a list of {length} numbers, got {_shown(value)}")
    if len(value) != length:
        raise InstanceError(field, f"must have {length} entries, got {len(value)}")
    return np.array([_number(v, f"{field}[{i}]") for i, v in enumerate(value)])


def read_rows(value: Any, field: str, n_columns: int, *, min_rows: int = 0,
              max_rows: int | None = None) -> np.ndarray:
    """A list of rows of ``n_columns`` finite numbers, shape ``(n, n_columns)``; more than
    ``max_rows`` rows are refused before any is read."""
    if not isinstance(value, (list, tuple)):
        raise InstanceError(field, f"must be a list of [{n_columns} numbers] rows, got {_shown(value)}")
    if len(value) < min_rows:
        raise InstanceError(field, f"must have at least {min_rows} rows, got {len(value)}")
    if max_rows is not None and len(value) > max_rows:
        raise InstanceError(field, f"{len(value)} rows; at most {max_rows} (size limits: docs/design.md §9)")
    rows = [read_vector(row, f"{field}[{i}]", n_columns) for i, row in enumerate(value)]
    return np.array(rows).reshape(len(rows), n_columns)


def read_polyline(value: Any, field: str, max_points: int | None = None) -> np.ndarray:
    """At least two (at most ``max_points``) [x, y] points with no zero-length segment."""
    points = read_rows(value, field, 2, min_rows=2, max_rows=max_points)
    lengths = np.hypot(*np.diff(points, axis=0).T)
    short = np.flatnonzero(lengths < 1e-6)
    if short.size:
        raise InstanceError(f"{field}[{short[0] + 1}]", "repeats the previous point (zero-length segment)")
    return points


def read_obstacles(data: Mapping[str, Any], field: str = "obstacles", max_rows: int | None = None) -> np.ndarray:
    """Optional circles ``[x, y, radius]`` (m) with radius >= 0, shape ``(n, 3)``, at most ``max_rows``."""
    obstacles = read_rows(data.get(field, []), field, 3, max_rows=max_rows)
    negative = np.flatnonzero(obstacles[:, 2] < 0)
    if negative.size:
        i = int(negative[0])
        raise InstanceError(f"{field}[{i}][2]", f"radius must be >= 0 m, got {obstacles[i, 2]}")
    return obstacles


def read_image(value: Any, field: str, max_side: int, max_channels: int) -> np.ndarray:
    """An observation image (C, S, S): a path to a ``.npy`` file or nested lists of finite numbers;
    one of more than ``max_channels`` x ``max_side`` x ``max_side`` is refused before it is read."""
    if isinstance(value, str):
        try:
            header = np.load(value, mmap_mode="r", allow_pickle=False)  # reads the shape only
            if not isinstance(header, np.ndarray) or header.dtype.kind not in "biuf":
                if hasattr(header, "close"):
                    header.close()  # an .npz archive
                raise InstanceError(field, f"{_shown(value)} holds no numeric .npy array")
            _check_image_shape(header.shape, field, max_side, max_channels)
            image = np.array(header, dtype=float)
        except (OSError, ValueError) as error:
            raise InstanceError(field, f"cannot read {_shown(value)} as a .npy array: {_shown(error, 120)}") from None
    elif isinstance(value, list):
        _check_image_shape(_nested_shape(value), field, max_side, max_channels)
        try:
            image = np.array(value, dtype=float)
        except (TypeError, ValueError, OverflowError):
            raise InstanceError(field, "must be nested lists of numbers (C x S x S)") from None
    else:
        raise InstanceError(field, f"must be a .npy path or nested lists, got {type(value).__name__}")
    if image.ndim != 3 or image.shape[1] != image.shape[2] or not np.all(np.isfinite(image)):
        raise InstanceError(field, f"must be a finite C x S x S array, got shape {image.shape}")
    return image


def _nested_shape(value: Any) -> tuple[int, ...]:
    """The lengths of the first list at each nesting level (3 levels): the shape nested lists claim."""
    shape = []
    while isinstance(value, list) and len(shape) < 3:
        shape.append(len(value))
        value = value[0] if value else None
    return tuple(shape)


def _check_image_shape(shape: tuple[int, ...], field: str, max_side: int, max_channels: int) -> None:
    if len(shape) >= 1 and shape[0] > max_channels:
        raise InstanceError(field, f"{shape[0]} channels; at most {max_channels}")
    if any(side > max_side for side in shape[1:3]):
        raise InstanceError(field, f"shape {shape}; at most {max_side} x {max_side} px "
                                   "(size limits: docs/design.md §9)")


def check_known_fields(data: Mapping[str, Any], known: set[str], where: str = "") -> None:
    unknown = sorted(set(data) - known)
    if unknown:
        raise InstanceError(f"{where}{unknown[0]}", f"unknown field; expected one of {sorted(known)}")


def check_dataclass_fields(obj: Any, *, integers: Mapping[str, int] = {}, positive: tuple[str, ...] = (),
                           nonnegative: tuple[str, ...] = (), pairs: tuple[str, ...] = ()) -> None:
    """Validate a configuration dataclass's fields; raises ``ValueError`` naming ``Class.field``.

    ``integers`` maps names to their minimum (bool is no integer); ``positive`` and
    ``nonnegative`` are finite real numbers > 0 and >= 0; ``pairs`` are tuples ``(low, high)`` of
    finite numbers with ``low < high`` (tuples, so the dataclass stays hashable).
    """
    owner = type(obj).__name__

    def real(name: str, value: Any) -> float:
        try:
            number = float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else math.nan
        except OverflowError:  # an integer beyond float's range
            number = math.inf
        if not math.isfinite(number):
            raise ValueError(f"{owner}.{name} must be a finite number, got {_shown(value)}")
        return number

    for name, minimum in integers.items():
        value = getattr(obj, name)
        if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
            raise ValueError(f"{owner}.{name} must be an integer >= {minimum}, got {_shown(value)}")
    for name in positive + nonnegative:
        value = real(name, getattr(obj, name))
        if value < 0 or (name in positive and value == 0):
            raise ValueError(f"{owner}.{name} must be {'> 0' if name in positive else '>= 0'}, got {value!r}")
    for name in pairs:
        value = getattr(obj, name)
        if not isinstance(value, tuple) or len(value) != 2:
            raise ValueError(f"{owner}.{name} must be a tuple (low, high), got {_shown(value)}")
        low, high = real(f"{name}[0]", value[0]), real(f"{name}[1]", value[1])
        if not low < high:
            raise ValueError(f"{owner}.{name} must have low < high, got {value!r}")


def one_line(message: str) -> str:
    """``message`` as one printable line: line breaks and other control characters (which a hostile
    value may carry into an error) escaped as ``\\xNN``."""
    return "".join(c if c.isprintable() else c.encode("unicode_escape").decode("ascii") for c in message)


def file_path(text: str) -> Path:
    """A command-line path argument (argparse ``type=``): one the operating system cannot take (a
    null byte in it) is refused as the flag's error, not a ValueError from deep inside ``open``."""
    if "\0" in text:
        raise argparse.ArgumentTypeError("the path contains a null byte")
    return Path(text)
