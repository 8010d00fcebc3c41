"""Where a direct solver's step goes, and the QP layer's backends: ``python -m studies.benchmarks.solver``.

Needs no trained model. On the first steps of unseen robot episodes and test-town routes it prints,
measured, never asserted:

- for ``ipopt``: what building the structure costs (its CasADi graph; the solver), the wall time
  per step (p50, p95) and its breakdown per solve (means): each NLP
  function CasADi evaluates for IPOPT (objective, constraints, their derivatives, the Lagrangian's
  Hessian), the rest of IPOPT's own time (the linear solver and IPOPT's iterations), and the Python
  around the call (the wall time beyond IPOPT's own);
- for the QP safety layer: its own wall time per step (linearisation and QP) with OSQP and DAQP
  called directly and OSQP through the cvxpy reference, interleaved on the same plans, against the
  target of 1 ms (docs/design.md §8), and each backend's largest plan difference from cvxpy's. The
  plans to correct are the IPOPT optimum with seeded Gaussian noise on every state and control
  (standing in for a learned plan; ``--noise``);
- then FATROP and candidate segments against ``ipopt`` (``studies.framework.direct``), interleaved
  on those first steps and on the steps of a closed-loop driving route (``--route-m``), and their
  plans at tolerance 1e-10: the speed issue's lines, also in ``python -m studies.runtime``.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from typing import Sequence

import numpy as np

from dcil_opt import Plan, ProblemInstance, SolveStatus
from solvers import QpSafetyLayer, make_planner

from ..framework.direct import DIRECT_TARGETS, closed_loop_route_steps, compare_direct_solvers
from ..framework.episodes import STUDY_IPOPT, STUDY_QP, environment
from ..framework.interleave import interleaved_plans, largest_state_difference
from ..worlds import study_world

# The closed-loop route ends at its goal; this only bounds one that stalls.
ROUTE_MAX_STEPS = 6000
QP_TARGET_S = 1e-3  # the layer's own time per step, p50 (docs/design.md §8)
# CasADi's timers of the functions nlpsol evaluates for IPOPT, by what they compute.
FUNCTIONS = {"objective": "t_wall_nlp_f", "constraints": "t_wall_nlp_g", "objective gradient": "t_wall_nlp_grad_f",
             "constraint Jacobian": "t_wall_nlp_jac_g", "Lagrangian Hessian": "t_wall_nlp_hess_l"}


def first_steps(world: str, count: int) -> list[ProblemInstance]:
    """The first planning step of ``count`` unseen robot episodes or 100 m test-town routes."""
    result = []
    for k in range(count):
        env = environment(study_world(world).test_scenario(k, length_m=100.0))
        result.append(env.instance(env.initial_state(), env.initial_control(), 0.0))
    return result


def _ms(seconds) -> str:
    values = 1e3 * np.asarray(seconds, float)
    return f"p50 {np.median(values):8.3f} ms  p95 {np.percentile(values, 95):8.3f} ms"


def ipopt_breakdown(batch: Sequence[ProblemInstance]) -> list[Plan]:
    """Time ``ipopt`` on ``batch`` and print where a solve's time goes; returns the plans."""
    planner = make_planner("ipopt", options=STUDY_IPOPT)
    started = time.perf_counter()
    batch[0].world.nlp().symbolic()  # the structure's CasADi graph, once per process
    graph = time.perf_counter() - started
    planner.plan(batch[0])  # builds the structure's solver outside the timing
    print(f"  building the structure (once per process): CasADi graph {graph:.2f} s, "
          f"IPOPT solver and a first solve {time.perf_counter() - started - graph:.2f} s")
    solver = planner.program(batch[0].world).solver
    walls, plans, parts = [], [], {name: [] for name in (*FUNCTIONS, "IPOPT total")}
    for instance in batch:
        started = time.perf_counter()
        plans.append(planner.plan(instance))
        walls.append(time.perf_counter() - started)
        stats = solver.stats()
        for name, key in FUNCTIONS.items():
            parts[name].append(stats.get(key, 0.0))
        parts["IPOPT total"].append(stats["t_wall_total"])
    mean = {name: float(np.mean(values)) for name, values in parts.items()}
    wall = float(np.mean(walls))
    functions = sum(mean[name] for name in FUNCTIONS)
    print(f"  ipopt wall per step: {_ms(walls)}   (mean {1e3 * wall:.2f} ms, "
          f"{np.mean([p.iterations for p in plans]):.1f} iterations, "
          f"{sum(p.status is SolveStatus.SOLVED for p in plans)}/{len(plans)} solved)")
    rows = [(name, mean[name]) for name in FUNCTIONS]
    rows += [("the rest of IPOPT (linear solver, iterations)", mean["IPOPT total"] - functions),
             ("Python around the call", wall - mean["IPOPT total"])]
    for name, seconds in rows:
        print(f"    {name:<46} {1e3 * seconds:8.3f} ms  {100 * seconds / wall:5.1f} %")
    print(f"    {'NLP function evaluations, all':<46} {1e3 * functions:8.3f} ms  {100 * functions / wall:5.1f} %")
    return plans


def qp_backends(batch: Sequence[ProblemInstance], optima: Sequence[Plan], noise: float, seed: int) -> None:
    """The QP layer's time with each backend on the same noisy plans, interleaved, and each direct
    backend's largest plan difference from the cvxpy reference."""
    rng = np.random.default_rng(seed)
    starts = [Plan(p.states + noise * rng.normal(size=p.states.shape),
                   p.controls + noise * rng.normal(size=p.controls.shape), SolveStatus.SOLVED) for p in optima]
    layers = {backend: QpSafetyLayer(replace(STUDY_QP, backend=backend)) for backend in ("osqp", "daqp", "cvxpy")}
    timed = interleaved_plans(layers, list(zip(batch, starts)))
    for backend, (walls, answers) in timed.items():
        solved = sum(a.status.is_success for a in answers)
        own = np.median([a.diagnostics["solver_time_s"] for a in answers])
        difference = largest_state_difference(answers, timed["cvxpy"][1])
        iterations = np.median([a.iterations for a in answers])
        print(f"  qp layer, {backend:<6} {_ms(walls)}   (the backend's own p50 {1e3 * own:.3f} ms, "
              f"{iterations:g} iterations median, "
              f"{solved}/{len(batch)} solved; "
              f"largest state difference from cvxpy {difference:.1e})")
    p50 = float(np.median(timed[STUDY_QP.backend][0]))
    verdict = "meets" if p50 <= QP_TARGET_S else f"misses by {p50 / QP_TARGET_S:.1f}x"
    print(f"  qp layer ({STUDY_QP.backend}, the studies') p50 {1e3 * p50:.3f} ms against the target of "
          f"{1e3 * QP_TARGET_S:g} ms: {verdict}; daqp / osqp p50 "
          f"{np.median(timed['daqp'][0]) / np.median(timed['osqp'][0]):.3f}")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m studies.benchmarks.solver", description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=40, help="first steps per world (default 40)")
    parser.add_argument("--noise", type=float, default=0.05, help="std of the noise on the plans the QP corrects")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--route-m", type=float, default=200.0, help="length of the closed-loop driving route (m)")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.steps < 2:
        print("error: --steps: must be >= 2", file=sys.stderr)
        return 2
    batches = {}
    for world in ("robot", "driving"):
        print(f"{world}: the first steps of {args.steps} unseen {'episodes' if world == 'robot' else 'routes'}")
        batches[world] = first_steps(world, args.steps)
        optima = ipopt_breakdown(batches[world])
        qp_backends(batches[world], optima, args.noise, args.seed)
    print(f"the direct solvers against ipopt, interleaved on those steps and on a {args.route_m:g} m closed-loop route")
    route = [(instance, start) for instance, start, _ in closed_loop_route_steps(args.route_m, ROUTE_MAX_STEPS)]
    measured, notes = compare_direct_solvers(batches, route)
    for name, value in measured.items():
        target = DIRECT_TARGETS[name]
        verdict = "meets" if value <= target else f"misses by {value / target:.1f}x"
        print(f"  {name}: {value:.3g} (target <= {target:g}) -> {verdict}" + (f" ({notes[name]})" if name in notes else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
