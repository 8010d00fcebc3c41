"""Benchmark of the simulator parts: ``python -m studies.benchmarks.simulator``.

Prints measured p50/p95 per call, never asserts them: the simulator's own cost per step
(integration, judging, bookkeeping; the controller excluded), a DWA expert step, a driving
expert step, and the two rasters. The driving BEV is timed along a route at 96 px (the default
profile) and 192 px (the paper's), for the renderer in use and for the painter it replaced
(``sims.raster._reference``), in the same run, against the target of 1 ms a frame at 96 px.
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
from sims.raster import DRIVING_RASTER, bev_raster, occupancy_raster
from sims.raster._reference import reference_bev_raster
from sims.simulator import Decision

from ..framework.profiles import training_setup

BEV_TARGET_S = 1e-3  # per frame at 96 px (docs/design.md §8)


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


def _timed(call: Callable[[], object]) -> float:
    started = time.perf_counter()
    call()
    return time.perf_counter() - started


def _bev_benchmark(frames: int) -> None:
    """Both BEV painters on the same frames: the car on a test-town route, at ``frames`` arclengths
    from its start to its end, at the time it would reach them at 5 m/s (the lights change)."""
    env = DrivingEnvironment(DrivingEpisode("test", 0, 0))
    route = env.route
    places = [(s, route.start_state(at_m=s), s / 5.0) for s in np.linspace(5.0, route.length_m - 5.0, frames)]
    specs = {96: training_setup("driving", "dcil", "default").dataset.raster_spec, 192: DRIVING_RASTER}
    for size, spec in specs.items():
        env.place_at(places[0][0])
        # The first frame at a resolution draws the town's static layers (once per town).
        once = _timed(lambda: bev_raster(env.frame(places[0][1], places[0][2]), spec))
        times: dict[str, list[float]] = {"new": [], "old": []}
        for s, state, time_s in places:
            env.place_at(s)
            frame = env.frame(state, time_s)
            times["new"].append(_timed(lambda: bev_raster(frame, spec)))
            times["old"].append(_timed(lambda: reference_bev_raster(frame, spec)))
        label = f"raster: driving BEV {size} x {size} RGB at {spec.px_per_m:g} px/m"
        _line(f"{label}, new renderer", times["new"])
        _line(f"{label}, old Path painter", times["old"])
        ratio = np.median(times["new"]) / np.median(times["old"])
        target = ""
        if size == 96:
            met = "met" if np.median(times["new"]) <= BEV_TARGET_S else "NOT met"
            target = f"; target <= {1e3 * BEV_TARGET_S:g} ms a frame: {met}"
        print(f"  {'':<62} new / old p50 {ratio:.4f} ({1 / ratio:.0f}x faster){target}; "
              f"first frame (draws the town's static layers): {1e3 * once:.1f} ms")


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m studies.benchmarks.simulator",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=5, help="episodes per world (default 5)")
    parser.add_argument("--bev-frames", type=int, default=200, help="BEV frames along a route (default 200)")
    args = parser.parse_args(argv)
    for flag, value in (("--episodes", args.episodes), ("--bev-frames", args.bev_frames)):
        if value < 1:
            print(f"error: {flag}: must be >= 1", file=sys.stderr)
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
    _bev_benchmark(args.bev_frames)
    return 0


if __name__ == "__main__":
    sys.exit(main())
