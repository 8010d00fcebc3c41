"""Small NumPy helpers shared by the worlds, rasters and metrics (angles, frames, polylines)."""

from __future__ import annotations

import numpy as np

from dcil_opt.geometry import into_frame, out_of_frame


def wrap_angle(angle):
    """Angle(s) in rad wrapped to [-pi, pi)."""
    return (np.asarray(angle) + np.pi) % (2 * np.pi) - np.pi


def to_local(points: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """World points ``(..., 2)`` in the frame of ``pose = [x, y, heading]`` (x forward, y left)."""
    d = np.asarray(points, float) - pose[:2]
    return np.stack(into_frame(d[..., 0], d[..., 1], pose[2]), axis=-1)


def to_world(points: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """Inverse of :func:`to_local`."""
    p = np.asarray(points, float)
    return np.stack(out_of_frame(p[..., 0], p[..., 1], pose[0], pose[1], pose[2]), axis=-1)


def polyline_arclength(polyline: np.ndarray) -> np.ndarray:
    """Cumulative length (m) at each vertex, starting at 0."""
    return np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(polyline, axis=0).T))])


def project_on_polyline(points: np.ndarray, polyline: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For points ``(n, 2)``: arclength of the closest point on the polyline and the signed lateral
    offset (positive on the left of the polyline's direction)."""
    points = np.atleast_2d(points)
    a, b = polyline[:-1], polyline[1:]
    d = b - a
    length_sq = np.maximum(np.sum(d * d, axis=1), 1e-12)
    rel = points[:, None, :] - a[None, :, :]
    t = np.clip(np.sum(rel * d[None], axis=2) / length_sq[None], 0.0, 1.0)
    offset = rel - t[..., None] * d[None]
    distance = np.hypot(offset[..., 0], offset[..., 1])
    best = np.argmin(distance, axis=1)
    rows = np.arange(points.shape[0])
    cross = d[best, 0] * rel[rows, best, 1] - d[best, 1] * rel[rows, best, 0]
    arclength = polyline_arclength(polyline)[best] + t[rows, best] * np.sqrt(length_sq[best])
    return arclength, np.where(cross >= 0, 1.0, -1.0) * distance[rows, best]


def resample_polyline(polyline: np.ndarray, start: float, length: float, n_points: int) -> np.ndarray:
    """``n_points`` equally spaced points from arclength ``start`` over ``length`` (m); beyond the
    ends the first/last segment is extended straight on."""
    s = polyline_arclength(polyline)
    targets = start + np.linspace(0.0, length, n_points)
    index = np.clip(np.searchsorted(s, targets, side="right") - 1, 0, len(s) - 2)
    seg_length = np.maximum(s[index + 1] - s[index], 1e-12)
    t = (targets - s[index]) / seg_length
    return polyline[index] + t[:, None] * (polyline[index + 1] - polyline[index])
