"""Planar geometry written once for every backend: footprints, point-line and point-polyline distances.

Conventions (all lengths in m): a directed line or polyline has its *left* side positive, i.e. a
signed distance is positive where the 2D cross product ``(b - a) x (p - a)`` is non-negative.
"""

from __future__ import annotations

from dataclasses import dataclass

import math

import numpy as np

from .ops import NUMPY, Array, ArrayOps

# Guards the projection of a point onto a degenerate (zero-length) segment; user polylines with
# such segments are rejected at validation, this only keeps padded data finite.
SEGMENT_LENGTH_EPS = 1e-12


def into_frame(dx: Array, dy: Array, heading: Array, ops: ArrayOps = NUMPY) -> tuple[Array, Array]:
    """A world offset (dx, dy) in the frame of a pose with ``heading``: (forward, left). The one
    frame rotation of every layer (the policies' outputs, parameter features, measurements, rasters)."""
    cos, sin = ops.cos(heading), ops.sin(heading)
    return cos * dx + sin * dy, -sin * dx + cos * dy


def out_of_frame(forward: Array, left: Array, x: Array, y: Array, heading: Array,
                 ops: ArrayOps = NUMPY) -> tuple[Array, Array]:
    """Inverse of :func:`into_frame` from the pose [x, y, heading]: the world point of (forward, left)."""
    cos, sin = ops.cos(heading), ops.sin(heading)
    return x + cos * forward - sin * left, y + sin * forward + cos * left


@dataclass(frozen=True)
class Footprint:
    """Circles that cover a body: centres at ``offsets`` (m) along the heading, common ``radius`` (m)."""

    offsets: tuple[float, ...]
    radius: float

    def __post_init__(self) -> None:
        if not self.offsets:
            raise ValueError("Footprint.offsets must name at least one circle")
        if not all(math.isfinite(o) for o in self.offsets):
            raise ValueError(f"Footprint.offsets must be finite, got {self.offsets}")
        if not (math.isfinite(self.radius) and self.radius >= 0):
            raise ValueError(f"Footprint.radius must be >= 0 m, got {self.radius}")

    @classmethod
    def single_circle(cls, radius: float) -> "Footprint":
        return cls(offsets=(0.0,), radius=radius)

    @classmethod
    def vehicle(cls, length: float, width: float, n_circles: int = 4) -> "Footprint":
        """``n_circles`` equal circles along a ``length`` x ``width`` rectangle (docs/design.md §3).

        Centres at ``-L/2 + (2i - 1) L / (2n)``, radius ``sqrt((L / 2n)^2 + (W / 2)^2)``.
        """
        half_cell = length / (2 * n_circles)
        offsets = tuple(-length / 2 + (2 * i - 1) * half_cell for i in range(1, n_circles + 1))
        return cls(offsets=offsets, radius=math.hypot(half_cell, width / 2))

    def centres(self, x: Array, y: Array, heading: Array, ops: ArrayOps) -> tuple[Array, Array]:
        """Circle centres, shape ``(..., n_circles)`` each, for poses given as ``(..., 1)`` arrays."""
        cos_h, sin_h = ops.cos(heading), ops.sin(heading)
        centres_x = ops.concatenate([x + offset * cos_h for offset in self.offsets], axis=-1)
        centres_y = ops.concatenate([y + offset * sin_h for offset in self.offsets], axis=-1)
        return centres_x, centres_y

    def centre_points(self, pose) -> np.ndarray:
        """The circle centres ``(n_circles, 2)`` of one pose [x, y, heading, ...] (NumPy, m)."""
        pose = np.asarray(pose, float)
        centres_x, centres_y = self.centres(pose[0:1], pose[1:2], pose[2:3], NUMPY)
        return np.stack([centres_x, centres_y], axis=-1)


def signed_distance_to_line(
    px: Array, py: Array, line: Array, ops: ArrayOps
) -> Array:
    """Signed distance of points ``(px, py)`` to the infinite line through ``line[..., 0, :]`` and
    ``line[..., 1, :]``; positive on the line's left. ``line`` has shape ``(..., 2, 2)``; the
    point arrays broadcast against ``line[..., 0, 0:1]``.
    """
    ax, ay = line[..., 0, 0:1], line[..., 0, 1:2]
    dx, dy = line[..., 1, 0:1] - ax, line[..., 1, 1:2] - ay
    cross = dx * (py - ay) - dy * (px - ax)
    return cross / ops.hypot(dx, dy)


def signed_distance_to_polyline(
    px: Array, py: Array, polyline: Array, ops: ArrayOps
) -> Array:
    """Signed distance of each point to a polyline, positive on its left.

    ``px``, ``py``: ``(..., n_points)``; ``polyline``: ``(..., n_vertices, 2)``. For every point
    the closest segment is selected anew (as the paper does at every correction step); the
    distance is the Euclidean distance to that segment. The side is the segment's side where the
    point projects inside it, and the side of the vertex normal (the sum of the two adjacent
    segments' normals) where it projects onto an end vertex, so points beyond a sharp corner get
    the right sign too.
    """
    geometry = _segment_geometry(polyline, ops)
    return ops.per_element(_signed_distance_of_point, (px, py, *[g[..., None, :] for g in geometry]),
                           (0, 0) + (1,) * len(geometry))


# What one segment contributes to a distance (the outputs of _segment_geometry, in order).
SEGMENT_FIELDS = ("ax", "ay", "dx", "dy", "start_nx", "start_ny", "end_nx", "end_ny", "length_sq")


def signed_distance_to_candidates(px: Array, py: Array, candidates: Array, ops: ArrayOps) -> Array:
    """:func:`signed_distance_to_polyline` with each point's closest segment chosen among its own
    candidates: ``candidates (..., n_points, n_candidates, len(SEGMENT_FIELDS))``, rows of
    :func:`polyline_segments`. Equal to it (value and derivatives) wherever every point's closest
    segment of the whole polyline is among its candidates: the selection then picks the same
    segment, whose geometry (vertex normals included) is copied, not recomputed."""
    fields = [candidates[..., i] for i in range(len(SEGMENT_FIELDS))]
    return ops.per_element(_signed_distance_of_point, (px, py, *fields), (0, 0) + (1,) * len(fields))


def polyline_segments(polyline: np.ndarray) -> np.ndarray:
    """The geometry of a NumPy polyline's segments, ``(..., n_segments, len(SEGMENT_FIELDS))``."""
    return np.stack(_segment_geometry(np.asarray(polyline, float), NUMPY), axis=-1)


def closest_segments(px: np.ndarray, py: np.ndarray, polyline: np.ndarray) -> np.ndarray:
    """The index of the segment :func:`signed_distance_to_polyline` picks for each NumPy point
    ``(..., n_points)`` (the first on ties), as integers of the points' shape."""
    ax, ay, dx, dy, *_, length_sq = _segment_geometry(np.asarray(polyline, float), NUMPY)
    keys = _closeness_keys(np.asarray(px, float), np.asarray(py, float), ax[..., None, :], ay[..., None, :],
                           dx[..., None, :], dy[..., None, :], length_sq[..., None, :], NUMPY)
    return np.argmin(keys, axis=-1)


def segment_window(polyline: np.ndarray, px: np.ndarray, py: np.ndarray, count: int) -> tuple[np.ndarray, np.ndarray]:
    """For each NumPy point ``(n_points,)``, ``count`` consecutive segments of ``polyline`` centred
    on its closest one (shifted inwards at the ends): their rows of :func:`polyline_segments`
    ``(n_points, count, len(SEGMENT_FIELDS))`` and the index of each point's first ``(n_points,)``."""
    segments = polyline_segments(polyline)
    if not 1 <= count <= segments.shape[0]:
        raise ValueError(f"count must be 1..{segments.shape[0]} (the polyline's segments), got {count}")
    first = np.clip(closest_segments(px, py, polyline) - (count - 1) // 2, 0, segments.shape[0] - count)
    return segments[first[:, None] + np.arange(count)], first


def _segment_geometry(polyline: Array, ops: ArrayOps) -> tuple[Array, ...]:
    """Start points, directions, the start and end vertex normals and the squared lengths of a
    polyline's segments, each ``(..., n_segments)``."""
    ax, ay = polyline[..., :-1, 0], polyline[..., :-1, 1]
    dx, dy = polyline[..., 1:, 0] - ax, polyline[..., 1:, 1] - ay
    length = ops.hypot(dx, dy)
    nx, ny = -dy / length, dx / length  # unit left normals of the segments
    start_nx = nx + ops.concatenate([nx[..., :1], nx[..., :-1]], axis=-1)
    start_ny = ny + ops.concatenate([ny[..., :1], ny[..., :-1]], axis=-1)
    end_nx = nx + ops.concatenate([nx[..., 1:], nx[..., -1:]], axis=-1)
    end_ny = ny + ops.concatenate([ny[..., 1:], ny[..., -1:]], axis=-1)
    return ax, ay, dx, dy, start_nx, start_ny, end_nx, end_ny, ops.maximum(dx * dx + dy * dy, SEGMENT_LENGTH_EPS)


def _closeness_keys(px: Array, py: Array, ax: Array, ay: Array, dx: Array, dy: Array,
                    segment_length_sq: Array, ops: ArrayOps) -> Array:
    """The squared distance of points ``(...)`` to each segment on the last axis: a key that only
    picks the closest segment and is never differentiated, so the plain Euclidean form."""
    rel_x, rel_y = px[..., None] - ax, py[..., None] - ay
    along = ops.clip((rel_x * dx + rel_y * dy) / segment_length_sq, 0.0, 1.0)
    off_x, off_y = rel_x - along * dx, rel_y - along * dy
    return off_x * off_x + off_y * off_y


def _signed_distance_of_point(px: Array, py: Array, ax: Array, ay: Array, dx: Array, dy: Array, start_nx: Array,
                              start_ny: Array, end_nx: Array, end_ny: Array, segment_length_sq: Array,
                              ops: ArrayOps) -> Array:
    """:func:`signed_distance_to_polyline` for points ``(...)`` and segment geometry
    ``(..., n_segments)`` (:func:`_segment_geometry`) that broadcast against each other."""
    # The closest segment's geometry, then its signed distance alone: the point enters the
    # selection only through comparisons, so derivatives (IPOPT's Jacobian and Hessian, the
    # correction's gradient) go through one segment's formula instead of every segment's.
    ax, ay, dx, dy, start_nx, start_ny, end_nx, end_ny = ops.select_at_min(
        _closeness_keys(ops.stop_gradient(px), ops.stop_gradient(py), ax, ay, dx, dy, segment_length_sq, ops),
        [ax, ay, dx, dy, start_nx, start_ny, end_nx, end_ny])
    length = ops.hypot(dx, dy)
    nx, ny = -dy / length, dx / length
    rel_x, rel_y = px - ax, py - ay
    # Which part of the segment is closest (start vertex, inside, end vertex) and the side only
    # select branches; the projection `along` enters a distance only where it is clipped to 0 or
    # 1. So none of them has a derivative (but on the null set where a point projects exactly onto
    # a vertex), and torch does not record them: the correction differentiates this twice per step.
    fixed_x, fixed_y = ops.stop_gradient(rel_x), ops.stop_gradient(rel_y)
    length_sq = ops.maximum(dx * dx + dy * dy, SEGMENT_LENGTH_EPS)
    raw_along = (fixed_x * dx + fixed_y * dy) / length_sq
    along = ops.clip(raw_along, 0.0, 1.0)
    inside_side = nx * rel_x + ny * rel_y
    # Where the point projects inside the segment the distance is the perpendicular |n . rel|,
    # linear in the point: the Euclidean form has the same value but a Hessian that blows up as
    # the point nears the line, and the training-time correction differentiates through it.
    end_distance = ops.hypot(rel_x - along * dx, rel_y - along * dy)
    inside_distance = ops.where_nonnegative(inside_side, inside_side, -inside_side)
    distance = ops.where_nonnegative(-raw_along, end_distance,
                                     ops.where_nonnegative(raw_along - 1.0, end_distance, inside_distance))
    start_side = start_nx * fixed_x + start_ny * fixed_y
    end_side = end_nx * (fixed_x - dx) + end_ny * (fixed_y - dy)
    side = ops.where_nonnegative(-raw_along, start_side, ops.where_nonnegative(
        raw_along - 1.0, end_side, ops.stop_gradient(inside_side)))
    return ops.where_nonnegative(side, distance, -distance)

