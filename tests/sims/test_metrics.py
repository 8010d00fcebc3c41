"""Metrics on hand-built histories whose answers are known."""

from __future__ import annotations

import numpy as np
import pytest

from dcil_opt import SolveStatus
from sims.environment import EpisodeRecord, Outcome, StepRecord
from sims.metrics import driving_episode_metrics, driving_summary, kinematic_violations, robot_summary


def straight_drive(n_steps: int, speed: float = 5.0, dt: float = 0.1, events=lambda k: ()) -> list[StepRecord]:
    return [StepRecord(time_s=k * dt, state=np.array([k * dt * speed, 0.0, 0.0, speed]), control=np.zeros(2),
                       events=events(k), progress_m=(k + 1) * dt * speed) for k in range(n_steps)]


def record(steps, outcome, world="driving", info=None, episode_id="e"):
    final = steps[-1].state + np.array([0.5, 0, 0, 0]) if world == "driving" else steps[-1].state
    return EpisodeRecord(world, episode_id, outcome, tuple(steps), final, 0.1, info or {"route_length_m": 100.0})


def test_clean_route_scores_100():
    m = driving_episode_metrics(record(straight_drive(200), Outcome.GOAL))
    assert m.success and m.route_completion_percent == 100.0
    assert m.infraction_penalty == 1.0 and m.driving_score == 100.0
    assert m.distance_km == pytest.approx(0.1)


def test_a_red_light_run_costs_0_7():
    steps = straight_drive(200, events=lambda k: ("red_light",) if k == 50 else ())
    m = driving_episode_metrics(record(steps, Outcome.GOAL))
    assert not m.success and m.infractions["red_light"] == 1
    assert m.infraction_penalty == pytest.approx(0.7) and m.driving_score == pytest.approx(70.0)
    summary = driving_summary([record(steps, Outcome.GOAL)])
    assert summary["red_lights_per_km"] == pytest.approx(10.0)  # one in 0.1 km


def test_a_collision_ends_the_route_with_partial_completion():
    steps = straight_drive(80, events=lambda k: ("collision_layout",) if k == 79 else ())
    m = driving_episode_metrics(record(steps, Outcome.COLLISION))
    assert m.route_completion_percent == pytest.approx(40.0)
    assert m.infraction_penalty == pytest.approx(0.65)
    assert m.driving_score == pytest.approx(26.0)


def test_a_blocked_car_and_time_outside_the_lane():
    moving = straight_drive(40, events=lambda k: ("outside_lane", "wrong_lane") if 10 <= k < 20 else ())
    standing = [StepRecord(time_s=4.0 + k * 0.1, state=moving[-1].state.copy(), control=np.zeros(2),
                           progress_m=moving[-1].progress_m) for k in range(450)]
    episode = EpisodeRecord("driving", "b", Outcome.BLOCKED, tuple(moving + standing), moving[-1].state,
                            0.1, {"route_length_m": 100.0})
    m = driving_episode_metrics(episode)
    assert m.infractions["blocked"] == 1 and m.infractions["outside_lane"] == 1 and m.infractions["wrong_lane"] == 1
    assert m.outside_lane_m == pytest.approx(5.0) and m.wrong_lane_m == pytest.approx(5.0)
    assert m.infraction_penalty == pytest.approx(1 - 5.0 / 19.5)  # off-lane share of 19.5 m driven
    assert m.route_completion_percent == pytest.approx(20.0)


def test_kcv_counts_every_violated_check():
    controls = np.tile([0.5, 0.0], (10, 1))
    bad = controls.copy()
    bad[3, 0] = 1.5  # v over 1 m/s, and the rates into and out of it exceed 0.2 m/s^2
    bad[7, 1] = 0.9  # omega over 0.7 rad/s; rates 3 rad/s^2 in and out exceed 0.7 rad/s^2
    # The first plan starts from rest (no previous control is recorded before it), then holds 0.
    steps = [StepRecord(0.0, np.zeros(3), np.array([0.5, 0.0]), SolveStatus.SOLVED, plan_controls=0 * controls),
             StepRecord(0.1, np.zeros(3), np.array([0.5, 0.0]), SolveStatus.SOLVED, plan_controls=bad)]
    kcv = kinematic_violations(record(steps, Outcome.GOAL, world="robot"))
    assert kcv.checks == 2 * 10 * 4
    assert kcv.count == 6 and kcv.percent == pytest.approx(100 * 6 / 80)


def test_robot_summary_rates_and_time_relative_to_the_expert():
    goal = [StepRecord(k * 0.1, np.zeros(3), np.zeros(2)) for k in range(120)]
    expert = [StepRecord(k * 0.1, np.zeros(3), np.zeros(2)) for k in range(100)]
    crash = [StepRecord(0.0, np.zeros(3), np.zeros(2), events=("collision",))]
    records = [record(goal, Outcome.GOAL, "robot", {}, "a"), record(crash, Outcome.COLLISION, "robot", {}, "b")]
    experts = [record(expert, Outcome.GOAL, "robot", {}, "a"), record(expert, Outcome.GOAL, "robot", {}, "b")]
    summary = robot_summary(records, experts)
    assert summary["grr_percent"] == 50.0 and summary["cr_percent"] == 50.0
    assert summary["time_percent_of_expert"] == pytest.approx(120.0)
