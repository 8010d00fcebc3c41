"""Closed-loop metrics: pure functions of recorded episodes (paper Tables I and II, DESIGN §6)."""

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
