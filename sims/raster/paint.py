"""Vectorised painters of class labels on a pixel grid, in grid coordinates.

A grid coordinate (row, col) is measured in pixels; pixel ``(i, j)`` covers ``[i, i + 1) x
[j, j + 1)`` and is painted when its centre ``(i + 0.5, j + 0.5)`` lies in the shape. Labels are
painted with ``max`` (a label never lowers a pixel), so layers painted in any order give the image
of painting them in ascending label order. Only a shape's bounding box is visited. The same
painters draw the per-town world raster (once) and the per-frame ego image.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np


def _box(labels: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> tuple[tuple[int, int], tuple[int, int]] | None:
    """First and last pixel index (row, col) whose centre lies in ``[lower, upper]``; None if none."""
    # Python scalars: two numbers per call, where NumPy's per-call overhead would dominate.
    (height, width), (r0, c0), (r1, c1) = labels.shape, lower.tolist(), upper.tolist()
    first = max(math.ceil(r0 - 0.5), 0), max(math.ceil(c0 - 0.5), 0)
    last = min(math.floor(r1 - 0.5), height - 1), min(math.floor(c1 - 0.5), width - 1)
    return None if last[0] < first[0] or last[1] < first[1] else (first, last)


def clamp(values: np.ndarray, lower: int, upper: int) -> np.ndarray:
    """``np.clip`` without its per-call overhead (several calls a frame)."""
    return np.minimum(np.maximum(values, lower), upper)


def fill_polygons(labels: np.ndarray, polygons: Sequence[np.ndarray], values: Sequence[int]) -> None:
    """Raise to ``values[k]`` the pixels whose centre lies inside polygon k (vertices ``(n, 2)``,
    closed implicitly; nonzero winding, so a self-overlapping outline still fills), in place.

    Scanline fill of all polygons at once (a frame's few shapes cost one pass): every edge
    crossing a pixel row's centre line adds its direction (+1 or -1) at the first pixel right of
    the crossing; a running sum along the row is the winding number of each pixel centre."""
    if not len(polygons):
        return
    sizes = np.array([len(polygon) for polygon in polygons])
    a = np.concatenate(polygons).astype(float)
    box = _box(labels, a.min(axis=0), a.max(axis=0))
    if box is None:
        return
    (row0, col0), (row1, col1) = box
    n_polygons, n_rows, n_cols = len(polygons), row1 - row0 + 1, col1 - col0 + 1
    ends = np.cumsum(sizes)
    following = np.arange(1, len(a) + 1)
    following[ends - 1] = ends - sizes  # the last vertex closes on the first
    b = a[following]
    owner = np.repeat(np.arange(n_polygons), sizes)
    # Edge e crosses the centre lines k + 0.5 in [min, max) of its end rows (half-open: a vertex on
    # a line counts once; a horizontal edge crosses none).
    first_row = clamp(np.ceil(np.minimum(a[:, 0], b[:, 0]) - 0.5).astype(np.intp), row0, row1 + 1)
    stop_row = clamp(np.ceil(np.maximum(a[:, 0], b[:, 0]) - 0.5).astype(np.intp), row0, row1 + 1)
    counts = stop_row - first_row
    edge = np.repeat(np.arange(len(a)), counts)
    if edge.size == 0:
        return
    row = first_row[edge] + np.arange(edge.size) - np.repeat(np.cumsum(counts) - counts, counts)
    a, b = a[edge], b[edge]
    crossing = a[:, 1] + (row + 0.5 - a[:, 0]) * (b[:, 1] - a[:, 1]) / (b[:, 0] - a[:, 0])
    # Pixel c's centre lies right of the crossing when c + 0.5 > crossing.
    first_right = clamp(np.floor(crossing - 0.5).astype(np.intp) + 1 - col0, 0, n_cols)
    flat = (owner[edge] * n_rows + row - row0) * (n_cols + 1) + first_right
    steps = np.bincount(flat, weights=np.sign(b[:, 0] - a[:, 0]), minlength=n_polygons * n_rows * (n_cols + 1))
    winding = np.cumsum(steps.reshape(n_polygons, n_rows, n_cols + 1)[..., :n_cols], axis=2)
    painted = np.max((np.abs(winding) > 0.5) * np.asarray(values, np.uint8)[:, None, None], axis=0)
    block = labels[row0:row1 + 1, col0:col1 + 1]
    np.maximum(block, painted.astype(labels.dtype), out=block)


def fill_disc(labels: np.ndarray, centre: np.ndarray, radius: float, label: int) -> None:
    """Raise to ``label`` the pixels whose centre lies within ``radius`` (px) of ``centre``, in place."""
    centre = np.asarray(centre, float)
    box = _box(labels, centre - radius, centre + radius)
    if box is None:
        return
    (row0, col0), (row1, col1) = box
    rows = np.arange(row0, row1 + 1)[:, None] + 0.5 - centre[0]
    cols = np.arange(col0, col1 + 1)[None, :] + 0.5 - centre[1]
    inside = rows**2 + cols**2 <= radius**2
    block = labels[row0:row1 + 1, col0:col1 + 1]
    np.maximum(block, inside * np.uint8(label), out=block)
