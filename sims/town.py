"""Procedural towns of two-lane roads: junction grids, curved roads, traffic lights, routes.

A town is a grid of junctions joined by two-way roads (one 4 m lane per direction, driving on the
right). Some grid edges are dropped (the network stays connected), roads may bulge sideways
(curves), and junctions of degree >= 3 carry traffic lights cycling green / yellow / red per
axis. A *route* is a walk through the network; its lane centreline runs on the right lane and
turns at junctions along quadratic Bezier arcs.

Two families, like CARLA's Town01 -> Town02: ``train`` (wider grid, straight roads) and ``test``
(another grid size and spacing, curved roads); the seeds also differ by family.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .geometry import polyline_arclength, project_on_polyline


@dataclass(frozen=True)
class TownConfig:
    rows: int
    cols: int
    spacing_m: float
    curve_amplitude_m: tuple[float, float]  # lateral bulge of a road's middle, drawn per road
    drop_fraction: float  # share of grid roads removed (connectivity kept)
    lane_width_m: float = 4.0
    junction_radius_m: float = 14.0  # lanes end this far from the junction centre; turns in between
    green_s: float = 12.0
    yellow_s: float = 3.0
    seed_offset: int = 0


TOWN_FAMILIES: dict[str, TownConfig] = {
    "train": TownConfig(rows=4, cols=4, spacing_m=90.0, curve_amplitude_m=(0.0, 0.0), drop_fraction=0.15),
    # The training layout with roads that bulge as the test family's do (a data-set option).
    "train_curved": TownConfig(rows=4, cols=4, spacing_m=90.0, curve_amplitude_m=(0.0, 6.0), drop_fraction=0.15),
    "test": TownConfig(rows=3, cols=5, spacing_m=75.0, curve_amplitude_m=(2.0, 6.0), drop_fraction=0.1,
                       seed_offset=1_000_003),
}


def offset_polyline(polyline: np.ndarray, offset: float) -> np.ndarray:
    """The polyline moved ``offset`` m to its left (negative: right), using vertex normals."""
    tangent = np.gradient(polyline, axis=0)
    tangent /= np.maximum(np.hypot(tangent[:, 0], tangent[:, 1]), 1e-12)[:, None]
    normal = np.stack([-tangent[:, 1], tangent[:, 0]], axis=1)
    return polyline + offset * normal


@dataclass(frozen=True)
class StopLine:
    """Where an approach to a lit junction must stop; ``points`` ordered per dcil_opt's StopLine."""

    junction: int
    axis: int  # 0: roads leaving the junction along x, 1: along y
    points: np.ndarray  # (2, 2), first point on the approaching driver's right


@dataclass(frozen=True)
class Town:
    family: str
    seed: int
    config: TownConfig
    nodes: np.ndarray  # (n, 2) junction centres, m
    roads: dict[tuple[int, int], np.ndarray]  # (i, j) -> road centreline from node i to j (both keys)
    lit: frozenset[int]  # junctions with traffic lights
    light_offsets_s: dict[int, float] = field(default_factory=dict)

    def neighbours(self, node: int) -> list[int]:
        return sorted(j for (i, j) in self.roads if i == node)

    def lane_centre(self, i: int, j: int) -> np.ndarray:
        """Centreline of the right lane from junction i to j (without the junction areas)."""
        return offset_polyline(self.roads[(i, j)], -self.config.lane_width_m / 2)

    def light_state(self, junction: int, axis: int, time_s: float) -> str:
        """"green", "yellow" or "red" for the approach along ``axis`` at ``time_s``."""
        c = self.config
        period = 2 * (c.green_s + c.yellow_s)
        phase = (time_s + self.light_offsets_s.get(junction, 0.0) + axis * (c.green_s + c.yellow_s)) % period
        return "green" if phase < c.green_s else "yellow" if phase < c.green_s + c.yellow_s else "red"


def _grid_edges(rows: int, cols: int) -> list[tuple[int, int]]:
    index = lambda r, c: r * cols + c  # noqa: E731
    edges = [(index(r, c), index(r, c + 1)) for r in range(rows) for c in range(cols - 1)]
    edges += [(index(r, c), index(r + 1, c)) for r in range(rows - 1) for c in range(cols)]
    return edges


def _connected(n: int, edges: list[tuple[int, int]]) -> bool:
    adjacency = {i: set() for i in range(n)}
    for a, b in edges:
        adjacency[a].add(b)
        adjacency[b].add(a)
    seen, frontier = {0}, [0]
    while frontier:
        for nxt in adjacency[frontier.pop()] - seen:
            seen.add(nxt)
            frontier.append(nxt)
    return len(seen) == n


def generate_town(family: str, seed: int) -> Town:
    """A seeded town of a family (``train`` or ``test``)."""
    if family not in TOWN_FAMILIES:
        raise ValueError(f"unknown town family {family!r}; expected one of {sorted(TOWN_FAMILIES)}")
    config = TOWN_FAMILIES[family]
    rng = np.random.default_rng(seed + config.seed_offset)
    rows, cols = config.rows, config.cols
    nodes = np.array([[c * config.spacing_m, r * config.spacing_m] for r in range(rows) for c in range(cols)], float)
    grid = _grid_edges(rows, cols)
    edges = list(grid)
    for index in rng.permutation(len(grid))[: int(config.drop_fraction * len(grid))]:
        dropped = grid[index]
        remaining = [e for e in edges if e != dropped]
        # Keep the network connected and every junction on at least two roads (no dead ends).
        if _connected(len(nodes), remaining) and all(sum(n in e for e in remaining) >= 2 for n in dropped):
            edges = remaining
    roads: dict[tuple[int, int], np.ndarray] = {}
    for a, b in edges:
        s = np.linspace(0.0, 1.0, max(int(config.spacing_m / 1.5), 8))
        direction = nodes[b] - nodes[a]
        normal = np.array([-direction[1], direction[0]]) / np.hypot(*direction)
        amplitude = rng.uniform(*config.curve_amplitude_m) * rng.choice([-1.0, 1.0])
        # sin^2 keeps the road straight and aligned with the grid where it meets the junctions.
        bulge = amplitude * np.sin(np.pi * s) ** 2
        centre = nodes[a] + s[:, None] * direction + bulge[:, None] * normal
        roads[(a, b)] = centre
        roads[(b, a)] = centre[::-1].copy()
    degree = {i: sum(1 for (a, _) in roads if a == i) for i in range(len(nodes))}
    lit = frozenset(i for i, d in degree.items() if d >= 3)
    offsets = {i: float(rng.uniform(0.0, 2 * (config.green_s + config.yellow_s))) for i in lit}
    return Town(family, seed, config, nodes, roads, lit, offsets)


@dataclass(frozen=True)
class Route:
    """A walk through the town with its lane centreline and stop lines (in route order)."""

    town: Town
    nodes: tuple[int, ...]
    centreline: np.ndarray  # (n, 2) right-lane centre, ~1 m spacing
    stop_lines: tuple[tuple[float, StopLine], ...]  # (arclength of the line on the route, line)

    @property
    def length_m(self) -> float:
        return float(polyline_arclength(self.centreline)[-1])

    def left_boundary(self) -> np.ndarray:
        return offset_polyline(self.centreline, self.town.config.lane_width_m / 2)

    def right_boundary(self) -> np.ndarray:
        return offset_polyline(self.centreline, -self.town.config.lane_width_m / 2)

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Arclength along the route and lateral offset (left positive) of points ``(n, 2)``."""
        return project_on_polyline(points, self.centreline)

    def start_state(self, speed: float = 0.0, lateral_offset: float = 0.0, heading_offset: float = 0.0,
                    at_m: float = 5.0) -> np.ndarray:
        """A state ``at_m`` along the route, optionally offset sideways (m) and turned (rad)."""
        s = polyline_arclength(self.centreline)
        i = int(np.clip(np.searchsorted(s, at_m), 1, len(s) - 1))
        tangent = self.centreline[i] - self.centreline[i - 1]
        heading = float(np.arctan2(tangent[1], tangent[0]))
        position = np.interp(at_m, s, self.centreline[:, 0]), np.interp(at_m, s, self.centreline[:, 1])
        normal = np.array([-np.sin(heading), np.cos(heading)])
        x, y = np.array(position) + lateral_offset * normal
        return np.array([x, y, heading + heading_offset, speed])


def _bezier(p0: np.ndarray, control: np.ndarray, p1: np.ndarray, n: int) -> np.ndarray:
    t = np.linspace(0.0, 1.0, n)[:, None]
    return (1 - t) ** 2 * p0 + 2 * (1 - t) * t * control + t**2 * p1


def _trim(polyline: np.ndarray, start: float, end: float) -> np.ndarray:
    """The part of a polyline between arclengths ``start`` and ``length - end``."""
    s = polyline_arclength(polyline)
    keep = (s >= start) & (s <= s[-1] - end)
    return polyline[keep]


def make_route(town: Town, seed: int, min_length_m: float = 300.0) -> Route:
    """A seeded random walk (no U-turns) whose lane centreline is at least ``min_length_m`` long."""
    if not min_length_m > 0:
        raise ValueError(f"min_length_m must be > 0 m, got {min_length_m!r}")
    rng = np.random.default_rng(seed)
    current = int(rng.integers(len(town.nodes)))
    walk = [current, int(rng.choice(town.neighbours(current)))]
    while True:
        if (len(walk) - 1) * town.config.spacing_m >= min_length_m:
            route = route_through(town, walk)
            if route.length_m >= min_length_m:
                return route
        options = [n for n in town.neighbours(walk[-1]) if n != walk[-2]] or [walk[-2]]
        walk.append(int(rng.choice(options)))


def route_through(town: Town, walk: list[int]) -> Route:
    """The route along junctions ``walk`` (consecutive ones must be joined by a road)."""
    for a, b in zip(walk[:-1], walk[1:]):
        if (a, b) not in town.roads:
            raise ValueError(f"no road from junction {a} to {b}")
    radius = town.config.junction_radius_m
    pieces, stop_lines = [], []
    for leg, (a, b) in enumerate(zip(walk[:-1], walk[1:])):
        lane = _trim(town.lane_centre(a, b), radius, radius)
        if pieces:  # the turn through junction a
            previous_end, previous_tangent = pieces[-1][-1], pieces[-1][-1] - pieces[-1][-2]
            start, tangent = lane[0], lane[1] - lane[0]
            control = _line_intersection(previous_end, previous_tangent, start, tangent)
            if max(np.hypot(*(control - previous_end)), np.hypot(*(control - start))) > 2 * radius:
                control = 0.5 * (previous_end + start)  # (nearly) straight on
            pieces.append(_bezier(previous_end, control, start, 12)[1:-1])
        pieces.append(lane)
        if b in town.lit and leg < len(walk) - 2:
            end, direction = lane[-1], lane[-1] - lane[-2]
            direction = direction / np.hypot(*direction)
            left = np.array([-direction[1], direction[0]]) * town.config.lane_width_m / 2
            axis = int(abs(direction[1]) > abs(direction[0]))
            stop_lines.append((len(pieces) - 1, StopLine(b, axis, np.array([end - left, end + left]))))
    centreline = np.vstack(pieces)
    s = polyline_arclength(centreline)
    located = []
    for piece_index, line in stop_lines:
        end_index = sum(len(p) for p in pieces[: piece_index + 1]) - 1
        located.append((float(s[end_index]), line))
    return Route(town, tuple(walk), centreline, tuple(located))


def _line_intersection(p: np.ndarray, d: np.ndarray, q: np.ndarray, e: np.ndarray) -> np.ndarray:
    """Intersection of lines p + t d and q + u e; the midpoint when they are parallel."""
    matrix = np.array([[d[0], -e[0]], [d[1], -e[1]]])
    if abs(np.linalg.det(matrix)) < 1e-9:
        return 0.5 * (p + q)
    t, _ = np.linalg.solve(matrix, q - p)
    return p + t * d
