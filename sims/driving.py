"""Driving world (paper SDE, a 2D stand-in for CARLA): a route through a town in the closed loop."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from dcil_opt import DrivingWorld, Observation

from .environment import CarEnvironment, Outcome, StepRecord, raster_of
from .geometry import polyline_arclength, project_on_polyline, resample_polyline
from .raster import DRIVING_RASTER, RasterSpec, TownFrame, bev_raster
from .town import Route, Town, generate_town, make_route, offset_polyline


@lru_cache(maxsize=16)
def cached_town(family: str, seed: int) -> Town:
    return generate_town(family, seed)


@dataclass(frozen=True)
class DrivingEpisode:
    """A route in a town and how the car is spawned on it (offsets in m and rad, speed in m/s)."""

    town_family: str
    town_seed: int
    route_seed: int
    route_length_m: float = 300.0
    lateral_offset_m: float = 0.0  # +4 m is the opposite lane's centre
    heading_offset_rad: float = 0.0
    start_speed: float = 0.0
    world: DrivingWorld = field(default_factory=DrivingWorld)

    def __post_init__(self) -> None:
        values = (self.route_length_m, self.lateral_offset_m, self.heading_offset_rad, self.start_speed)
        if not np.all(np.isfinite(values)):
            raise ValueError(f"DrivingEpisode: offsets, speed and length must be finite, got {values}")
        if not self.route_length_m > 0 or self.start_speed < 0:
            raise ValueError("DrivingEpisode: route_length_m must be > 0 m and start_speed >= 0 m/s")

    @property
    def episode_id(self) -> str:
        return (f"driving-{self.town_family}{self.town_seed}-route{self.route_seed}"
                f"-lat{self.lateral_offset_m:+.2f}-yaw{self.heading_offset_rad:+.2f}")

    def town(self) -> Town:
        return cached_town(self.town_family, self.town_seed)

    def route(self) -> Route:
        return make_route(self.town(), self.route_seed, self.route_length_m)


# Which rule imposes a red light's stop line on the NLP (:meth:`DrivingEnvironment.active_stop_line`);
# the NLP parameters of driving data sets hold it, so it keys them.
STOP_LINE_REVISION = 1


@dataclass(frozen=True)
class DrivingEnvironmentConfig:
    sim_dt: float = 0.1  # s
    corridor_behind_m: float = 5.0  # the corridor polylines start this far behind the car
    corridor_margin_m: float = 10.0  # ... and reach this much beyond what the horizon can drive
    stop_line_lookahead_m: float = 60.0
    yellow_deceleration: float = 4.0  # m/s^2: at yellow, stop only if this suffices (else go on)
    blocked_time_s: float = 45.0  # slower than blocked_speed for this long: blocked
    blocked_speed: float = 0.1  # m/s
    route_deviation_m: float = 8.0  # farther than this from the route's lane centre: deviation
    raster: RasterSpec = DRIVING_RASTER


class DrivingEnvironment(CarEnvironment):
    """A :class:`DrivingEpisode` in the closed loop; tracks the car's arclength along the route."""

    def __init__(self, episode: DrivingEpisode, config: DrivingEnvironmentConfig = DrivingEnvironmentConfig()):
        if not config.sim_dt > 0:
            raise ValueError(f"DrivingEnvironmentConfig.sim_dt must be > 0 s, got {config.sim_dt!r}")
        self.episode = episode
        self.config = config
        self.world = episode.world
        self.sim_dt = config.sim_dt
        self.episode_id = episode.episode_id
        self.town = episode.town()
        self.route = episode.route()
        self.time_limit_s = self.route.length_m / (0.5 * self.world.speed_limit) + 60.0
        self._arclength = polyline_arclength(self.route.centreline)
        self._s, self._lateral = 0.0, 0.0
        self.start_arclength_m = 5.0  # where the car is spawned along the route

    # --- the route frame ---------------------------------------------------------------------
    def locate(self, state: np.ndarray) -> tuple[float, float]:
        """Arclength along the route and lateral offset (left +) of the car centre, searched near
        the last known arclength (routes may pass a road twice)."""
        lo = np.searchsorted(self._arclength, self._s - 10.0)
        hi = np.searchsorted(self._arclength, self._s + 40.0) + 1
        lo, hi = max(lo - 1, 0), min(hi + 1, len(self._arclength))
        s, lateral = project_on_polyline(state[None, :2], self.route.centreline[lo:hi])
        return float(s[0] + self._arclength[lo]), float(lateral[0])

    def initial_state(self) -> np.ndarray:
        e = self.episode
        self._s, self._lateral = self.start_arclength_m, e.lateral_offset_m
        return self.route.start_state(e.start_speed, e.lateral_offset_m, e.heading_offset_rad,
                                      at_m=self.start_arclength_m)

    def initial_control(self) -> np.ndarray:
        return np.zeros(2)

    def corridor(self, speed: float) -> tuple[np.ndarray, np.ndarray]:
        """Left and right lane boundaries around the car, ``n_segments`` equal segments each,
        reaching beyond what the horizon can drive from ``speed`` (m/s): full acceleration, capped
        by the speed limit. A corridor that ends inside the reachable set stalls IPOPT."""
        c, world = self.config, self.world
        horizon_s = world.horizon * world.dt
        reach = min(max(speed, 0.0) * horizon_s + 0.5 * world.acceleration_bounds[1] * horizon_s**2,
                    world.speed_limit * horizon_s)
        ahead = reach + c.corridor_margin_m
        centre = resample_polyline(self.route.centreline, self._s - c.corridor_behind_m,
                                   c.corridor_behind_m + ahead, world.n_segments + 1)
        half = self.town.config.lane_width_m / 2
        return offset_polyline(centre, half), offset_polyline(centre, -half)

    @property
    def arclength(self) -> float:
        """The car centre's arclength along the route (m), as of the last judged step."""
        return self._s

    def place_at(self, arclength: float) -> None:
        """Set where along the route the car is (m), e.g. to re-render a stored sample."""
        self._s = float(arclength)

    def frame(self, state: np.ndarray, time_s: float) -> TownFrame:
        """What a bird's-eye view of this environment shows at ``state`` and ``time_s`` (the car's
        arclength as last judged)."""
        vehicle = self.world.vehicle
        return TownFrame(self.town, self.route, self._s, float(time_s), np.asarray(state[:3], float),
                         (vehicle.length, vehicle.width))

    def active_stop_line(self, state: np.ndarray, time_s: float) -> np.ndarray | None:
        """The stop line the NLP gets: the next light's line when it is red and full braking still
        stops the car before crossing it as :meth:`judge` counts it (its front circle's centre),
        or yellow and ``yellow_deceleration`` stops its footprint before it (the expert's rule for
        going on at yellow). A line the car can no longer stop before is not imposed: the NLP would
        only be infeasible; running the red is counted by :meth:`judge`.

        At red the footprint's edge may already be over the line while its centre is not: the line
        stays imposed (a plan then starts infeasible, and standing is the least violation). Before
        STOP_LINE_REVISION 1 it was dropped from the edge on, and a learner creeping up to a red
        line at 0.3-0.5 m/s lost the line a footprint radius before the line and drove through."""
        light = self.next_light(time_s)
        if light is None:
            return None
        s_line, points, colour = light
        front = self._s + max(self.world.footprint.offsets)
        if colour == "red":
            room, braking = s_line - front, -self.world.acceleration_bounds[0]
        elif colour == "yellow":
            room, braking = s_line - front - self.world.footprint.radius, self.config.yellow_deceleration
        else:
            return None
        return points if room >= state[3] ** 2 / (2 * braking) else None

    def next_light(self, time_s: float) -> tuple[float, np.ndarray, str] | None:
        """(arclength, stop-line points, colour) of the first light ahead whose line the car's front
        circle centre has not passed, within ``stop_line_lookahead_m``."""
        s_front = self._s + max(self.world.footprint.offsets)
        for s_line, line in self.route.stop_lines:
            if s_front <= s_line <= s_front + self.config.stop_line_lookahead_m:
                return s_line, line.points, self.town.light_state(line.junction, line.axis, time_s)
        return None

    def instance(self, state, previous_control, time_s, observe=None):
        left, right = self.corridor(float(state[3]))
        measurement = self.measurement(state, previous_control)
        if observe is None:
            observation = Observation(measurement=measurement)
        else:
            raster = raster_of(observe, self.world)
            observation = Observation(bev_raster(self.frame(state, time_s), raster), measurement, raster.px_per_m,
                                      raster.ego_pixel[0])
        return self.world.instance(state, left, right, self.active_stop_line(state, time_s),
                                   self.world.speed_limit, previous_control=previous_control,
                                   observation=observation)

    def default_observation(self):
        raster = self.config.raster
        return self.world.observation_spec(raster.size_px, raster.px_per_m, raster.ego_pixel[0])

    def measurement(self, state: np.ndarray, previous_control: np.ndarray) -> np.ndarray:
        """The world's SDE measurement (see :meth:`DrivingWorld.measurement_of`)."""
        return self.world.measurement_of(state, previous_control, self.world.speed_limit)

    # --- the closed loop -------------------------------------------------------------------
    def saturate(self, control, previous_control):
        world = self.world
        return np.array([np.clip(control[0], *world.acceleration_bounds), np.clip(control[1], *world.steering_bounds)])

    def brake_control(self, state, previous_control):
        return np.array([self.world.acceleration_bounds[0], 0.0])

    def constraint_violation(self, state, progress_m=0.0):
        """How far (m) the worst footprint circle reaches over the lane corridor's boundaries
        (the NLP's ``lane_corridor`` rows, measured against the route's lane)."""
        footprint = self.world.footprint
        centres = footprint.centre_points(state)
        s = progress_m + self.start_arclength_m
        reach = max(abs(o) for o in footprint.offsets) + footprint.radius + 10.0
        lo = max(int(np.searchsorted(self._arclength, s - reach)) - 1, 0)
        hi = min(int(np.searchsorted(self._arclength, s + reach)) + 1, len(self._arclength))
        _, lateral = project_on_polyline(centres, self.route.centreline[lo:hi])
        half = self.town.config.lane_width_m / 2
        return float(max(0.0, np.max(np.abs(lateral) + footprint.radius - half)))

    def off_road(self, state: np.ndarray) -> bool:
        """A footprint circle's centre is off the road surface (a layout collision): farther than a
        lane width from every road centreline and outside every junction area (a disc of the
        junction radius plus half a lane, where the turns run)."""
        footprint = self.world.footprint
        centres = footprint.centre_points(state)
        config = self.town.config
        junction_reach = config.junction_radius_m + config.lane_width_m / 2
        near_junction = np.min(np.hypot(*(centres[:, None, :] - self.town.nodes[None]).transpose(2, 0, 1)), axis=1)
        centres = centres[near_junction > junction_reach]
        if centres.size == 0:
            return False
        limit = config.lane_width_m
        for polyline in self._nearby_roads(state):
            _, lateral = project_on_polyline(centres, polyline)
            centres = centres[np.abs(lateral) > limit]
            if centres.size == 0:
                return False
        return True

    def _nearby_roads(self, state: np.ndarray) -> list[np.ndarray]:
        reach = self.town.config.spacing_m
        return [road for (a, b), road in self.town.roads.items()
                if a < b and np.min(np.hypot(*(road - state[:2]).T)) < reach]

    def judge(self, previous_state, state, time_s):
        previous_s = self._s
        self._s, lateral = self.locate(state)
        self._lateral = lateral
        events: list[str] = []
        half = self.town.config.lane_width_m / 2
        if abs(lateral) > half:
            events.append("outside_lane")
            if half < lateral <= 3 * half:
                events.append("wrong_lane")
        front = max(self.world.footprint.offsets)
        for s_line, line in self.route.stop_lines:
            crossed = previous_s + front < s_line <= self._s + front
            if crossed and self.town.light_state(line.junction, line.axis, time_s) == "red":
                events.append("red_light")
        if self.off_road(state):
            events.append("collision_layout")
        return tuple(events), self._s - self.start_arclength_m  # progress from the spawn point

    def outcome(self, state, time_s, history: list[StepRecord]):
        if history and "collision_layout" in history[-1].events:
            return Outcome.COLLISION
        if self._s >= self.route.length_m - 3.0:
            return Outcome.GOAL
        if abs(self._lateral) > self.config.route_deviation_m:
            return Outcome.ROUTE_DEVIATION
        if time_s >= self.time_limit_s - 1e-9:
            return Outcome.TIMEOUT
        window = int(round(self.config.blocked_time_s / self.sim_dt))
        if len(history) >= window and all(step.state[3] < self.config.blocked_speed for step in history[-window:]):
            return Outcome.BLOCKED
        return None

    def draw_top_down(self, ax) -> None:
        """The route's lane: its boundaries (black) and centreline (dashed), and its stop lines."""
        half = self.town.config.lane_width_m / 2
        centre = self.route.centreline
        for side in (half, -half):
            boundary = offset_polyline(centre, side)
            ax.plot(boundary[:, 0], boundary[:, 1], color="black", lw=1.0)
        ax.plot(centre[:, 0], centre[:, 1], color="0.6", ls="--", lw=0.6)
        for _, line in self.route.stop_lines:
            ax.plot(line.points[:, 0], line.points[:, 1], color="tab:red", lw=2.0)

    def info(self):
        # The length the metrics complete: from the spawn point to the end.
        return {"route_length_m": self.route.length_m - self.start_arclength_m, "planner_dt_s": self.world.dt,
                "town": f"{self.town.family}{self.town.seed}"}
