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


def fill_polygons(labels: np.ndarray, polygons: Sequence[np.ndarray], values: Sequence[int]) -> None:
    """Raise to ``values[k]`` the pixels whose centre lies inside polygon k (vertices ``(n, 2)``,
    closed implicitly; nonzero winding, so a self-overlapping outline still fills), in place.

    Scanline fill, each polygon over its own bounding box, the edges of all polygons at once (a
    frame's few shapes cost one pass): every edge crossing a pixel row's centre line adds its
    direction (+1 or -1) at the first pixel right of the crossing; a running sum along the row is
    then the winding number of each pixel centre."""
    if not len(polygons):
        return
    sizes = np.array([len(polygon) for polygon in polygons])
    a = np.concatenate(polygons).astype(float)
    ends = np.cumsum(sizes)
    starts = ends - sizes
    # Per polygon: the first and last pixel (row, col) whose centre lies within its bounds.
    shape = np.array(labels.shape)
    first = np.maximum(np.ceil(np.minimum.reduceat(a, starts) - 0.5).astype(np.intp), 0)
    last = np.minimum(np.floor(np.maximum.reduceat(a, starts) - 0.5).astype(np.intp), shape - 1)
    extent = np.maximum(last - first + 1, 0)  # (rows, cols) of each box; 0: off the image
    area = extent[:, 0] * (extent[:, 1] + 1)  # a spare column takes the crossings right of the box
    offset = np.cumsum(area) - area
    following = np.arange(1, len(a) + 1)
    following[ends - 1] = starts  # the last vertex closes on the first
    b = a[following]
    owner = np.repeat(np.arange(len(polygons)), sizes)
    row0, rows, cols = first[owner, 0], extent[owner, 0], extent[owner, 1]
    # Edge e crosses the centre lines k + 0.5 in [min, max) of its end rows (half-open: a vertex on
    # a line counts once; a horizontal edge crosses none), within its polygon's box.
    first_row = np.ceil(np.minimum(a[:, 0], b[:, 0]) - 0.5).astype(np.intp)
    stop_row = np.ceil(np.maximum(a[:, 0], b[:, 0]) - 0.5).astype(np.intp)
    first_row = np.minimum(np.maximum(first_row, row0), row0 + rows)
    counts = np.maximum(np.minimum(stop_row, row0 + rows) - first_row, 0) * (cols > 0)
    edge = np.repeat(np.arange(len(a)), counts)
    if edge.size == 0:
        return
    row = first_row[edge] + np.arange(edge.size) - np.repeat(np.cumsum(counts) - counts, counts)
    a, b, owner = a[edge], b[edge], owner[edge]
    crossing = a[:, 1] + (row + 0.5 - a[:, 0]) * (b[:, 1] - a[:, 1]) / (b[:, 0] - a[:, 0])
    # Pixel c's centre lies right of the crossing when c + 0.5 > crossing.
    width = extent[owner, 1]
    right = np.minimum(np.maximum(np.floor(crossing - 0.5).astype(np.intp) + 1 - first[owner, 1], 0), width)
    flat = offset[owner] + (row - first[owner, 0]) * (width + 1) + right
    steps = np.bincount(flat, weights=np.sign(b[:, 0] - a[:, 0]), minlength=int(area.sum()))
    for k in np.flatnonzero(extent[:, 0] * extent[:, 1]).tolist():
        (r0, c0), (n_rows, n_cols) = first[k].tolist(), extent[k].tolist()
        region = steps[offset[k]:offset[k] + area[k]].reshape(n_rows, n_cols + 1)[:, :n_cols]
        inside = np.abs(np.cumsum(region, axis=1)) > 0.5
        block = labels[r0:r0 + n_rows, c0:c0 + n_cols]
        np.maximum(block, inside * np.uint8(values[k]), out=block)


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
