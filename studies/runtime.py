"""Benchmark of the direct backends (DESIGN §8): ``python -m studies.runtime``.

Prints measured figures, never asserts them: per-step wall time (p50, p95) of ``ipopt``,
``ipopt-soft`` and ``qp`` on seeded robot instances (H = 10, 3 obstacles) and driving instances,
and the ratio of the wall time of an ``ipopt`` step to IPOPT's own reported time (target <= 1.2).
It then trains a DCIL on the smoke robot data and prints DESIGN §8's DCIL and hybrid ratios. The
report (issue 5) will extend this study.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import Counter
from typing import Sequence

import numpy as np

from dcil_opt import DrivingWorld, Plan, Planner, ProblemInstance, RobotWorld
from solvers import make_planner

IPOPT_OVERHEAD_TARGET = 1.2


def robot_instances(count: int, seed: int) -> list[ProblemInstance]:
    """Seeded robot steps: goal 6-12 m ahead, 3 obstacles near the straight path, feasible start."""
    world, rng = RobotWorld(), np.random.default_rng(seed)
    instances = []
    while len(instances) < count:
        heading = rng.uniform(-np.pi, np.pi)
        direction = np.array([np.cos(heading), np.sin(heading)])
        normal = np.array([-direction[1], direction[0]])
        goal = rng.uniform(6.0, 12.0) * direction + rng.normal(scale=1.0) * normal
        along, across = rng.uniform(3.0, 9.0, size=3), rng.normal(scale=1.5, size=3)
        radii = rng.uniform(0.1, 1.5, size=3)
        centres = along[:, None] * direction + across[:, None] * normal
        clearance = np.linalg.norm(centres, axis=1) - (world.robot_radius + radii + world.obstacle_margin)
        if np.any(clearance < 0.5):
            continue  # start inside (or at) a safety margin: not what this benchmark times
        previous = [rng.uniform(0.0, 1.0), rng.uniform(-0.3, 0.3)]
        instances.append(world.instance([0.0, 0.0, heading], goal, np.c_[centres, radii], previous))
    return instances


def driving_instances(count: int, seed: int) -> list[ProblemInstance]:
    """Seeded driving steps on a straight lane with a small lateral offset, some with a stop line."""
    world, rng = DrivingWorld(), np.random.default_rng(seed)
    xs = np.linspace(-10.0, 70.0, world.n_segments + 1)
    left, right = np.c_[xs, np.full_like(xs, 2.0)], np.c_[xs, np.full_like(xs, -2.0)]
    instances = []
    for _ in range(count):
        state = [0.0, rng.uniform(-0.5, 0.5), rng.uniform(-0.1, 0.1), rng.uniform(0.0, 8.0)]
        stop_x = rng.uniform(15.0, 40.0)
        stop_line = [[stop_x, -2.0], [stop_x, 2.0]] if rng.random() < 0.3 else None
        instances.append(world.instance(state, left, right, stop_line, previous_control=[0.0, 0.0]))
    return instances


def time_planner(planner: Planner, instances: Sequence[ProblemInstance]) -> tuple[np.ndarray, list[Plan]]:
    planner.plan(instances[0])  # build the solver for this structure outside the timing
    walls, plans = [], []
    for instance in instances:
        started = time.perf_counter()
        plans.append(planner.plan(instance))
        walls.append(time.perf_counter() - started)
    return np.array(walls), plans


def report(label: str, walls: np.ndarray, plans: list[Plan]) -> None:
    statuses = Counter(plan.status.value for plan in plans)
    iterations = np.median([plan.iterations for plan in plans])
    print(f"  {label:<22} p50 {1e3 * np.median(walls):7.2f} ms   p95 {1e3 * np.percentile(walls, 95):7.2f} ms"
          f"   median iterations {iterations:5.0f}   statuses {dict(statuses)}")


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m studies.runtime", description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=100, help="planning steps per backend and world (default 100)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the generated instances (default 0)")
    args = parser.parse_args(argv)
    if args.steps < 1:
        print("error: --steps: must be >= 1", file=sys.stderr)
        return 2
    robot, driving = robot_instances(args.steps, args.seed), driving_instances(args.steps, args.seed)
    print(f"Direct backends, {args.steps} seeded steps per row (seed {args.seed}); wall = whole plan() call.")
    print("robot (H = 10, dt = 0.3 s, 3 obstacles):")
    walls, plans = time_planner(make_planner("ipopt"), robot)
    report("ipopt", walls, plans)
    ipopt_own = np.array([plan.diagnostics["solver_time_s"] for plan in plans])
    ratio_median = np.median(walls) / np.median(ipopt_own)
    ratio_total = walls.sum() / ipopt_own.sum()
    verdict = "meets" if ratio_median <= IPOPT_OVERHEAD_TARGET else "MISSES"
    print(f"  ipopt wall / IPOPT's own time: median ratio {ratio_median:.3f}, total ratio {ratio_total:.3f}"
          f" -> {verdict} the <= {IPOPT_OVERHEAD_TARGET} target"
          f" (IPOPT's own p50 {1e3 * np.median(ipopt_own):.2f} ms)")
    report("ipopt-soft", *time_planner(make_planner("ipopt-soft"), robot))
    report("qp (from ipopt plans)", *_time_qp(robot, plans))
    print("driving (H = 20, dt = 0.2 s, 4 footprint circles, 10 boundary segments):")
    report("ipopt", *time_planner(make_planner("ipopt"), driving))
    report("ipopt-soft", *time_planner(make_planner("ipopt-soft"), driving))
    learned_ratios(args.steps, args.seed)
    return 0


def _ratio_line(label: str, value: float, target: float) -> None:
    verdict = "meets" if value <= target else f"MISSES by {value / target:.1f}x"
    print(f"  {label:<58} {value:8.3f}  (target <= {target}) -> {verdict}")


def learned_ratios(steps: int, seed: int) -> None:
    """DESIGN §8's DCIL and hybrid ratios, on a DCIL trained on the smoke robot data (weights do
    not change the timings; the hybrid's iteration counts do depend on how good DCIL is)."""
    import torch

    from dcil_opt import RobotWorld
    from dcil_opt.training import TrainingConfig, train
    from sims import RobotEnvironment, generate_robot_episode
    from sims.datasets import build_dataset
    from sims.robot import RobotEnvironmentConfig

    from .profiles import training_setup
    from .train import DEFAULT_CACHE, as_training_data

    torch.set_num_threads(1)  # DESIGN §8: one core
    setup = training_setup("robot", "dcil", "smoke", seed)
    splits = build_dataset(setup.dataset, DEFAULT_CACHE)
    config = TrainingConfig(**{**setup.training.__dict__, "epochs": 6, "progress": False})
    policy, _ = train(RobotWorld(), config, as_training_data(splits.train, "train", False),
                      as_training_data(splits.validation, "validation", False))
    dcil = make_planner("dcil", policy=policy)
    raster = RobotEnvironmentConfig(raster=setup.dataset.raster_spec)
    instances = []
    for k in range(steps):
        env = RobotEnvironment(generate_robot_episode(10_000 + seed * 1000 + k), raster)
        instances.append(env.instance(env.initial_state(), np.zeros(2), 0.0, with_image=True))
    dcil.plan(instances[0])
    plans = [dcil.plan(instance) for instance in instances]
    network = np.median([p.diagnostics["network_time_s"] for p in plans])
    correction = np.median([p.diagnostics["correction_time_s"] for p in plans])
    dcil_step = np.median([p.solve_time_s for p in plans])
    cold_walls, cold_plans = time_planner(make_planner("ipopt"), instances)
    batch = (instances * (256 // len(instances) + 1))[:256]
    dcil.plan_batch(batch)
    started = time.perf_counter()
    dcil.plan_batch(batch)
    per_sample_256 = (time.perf_counter() - started) / 256
    print(f"learned (robot, DCIL trained on the smoke data, {steps} seeded first steps, torch on 1 thread):")
    print(f"  network forward p50 {1e3 * network:.3f} ms, completion + correction p50 {1e3 * correction:.3f} ms,"
          f" DCIL step p50 {1e3 * dcil_step:.3f} ms, cold IPOPT step p50 {1e3 * np.median(cold_walls):.3f} ms")
    _ratio_line("completion + correction / network forward (batch 1)", correction / network, 0.3)
    _ratio_line("DCIL step / cold IPOPT step", dcil_step / np.median(cold_walls), 0.5)
    _ratio_line("per-sample time at batch 256 / batch 1", per_sample_256 / dcil_step, 0.05)
    hybrid_plans = [make_planner("hybrid", policy=policy).plan(instance) for instance in instances]
    hybrid_iterations = np.median([p.iterations for p in hybrid_plans])
    cold_iterations = np.median([p.iterations for p in cold_plans])
    _ratio_line("hybrid IPOPT iterations / cold (median)", hybrid_iterations / cold_iterations, 0.35)
    hybrid_wall = np.median([p.solve_time_s - p.diagnostics["dcil_time_s"] for p in hybrid_plans])
    _ratio_line("hybrid IPOPT wall / cold (median)", hybrid_wall / np.median(cold_walls), 0.5)
    print(f"  hybrid statuses: {dict(Counter(p.status.value for p in hybrid_plans))}")


def _time_qp(instances: Sequence[ProblemInstance], reference_plans: Sequence[Plan]):
    """The QP corrects a slightly perturbed IPOPT plan, as it would a learned planner's output."""
    qp, rng = make_planner("qp"), np.random.default_rng(1)
    starts = [Plan(p.states + 0.05 * rng.normal(size=p.states.shape),
                   p.controls + 0.05 * rng.normal(size=p.controls.shape), p.status) for p in reference_plans]
    qp.plan(instances[0], starts[0])
    walls, plans = [], []
    for instance, start in zip(instances, starts):
        started = time.perf_counter()
        plans.append(qp.plan(instance, start))
        walls.append(time.perf_counter() - started)
    return np.array(walls), plans


if __name__ == "__main__":
    sys.exit(main())
