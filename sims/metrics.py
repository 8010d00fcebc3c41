"""Closed-loop metrics: pure functions of recorded episodes (paper Tables I and II, docs/design.md §6)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from dcil_opt import RobotWorld

from .environment import EpisodeRecord, Outcome

KCV_TOLERANCE = 1e-4  # paper: a kinematic check fails when a bound is exceeded by more than this


@dataclass(frozen=True)
class KinematicViolations:
    """Kinematic constraint violations of the plans of an episode (paper KCV)."""

    count: int  # failed checks
    checks: int  # all checks: (v, omega, a, omega_dot) x H per plan

    @property
    def percent(self) -> float:
        return 100.0 * self.count / self.checks if self.checks else 0.0


def kinematic_violations(record: EpisodeRecord, world: RobotWorld = RobotWorld(),
                         tolerance: float = KCV_TOLERANCE) -> KinematicViolations:
    """Count plan steps whose v, omega, a or omega_dot leave their bounds by more than ``tolerance``.

    Rates use the planner's dt; the first one is taken against the control applied before the plan.
    """
    low = np.array([world.speed_bounds[0], world.yaw_rate_bounds[0],
                    world.acceleration_bounds[0], world.yaw_acceleration_bounds[0]])
    high = np.array([world.speed_bounds[1], world.yaw_rate_bounds[1],
                     world.acceleration_bounds[1], world.yaw_acceleration_bounds[1]])
    count = checks = 0
    previous = np.zeros(2)
    for step in record.steps:
        if step.plan_controls is not None:
            controls = np.asarray(step.plan_controls, float)
            rates = np.diff(np.vstack([previous, controls]), axis=0) / world.dt
            values = np.hstack([controls, rates])
            count += int(np.sum((values > high + tolerance) | (values < low - tolerance)))
            checks += values.size
        previous = step.control
    return KinematicViolations(count, checks)


@dataclass(frozen=True)
class RobotEpisodeMetrics:
    goal_reached: bool
    collision: bool
    time_s: float  # episode duration
    kcv: KinematicViolations
    planner_failures: int  # steps whose plan failed (the failure policy applied)


def robot_episode_metrics(record: EpisodeRecord, world: RobotWorld = RobotWorld()) -> RobotEpisodeMetrics:
    return RobotEpisodeMetrics(
        goal_reached=record.outcome is Outcome.GOAL,
        collision=record.outcome is Outcome.COLLISION or any("collision" in s.events for s in record.steps),
        time_s=record.duration_s,
        kcv=kinematic_violations(record, world),
        planner_failures=sum(s.fallback is not None for s in record.steps),
    )


def robot_summary(records: Sequence[EpisodeRecord], expert_records: Sequence[EpisodeRecord],
                  world: RobotWorld = RobotWorld()) -> dict[str, float]:
    """Paper Table I: GRR (%), CR (%), Time (% of the expert's time, over the episodes that both
    the method and the expert finished at the goal), KCV (total count and % of checks)."""
    metrics = [robot_episode_metrics(r, world) for r in records]
    if not metrics:
        raise ValueError("robot_summary needs at least one episode")
    expert_time = {r.episode_id: r.duration_s for r in expert_records if r.outcome is Outcome.GOAL}
    ratios = [100.0 * m.time_s / expert_time[r.episode_id] for r, m in zip(records, metrics)
              if m.goal_reached and r.episode_id in expert_time]
    kcv_count = sum(m.kcv.count for m in metrics)
    kcv_checks = sum(m.kcv.checks for m in metrics)
    return {
        "episodes": float(len(metrics)),
        "grr_percent": 100.0 * np.mean([m.goal_reached for m in metrics]),
        "cr_percent": 100.0 * np.mean([m.collision for m in metrics]),
        "time_percent_of_expert": float(np.mean(ratios)) if ratios else float("nan"),
        "kcv_count": float(kcv_count),
        "kcv_percent": 100.0 * kcv_count / kcv_checks if kcv_checks else 0.0,
        "planner_failure_steps": float(sum(m.planner_failures for m in metrics)),
    }


# CARLA leaderboard / Roach infraction coefficients (docs/design.md §6).
PENALTY_COEFFICIENTS = {
    "collision_layout": 0.65,
    "collision_vehicle": 0.60,
    "collision_pedestrian": 0.50,
    "red_light": 0.70,
    "stop": 0.80,
}


def _occurrences(record: EpisodeRecord, event: str) -> int:
    """How often ``event`` starts (consecutive steps with it count once)."""
    count, active = 0, False
    for step in record.steps:
        present = event in step.events
        count += present and not active
        active = present
    return count


def _distance_with(record: EpisodeRecord, event: str | None) -> float:
    """Distance (m) driven during steps with ``event`` (all steps for None)."""
    states = [s.state for s in record.steps] + [record.final_state]
    total = 0.0
    for step, start, end in zip(record.steps, states[:-1], states[1:]):
        if event is None or event in step.events:
            total += float(np.hypot(*(np.asarray(end[:2]) - np.asarray(start[:2]))))
    return total


@dataclass(frozen=True)
class DrivingEpisodeMetrics:
    success: bool
    route_completion_percent: float
    infraction_penalty: float
    driving_score: float
    distance_km: float
    infractions: dict[str, int]  # collision_layout, red_light, blocked, route_deviation, outside_lane, wrong_lane
    outside_lane_m: float
    wrong_lane_m: float


def driving_episode_metrics(record: EpisodeRecord) -> DrivingEpisodeMetrics:
    """CARLA-leaderboard metrics of one route (Roach's formula)."""
    route_length = float(record.info["route_length_m"])
    progress = record.steps[-1].progress_m if record.steps else 0.0
    completion = 100.0 if record.outcome is Outcome.GOAL else 100.0 * min(max(progress, 0.0) / route_length, 1.0)
    distance = _distance_with(record, None)
    outside = _distance_with(record, "outside_lane")
    infractions = {event: _occurrences(record, event)
                   for event in ("collision_layout", "red_light", "outside_lane", "wrong_lane")}
    infractions["blocked"] = int(record.outcome is Outcome.BLOCKED)
    infractions["route_deviation"] = int(record.outcome is Outcome.ROUTE_DEVIATION)
    penalty = float(np.prod([PENALTY_COEFFICIENTS[e] ** infractions.get(e, 0) for e in PENALTY_COEFFICIENTS]))
    penalty *= 1.0 - (outside / distance if distance > 0 else 0.0)
    success = record.outcome is Outcome.GOAL and infractions["collision_layout"] == 0 and infractions["red_light"] == 0
    return DrivingEpisodeMetrics(
        success=success,
        route_completion_percent=completion,
        infraction_penalty=penalty,
        driving_score=completion * penalty,
        distance_km=distance / 1000.0,
        infractions=infractions,
        outside_lane_m=outside,
        wrong_lane_m=_distance_with(record, "wrong_lane"),
    )


def driving_summary(records: Sequence[EpisodeRecord]) -> dict[str, float]:
    """Paper Table II: success rate, driving score, route completion, infraction penalty (means
    over routes, %) and infractions per km driven."""
    metrics = [driving_episode_metrics(r) for r in records]
    if not metrics:
        raise ValueError("driving_summary needs at least one episode")
    km = max(sum(m.distance_km for m in metrics), 1e-9)
    per_km = lambda event: sum(m.infractions[event] for m in metrics) / km  # noqa: E731
    return {
        "episodes": float(len(metrics)),
        "success_percent": 100.0 * np.mean([m.success for m in metrics]),
        "driving_score": float(np.mean([m.driving_score for m in metrics])),
        "route_completion_percent": float(np.mean([m.route_completion_percent for m in metrics])),
        "infraction_penalty": float(np.mean([m.infraction_penalty for m in metrics])),
        "collisions_layout_per_km": per_km("collision_layout"),
        "red_lights_per_km": per_km("red_light"),
        "blocked_per_km": per_km("blocked"),
        "outside_lane_per_km": per_km("outside_lane"),
        "wrong_lane_per_km": per_km("wrong_lane"),
        "outside_lane_m": float(sum(m.outside_lane_m for m in metrics)),
        "wrong_lane_m": float(sum(m.wrong_lane_m for m in metrics)),
        "km_driven": float(km),
    }


@dataclass(frozen=True)
class Recovery:
    """How an episode that starts outside the feasible set comes back into it."""

    start_violation_m: float
    max_violation_m: float
    integrated_violation_m_s: float  # integral of the violation over time
    recovered: bool  # back inside (violation <= tolerance) and staying there to the episode's end
    time_to_recover_s: float | None  # None when it never recovered


def recovery(violations: Sequence[float], dt: float, tolerance: float = 1e-3, hold_s: float = 1.0,
             reached_goal: bool = False) -> Recovery:
    """Recovery from a violation series sampled every ``dt`` s (the simulator step).

    The vehicle has recovered at the first sample after which every sample is within
    ``tolerance``, provided it then stays inside for at least ``hold_s`` (or the episode ends at
    its goal); a return inside in the last moments of a timed-out episode does not count.
    """
    values = np.asarray(violations, float)
    if values.size == 0:
        raise ValueError("recovery needs at least one sample")
    outside = np.flatnonzero(values > tolerance)
    first_inside = 0 if outside.size == 0 else int(outside[-1]) + 1
    held = (values.size - first_inside) * dt >= hold_s - 1e-9
    recovered = first_inside < values.size and (held or reached_goal)
    return Recovery(
        start_violation_m=float(values[0]),
        max_violation_m=float(values.max()),
        integrated_violation_m_s=float(values.sum() * dt),
        recovered=bool(recovered),
        time_to_recover_s=first_inside * dt if recovered else None,
    )
