"""Vectorised painters for the observation a learned planner renders from an instance.

Every painter takes the pixel centres in world coordinates (see
:func:`~dcil_opt.observation.pixel_centres`) and returns a boolean mask, so one frame costs a few
NumPy passes over the pixels and the shapes' segments, with no per-pixel Python.
"""

from __future__ import annotations

import numpy as np

# Bird's-eye-view classes (RGB) of the driving world (the convention of Roach's BEV); the
# simulator's town BEV (sims.raster) draws the same classes in the same colours.
BEV_COLOURS: dict[str, tuple[int, int, int]] = {
    "road": (80, 80, 80),
    "route": (40, 90, 170),
    "lane_marking": (255, 255, 255),
    "light_green": (0, 200, 0),
    "light_yellow": (230, 200, 0),
    "light_red": (230, 0, 0),
    "ego": (0, 220, 220),
}


def inside_discs(points: np.ndarray, discs: np.ndarray) -> np.ndarray:
    """Points ``(..., 2)`` inside any disc ``[x, y, radius]`` (``(n, 3)``)."""
    discs = np.asarray(discs, float).reshape(-1, 3)
    mask = np.zeros(points.shape[:-1], dtype=bool)
    for cx, cy, radius in discs:  # a handful of discs: one vectorised pass each
        if radius > 0:
            mask |= (points[..., 0] - cx) ** 2 + (points[..., 1] - cy) ** 2 <= radius**2
    return mask


def inside_polygon(points: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    """Points ``(..., 2)`` inside the closed polygon ``vertices`` ``(m, 2)`` (even-odd rule)."""
    x, y = points[..., 0:1], points[..., 1:2]
    start, end = vertices, np.roll(vertices, -1, axis=0)
    straddles = (start[:, 1] > y) != (end[:, 1] > y)
    dy = np.where(end[:, 1] == start[:, 1], 1.0, end[:, 1] - start[:, 1])
    crossing_x = start[:, 0] + (y - start[:, 1]) * (end[:, 0] - start[:, 0]) / dy
    return (np.count_nonzero(straddles & (x < crossing_x), axis=-1) % 2) == 1


def polyline_distance(points: np.ndarray, polyline: np.ndarray) -> np.ndarray:
    """Distance (m) from points ``(..., 2)`` to the polyline ``(m, 2)``."""
    start, end = polyline[:-1], polyline[1:]
    along = end - start
    length2 = np.maximum(np.sum(along**2, axis=-1), 1e-12)
    relative = points[..., None, :] - start
    t = np.clip(np.sum(relative * along, axis=-1) / length2, 0.0, 1.0)
    nearest = start + t[..., None] * along
    return np.sqrt(np.min(np.sum((points[..., None, :] - nearest) ** 2, axis=-1), axis=-1))


def inside_box(points: np.ndarray, pose: np.ndarray, length: float, width: float) -> np.ndarray:
    """Points inside a ``length`` x ``width`` rectangle centred at ``pose`` [x, y, heading]."""
    cos, sin = np.cos(pose[2]), np.sin(pose[2])
    dx, dy = points[..., 0] - pose[0], points[..., 1] - pose[1]
    forward, left = cos * dx + sin * dy, -sin * dx + cos * dy
    return (np.abs(forward) <= length / 2) & (np.abs(left) <= width / 2)


def corridor_bev(points: np.ndarray, pose: np.ndarray, lane_left: np.ndarray, lane_right: np.ndarray,
                 stop_line: np.ndarray | None, vehicle_size: tuple[float, float]) -> np.ndarray:
    """RGB ``(3, S, S)`` uint8 bird's-eye view of a lane corridor, at pixel centres ``(S, S, 2)``.

    The lane between the two boundaries is the route, its left boundary the lane marking, and one
    lane width beyond it the road of the oncoming lane (this world's roads have one lane per
    direction); ``stop_line`` (two points, or None) is drawn red, the ego as its box.
    """
    lane = inside_polygon(points, np.vstack([lane_left, lane_right[::-1]]))
    width = float(np.median(polyline_distance(lane_left, lane_right)))
    image = np.zeros(points.shape[:-1] + (3,), dtype=np.uint8)
    left_distance = polyline_distance(points, lane_left)
    # The simulator's order: road, lane marking, then the route on top (so the marking shows on
    # the oncoming side of the boundary only), stop line, ego.
    image[lane | (left_distance <= width)] = BEV_COLOURS["road"]
    image[left_distance <= 0.15] = BEV_COLOURS["lane_marking"]
    image[lane] = BEV_COLOURS["route"]
    if stop_line is not None:
        image[polyline_distance(points, stop_line) <= 0.4] = BEV_COLOURS["light_red"]
    image[inside_box(points, pose, *vehicle_size)] = BEV_COLOURS["ego"]
    return image.transpose(2, 0, 1).copy()
