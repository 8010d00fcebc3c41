"""The bird's-eye-view painter before the fast renderer (matplotlib point-in-path tests over every
pixel, ~13 ms a frame at 96 px): the slow reference of the tests and of ``studies.benchmarks.simulator``,
used by nothing else."""

from __future__ import annotations

import numpy as np
from matplotlib.path import Path

from ..geometry import polyline_arclength, to_world
from ..town import offset_polyline
from .scene import TownFrame
from .spec import BEV_COLOURS, DRIVING_RASTER, RasterSpec


def _band(polyline: np.ndarray, half_width: float) -> Path:
    left, right = offset_polyline(polyline, half_width), offset_polyline(polyline, -half_width)
    return Path(np.vstack([left, right[::-1], left[:1]]), closed=True)


def reference_bev_raster(frame: TownFrame, spec: RasterSpec = DRIVING_RASTER) -> np.ndarray:
    """What :func:`sims.raster.bev_raster` draws, painted the slow way (the reference)."""
    town, route, time_s = frame.town, frame.route, frame.time_s
    pose = np.asarray(frame.pose[:3], float)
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
    s = frame.arclength_m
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
    half_length, half_width = frame.ego_size[0] / 2, frame.ego_size[1] / 2
    corners = to_world(np.array([[half_length, half_width], [half_length, -half_width],
                                 [-half_length, -half_width], [-half_length, half_width]]), pose)
    paint(Path(np.vstack([corners, corners[:1]]), closed=True).contains_points(centres), "ego")
    return image.reshape(spec.size_px, spec.size_px, 3).transpose(2, 0, 1).copy()
