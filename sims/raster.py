"""Ego-centred rasters for the learned planners: robot occupancy and driving bird's-eye view.

Image convention (both): the ego heading points up (towards row 0), the ego's left is image left.
``pixel_centres`` gives each pixel's centre in the ego frame (x forward, y left, m).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.path import Path

from .geometry import polyline_arclength, to_local, to_world

if TYPE_CHECKING:  # pragma: no cover
    from .driving import DrivingEnvironment


@dataclass(frozen=True)
class RasterSpec:
    """Size (px), resolution (px/m) and where the ego sits: ``ego_row`` px from the top."""

    size_px: int = 128
    px_per_m: float = 10.0
    ego_row: float | None = None  # None: the image centre

    def __post_init__(self) -> None:
        if isinstance(self.size_px, bool) or not isinstance(self.size_px, int) or self.size_px < 4:
            raise ValueError(f"RasterSpec.size_px must be an integer >= 4, got {self.size_px!r}")
        if not self.px_per_m > 0:
            raise ValueError(f"RasterSpec.px_per_m must be > 0, got {self.px_per_m!r}")

    @property
    def ego_pixel(self) -> tuple[float, float]:
        row = self.size_px / 2 if self.ego_row is None else self.ego_row
        return row, self.size_px / 2

    def pixel_centres(self) -> np.ndarray:
        """``(size, size, 2)`` ego-frame coordinates (m) of the pixel centres."""
        rows = np.arange(self.size_px) + 0.5
        ego_row, ego_col = self.ego_pixel
        forward = (ego_row - rows) / self.px_per_m
        left = (ego_col - rows) / self.px_per_m
        return np.stack(np.meshgrid(forward, left, indexing="ij"), axis=-1)

    def world_to_pixel(self, points: np.ndarray, pose: np.ndarray) -> np.ndarray:
        """(row, col) floats of world points ``(n, 2)`` in the image of an ego at ``pose``."""
        local = to_local(np.atleast_2d(points), pose)
        ego_row, ego_col = self.ego_pixel
        return np.stack([ego_row - local[:, 0] * self.px_per_m, ego_col - local[:, 1] * self.px_per_m], axis=1)


def occupancy_raster(obstacles: np.ndarray, pose: np.ndarray, spec: RasterSpec = RasterSpec()) -> np.ndarray:
    """Binary ``(1, size, size)`` float32 image: 1 where a pixel centre lies inside an obstacle."""
    centres = to_world(spec.pixel_centres(), pose)
    image = np.zeros((spec.size_px, spec.size_px), dtype=bool)
    # No pixel centre is farther from the ego than the window's diagonal.
    reach = np.sqrt(2.0) * spec.size_px / spec.px_per_m
    for cx, cy, radius in np.asarray(obstacles, float).reshape(-1, 3):
        if np.hypot(cx - pose[0], cy - pose[1]) > reach + radius:
            continue
        image |= (centres[..., 0] - cx) ** 2 + (centres[..., 1] - cy) ** 2 <= radius**2
    return image[None].astype(np.float32)


# Bird's-eye-view classes (RGB), painted in this order; colour-coded as in Roach's BEV.
BEV_COLOURS: dict[str, tuple[int, int, int]] = {
    "road": (80, 80, 80),
    "route": (40, 90, 170),
    "lane_marking": (255, 255, 255),
    "light_green": (0, 200, 0),
    "light_yellow": (230, 200, 0),
    "light_red": (230, 0, 0),
    "ego": (0, 220, 220),
}
DRIVING_RASTER = RasterSpec(size_px=192, px_per_m=5.0, ego_row=152.0)  # paper: ego 40 px above the bottom


def _band(polyline: np.ndarray, half_width: float) -> Path:
    from .town import offset_polyline

    left, right = offset_polyline(polyline, half_width), offset_polyline(polyline, -half_width)
    return Path(np.vstack([left, right[::-1], left[:1]]), closed=True)


def bev_raster(env: "DrivingEnvironment", state: np.ndarray, time_s: float,
               spec: RasterSpec = DRIVING_RASTER) -> np.ndarray:
    """Ego-centred RGB bird's-eye view ``(3, size, size)`` uint8 of a driving environment."""
    town, route = env.town, env.route
    pose = np.asarray(state[:3], float)
    centres = to_world(spec.pixel_centres(), pose).reshape(-1, 2)
    image = np.zeros((centres.shape[0], 3), dtype=np.uint8)
    reach = np.sqrt(2.0) * spec.size_px / spec.px_per_m

    def paint(mask: np.ndarray, colour: str) -> None:
        image[mask] = BEV_COLOURS[colour]

    width = town.config.lane_width_m
    near_roads = [road for (a, b), road in town.roads.items()
                  if a < b and np.min(np.hypot(*(road - pose[:2]).T)) < reach]
    road = np.zeros(len(centres), dtype=bool)
    for polyline in near_roads:
        road |= _band(polyline, width).contains_points(centres)
    junction_distance = np.hypot(*(centres[:, None, :] - town.nodes[None]).transpose(2, 0, 1)).min(axis=1)
    road |= junction_distance <= town.config.junction_radius_m
    paint(road, "road")
    s = env.arclength
    along = polyline_arclength(route.centreline)
    window = (along > s - reach) & (along < s + reach)
    if np.count_nonzero(window) >= 2:
        paint(_band(route.centreline[window], width / 2).contains_points(centres), "route")
    for polyline in near_roads:
        trimmed = polyline[np.hypot(*(polyline - polyline[0]).T) > town.config.junction_radius_m]
        trimmed = trimmed[np.hypot(*(trimmed - polyline[-1]).T) > town.config.junction_radius_m]
        if len(trimmed) >= 2:
            paint(_band(trimmed, 0.15).contains_points(centres), "lane_marking")
    for s_line, line in route.stop_lines:
        if abs(s_line - s) < reach:
            light = town.light_state(line.junction, line.axis, time_s)
            paint(_band(line.points, 0.4).contains_points(centres), f"light_{light}")
    vehicle = env.world.vehicle
    half_length, half_width = vehicle.length / 2, vehicle.width / 2
    corners = to_world(np.array([[half_length, half_width], [half_length, -half_width],
                                 [-half_length, -half_width], [-half_length, half_width]]), pose)
    paint(Path(np.vstack([corners, corners[:1]]), closed=True).contains_points(centres), "ego")
    return image.reshape(spec.size_px, spec.size_px, 3).transpose(2, 0, 1).copy()
