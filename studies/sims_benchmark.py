"""Benchmark of the simulator parts (issue 3): ``python -m studies.sims_benchmark``.

Prints measured p50/p95 per call, never asserts them: the simulator's own cost per step
(integration, judging, bookkeeping; the controller excluded), a DWA expert step, a driving
expert step, and the two rasters.
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import Callable, Sequence

import numpy as np

from sims import DrivingEnvironment, DrivingEpisode, RobotEnvironment, generate_robot_episode, run_episode
from sims.driver import RuleBasedDriver
from sims.dwa import DwaExpert
from sims.raster import bev_raster, occupancy_raster
from sims.simulator import Decision


class _TimedController:
    """Wraps a controller and keeps the time spent in it, so the rest is the simulator's."""

    def __init__(self, inner):
        self.inner, self.times = inner, []

    def reset(self, env):
        self.inner.reset(env)

    def act(self, env, state, previous_control, time_s) -> Decision:
        started = time.perf_counter()
        decision = self.inner.act(env, state, previous_control, time_s)
        self.times.append(time.perf_counter() - started)
        return decision


def _line(label: str, seconds: Sequence[float]) -> None:
    values = 1e3 * np.asarray(seconds)
    print(f"  {label:<62} p50 {np.median(values):7.3f} ms   p95 {np.percentile(values, 95):7.3f} ms   (n = {len(values)})")


def _simulate(make_env: Callable, controller, episodes: int) -> tuple[list[float], list[float]]:
    overhead, controller_times = [], []
    for i in range(episodes):
        timed = _TimedController(controller)
        started = time.perf_counter()
        record = run_episode(make_env(i), timed)
        total = time.perf_counter() - started
        overhead.append((total - sum(timed.times)) / len(record.steps))
        controller_times.extend(timed.times)
    return overhead, controller_times


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m studies.sims_benchmark", description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=5, help="episodes per world (default 5)")
    args = parser.parse_args(argv)
    if args.episodes < 1:
        print("error: --episodes: must be >= 1", file=sys.stderr)
        return 2
    print(f"Simulator benchmark, {args.episodes} seeded episodes per world.")
    overhead, dwa = _simulate(lambda i: RobotEnvironment(generate_robot_episode(i)), DwaExpert(), args.episodes)
    _line("robot: simulator step, controller excluded (per-episode mean)", overhead)
    _line("robot: DWA expert step", dwa)
    overhead, driver = _simulate(lambda i: DrivingEnvironment(DrivingEpisode("test", 0, i, 150.0)),
                                 RuleBasedDriver(), args.episodes)
    _line("driving: simulator step, controller excluded (per-episode mean)", overhead)
    _line("driving: rule-based driver step", driver)
    episode = generate_robot_episode(0)
    occupancy = []
    for k in range(50):
        pose = np.array([*episode.start[:2] + 0.1 * k, 0.05 * k])
        started = time.perf_counter()
        occupancy_raster(episode.obstacles, pose)
        occupancy.append(time.perf_counter() - started)
    _line("raster: robot occupancy 128 x 128", occupancy)
    env = DrivingEnvironment(DrivingEpisode("test", 0, 0))
    state = env.initial_state()
    bev = []
    for k in range(20):
        started = time.perf_counter()
        bev_raster(env, state, 0.5 * k)
        bev.append(time.perf_counter() - started)
    _line("raster: driving BEV 192 x 192 RGB", bev)
    return 0


if __name__ == "__main__":
    sys.exit(main())
