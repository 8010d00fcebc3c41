"""What a bird's-eye view shows, as plain geometry: :class:`BevScene` and its builders.

A scene holds world-frame shapes per colour class: the static layers (road surface, lane
markings), the route, the stop lines with their light colour, and the ego's pose and footprint. It
is built from a :class:`TownFrame` (a town, the route driven, where along it and when:
:func:`town_scene`) or from a lane corridor alone
(:func:`corridor_scene`, e.g. from a single planning instance), and drawn by
:func:`sims.raster.bev.render_bev`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Hashable, Union

import numpy as np

from ..geometry import polyline_arclength
from ..town import Route, Town, offset_polyline

LANE_MARKING_HALF_WIDTH_M = 0.15
STOP_LINE_HALF_WIDTH_M = 0.4
LIGHT_COLOURS = ("green", "yellow", "red")


@dataclass(frozen=True)
class Band:
    """A strip ``half_width`` (m) either side of a polyline ``(n >= 2, 2)`` (world frame), with
    flat ends: the polygon between the polyline's offsets (vertex normals, as the lanes are built)."""

    polyline: np.ndarray
    half_width: float

    def outline(self) -> np.ndarray:
        left = offset_polyline(self.polyline, self.half_width)
        right = 2 * self.polyline - left  # the same offset to the right
        return np.vstack([left, right[::-1]])


@dataclass(frozen=True)
class Polygon:
    """The inside of a closed polygon ``(n, 2)`` (world frame; nonzero winding)."""

    vertices: np.ndarray


@dataclass(frozen=True)
class Disc:
    """The points within ``radius`` (m) of ``centre`` (world frame)."""

    centre: np.ndarray
    radius: float


Shape = Union[Band, Polygon, Disc]


@dataclass(frozen=True)
class StaticLayers:
    """The layers that do not change along an episode. ``cache_key`` names them for the renderer's
    per-town raster cache (equal keys: equal layers); None draws them anew every frame."""

    road: tuple[Shape, ...]
    lane_marking: tuple[Shape, ...]
    cache_key: Hashable | None = None


@dataclass(frozen=True)
class BevScene:
    """Everything one bird's-eye view shows. ``stop_lines``: (shape, light colour) pairs, the
    colour one of :data:`LIGHT_COLOURS`; ``ego_size``: (length, width) of the ego box (m)."""

    static: StaticLayers
    route: tuple[Shape, ...]
    stop_lines: tuple[tuple[Shape, str], ...]
    ego_pose: np.ndarray  # [x, y, heading]
    ego_size: tuple[float, float]

    def __post_init__(self) -> None:
        for _, light in self.stop_lines:
            if light not in LIGHT_COLOURS:
                raise ValueError(f"BevScene: a stop line's light must be one of {LIGHT_COLOURS}, got {light!r}")


def _remembered(cache: dict, key: Hashable, build: Callable[[], object], kept: int = 16):
    """``cache[key]``, built now if missing; the oldest entry goes when ``kept`` are held."""
    if key not in cache:
        if len(cache) >= kept:
            del cache[next(iter(cache))]
        cache[key] = build()
    return cache[key]


def town_layers(town: Town) -> StaticLayers:
    """The road surface (both lanes of every road and the junction discs) and the lane markings
    (road centrelines outside the junctions) of a town, built once per town."""
    # A town is determined by its family, seed and config (generate_town); the town object itself
    # is unhashable (dict and array fields).
    key = ("town", town.family, town.seed, town.config)
    return _remembered(_TOWN_LAYERS, key, lambda: _build_town_layers(town, key))


_TOWN_LAYERS: dict[Hashable, StaticLayers] = {}


def _build_town_layers(town: Town, key: Hashable) -> StaticLayers:
    config = town.config
    radius = config.junction_radius_m
    roads = [road for (a, b), road in town.roads.items() if a < b]
    surface = [Band(road, config.lane_width_m) for road in roads] + [Disc(node, radius) for node in town.nodes]
    markings = []
    for road in roads:
        trimmed = road[np.hypot(*(road - road[0]).T) > radius]
        trimmed = trimmed[np.hypot(*(trimmed - road[-1]).T) > radius]
        if len(trimmed) >= 2:
            markings.append(Band(trimmed, LANE_MARKING_HALF_WIDTH_M))
    return StaticLayers(tuple(surface), tuple(markings), cache_key=key)


@dataclass(frozen=True)
class _RouteLane:
    """A route's lane boundaries (with the arclength at each vertex) and its stop-line rectangles:
    computed once per route, cut to the stretch in view each frame."""

    route: Route  # held, so that the id keying the cache is not reused while the entry lives
    along: np.ndarray
    left: np.ndarray
    right: np.ndarray
    stop_lines: tuple[Polygon, ...]


_ROUTE_LANES: dict[int, _RouteLane] = {}


def _route_lane(route: Route) -> _RouteLane:
    return _remembered(_ROUTE_LANES, id(route), lambda: _build_route_lane(route))


def _build_route_lane(route: Route) -> _RouteLane:
    outline = Band(route.centreline, route.town.config.lane_width_m / 2).outline()
    left, reversed_right = np.split(outline, 2)
    lines = tuple(Polygon(Band(line.points, STOP_LINE_HALF_WIDTH_M).outline()) for _, line in route.stop_lines)
    return _RouteLane(route, polyline_arclength(route.centreline), left, reversed_right[::-1], lines)


@dataclass(frozen=True)
class TownFrame:
    """Where and when a frame of a town is drawn: the town, the route being driven, the car's
    arclength along it (m), the time (s; it sets the lights), the ego pose [x, y, phi] (m, rad) and
    footprint (length, width; m). Plain data: no environment is needed to draw one."""

    town: Town
    route: Route
    arclength_m: float
    time_s: float
    pose: np.ndarray
    ego_size: tuple[float, float]


def town_scene(frame: TownFrame, reach_m: float) -> BevScene:
    """The scene of ``frame``: the town's layers, the route's lane within ``reach_m`` of the car's
    arclength (routes may pass a place twice: only the stretch being driven shows) and the stop
    lines within that stretch, coloured by their light."""
    town, route, s, time_s = frame.town, frame.route, frame.arclength_m, frame.time_s
    lane = _route_lane(route)
    # The vertices with s - reach < arclength < s + reach.
    first = int(np.searchsorted(lane.along, s - reach_m, side="right"))
    stop = int(np.searchsorted(lane.along, s + reach_m, side="left"))
    stretch = ((Polygon(np.vstack([lane.left[first:stop], lane.right[first:stop][::-1]])),)
               if stop - first >= 2 else ())
    stop_lines = tuple((outline, town.light_state(line.junction, line.axis, time_s))
                       for outline, (s_line, line) in zip(lane.stop_lines, route.stop_lines)
                       if abs(s_line - s) < reach_m)
    return BevScene(town_layers(town), stretch, stop_lines, np.asarray(frame.pose[:3], float),
                    (float(frame.ego_size[0]), float(frame.ego_size[1])))


def corridor_scene(left: np.ndarray, right: np.ndarray, ego_pose: np.ndarray, ego_size: tuple[float, float],
                   stop_line: np.ndarray | None = None, light: str = "red",
                   opposite_lane_m: float = 0.0) -> BevScene:
    """The scene of a lane corridor alone (no town): the lane between the ``left`` and ``right``
    boundary polylines ``(n, 2)`` is road and route; with ``opposite_lane_m`` > 0, a lane that wide
    left of ``left`` is road too and ``left`` is its lane marking (a two-lane road as in the towns).
    ``stop_line``: two points ``(2, 2)`` or None; ``light`` its colour (an imposed stop line is red)."""
    left, right = np.asarray(left, float), np.asarray(right, float)
    if left.ndim != 2 or right.ndim != 2 or left.shape[1:] != (2,) or right.shape[1:] != (2,) \
            or min(len(left), len(right)) < 2:
        raise ValueError("corridor_scene: left and right must be polylines of at least two [x, y] points")
    if not opposite_lane_m >= 0:
        raise ValueError(f"corridor_scene: opposite_lane_m must be >= 0 m, got {opposite_lane_m!r}")
    lane = Polygon(np.vstack([left, right[::-1]]))
    road, markings = [lane], []
    if opposite_lane_m > 0:
        road.append(Polygon(np.vstack([offset_polyline(left, opposite_lane_m), left[::-1]])))
        markings.append(Band(left, LANE_MARKING_HALF_WIDTH_M))
    lines = () if stop_line is None else ((Band(np.asarray(stop_line, float), STOP_LINE_HALF_WIDTH_M), light),)
    return BevScene(StaticLayers(tuple(road), tuple(markings)), (lane,), lines, np.asarray(ego_pose[:3], float),
                    (float(ego_size[0]), float(ego_size[1])))
