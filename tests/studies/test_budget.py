"""The budget study: every method's knob at every level asked, the rows bounded by it, the Pareto
front, the answers at 1, 5 and 20 ms, and the knobs themselves (studies/framework/budgets.py)."""

from __future__ import annotations

import json
from dataclasses import replace

import pytest

from dcil_opt.methods import PLANNER_METHODS, SolverOptions, method_spec
from dcil_opt.worlds import WORLDS
from solvers.candidates import MAX_CANDIDATE_SOLVES
from studies.budget import TIME_BUDGETS_MS, budget_tasks
from studies.framework.budgets import (CORRECTION_STEPS, HYBRID_ITERATIONS, QP_ITERATIONS, SOLVER_ITERATIONS,
                                       budget_knob, budgeted_planner_options)
from studies.framework.episodes import STUDY_OPTIONS, EpisodeTask, study_planner
from studies.framework.tradeoffs import level_difference, level_key, pareto_front
from studies.worlds import study_world

from ..learned_fixtures import trained


def _levels(smoke_runs) -> dict:
    return json.loads((smoke_runs["budget"] / "results.json").read_text())


def _iteration_bound(method: str, world: str, level: int) -> int:
    """The most iterations one step may take at ``level``: a solver on candidate segments may solve
    up to MAX_CANDIDATE_SOLVES + 1 times (solvers.candidates), where the world has segment searches."""
    spec = method_spec(method)
    candidates = getattr(STUDY_OPTIONS.get(spec.options), "corridor_candidates", 0)
    structure = WORLDS[world]()
    searches = candidates and structure.candidate_nlp(candidates) is not structure.nlp()
    return level * (MAX_CANDIDATE_SOLVES + 1) if searches else level


def test_every_method_runs_at_every_level_and_no_row_exceeds_its_budget(smoke_runs):
    result = _levels(smoke_runs)
    for world, entry in result["worlds"].items():
        levels = entry["methods"]
        assert len(levels) == sum(1 if budget_knob(m) is None else len(budget_knob(m).levels_of("smoke"))
                                  for m in PLANNER_METHODS)
        for method in PLANNER_METHODS:
            knob = budget_knob(method)
            expected = [method] if knob is None else [level_key(method, level) for level in knob.levels_of("smoke")]
            # Every level drove the same episodes at the same seeds.
            assert len({frozenset((r["seed"], r["episode_id"]) for r in levels[key]["episodes"])
                        for key in expected}) == 1, (world, method)
            for key in expected:
                budget = levels[key]["budget"]
                assert budget["method"] == method and budget["episodes"] == len(levels[key]["episodes"])
                for row in levels[key]["episodes"]:
                    assert row["planner"] == method and row["budget"] == budget["level"]
                    if knob is CORRECTION_STEPS:  # every step takes exactly its correction steps
                        assert row["max_iterations"] == budget["level"], (world, key)
                    elif knob in (SOLVER_ITERATIONS, HYBRID_ITERATIONS) and row["max_iterations"] is not None:
                        assert row["max_iterations"] <= _iteration_bound(method, world, budget["level"]), (world, key)
                timing = budget["timing"]
                assert timing["step_ms_p50"] > 0 and timing["step_ms_p95"] >= timing["step_ms_p50"]
                assert 0 <= budget["fallback_steps"] <= budget["steps"]
        # The cap reached the solver: two iterations never solve a step (each one falls back), sixty do.
        low, high = levels[level_key("ipopt", 2)], levels[level_key("ipopt", 60)]
        assert low["budget"]["max_iterations"] == 2 and low["budget"]["fallback_steps"] == low["budget"]["steps"]
        assert high["budget"]["max_iterations"] > 2 and high["budget"]["fallback_percent"] < 100.0


def test_the_study_answers_at_every_time_budget_and_marks_a_front(smoke_runs):
    result = _levels(smoke_runs)
    for world, answers in result["comparisons"]["timing"]["ahead_at_time"].items():
        levels = result["worlds"][world]["methods"]
        assert list(answers) == [f"{limit:g}" for limit in TIME_BUDGETS_MS]
        for limit, answer in answers.items():
            if answer is not None:
                assert levels[answer["best"]]["budget"]["timing"]["step_ms_p50"] <= float(limit)
        metric = study_world(world).budget_quality[0][1]
        assert any(metric in entry["budget"]["timing"]["pareto"] for entry in levels.values())
    out = smoke_runs["budget"]
    for world in result["worlds"]:
        assert (out / "figures" / f"budget_{world}.pdf").exists()
        assert all((out / "tables" / f"{name}.md").exists() for name in (f"budget_{world}", f"budget_{world}_ahead"))


def test_pareto_front_keeps_what_nothing_beats():
    points = [(1.0, 10.0), (2.0, 5.0), (2.0, 30.0), (5.0, 30.0), (10.0, 80.0), (float("nan"), 99.0), (20.0, 70.0)]
    assert pareto_front(points, higher_is_better=True) == [0, 2, 4]
    # Lower is better (a collision rate): the cheapest point with the fewest collisions, then better ones.
    assert pareto_front([(1.0, 10.0), (2.0, 5.0), (3.0, 7.0), (4.0, 0.0)], higher_is_better=False) == [0, 1, 3]
    assert pareto_front([], higher_is_better=True) == []


def test_knobs_come_from_the_catalogue():
    for method in PLANNER_METHODS:
        spec = method_spec(method)
        knob = budget_knob(method)
        if spec.options is SolverOptions.QP:
            assert knob is QP_ITERATIONS
        elif spec.options is not SolverOptions.NONE:
            assert knob in (SOLVER_ITERATIONS, HYBRID_ITERATIONS)
        else:
            assert (knob is CORRECTION_STEPS) == spec.corrects
    for knob in (SOLVER_ITERATIONS, HYBRID_ITERATIONS, QP_ITERATIONS, CORRECTION_STEPS):
        levels = knob.levels_of("default")
        assert len(levels) >= 5 and list(levels) == sorted(set(levels))


def test_a_budget_sets_the_knob_and_nothing_else():
    for method in ("ipopt", "fatrop", "qp", "hybrid", "hybrid-fatrop"):
        base = STUDY_OPTIONS[method_spec(method).options]
        options = budgeted_planner_options(method, 3, {"options": base})["options"]
        assert options.max_iter == 3 and options == type(base)(**{**vars(base), "max_iter": 3})
    assert study_planner("ipopt", budget=5).options.max_iter == 5
    assert study_planner("fatrop", budget=5).options == replace(STUDY_OPTIONS[SolverOptions.FATROP], max_iter=5)
    assert study_planner("qp", budget=3).options == replace(STUDY_OPTIONS[SolverOptions.QP], max_iter=3)
    assert budgeted_planner_options("dcil", 2, {}) == {"correction_steps": 2}


def test_the_budget_reaches_the_hybrids_solvers_and_the_learned_planners():
    policy, _ = trained("robot", "dcil")
    for method in ("hybrid", "hybrid-soft", "hybrid-fatrop"):
        planner = study_planner(method, policy, budget=2)
        solvers = [planner.solver] + ([planner.solver_with_duals] if planner.solver_with_duals else [])
        assert all(solver.options.max_iter == 2 for solver in solvers), method
    assert study_planner("dcil", policy, budget=7).correction_steps == 7
    dkm, _ = trained("robot", "dkm")
    assert study_planner("dkm-corr", dkm, budget=0).correction_steps == 0


def test_a_direct_method_pairs_with_every_training_seed_of_a_learned_one():
    def rows(planner, seeds, values):
        return [{"planner": planner, "seed": s, "episode_id": f"e{i}", "goal_reached": v}
                for s in seeds for i, v in enumerate(values)]

    direct = {"episodes": rows("ipopt", [0], [True, False, True])}
    learned = {"episodes": rows("dcil", [0, 1], [True, True, True])}
    difference = level_difference(learned, direct, "goal_reached")
    assert difference["n"] == 6 and difference["mean"] == pytest.approx(1 / 3)


@pytest.mark.parametrize("method, level, message", [("il", 2, "no budget knob"), ("ipopt", -1, "integer >= 0"),
                                                    ("ipopt", 2.5, "integer >= 0"), ("ipopt", 2, "none were given")])
def test_a_bad_budget_is_refused_naming_it(method, level, message):
    with pytest.raises(ValueError, match=f"budget: .*{message}"):
        budgeted_planner_options(method, level, {})


def test_a_task_with_a_budget_needs_a_knob():
    scenario = study_world("robot").closed_loop_scenarios("smoke")[0]
    with pytest.raises(ValueError, match="EpisodeTask.budget"):
        EpisodeTask(scenario, "il", budget=2)
    with pytest.raises(ValueError, match="EpisodeTask.budget"):
        EpisodeTask(scenario, "expert", budget=2)
    tasks = budget_tasks([EpisodeTask(scenario, "il"), EpisodeTask(scenario, "ipopt")], "default")
    # Level by level in the catalogue's order of methods (IPOPT before IL).
    levels = SOLVER_ITERATIONS.levels_of("default")
    assert [(t.method, t.budget) for t in tasks] == [*(("ipopt", level) for level in levels), ("il", None)]
