"""Parking world: seeded lots (a bay between parked cars, a wall behind it, pillars), the closed
loop of one episode, and a pure-pursuit expert that drives a smooth path into the bay."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from dcil_opt import NUMPY, Observation, ProblemInstance
from dcil_opt.worlds.parking import ParkingWorld, box_signed_distance, inside_boxes, measurement_of

from .environment import CarEnvironment, Outcome, raster_of
from .geometry import polyline_arclength, resample_polyline, to_world, wrap_angle
from .raster import RasterSpec
from .simulator import Decision

BAY_WIDTH_M = 3.2  # between the neighbours' sides
NEIGHBOUR_HALF_SIZE_M = (2.2, 0.9)  # parked cars, along and across the bay
WALL_GAP_M = 1.2  # from the parked car's front to the wall
WALL_HALF_THICKNESS_M = 0.3
ENTRANCE_M = 7.0  # the expert's path ends straight along the bay's axis for this long


@dataclass(frozen=True)
class ParkingEpisodeConfig:
    """How random lots are drawn (lengths in m, angles in rad, times in s)."""

    start_distance: tuple[float, float] = (10.0, 16.0)  # ahead of the bay, along its axis
    start_lateral: float = 3.0  # at most this far off the bay's axis
    start_heading: float = 0.4  # at most this far from the bay's heading
    n_pillars: tuple[int, int] = (0, 2)
    pillar_half_size: tuple[float, float] = (0.3, 0.8)
    missing_neighbour_probability: float = 0.3  # a side of the bay without a parked car
    time_limit_s: float = 30.0

    def __post_init__(self) -> None:
        low, high = self.start_distance
        if not ENTRANCE_M + 2.0 <= low <= high:
            raise ValueError(f"ParkingEpisodeConfig.start_distance must be {ENTRANCE_M + 2.0} <= low <= high m, got {self.start_distance}")
        if not (0 <= self.n_pillars[0] <= self.n_pillars[1]):
            raise ValueError(f"ParkingEpisodeConfig.n_pillars must be 0 <= low <= high, got {self.n_pillars}")
        if not self.time_limit_s > 0:
            raise ValueError(f"ParkingEpisodeConfig.time_limit_s must be > 0 s, got {self.time_limit_s!r}")


@dataclass(frozen=True)
class ParkingEpisode:
    """One task: start pose, the bay's pose (the goal), boxes ``[x, y, half_x, half_y]`` (m) and
    the expert's path into the bay."""

    seed: int
    start: np.ndarray  # [x, y, psi]
    goal: np.ndarray  # [x, y, psi]
    boxes: np.ndarray
    path: np.ndarray  # (n, 2), from the start to the goal
    time_limit_s: float
    world: ParkingWorld = field(default_factory=ParkingWorld)


def _aligned_box(centre: np.ndarray, along: float, across: float, heading: float) -> list[float]:
    """A box of half-sizes ``along`` / ``across`` a bay whose heading is a multiple of pi/2."""
    turned = abs(np.sin(heading)) > 0.5
    return [*centre, across if turned else along, along if turned else across]


def _bezier(points: np.ndarray, n: int) -> np.ndarray:
    t = np.linspace(0.0, 1.0, n)[:, None]
    p0, p1, p2, p3 = points
    return (1 - t) ** 3 * p0 + 3 * (1 - t) ** 2 * t * p1 + 3 * (1 - t) * t**2 * p2 + t**3 * p3


def generate_parking_episode(seed: int, config: ParkingEpisodeConfig = ParkingEpisodeConfig(),
                             world: ParkingWorld = ParkingWorld()) -> ParkingEpisode:
    """A seeded lot: the bay faces one of the four axes; pillars keep clear of the expert's path."""
    rng = np.random.default_rng(seed)
    heading = float(rng.integers(4)) * np.pi / 2
    forward, left = np.array([np.cos(heading), np.sin(heading)]), np.array([-np.sin(heading), np.cos(heading)])
    goal_xy = rng.uniform(0.0, 20.0, 2)
    along, across = NEIGHBOUR_HALF_SIZE_M
    boxes = [_aligned_box(goal_xy + side * (BAY_WIDTH_M / 2 + across) * left, along, across, heading)
             for side in (-1, 1) if rng.uniform() >= config.missing_neighbour_probability]
    wall_centre = goal_xy + (world.vehicle.length / 2 + WALL_GAP_M + WALL_HALF_THICKNESS_M) * forward
    boxes.append(_aligned_box(wall_centre, WALL_HALF_THICKNESS_M, 2 * BAY_WIDTH_M, heading))
    distance = rng.uniform(*config.start_distance)
    start_xy = goal_xy - distance * forward + rng.uniform(-1, 1) * config.start_lateral * left
    start_heading = heading + rng.uniform(-1, 1) * config.start_heading
    entrance = goal_xy - ENTRANCE_M * forward
    reach = 0.4 * float(np.hypot(*(entrance - start_xy)))
    curve = _bezier(np.array([start_xy, start_xy + reach * np.array([np.cos(start_heading), np.sin(start_heading)]),
                              entrance - reach * forward, entrance]), 40)
    path = np.vstack([curve, entrance + np.linspace(0.0, ENTRANCE_M, 15)[1:, None] * forward])
    footprint = world.footprint  # pillars keep the whole car clear (its farthest circle) by 0.5 m more
    clearance = max(abs(o) for o in footprint.offsets) + footprint.radius + world.obstacle_margin + 0.5
    wanted, pillars = int(rng.integers(config.n_pillars[0], config.n_pillars[1] + 1)), []
    for _ in range(50 * wanted):
        if len(pillars) == wanted:
            break
        centre = goal_xy + rng.uniform(-16.0, -3.0) * forward + rng.uniform(-8.0, 8.0) * left
        pillar = np.array([*centre, *rng.uniform(*config.pillar_half_size, 2)])
        if np.min(box_signed_distance(path[:, 0], path[:, 1], pillar, NUMPY)) > clearance:
            pillars.append(pillar)
    boxes.extend(pillars)
    return ParkingEpisode(seed, np.array([*start_xy, start_heading]), np.array([*goal_xy, heading]),
                          np.array(boxes, float).reshape(-1, 4), path, config.time_limit_s, world)


def parking_instance(episode: ParkingEpisode, state: np.ndarray, previous_control: np.ndarray,
                     image: np.ndarray | None = None, raster: RasterSpec | None = None) -> ProblemInstance:
    """The planning step at ``state``: the ``n_obstacles`` boxes nearest to the car, the bay, the
    measurement (and ``image``, drawn at ``raster``)."""
    world = episode.world
    nearest = np.argsort(box_signed_distance(state[0], state[1], episode.boxes, NUMPY), kind="stable")
    observation = Observation(image, measurement_of(np.asarray(state, float), episode.goal),
                              None if raster is None else raster.px_per_m, None if raster is None else raster.ego_pixel[0])
    return world.instance(state, episode.goal, episode.boxes[nearest[:world.n_obstacles]], previous_control,
                          observation=observation)


def boxes_raster(boxes: np.ndarray, pose: np.ndarray, spec: RasterSpec) -> np.ndarray:
    """Binary ``(1, size, size)`` float32 image: 1 where a pixel centre lies inside a box."""
    return inside_boxes(to_world(spec.pixel_centres(), pose), boxes)[None].astype(np.float32)


@dataclass(frozen=True)
class ParkingEnvironmentConfig:
    sim_dt: float = 0.1  # s, replanning period
    parked_distance_m: float = 0.4  # the car's centre this close to the bay's,
    parked_heading_rad: float = 0.15  # ... its heading this close to the bay's,
    parked_speed: float = 0.2  # ... and this slow (m/s): parked
    blocked_time_s: float = 10.0  # moved less than blocked_distance_m in this long: blocked
    blocked_distance_m: float = 0.3
    raster: RasterSpec = field(default_factory=lambda: RasterSpec(size_px=64, px_per_m=4.0))


class ParkingEnvironment(CarEnvironment):
    """A :class:`ParkingEpisode` in the closed loop."""

    def __init__(self, episode: ParkingEpisode, config: ParkingEnvironmentConfig = ParkingEnvironmentConfig()):
        if not config.sim_dt > 0:
            raise ValueError(f"ParkingEnvironmentConfig.sim_dt must be > 0 s, got {config.sim_dt!r}")
        self.episode, self.config, self.world = episode, config, episode.world
        self.sim_dt = config.sim_dt
        self.episode_id = f"parking-{episode.seed}"
        self._start_distance = self.goal_distance(episode.start)

    def initial_state(self) -> np.ndarray:
        return np.array([*self.episode.start, 0.0])

    def initial_control(self) -> np.ndarray:
        return np.zeros(2)

    def instance(self, state, previous_control, time_s, observe=None):
        if observe is None:
            return parking_instance(self.episode, state, previous_control)
        raster = raster_of(observe, self.world)
        image = boxes_raster(self.episode.boxes, state, raster)  # every box, not only the NLP's
        return parking_instance(self.episode, state, previous_control, image, raster)

    def default_observation(self):
        raster = self.config.raster
        return self.world.observation_spec(raster.size_px, raster.px_per_m, raster.ego_pixel[0])

    def saturate(self, control, previous_control):
        world, dt = self.world, self.sim_dt
        rate_low = np.array([world.acceleration_rate_bounds[0], world.steering_rate_bounds[0]]) * dt
        rate_high = np.array([world.acceleration_rate_bounds[1], world.steering_rate_bounds[1]]) * dt
        limited = np.clip(control, previous_control + rate_low, previous_control + rate_high)
        return np.clip(limited, [world.acceleration_bounds[0], world.steering_bounds[0]],
                       [world.acceleration_bounds[1], world.steering_bounds[1]])

    def brake_control(self, state, previous_control):
        return np.array([self.world.acceleration_bounds[0], previous_control[1]])

    def clearance(self, state: np.ndarray) -> float:
        """The smallest signed distance (m) of a footprint circle's centre to a box, less its radius."""
        centres = self.world.footprint.centre_points(state)
        if self.episode.boxes.size == 0:
            return np.inf
        distance = box_signed_distance(centres[:, None, 0], centres[:, None, 1], self.episode.boxes, NUMPY)
        return float(np.min(distance)) - self.world.footprint.radius

    def constraint_violation(self, state, progress_m=0.0):
        """Depth (m) of the worst footprint circle inside a box's margin (the NLP's ``boxes`` rows)."""
        return max(0.0, self.world.obstacle_margin - self.clearance(state))

    def goal_distance(self, state: np.ndarray) -> float:
        return float(np.hypot(*(np.asarray(state[:2]) - self.episode.goal[:2])))

    def parked(self, state: np.ndarray) -> bool:
        c = self.config
        return (self.goal_distance(state) <= c.parked_distance_m and abs(state[3]) <= c.parked_speed
                and abs(wrap_angle(state[2] - self.episode.goal[2])) <= c.parked_heading_rad)

    def judge(self, previous_state, state, time_s):
        events = ("collision",) if self.clearance(state) < 0.0 else ()
        return events, self._start_distance - self.goal_distance(state)

    def outcome(self, state, time_s, history):
        if history and "collision" in history[-1].events:
            return Outcome.COLLISION
        if self.parked(state):
            return Outcome.GOAL
        if time_s >= self.episode.time_limit_s - 1e-9:
            return Outcome.TIMEOUT
        window = int(round(self.config.blocked_time_s / self.sim_dt))
        if len(history) > window and np.hypot(*(state[:2] - history[-window].state[:2])) < self.config.blocked_distance_m:
            return Outcome.BLOCKED
        return None

    def info(self):
        return {"goal_distance_m": self._start_distance, "planner_dt_s": self.world.dt}

    def draw_top_down(self, ax) -> None:
        """Boxes (grey) and the bay (green outline)."""
        from matplotlib.patches import Rectangle

        for x, y, hx, hy in self.episode.boxes:
            ax.add_patch(Rectangle((x - hx, y - hy), 2 * hx, 2 * hy, color="0.55"))
        gx, gy, _ = self.episode.goal
        ax.plot(*self.episode.path.T, color="tab:green", lw=0.6, ls=":")
        ax.plot(gx, gy, marker="+", color="tab:green")


@dataclass(frozen=True)
class ParkingExpertConfig:
    cruise_speed: float = 1.6  # m/s, below the NLP's speed bound
    stop_deceleration: float = 0.8  # m/s^2, the speed profile's braking towards the bay's end
    speed_gain: float = 1.5  # 1/s
    lookahead_min_m: float = 2.0
    lookahead_time_s: float = 0.5


class ParkingExpert:
    """Pure pursuit along the episode's path into the bay, at a speed that comes to rest at its end
    (a :class:`~sims.simulator.Controller` for :class:`ParkingEnvironment`)."""

    name = "parking_expert"

    def __init__(self, config: ParkingExpertConfig = ParkingExpertConfig()):
        self.config = config
        self._s = 0.0

    def reset(self, env: ParkingEnvironment) -> None:
        self._s = 0.0

    def act(self, env: ParkingEnvironment, state, previous_control, time_s) -> Decision:
        c, world, path = self.config, env.world, env.episode.path
        arclength = polyline_arclength(path)
        window = (arclength >= self._s - 1.0) & (arclength <= self._s + 4.0)
        nearest = np.flatnonzero(window)[np.argmin(np.hypot(*(path[window] - state[:2]).T))]
        self._s = max(self._s, float(arclength[nearest]))
        v = max(float(state[3]), 0.0)
        lookahead = c.lookahead_min_m + c.lookahead_time_s * v
        remaining = float(arclength[-1]) - self._s
        target = resample_polyline(path, self._s + lookahead, 0.0, 1)[0]  # past the end: along the bay's axis
        alpha = wrap_angle(np.arctan2(target[1] - state[1], target[0] - state[0]) - state[2])
        wheelbase = world.vehicle.front_axle_to_centre + world.vehicle.rear_axle_to_centre
        steering = float(np.arctan2(2.0 * wheelbase * np.sin(alpha), lookahead))
        to_go = env.goal_distance(state) if remaining < 1.0 else remaining
        room = max(to_go - 0.05, 0.0)
        acceleration = c.speed_gain * (min(c.cruise_speed, np.sqrt(2.0 * c.stop_deceleration * room)) - v)
        if v > 0.05:  # brake hard enough to stop at the bay's centre whatever the gain
            acceleration = min(acceleration, -v * v / (2.0 * max(room, 0.02)) + c.stop_deceleration)
        return Decision(np.array([acceleration, steering]))
