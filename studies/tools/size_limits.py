"""Build and solve time of one ``python -m solvers ipopt`` step against the instance's sizes:
``python -m studies.tools.size_limits``.

The instance limits of :mod:`dcil_opt.limits` were chosen from what this prints. For each size
it times, in this process and from a cold structure cache, building the structure (the NLP's
CasADi graph and IPOPT's ``nlpsol``) and IPOPT's solve, through the world constructors, which
apply no limit; then how long the same instance as JSON takes to be refused where it breaks a
limit. Sizes are swept one at a time from the world's defaults: the horizon and the obstacle
count of the robot, the horizon, the boundary segments (polyline points - 1) and the obstacle
count of driving, the horizon and the box count of parking, and the side of a one-channel
``image`` given as nested lists (its "build" is decoding and reading it).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any, Callable, Sequence

import numpy as np

from dcil_opt import DrivingWorld, InstanceError, ProblemInstance, RobotWorld, parse_instance
from dcil_opt.limits import MAX_IMAGE_CHANNELS
from dcil_opt.validation import read_image
from dcil_opt.worlds.base import _cached_nlp
from dcil_opt.worlds.parking import ParkingWorld

SWEEPS: dict[str, tuple[int, ...]] = {
    "robot horizon": (10, 50, 100, 200, 400),
    "robot obstacles": (3, 50, 100, 200, 400),
    "driving horizon": (20, 30, 40, 60),
    "driving boundary segments": (10, 20, 40, 60),
    "driving obstacles": (0, 10, 20, 40),
    "parking horizon": (15, 40, 100, 150),
    "parking boxes": (4, 10, 30, 50),
    "image side (px)": (64, 192, 512, 1024),
}
QUICK_SWEEPS: dict[str, tuple[int, ...]] = {name: sizes[:3] for name, sizes in SWEEPS.items()}


def robot_instance(horizon: int = 10, obstacles: int = 3) -> dict[str, Any]:
    """A robot instance with ``obstacles`` small circles spread along the way to the goal."""
    rows = [[2.0 + 20.0 * i / max(obstacles, 1), 3.0 + (i % 7), 0.3] for i in range(obstacles)]
    return {"world": "robot", "horizon": horizon, "state": [0.0, 0.0, 0.0], "goal": [8.0, 0.0], "obstacles": rows}


def driving_instance(horizon: int = 20, segments: int = 10, obstacles: int = 0) -> dict[str, Any]:
    """A straight 4 m lane along +x, its boundaries in ``segments`` segments, obstacles off the lane."""
    xs = np.linspace(-10.0, 10.0 + 10.0 * horizon, segments + 1)
    rows = [[5.0 * i, 12.0, 0.5] for i in range(obstacles)]
    return {"world": "driving", "horizon": horizon, "state": [0.0, 0.0, 0.0, 5.0],
            "lane_left": [[float(x), 2.0] for x in xs], "lane_right": [[float(x), -2.0] for x in xs],
            "obstacles": rows}


def parking_instance(horizon: int = 15, boxes: int = 4) -> dict[str, Any]:
    """A parking instance: the bay 10 m ahead, ``boxes`` small boxes (0.6 m square) to the left of
    the way there."""
    rows = [[2.0 + 8.0 * i / max(boxes, 1), 3.0 + (i % 5), 0.3, 0.3] for i in range(boxes)]
    return {"world": "parking", "horizon": horizon, "state": [0.0, 0.0, 0.0, 0.0], "goal": [10.0, 0.0, 0.0],
            "boxes": rows}


def image_instance(side: int) -> dict[str, Any]:
    """A robot instance carrying a one-channel ``side`` x ``side`` image as nested lists."""
    return {**robot_instance(), "image": np.zeros((1, side, side)).tolist(), "image_px_per_m": 10.0,
            "measurement": [0.0, 0.0, 8.0, 0.0]}


def _robot_unchecked(data: dict[str, Any], obstacles: np.ndarray) -> ProblemInstance:
    world = RobotWorld(horizon=data["horizon"], n_obstacles=max(3, len(obstacles)))
    return world.instance(data["state"], data["goal"], obstacles)


def _driving_unchecked(data: dict[str, Any], obstacles: np.ndarray) -> ProblemInstance:
    left, right = np.array(data["lane_left"]), np.array(data["lane_right"])
    world = DrivingWorld(horizon=data["horizon"], n_segments=max(10, len(left) - 1), n_obstacles=len(obstacles))
    return world.instance(data["state"], left, right, obstacles=obstacles)


def _parking_unchecked(data: dict[str, Any], boxes: np.ndarray) -> ProblemInstance:
    world = ParkingWorld(horizon=data["horizon"], n_obstacles=max(4, len(boxes)))
    return world.instance(data["state"], data["goal"], boxes)


# The limits swept here are the built-in worlds' own (dcil_opt.limits), on their instance schemas:
# per world, the builder and the field that holds its obstacles (rows of 3 or 4 numbers).
UNCHECKED_BUILDERS: dict[str, tuple[Callable[[dict[str, Any], np.ndarray], ProblemInstance], str, int]] = {
    "robot": (_robot_unchecked, "obstacles", 3), "driving": (_driving_unchecked, "obstacles", 3),
    "parking": (_parking_unchecked, "boxes", 4)}


def unchecked_instance(data: dict[str, Any]) -> ProblemInstance:
    """The instance of ``data`` built through the world constructors, which apply no size limit."""
    build, field, width = UNCHECKED_BUILDERS[data["world"]]
    return build(data, np.array(data.get(field, []), float).reshape(-1, width))


def refusal_s(data: dict[str, Any]) -> float | None:
    """Seconds ``parse_instance`` takes to refuse ``data`` (None: within the limits)."""
    started = time.perf_counter()
    try:
        parse_instance(json.loads(json.dumps(data)))
    except InstanceError:
        return time.perf_counter() - started
    return None


def time_step(data: dict[str, Any]) -> dict[str, Any]:
    """Seconds to build (from a cold cache) and solve one step of ``data`` with IPOPT, and to refuse
    it as instance JSON where it breaks a limit."""
    from solvers.ipopt import IpoptPlanner, _PROGRAMS

    _cached_nlp.cache_clear()
    _PROGRAMS.clear()
    refused = refusal_s(data)
    instance = unchecked_instance(data)
    started = time.perf_counter()
    planner = IpoptPlanner()
    planner.program(instance.world)
    built = time.perf_counter()
    plan = planner.plan(instance)
    return {"build_s": built - started, "solve_s": time.perf_counter() - built, "status": plan.status.value,
            "refused_s": refused}


def time_image(side: int) -> dict[str, Any]:
    """Seconds to decode and read an image of ``side`` px as instance JSON (no limit applied), and
    to refuse it where it breaks the limit."""
    data = image_instance(side)
    text = json.dumps(data)
    started = time.perf_counter()
    read_image(json.loads(text)["image"], "image", max_side=side, max_channels=MAX_IMAGE_CHANNELS)
    read_s = time.perf_counter() - started
    return {"build_s": read_s, "solve_s": float("nan"), "status": "-", "refused_s": refusal_s(data)}


def sweep_cases(sweeps: dict[str, tuple[int, ...]]) -> list[tuple[str, int, Callable[[], dict[str, Any]]]]:
    makers: dict[str, Callable[[int], dict[str, Any]]] = {
        "robot horizon": lambda n: time_step(robot_instance(horizon=n)),
        "robot obstacles": lambda n: time_step(robot_instance(obstacles=n)),
        "driving horizon": lambda n: time_step(driving_instance(horizon=n)),
        "driving boundary segments": lambda n: time_step(driving_instance(segments=n)),
        "driving obstacles": lambda n: time_step(driving_instance(obstacles=n)),
        "parking horizon": lambda n: time_step(parking_instance(horizon=n)),
        "parking boxes": lambda n: time_step(parking_instance(boxes=n)),
        "image side (px)": time_image,
    }
    return [(name, size, lambda make=makers[name], size=size: make(size))
            for name, sizes in sweeps.items() for size in sizes]


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m studies.tools.size_limits", description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="the three smallest sizes of each sweep only")
    parser.add_argument("--sweep", action="append", choices=sorted(SWEEPS), help="only this sweep (repeatable)")
    args = parser.parse_args(argv)
    sweeps = QUICK_SWEEPS if args.quick else SWEEPS
    if args.sweep:
        sweeps = {name: sweeps[name] for name in args.sweep}
    print(f"{'size':>26} {'n':>5} {'build s':>8} {'solve s':>8} {'status':>8}  as instance JSON")
    for name, size, measure in sweep_cases(sweeps):
        times = measure()
        verdict = "accepted" if times["refused_s"] is None else f"refused in {times['refused_s'] * 1e3:.1f} ms"
        print(f"{name:>26} {size:>5} {times['build_s']:8.3f} {times['solve_s']:8.3f} {times['status']:>8}  {verdict}",
              flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
