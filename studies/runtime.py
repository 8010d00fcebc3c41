"""Per-step latency of every backend and the ratios of docs/design.md §8: ``python -m studies.runtime``.

Each backend plans the first step of the same unseen episodes (robot) and test-town routes
(driving), with images for the learned ones, torch on one thread (docs/design.md §8: one core). Reported:
wall time per plan() call (p50, p95), iterations, statuses, and the ratios of docs/design.md §8 with their
targets; a missed target is printed with its gap, never hidden. The hybrid is measured twice: on
those first steps, where it has DCIL's primal plan and the multipliers estimated there
(solvers.multipliers), and on the steps of closed-loop episodes, where the previous step's
multipliers warm-start IPOPT (docs/design.md §5), each against a cold IPOPT solve of the same instance.
The direct solvers are compared with today's IPOPT (the studies' settings) interleaved step by
step (studies.framework.interleave): FATROP, and both on candidate segments (solvers.candidates), on
the first steps of both worlds and on the steps of the closed-loop driving route replayed from
ipopt's warm starts; their plans are compared at tolerance 1e-10. The process pool's speed-up is
timed on ``closed_loop``'s evaluation phase at the same profile (seed 0), on one worker process and
on two: the whole phase, or at the default profile every 4th start of each world (every method's
share of the episodes at a quarter of the cost).
"""

from __future__ import annotations

import sys
import time
from collections import Counter
from typing import Sequence

import numpy as np
import torch

from dcil_opt import Plan, ProblemInstance
from dcil_opt.methods import TRAINED_METHODS
from reports import Bar, BarChart, Report, Table, method_label
from sims.simulator import FailurePolicy, PlannerController, SimulatorConfig, run_episode
from solvers import make_planner

from .closed_loop import closed_loop_scenarios, episode_tasks
from .framework.episodes import ALL_METHODS, MODEL_OF, STUDY_IPOPT, environment, run_episode_task, study_planner
from .framework.executors import Executor
from .framework.direct import DIRECT_TARGETS, RecordingPlanner, closed_loop_route_steps, compare_direct_solvers
from .framework.models import load_policy
from .framework.results import summarise
from .framework.runner import StudyRun, document, main as run_main, title_facts, write_outputs
from .framework.scenario import Scenario
from .worlds import study_world

STUDY = "runtime"
DEFAULT_SEEDS = {"smoke": 1, "default": 1, "paper": 1}
STEPS = {"smoke": 4, "default": 40, "paper": 200}
TRAINED = TRAINED_METHODS
TARGETS = {  # docs/design.md §8
    "ipopt wall / IPOPT's own time (robot, median)": 1.2,
    "completion + correction / network forward (robot, batch 1)": 0.3,
    "DCIL step / cold IPOPT step (robot)": 0.5,
    "per-sample time at batch 256 / batch 1 (robot DCIL)": 0.05,
    "hybrid IPOPT iterations / cold (robot first steps: DCIL's plan, estimated multipliers, median)": 0.35,
    "hybrid IPOPT wall / cold (robot first steps: DCIL's plan, estimated multipliers, median)": 0.5,
    "hybrid IPOPT iterations / cold (robot closed loop: plus previous multipliers, median)": 0.35,
    "hybrid IPOPT wall / cold (robot closed loop: plus previous multipliers, median)": 0.5,
    "QP safety layer p50 (robot) [ms]": 1.0,
    "QP safety layer p50 (driving) [ms]": 1.0,
    # 0.35 x the 60.1 ms and 0.7 x the 6.7 ms p50 that this study measured before the speed issue's work.
    "driving ipopt p50, first steps [ms]": 21.0,
    "robot ipopt p50, first steps [ms]": 4.7,
    "driving ipopt p50, every step of a closed-loop route [ms]": 50.0,
    "driving ipopt p95, every step of a closed-loop route [ms]": 100.0,
    "learned driving step with its BEV rendered p50 (DCIL) [ms]": 5.0,
    **DIRECT_TARGETS,
}
# The closed-loop route whose every ipopt step is timed: (route length m, steps at most).
ROUTE_STEPS = {"smoke": (30.0, 5), "default": (200.0, 2000), "paper": (200.0, 2000)}
# Closed-loop hybrid steps measured: (episodes, steps per episode).
CLOSED_LOOP_STEPS = {"smoke": (1, 4), "default": (4, 30), "paper": (10, 50)}
PARALLEL_TARGET = 1.8  # docs/design.md §8: 2 worker processes >= 1.8 x one
# Of closed_loop's evaluation phase, the speed-up times every k-th start of each world: every method
# keeps its share of the episodes. The whole default phase took 77 min (462 episodes, 1 worker then
# 2; docs/performance.md), most of this study's time; a quarter keeps the mix, though pool start-up
# and the last episodes weigh more in a shorter phase.
PARALLEL_EVERY = {"smoke": 1, "default": 4, "paper": 1}
PARALLEL_RATIO = "closed_loop's evaluation phase on 2 worker processes: speed-up over 1"
WORLDS = ("robot", "driving")  # what this study measures


def instances(world: str, count: int, observe) -> list[ProblemInstance]:
    """First planning steps of ``count`` unseen episodes or test-town routes, with the image a model
    of spec ``observe`` sees."""
    result = []
    for k in range(count):
        env = environment(study_world(world).test_scenario(k, length_m=100.0))
        state = env.initial_state()
        result.append(env.instance(state, env.initial_control(), 0.0, observe=observe))
    return result


def time_plans(planner, batch: Sequence[ProblemInstance]) -> tuple[np.ndarray, list[Plan]]:
    planner.plan(batch[0])  # builds the solver / generated functions outside the timing
    walls, plans = [], []
    for instance in batch:
        started = time.perf_counter()
        plans.append(planner.plan(instance))
        walls.append(time.perf_counter() - started)
    return np.array(walls), plans


def run(run: StudyRun) -> list[str]:
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # per-step latency on one core; restored for whoever runs next in this process
    try:
        return _run(run)
    finally:
        torch.set_num_threads(threads)


def _run(run: StudyRun) -> list[str]:
    steps = STEPS[run.options.profile]
    seed = run.options.seeds[0]
    setups = [run.setup(world, method, seed) for world in WORLDS for method in TRAINED]
    models = run.train(setups)
    run.stop_if_dry_run()  # the checkpoints are read next
    paths = {(s.dataset.world, m.method): str(m.path) for s, m in zip(setups, models)}
    records = {f"{s.dataset.world}/{m.method}": m.record() for s, m in zip(setups, models)}
    # Every model of a world and profile observes the same raster; the checkpoints say which.
    observes = {world: load_policy(paths[(world, "dcil")]).observation_spec for world in WORLDS}
    section: dict = {}
    plans_of: dict = {}
    with run.phase("benchmark"):
        for world in WORLDS:
            batch = instances(world, steps, observes[world])
            section[world] = {"methods": {}}
            for method in ALL_METHODS:
                planner = _planner(method, paths, world)
                walls, plans = time_plans(planner, batch)
                plans_of[(world, method)] = (walls, plans)
                rows = [{"episode_id": f"{world}-step{k}", "seed": seed, "status": p.status.value,
                         "iterations": int(p.iterations), "timing": {"wall_ms": 1e3 * w}}
                        for k, (w, p) in enumerate(zip(walls, plans))]
                section[world]["methods"][method] = {
                    "metrics": {"iterations": summarise([p.iterations for p in plans])},
                    "episodes": rows,
                    "statuses": dict(Counter(p.status.value for p in plans)),
                    "timing": {"p50_ms": 1e3 * float(np.median(walls)), "p95_ms": 1e3 * float(np.percentile(walls, 95)),
                               "mean_ms": 1e3 * float(np.mean(walls))},
                }
        ratios = _ratios(plans_of, paths, observes["robot"], run.options.profile)
        ratios[PARALLEL_RATIO] = _parallel_speedup(run)
    config = {"steps": steps, "methods": ALL_METHODS, "torch_threads": 1,  # the solvers' settings: document()
              "models": records}
    result = document(run, section, config, {"timing": {"ratios": ratios}})
    report = Report("Runtime of the backends", title_facts(result))
    report.add_table(_latency_table(section))
    report.add_table(_ratio_table(ratios))
    report.add_figure("latency", BarChart(
        [(world, [Bar(m, e["timing"]["p50_ms"], (0.0, e["timing"]["p95_ms"] - e["timing"]["p50_ms"]))
                  for m, e in section[world]["methods"].items()]) for world in section], "wall time per step [ms]"),
        "Wall time of one plan() call per backend: bar p50, whisker up to p95 (one core, first steps of unseen "
        "episodes). Learned methods include the network on the image; the hybrids include DCIL.")
    write_outputs(run, result, report)
    return [f"{name}: {_shown(r['measured'])} (target {'>=' if r.get('higher_is_better') else '<='} {r['target']})"
            f" -> {_verdict_text(r)}" for name, r in ratios.items()]


def _planner(method: str, paths, world: str):
    trained = MODEL_OF.get(method)
    return study_planner(method, None if trained is None else load_policy(paths[(world, trained)]))


def _ratios(plans_of, paths, observe, profile: str) -> dict:
    walls, plans = plans_of[("robot", "ipopt")]
    own = np.array([p.diagnostics.get("solver_time_s", np.nan) for p in plans])
    dcil_walls, dcil_plans = plans_of[("robot", "dcil")]
    network = np.median([p.diagnostics["network_time_s"] for p in dcil_plans])
    completion = np.median([p.diagnostics["completion_time_s"] for p in dcil_plans])
    _, hybrid_plans = plans_of[("robot", "hybrid")]
    per_sample, network_per_sample = _batched_dcil(load_policy(paths[("robot", "dcil")]), observe, STEPS[profile])
    hybrid_loop = _closed_loop_hybrid(load_policy(paths[("robot", "dcil")]), *CLOSED_LOOP_STEPS[profile])
    own_qp = {world: float(1e3 * (np.median(plans_of[(world, "qp")][0]) - np.median(plans_of[(world, "dkm")][0])))
              for world in WORLDS}
    route_steps = closed_loop_route_steps(*ROUTE_STEPS[profile])
    route_walls = np.array([plan.solve_time_s for _, _, plan in route_steps])
    direct, direct_notes = compare_direct_solvers({world: instances(world, STEPS[profile], None) for world in WORLDS},
                                                  [(instance, start) for instance, start, _ in route_steps])
    rendered = _rendered_driving_steps(load_policy(paths[("driving", "dcil")]), STEPS[profile])
    batch_one = float(np.median(dcil_walls))
    measured = {
        "ipopt wall / IPOPT's own time (robot, median)": float(np.median(walls) / np.nanmedian(own)),
        "completion + correction / network forward (robot, batch 1)": float(completion / network),
        "DCIL step / cold IPOPT step (robot)": batch_one / float(np.median(walls)),
        "per-sample time at batch 256 / batch 1 (robot DCIL)": per_sample / batch_one,
        "hybrid IPOPT iterations / cold (robot first steps: DCIL's plan, estimated multipliers, median)": float(
            np.median([p.iterations for p in hybrid_plans]) / max(np.median([p.iterations for p in plans]), 1)),
        "hybrid IPOPT wall / cold (robot first steps: DCIL's plan, estimated multipliers, median)": float(
            np.median([_ipopt_time(p) for p in hybrid_plans]) / np.median(walls)),
        "hybrid IPOPT iterations / cold (robot closed loop: plus previous multipliers, median)": hybrid_loop[0],
        "hybrid IPOPT wall / cold (robot closed loop: plus previous multipliers, median)": hybrid_loop[1],
        # The layer's own time: the qp backend's wall minus the DKM plan it corrects.
        "QP safety layer p50 (robot) [ms]": own_qp["robot"],
        "QP safety layer p50 (driving) [ms]": own_qp["driving"],
        "driving ipopt p50, first steps [ms]": float(1e3 * np.median(plans_of[("driving", "ipopt")][0])),
        "robot ipopt p50, first steps [ms]": float(1e3 * np.median(walls)),
        "driving ipopt p50, every step of a closed-loop route [ms]": float(1e3 * np.median(route_walls)),
        "driving ipopt p95, every step of a closed-loop route [ms]": float(1e3 * np.percentile(route_walls, 95)),
        "learned driving step with its BEV rendered p50 (DCIL) [ms]": float(1e3 * np.median(rendered)),
        **direct,
    }
    batch_name = "per-sample time at batch 256 / batch 1 (robot DCIL)"
    floor = network_per_sample / batch_one
    notes = {batch_name: f"the network's forward alone is {floor:.2f} x the batch-1 step per sample at batch 256"
             + (": one core is compute-bound on its convolutions, so no faster correction reaches the target"
                if floor > TARGETS[batch_name] else ""),
             "hybrid IPOPT iterations / cold (robot first steps: DCIL's plan, estimated multipliers, median)":
             f"{len(hybrid_plans)} first steps: median {np.median([p.iterations for p in hybrid_plans]):g} against "
             f"{np.median([p.iterations for p in plans]):g} cold iterations",
             "hybrid IPOPT iterations / cold (robot closed loop: plus previous multipliers, median)": hybrid_loop[2],
             "driving ipopt p50, every step of a closed-loop route [ms]":
             f"{len(route_walls)} steps of a {ROUTE_STEPS[profile][0]:g} m test-town route", **direct_notes}
    return {name: _verdict(value, TARGETS[name], note=notes.get(name)) for name, value in measured.items()}


def _shown(value: float) -> str:
    """A measured line's value: three decimals, or two significant digits below 0.01 (the plan differences)."""
    return f"{value:.3f}" if value == 0 or not np.isfinite(value) or abs(value) >= 0.01 else f"{value:.2g}"


def _verdict(value: float, target: float, higher_is_better: bool = False, note: str | None = None) -> dict:
    meets = value >= target if higher_is_better else value <= target
    gap = target / value if higher_is_better else value / target
    verdict = "not measured" if not np.isfinite(value) else ("meets" if meets else f"misses by {gap:.1f}x")
    entry = {"measured": value, "target": target, "verdict": verdict}
    if higher_is_better:
        entry["higher_is_better"] = True
    if note:
        entry["note"] = note
    return entry


def _ipopt_time(plan: Plan) -> float:
    """The hybrid's IPOPT part of a plan's time (its DCIL proposal excluded)."""
    return plan.solve_time_s - plan.diagnostics.get("dcil_time_s", 0.0)


def _rendered_driving_steps(policy, count: int) -> list[float]:
    """Wall time (s) of a learned driving step that renders its own BEV: the environment's instance
    with the observation the model declares, then the plan (first steps of ``count`` routes)."""
    planner = make_planner("dcil", policy=policy)
    walls = []
    for k in range(count):
        env = environment(study_world("driving").scenario(k, town_seed=k % 2, route_length_m=100.0))
        state = env.initial_state()
        if k == 0:  # builds the generated functions outside the timing
            planner.plan(env.instance(state, env.initial_control(), 0.0, observe=planner.observation_spec))
        started = time.perf_counter()
        planner.plan(env.instance(state, env.initial_control(), 0.0, observe=planner.observation_spec))
        walls.append(time.perf_counter() - started)
    return walls


def _batched_dcil(policy, observe, steps: int) -> tuple[float, float]:
    """Per-sample wall time of DCIL at batch 256, and of its network's forward alone."""
    dcil = make_planner("dcil", policy=policy)
    batch = (instances("robot", min(steps, 16), observe) * 256)[:256]
    dcil.plan_batch(batch)
    started = time.perf_counter()
    plans = dcil.plan_batch(batch)
    per_sample = (time.perf_counter() - started) / len(batch)
    return per_sample, float(np.mean([p.diagnostics["network_time_s"] for p in plans]))


def _closed_loop_hybrid(policy, episodes: int, steps: int) -> tuple[float, float, str]:
    """Median hybrid IPOPT iterations and wall over closed-loop robot steps that carry the previous
    step's multipliers, each divided by those of a cold IPOPT solve of the same instance, and a
    line saying what was measured."""
    hybrid = RecordingPlanner(make_planner("hybrid", policy=policy, options=STUDY_IPOPT))
    cold = make_planner("ipopt", options=STUDY_IPOPT)
    for k in range(episodes):
        env = environment(study_world("robot").scenario(k))
        run_episode(env, PlannerController(hybrid, study_world("robot").sim.tracker(), FailurePolicy.BRAKE),
                    SimulatorConfig(max_steps=steps))
    warm = [(instance, plan) for instance, start, plan in hybrid.steps
            if start is not None and start.dual is not None and plan.status.is_success]
    if not warm:
        return float("nan"), float("nan"), "no closed-loop step carried multipliers"
    cold_plans = [cold.plan(instance) for instance, _ in warm]
    hybrid_iterations = np.median([p.iterations for _, p in warm])
    cold_iterations = np.median([p.iterations for p in cold_plans])
    wall = np.median([_ipopt_time(p) for _, p in warm]) / np.median([p.solve_time_s for p in cold_plans])
    summary = (f"{len(warm)} steps of {episodes} episode{'s' if episodes != 1 else ''}: median {hybrid_iterations:g} against "
               f"{cold_iterations:g} cold iterations")
    return float(hybrid_iterations / max(cold_iterations, 1)), float(wall), summary


def every_kth_start(starts: Sequence[Scenario], k: int) -> list[Scenario]:
    """The 1st, (k+1)-th, (2k+1)-th, ... start of each world, in their order."""
    if k < 1:
        raise ValueError(f"every_kth_start: k must be >= 1, got {k}")
    taken: Counter = Counter()
    kept = []
    for start in starts:
        if taken[start.world] % k == 0:
            kept.append(start)
        taken[start.world] += 1
    return kept


def _parallel_speedup(run: StudyRun) -> dict:
    """Wall time of ``closed_loop``'s evaluation phase at this profile (every method's episodes in
    both worlds, seed 0, the expert's included; at the default profile on every 4th start of each
    world, :data:`PARALLEL_EVERY`) on a pool of one worker process and on a pool of two, each pool's
    start-up included. (One worker is a pool here, not this process, so that both arms run the
    same episodes in the same kind of process: 2 worker processes against 1.)"""
    starts = every_kth_start([scenario for scenario in closed_loop_scenarios(run.options.profile)
                              if scenario.world in WORLDS], PARALLEL_EVERY[run.options.profile])
    tasks, _ = episode_tasks(run, starts, run.options.methods, run.options.trained_methods, with_expert=True)
    walls = {}
    for workers in (1, 2):
        started = time.perf_counter()
        with Executor("process", workers=workers, progress=run.options.progress,
                      serial_when_one_worker=False) as executor:
            executor.map(run_episode_task, tasks, f"evaluation phase on {workers} process{'es' if workers > 1 else ''}")
        walls[workers] = time.perf_counter() - started
    note = f"{len(tasks)} of closed_loop's episodes: {walls[1]:.0f} s on a pool of 1, {walls[2]:.0f} s on a pool of 2"
    verdict = _verdict(walls[1] / walls[2], PARALLEL_TARGET, higher_is_better=True, note=note)
    return {**verdict, "episodes": len(tasks), "wall_s": {"1": walls[1], "2": walls[2]}}


def _latency_table(section) -> Table:
    rows = []
    for world, entry in section.items():
        for method, data in entry["methods"].items():
            statuses = ", ".join(f"{k} {v}" for k, v in sorted(data["statuses"].items()))
            rows.append((f"{world}: {method_label(method)}", data["timing"]["p50_ms"], data["timing"]["p95_ms"],
                         data["metrics"]["iterations"]["mean"], statuses))
    return Table("latency", "Wall time per planning step (p50, p95, ms), mean iterations and statuses per backend, "
                 "torch on one thread.", ("world: method", "p50 [ms]", "p95 [ms]", "iterations", "statuses"),
                 tuple(rows))


def _ratio_table(ratios) -> Table:
    notes = " ".join(f"{name}: {r['note']}." for name, r in ratios.items() if "note" in r)
    return Table("ratios", "docs/design.md §8 ratios measured in this run, with their targets (at most the target; the "
                 f"parallel speed-up: at least). {notes}", ("ratio", "measured", "target", "verdict"),
                 tuple((name, _shown(r["measured"]), ("≥ " if r.get("higher_is_better") else "≤ ") + str(r["target"]),
                        r["verdict"]) for name, r in ratios.items()), digits=3)


def _verdict_text(ratio: dict) -> str:
    return ratio["verdict"] + (f" ({ratio['note']})" if "note" in ratio else "")


def main(argv: Sequence[str] | None = None) -> int:
    return run_main(STUDY, __doc__.split("\n\n")[0], DEFAULT_SEEDS, run, argv, selectable_worlds=False)


if __name__ == "__main__":
    sys.exit(main())
