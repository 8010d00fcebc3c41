"""Where and how a closed-loop episode failed: one label per episode, a pure function of its record.

Outcome counts say *that* a learned planner fails; the circumstance says where, which is what
points at the cause: a robot that circles its goal lacks its own speed, a car that stands still
after a red light has not learned to start again, a car that leaves its lane in curves turns too
late. The labels, in the order they are checked:

robot: ``goal``, ``obstacle_contact``, ``stalled_at_start`` (never moved 1 m), ``circling_near_goal``
(blocked or out of time within 5 m of the goal while still moving), ``stalled_near_obstacle`` /
``stalled_in_the_open`` (standing still, closer / farther than 1 m to an obstacle's surface),
``wandering`` (out of time, moving, far from the goal), ``planner_error``.

driving: ``goal``, ``left_lane_in_curve`` / ``left_lane_on_straight`` (off the road or too far
from the lane; a curve is a heading change of more than 0.2 rad over the 20 m of route around the
place), ``stalled_at_start`` (never made 5 m), ``stalled_at_stop_line`` (standing still within 20 m
before a stop line), ``stalled_en_route``, ``too_slow`` (out of time while moving),
``planner_error``.
"""

from __future__ import annotations

import numpy as np

from .environment import EpisodeRecord, Outcome
from .geometry import polyline_arclength, resample_polyline

STANDSTILL_SPEED = 0.1  # m/s: slower than this counts as standing still
CURVE_HEADING_CHANGE = 0.2  # rad over CURVE_WINDOW_M of route
CURVE_WINDOW_M = 20.0
STOP_LINE_REACH_M = 20.0  # a car standing this close before a stop line waits at it
NEAR_GOAL_M = 5.0
NEAR_OBSTACLE_M = 1.0


def _speeds(record: EpisodeRecord) -> np.ndarray:
    """Speed (m/s) over each step from the executed positions (both worlds)."""
    positions = np.vstack([np.array([s.state[:2] for s in record.steps]).reshape(-1, 2), record.final_state[None, :2]])
    return np.hypot(*np.diff(positions, axis=0).T) / record.sim_dt


def _standstill_start(speeds: np.ndarray) -> int:
    """Index of the step from which the vehicle stood still until the end (len if it moved last)."""
    moving = np.flatnonzero(speeds >= STANDSTILL_SPEED)
    return 0 if moving.size == 0 else int(moving[-1]) + 1


def robot_failure(record: EpisodeRecord, goal: np.ndarray, obstacles: np.ndarray, robot_radius: float) -> str:
    """The circumstance of a robot episode (see the module docstring)."""
    if record.outcome is Outcome.GOAL:
        return "goal"
    if record.outcome is Outcome.PLANNER_ERROR:
        return "planner_error"
    if record.outcome is Outcome.COLLISION:
        return "obstacle_contact"
    states = np.array([s.state for s in record.steps]).reshape(-1, 3)
    if not len(states) or np.max(np.hypot(*(states[:, :2] - states[0, :2]).T)) < 1.0:
        return "stalled_at_start"
    speeds = _speeds(record)
    still = _standstill_start(speeds) < len(speeds) - 5  # standing still for the last steps
    goal_distance = float(np.hypot(*(record.final_state[:2] - goal)))
    if not still:
        return "circling_near_goal" if goal_distance <= NEAR_GOAL_M else "wandering"
    obstacles = np.asarray(obstacles, float).reshape(-1, 3)
    surface = (np.hypot(*(obstacles[:, :2] - record.final_state[:2]).T) - obstacles[:, 2]).min() - robot_radius \
        if len(obstacles) else np.inf
    return "stalled_near_obstacle" if surface <= NEAR_OBSTACLE_M else "stalled_in_the_open"


def _route_heading_change(centreline: np.ndarray, s: float) -> float:
    """Absolute heading change (rad) of the route over CURVE_WINDOW_M centred on arclength s."""
    start = max(s - CURVE_WINDOW_M / 2, 0.0)
    points = resample_polyline(centreline, start, CURVE_WINDOW_M, 9)
    heading = np.unwrap(np.arctan2(*np.diff(points, axis=0)[:, ::-1].T))
    return float(abs(heading[-1] - heading[0])) if len(heading) > 1 else 0.0


def driving_failure(record: EpisodeRecord, centreline: np.ndarray, stop_line_arclengths: np.ndarray,
                    start_arclength_m: float) -> str:
    """The circumstance of a driving episode (see the module docstring). Arclengths in m along the
    route's centreline; ``progress_m`` of the steps counts from ``start_arclength_m``."""
    if record.outcome is Outcome.GOAL:
        return "goal"
    if record.outcome is Outcome.PLANNER_ERROR:
        return "planner_error"
    progress = np.array([s.progress_m for s in record.steps] or [0.0])
    s_end = float(progress[-1]) + start_arclength_m
    if record.outcome in (Outcome.COLLISION, Outcome.ROUTE_DEVIATION):
        s_end = min(s_end, float(polyline_arclength(centreline)[-1]))
        curve = _route_heading_change(centreline, s_end) > CURVE_HEADING_CHANGE
        return "left_lane_in_curve" if curve else "left_lane_on_straight"
    speeds = _speeds(record)
    if float(progress.max()) < 5.0:
        return "stalled_at_start"
    first_still = _standstill_start(speeds)
    if first_still >= len(speeds) - 5:
        return "too_slow"
    s_still = float(progress[min(first_still, len(progress) - 1)]) + start_arclength_m
    ahead = np.asarray(stop_line_arclengths, float) - s_still
    if np.any((ahead >= -2.0) & (ahead <= STOP_LINE_REACH_M)):
        return "stalled_at_stop_line"
    return "stalled_en_route"
