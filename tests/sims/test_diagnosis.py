"""Failure circumstances of closed-loop episodes, on hand-made records with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from sims.diagnosis import driving_failure, robot_failure
from sims.environment import EpisodeRecord, Outcome, StepRecord

DT = 0.1


def _record(states: np.ndarray, outcome: Outcome, progress: np.ndarray | None = None) -> EpisodeRecord:
    progress = np.zeros(len(states)) if progress is None else progress
    steps = tuple(StepRecord(time_s=i * DT, state=s, control=np.zeros(2), progress_m=float(p))
                  for i, (s, p) in enumerate(zip(states[:-1], progress[:-1])))
    return EpisodeRecord("test", "e", outcome, steps, states[-1], DT)


def _line(start: np.ndarray, velocity: np.ndarray, n: int, n_x: int) -> np.ndarray:
    xy = start + np.outer(np.arange(n) * DT, velocity)
    return np.hstack([xy, np.zeros((n, n_x - 2))])


GOAL, OBSTACLES = np.array([20.0, 0.0]), np.array([[10.0, 5.0, 1.0]])


def _orbit(centre: np.ndarray, radius: float, n: int) -> np.ndarray:
    angle = np.arange(n) * DT * 0.6
    return np.stack([centre[0] + radius * np.cos(angle), centre[1] + radius * np.sin(angle), angle], axis=1)


@pytest.mark.parametrize("states, outcome, expected", [
    (_line(np.zeros(2), np.array([1.0, 0.0]), 200, 3), Outcome.GOAL, "goal"),
    (_line(np.zeros(2), np.array([1.0, 0.0]), 50, 3), Outcome.COLLISION, "obstacle_contact"),
    (_line(np.zeros(2), np.zeros(2), 300, 3), Outcome.BLOCKED, "stalled_at_start"),
    (_orbit(GOAL, 2.5, 600), Outcome.BLOCKED, "circling_near_goal"),
    (_orbit(np.array([0.0, -10.0]), 2.5, 600), Outcome.TIMEOUT, "wandering"),
    (np.vstack([_line(np.zeros(2), np.array([1.0, 0.0]), 80, 3), np.tile([7.9, 0.0, 0.0], (200, 1))]),
     Outcome.BLOCKED, "stalled_in_the_open"),
    (np.vstack([_line(np.array([2.0, 4.0]), np.array([1.0, 0.0]), 60, 3), np.tile([7.9, 4.0, 0.0], (200, 1))]),
     Outcome.BLOCKED, "stalled_near_obstacle"),
    (_line(np.zeros(2), np.zeros(2), 3, 3), Outcome.PLANNER_ERROR, "planner_error"),
])
def test_robot_circumstances(states, outcome, expected):
    assert robot_failure(_record(states, outcome), GOAL, OBSTACLES, robot_radius=1.0) == expected


STRAIGHT_THEN_CURVE = np.vstack([np.stack([np.linspace(0, 100, 101), np.zeros(101)], axis=1),
                                 [[100 + 20 * np.sin(a), 20 - 20 * np.cos(a)] for a in np.linspace(0.05, np.pi / 2, 40)]])


def _drive(speeds: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """States along the straight x axis with these speeds (m/s), and the progress from s = 5 m."""
    x = 5.0 + np.concatenate([[0.0], np.cumsum(speeds * DT)])
    return np.stack([x, np.zeros_like(x), np.zeros_like(x), np.append(speeds, speeds[-1])], axis=1), x - 5.0


@pytest.mark.parametrize("speeds, outcome, stop_lines, expected", [
    (np.full(100, 0.0), Outcome.BLOCKED, [], "stalled_at_start"),
    (np.concatenate([np.full(50, 5.0), np.zeros(300)]), Outcome.BLOCKED, [40.0], "stalled_at_stop_line"),
    (np.concatenate([np.full(50, 5.0), np.zeros(300)]), Outcome.BLOCKED, [80.0], "stalled_en_route"),
    (np.full(300, 1.0), Outcome.TIMEOUT, [], "too_slow"),
    (np.full(60, 5.0), Outcome.COLLISION, [], "left_lane_on_straight"),
    (np.full(200, 5.5), Outcome.ROUTE_DEVIATION, [], "left_lane_in_curve"),
    (np.full(300, 5.0), Outcome.GOAL, [], "goal"),
])
def test_driving_circumstances(speeds, outcome, stop_lines, expected):
    states, progress = _drive(speeds)
    record = _record(states, outcome, progress)
    assert driving_failure(record, STRAIGHT_THEN_CURVE, np.array(stop_lines), start_arclength_m=5.0) == expected
