"""Mobile-robot world (paper MRE): seeded episodes, per-step NLP parameters, measurements."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from dcil_opt import Observation, ProblemInstance, RobotWorld
from dcil_opt.worlds.robot import measurement_of

from .environment import Environment, Outcome, raster_of
from .geometry import to_local, wrap_angle
from .raster import RasterSpec, occupancy_raster


@dataclass(frozen=True)
class RobotEpisodeConfig:
    """How random robot episodes are drawn (lengths in m, times in s)."""

    arena_size: float = 30.0  # side of the square arena
    n_obstacles: tuple[int, int] = (6, 12)  # inclusive range
    obstacle_radius: tuple[float, float] = (0.1, 3.0)  # paper: r in [0.1, 3] m
    goal_radius: float = 1.0  # the goal region is a disc
    start_goal_distance: tuple[float, float] = (12.0, 25.0)
    free_space: float = 1.0  # extra clear distance around start and goal beyond the safety distance
    time_limit_s: float = 90.0

    def __post_init__(self) -> None:
        low, high = self.n_obstacles
        if isinstance(low, bool) or not isinstance(low, int) or low < 0 or high < low:
            raise ValueError(f"RobotEpisodeConfig.n_obstacles must be 0 <= low <= high, got {self.n_obstacles}")
        r_low, r_high = self.obstacle_radius
        if not (0 < r_low <= r_high):
            raise ValueError(f"RobotEpisodeConfig.obstacle_radius must be 0 < low <= high m, got {self.obstacle_radius}")
        d_low, d_high = self.start_goal_distance
        if not (0 < d_low <= d_high < self.arena_size * math.sqrt(2)):
            raise ValueError(f"RobotEpisodeConfig.start_goal_distance {self.start_goal_distance} does not fit the arena")
        for name in ("arena_size", "goal_radius", "time_limit_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"RobotEpisodeConfig.{name} must be > 0, got {getattr(self, name)!r}")


@dataclass(frozen=True)
class RobotEpisode:
    """One task: start pose, goal disc and circular obstacles ``[x, y, r]`` (m)."""

    seed: int
    start: np.ndarray
    goal: np.ndarray
    goal_radius: float
    obstacles: np.ndarray
    time_limit_s: float
    world: RobotWorld = field(default_factory=RobotWorld)

    def __post_init__(self) -> None:
        start = np.asarray(self.start, float)
        if start.shape != (3,) or not np.all(np.isfinite(start)):
            raise ValueError(f"RobotEpisode.start must be 3 finite numbers [x, y, phi], got {self.start!r}")
        obstacles = np.asarray(self.obstacles, float).reshape(-1, 3)
        if not np.all(np.isfinite(obstacles)) or np.any(obstacles[:, 2] <= 0):
            raise ValueError("RobotEpisode.obstacles must be finite [x, y, r] rows with r > 0")

    def safety_distance(self) -> np.ndarray:
        """Centre distance (m) the robot must keep from each obstacle (the NLP's clearance)."""
        return self.world.robot_radius + self.obstacles[:, 2] + self.world.obstacle_margin


def generate_robot_episode(seed: int, config: RobotEpisodeConfig = RobotEpisodeConfig(),
                           world: RobotWorld = RobotWorld()) -> RobotEpisode:
    """A seeded random episode; obstacles keep clear of the start and the goal region."""
    rng = np.random.default_rng(seed)
    size = config.arena_size
    while True:
        start_xy = rng.uniform(0.1 * size, 0.9 * size, 2)
        bearing = rng.uniform(-np.pi, np.pi)
        distance = rng.uniform(*config.start_goal_distance)
        goal = start_xy + distance * np.array([np.cos(bearing), np.sin(bearing)])
        if np.all((goal > 0.05 * size) & (goal < 0.95 * size)):
            break
    heading = wrap_angle(bearing + rng.uniform(-np.pi / 2, np.pi / 2))
    keep_clear = world.robot_radius + world.obstacle_margin + config.free_space
    obstacles = []
    target = int(rng.integers(config.n_obstacles[0], config.n_obstacles[1] + 1))
    for _ in range(200 * max(target, 1)):
        if len(obstacles) == target:
            break
        centre = rng.uniform(0.0, size, 2)
        radius = rng.uniform(*config.obstacle_radius)
        if np.hypot(*(centre - start_xy)) < radius + keep_clear:
            continue
        if np.hypot(*(centre - goal)) < radius + keep_clear + config.goal_radius:
            continue
        if any(np.hypot(*(centre - o[:2])) < radius + o[2] for o in obstacles):
            continue  # no overlapping obstacles
        obstacles.append([*centre, radius])
    return RobotEpisode(seed, np.array([*start_xy, heading]), goal, config.goal_radius,
                        np.array(obstacles, float).reshape(-1, 3), config.time_limit_s, world)


def closest_front_obstacles(obstacles: np.ndarray, pose: np.ndarray, count: int) -> np.ndarray:
    """The ``count`` obstacles with the nearest surface in the robot's front half-plane (paper)."""
    if obstacles.size == 0:
        return obstacles.reshape(0, 3)
    local = to_local(obstacles[:, :2], pose)
    surface = np.hypot(local[:, 0], local[:, 1]) - obstacles[:, 2]
    # An obstacle counts as in front when any part of it is: its centre is ahead of -r.
    in_front = local[:, 0] >= -obstacles[:, 2]
    order = np.argsort(np.where(in_front, surface, np.inf), kind="stable")
    chosen = [i for i in order[:count] if in_front[i]]
    return obstacles[chosen]


def robot_measurement(state: np.ndarray, control: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """Paper MRE measurement [v (m/s), omega (rad/s), d_goal (m), theta_goal (rad, in the robot frame)]."""
    return measurement_of(np.asarray(state, float), np.asarray(control, float), np.asarray(goal, float))


def robot_instance(episode: RobotEpisode, state: np.ndarray, previous_control: np.ndarray,
                   reference_states: np.ndarray | None = None, image: np.ndarray | None = None,
                   raster: RasterSpec | None = None) -> ProblemInstance:
    """The planning step at ``state``: closest front obstacles, goal, measurement (and ``image``,
    drawn at ``raster``)."""
    world = episode.world
    obstacles = closest_front_obstacles(episode.obstacles, state, world.n_obstacles)
    observation = Observation(image, robot_measurement(state, previous_control, episode.goal),
                              None if raster is None else raster.px_per_m, None if raster is None else raster.ego_pixel[0])
    return world.instance(state, episode.goal, obstacles, previous_control, reference_states, observation)


@dataclass(frozen=True)
class RobotEnvironmentConfig:
    sim_dt: float = 0.1  # s, replanning period
    blocked_time_s: float = 20.0  # moved less than blocked_distance_m in this long: blocked
    blocked_distance_m: float = 0.5
    raster: RasterSpec = field(default_factory=RasterSpec)


class RobotEnvironment(Environment):
    """A :class:`RobotEpisode` in the closed loop."""

    def __init__(self, episode: RobotEpisode, config: RobotEnvironmentConfig = RobotEnvironmentConfig()):
        if not config.sim_dt > 0:
            raise ValueError(f"RobotEnvironmentConfig.sim_dt must be > 0 s, got {config.sim_dt!r}")
        self.episode = episode
        self.config = config
        self.world = episode.world
        self.sim_dt = config.sim_dt
        self.episode_id = f"robot-{episode.seed}"
        self._start_distance = float(np.hypot(*(episode.start[:2] - episode.goal)))

    def initial_state(self) -> np.ndarray:
        return np.asarray(self.episode.start, float).copy()

    def initial_control(self) -> np.ndarray:
        return np.zeros(2)

    def instance(self, state, previous_control, time_s, observe=None):
        if observe is None:
            return robot_instance(self.episode, state, previous_control)
        raster = raster_of(observe, self.world)
        image = occupancy_raster(self.episode.obstacles, state, raster)  # every obstacle, not only the NLP's
        return robot_instance(self.episode, state, previous_control, image=image, raster=raster)

    def default_observation(self):
        raster = self.config.raster
        return self.world.observation_spec(raster.size_px, raster.px_per_m, raster.ego_pixel[0])

    def saturate(self, control, previous_control):
        # Actuators honour the bounds and the rate limits over one simulator step; the NLP's k = 0
        # rate row is written over the planner's dt, so without this a plan replanned every
        # sim_dt could change v three times faster than the robot allows.
        world, dt = self.world, self.sim_dt
        low = np.array([world.speed_bounds[0], world.yaw_rate_bounds[0]])
        high = np.array([world.speed_bounds[1], world.yaw_rate_bounds[1]])
        rate_low = np.array([world.acceleration_bounds[0], world.yaw_acceleration_bounds[0]]) * dt
        rate_high = np.array([world.acceleration_bounds[1], world.yaw_acceleration_bounds[1]]) * dt
        limited = np.clip(control, previous_control + rate_low, previous_control + rate_high)
        return np.clip(limited, low, high)

    def contact(self, state: np.ndarray) -> bool:
        """The robot's disc touches an obstacle (the margin of the NLP is not part of it)."""
        obstacles = self.episode.obstacles
        if obstacles.size == 0:
            return False
        distance = np.hypot(obstacles[:, 0] - state[0], obstacles[:, 1] - state[1])
        return bool(np.any(distance < self.world.robot_radius + obstacles[:, 2]))

    def constraint_violation(self, state, progress_m=0.0):
        """Depth (m) of the robot inside the nearest safety distance r_robot + r_j + margin."""
        obstacles = self.episode.obstacles
        if obstacles.size == 0:
            return 0.0
        distance = np.hypot(obstacles[:, 0] - state[0], obstacles[:, 1] - state[1])
        return float(max(0.0, np.max(self.episode.safety_distance() - distance)))

    def goal_distance(self, state: np.ndarray) -> float:
        return float(np.hypot(*(state[:2] - self.episode.goal)))

    def judge(self, previous_state, state, time_s):
        events = ("collision",) if self.contact(state) else ()
        return events, self._start_distance - self.goal_distance(state)

    def outcome(self, state, time_s, history):
        if history and "collision" in history[-1].events:
            return Outcome.COLLISION
        if self.goal_distance(state) <= self.episode.goal_radius:
            return Outcome.GOAL
        if time_s >= self.episode.time_limit_s - 1e-9:
            return Outcome.TIMEOUT
        window = int(round(self.config.blocked_time_s / self.sim_dt))
        if len(history) > window:
            moved = float(np.hypot(*(state[:2] - history[-window].state[:2])))
            if moved < self.config.blocked_distance_m:
                return Outcome.BLOCKED
        return None

    def info(self):
        return {"goal_distance_m": self._start_distance, "planner_dt_s": self.world.dt}

    def draw_top_down(self, ax) -> None:
        """Obstacles (grey) with their safety margin (dashed) and the goal disc (green)."""
        from matplotlib.patches import Circle

        for (x, y, radius), safety in zip(self.episode.obstacles, self.episode.safety_distance()):
            ax.add_patch(Circle((x, y), radius, color="0.55"))
            ax.add_patch(Circle((x, y), safety - self.world.robot_radius, fill=False, ls="--", color="0.55", lw=0.6))
        ax.add_patch(Circle(self.episode.goal, self.episode.goal_radius, color="tab:green", alpha=0.4))
