"""Learned planners from checkpoints, the hybrid and its fallback, the CLI with --model."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
import torch

from dcil_opt import RobotWorld, SolveStatus, instance_to_json
from dcil_opt.training import save_checkpoint
from sims import RobotEnvironment, generate_robot_episode
from solvers import FatropOptions, IpoptOptions, LearnedPlanner, make_planner
from solvers.cli import main
from studies.tools.train import main as train_main

from ..learned_fixtures import trained



def robot_step(seed: int = 11, start=None):
    env = RobotEnvironment(generate_robot_episode(seed))
    state = env.initial_state() if start is None else start(env)
    return env, env.instance(state, np.zeros(2), 0.0, observe=trained("robot", "dcil")[0].observation_spec)


@pytest.mark.parametrize("method, checkpoint", [("il", "il"), ("sl", "sl"), ("dkm", "dkm"),
                                                ("dkm-corr", "dkm"), ("dcil", "dcil")])
def test_learned_planners_return_plans(method, checkpoint):
    policy, _ = trained("robot", checkpoint)
    planner = make_planner(method, policy=policy)
    _, instance = robot_step()
    plan = planner.plan(instance)
    assert plan.status is SolveStatus.SOLVED
    assert plan.states.shape == (11, 3) and plan.controls.shape == (10, 2)
    np.testing.assert_allclose(plan.states[0], instance.initial_state, atol=1e-6)
    if method != "il" and method != "sl":
        assert plan.violations["dynamics"] <= 1e-9  # completion: the dynamics hold exactly
    assert plan.diagnostics["network_time_s"] > 0


@pytest.mark.parametrize("method", ["dcil", "dkm"])
def test_planner_generated_completion_matches_the_policys_torch_path(method):
    """The planner completes (DKM) and corrects (DCIL) through one generated CasADi function; the
    policy's forward does it in torch with autograd."""
    policy, _ = trained("robot", method)
    _, instance = robot_step()
    plan = LearnedPlanner(policy).plan(instance)
    with torch.no_grad():
        y = policy(torch.as_tensor(instance.observation.image[None]),
                   torch.as_tensor(instance.observation.measurement[None], dtype=torch.float32),
                   torch.as_tensor(instance.parameter_vector[None]), training_step=False)[0].numpy()
    states, controls = policy.nlp.variables.split(y)
    np.testing.assert_allclose(plan.controls, controls, atol=1e-9)
    np.testing.assert_allclose(plan.states, states, atol=1e-9)


def test_planners_of_one_model_share_their_generated_correction_and_plan_alike():
    """Every closed-loop episode makes a new planner; the generated correction is built once per
    NLP and correction, and a second planner's plans are the first one's, bit for bit."""
    policy, _ = trained("robot", "dcil")
    first, second = LearnedPlanner(policy), LearnedPlanner(policy)
    assert first._fast is second._fast
    dkm = LearnedPlanner(trained("robot", "dkm")[0])
    assert dkm._fast is not first._fast  # no correction steps: another function
    _, instance = robot_step()
    a, b = first.plan(instance), second.plan(instance)
    assert np.array_equal(a.states, b.states) and np.array_equal(a.controls, b.controls)


def test_batched_planning_matches_one_by_one():
    policy, _ = trained("robot", "dcil")
    planner = LearnedPlanner(policy)
    instances = [robot_step(seed)[1] for seed in range(4)]
    batched = planner.plan_batch(instances)
    for instance, plan in zip(instances, batched):
        np.testing.assert_allclose(plan.states, planner.plan(instance).states, atol=1e-6)


def test_hybrid_is_feasible_when_ipopt_succeeds():
    policy, _ = trained("robot", "dcil")
    hybrid = make_planner("hybrid", policy=policy)
    for seed in range(3):
        plan = hybrid.plan(robot_step(seed)[1])
        assert plan.status.is_success and not plan.fallback_used
        assert max(plan.violations.values()) <= 1e-6
        assert "dcil_violations" in plan.diagnostics


def test_the_fatrop_hybrid_reaches_the_ipopt_hybrids_optimum():
    """Both refine the same DCIL plan on the same NLP (min d(y_DCIL, y)); FATROP from the primal
    point alone, IPOPT with multipliers estimated at it."""
    policy, _ = trained("robot", "dcil")
    tight = 1e-12
    ipopt = make_planner("hybrid", policy=policy, options=IpoptOptions(tol=tight, constr_viol_tol=tight))
    fatrop = make_planner("hybrid-fatrop", policy=policy, options=FatropOptions(tol=tight, constr_viol_tol=tight))
    assert fatrop.name == "hybrid-fatrop"
    for seed in range(3):
        instance = robot_step(seed)[1]
        reference, plan = ipopt.plan(instance), fatrop.plan(instance)
        assert plan.status is SolveStatus.SOLVED and not plan.fallback_used
        assert plan.diagnostics["multipliers"] == "none"
        assert np.abs(plan.states - reference.states).max() <= 1e-6


def test_hybrid_falls_back_to_dcil_on_an_infeasible_start():
    policy, _ = trained("robot", "dcil")

    def inside_an_obstacle(env):
        obstacle = env.episode.obstacles[np.argmax(env.episode.obstacles[:, 2])]
        # 0.6 m into the safety margin, facing the obstacle (so it is among the front three)
        return np.array([obstacle[0] + obstacle[2] + 0.5, obstacle[1], np.pi])

    _, instance = robot_step(3, inside_an_obstacle)
    assert make_planner("ipopt").plan(instance).status is SolveStatus.INFEASIBLE
    plan = make_planner("hybrid", policy=policy).plan(instance)
    assert plan.status is SolveStatus.FALLBACK and plan.fallback_used
    assert plan.diagnostics["solver_status"] == "infeasible"
    fatrop = make_planner("hybrid-fatrop", policy=policy).plan(instance)
    assert fatrop.status is SolveStatus.FALLBACK and fatrop.fallback_used
    assert fatrop.diagnostics["solver_status"] in ("infeasible", "max_iter")
    soft = make_planner("hybrid-soft", policy=policy).plan(instance)
    assert soft.status.is_success and soft.diagnostics["slack_max"]["obstacles"] > 0


@pytest.mark.parametrize("method, checkpoint", [("dcil", "dcil"), ("dkm-corr", "dkm")])
def test_correction_steps_replace_the_checkpoints_count(method, checkpoint):
    """The budget study's knob: the checkpoint's own count gives the planner's plan bit for bit; 0
    steps is the completion alone (DKM's plan for a DKM checkpoint); each step is one iteration."""
    policy, _ = trained("robot", checkpoint)
    _, instance = robot_step()
    own = policy.config.correction.n_steps
    default = make_planner(method, policy=policy).plan(instance)
    same = make_planner(method, policy=policy, correction_steps=own).plan(instance)
    assert np.array_equal(same.controls, default.controls) and same.iterations == default.iterations == own
    none = make_planner(method, policy=policy, correction_steps=0).plan(instance)
    assert none.iterations == 0 and not np.array_equal(none.controls, default.controls)
    if checkpoint == "dkm":
        np.testing.assert_array_equal(none.controls, make_planner("dkm", policy=policy).plan(instance).controls)
    assert make_planner(method, policy=policy, correction_steps=own + 3).plan(instance).iterations == own + 3


@pytest.mark.parametrize("method, steps, message", [("dkm", 2, "does not correct"), ("sl", 1, "does not correct"),
                                                    ("dcil", -1, "integer >= 0"), ("dcil", 1.5, "integer >= 0"),
                                                    ("dcil", True, "integer >= 0")])
def test_correction_steps_are_checked(method, steps, message):
    policy, _ = trained("robot", "dkm" if method == "dkm" else "sl" if method == "sl" else "dcil")
    with pytest.raises(ValueError, match=f"correction_steps: .*{message}"):
        LearnedPlanner(policy, method, correction_steps=steps)


def test_an_instance_of_another_structure_is_refused_in_one_short_line():
    policy, _ = trained("robot", "dcil")
    other = RobotWorld(n_obstacles=4).instance([0.0, 0.0, 0.0], [8.0, 0.0], [[3.0, 0.5, 1.0]] * 4)
    with pytest.raises(ValueError) as raised:
        LearnedPlanner(policy).plan(other)
    message = str(raised.value)
    assert "'robot' world" in message and "another structure" in message
    assert "\n" not in message and len(message) < 200  # names, not the structures' reprs


def test_a_checkpoint_of_another_method_is_refused():
    policy, _ = trained("robot", "dcil")
    with pytest.raises(ValueError, match="cannot serve"):
        LearnedPlanner(policy, "dkm-corr")
    with pytest.raises(ValueError, match="needs --model"):
        make_planner("dcil")


def test_cli_plans_with_a_model(tmp_path, capsys):
    policy, log = trained("robot", "dcil")
    model = tmp_path / "dcil.pt"
    save_checkpoint(model, policy, RobotWorld(), log)
    _, instance = robot_step()
    path = tmp_path / "step.json"
    path.write_text(json.dumps(instance_to_json(instance)))
    assert main(["dcil", "--model", str(model), "--instance", str(path)]) == 0
    plan = json.loads(capsys.readouterr().out)
    assert plan["status"] == "solved" and len(plan["states"]) == 11
    assert main(["dcil", "--instance", str(path)]) == 2
    assert "--model" in capsys.readouterr().err


def test_studies_train_writes_a_checkpoint_the_cli_uses(tmp_path, capsys):
    out, cache = tmp_path / "models", tmp_path / "cache"
    argv = ["--world", "robot", "--method", "dkm", "--profile", "smoke", "--out", str(out), "--cache", str(cache),
            "--quiet"]
    assert train_main(argv) == 0
    assert (out / "dkm.pt").exists() and json.loads((out / "dkm.log.json").read_text())["log"]
    first = (out / "dkm.pt").read_bytes()
    capsys.readouterr()
    assert train_main(argv) == 0  # the second run finds the model in the cache
    assert "(cache)" in capsys.readouterr().out and (out / "dkm.pt").read_bytes() == first
    _, instance = robot_step()
    step = tmp_path / "step.json"
    step.write_text(json.dumps(instance_to_json(instance)))
    assert main(["dkm-corr", "--model", str(out / "dkm.pt"), "--instance", str(step)]) == 0
    assert json.loads(capsys.readouterr().out)["iterations"] == 5  # n_grad correction steps at test time


def test_a_hybrid_whose_dcil_plan_fails_reports_that_failure_and_no_solver_iterations(monkeypatch):
    policy, _ = trained("robot", "dcil")
    hybrid = make_planner("hybrid", policy=policy)
    _, instance = robot_step()
    failed = replace(hybrid.learned.plan(instance), status=SolveStatus.NUMERICAL_ERROR)
    assert failed.iterations == hybrid.learned.correction_steps > 0
    monkeypatch.setattr(hybrid.learned, "plan", lambda instance: failed)

    def never(*args):
        raise AssertionError("the solver ran on a failed DCIL plan")

    for solver in (hybrid.solver, hybrid.solver_with_duals):
        monkeypatch.setattr(solver, "plan", never)
    plan = hybrid.plan(instance)
    assert plan.status is SolveStatus.NUMERICAL_ERROR and not plan.fallback_used
    assert plan.iterations == 0 and plan.diagnostics["solver_status"] == "not_run"
    assert plan.diagnostics["multipliers"] == "none" and plan.diagnostics["dcil_time_s"] == failed.solve_time_s
    # The QP safety layer on a correcting model's failed plan: no QP, no iterations either.
    layered = make_planner("qp", policy=policy)
    monkeypatch.setattr(layered.proposer, "plan", lambda instance: failed)
    monkeypatch.setattr(layered.layer, "plan", never)
    plan = layered.plan(instance)
    assert plan.status is SolveStatus.NUMERICAL_ERROR and plan.iterations == 0
    assert plan.diagnostics["qp_status"] == "not_run"


def test_hybrid_uses_the_multipliers_of_a_previous_solution():
    policy, _ = trained("robot", "dcil")
    hybrid = make_planner("hybrid", policy=policy, estimate_multipliers=False)
    _, instance = robot_step(1)
    first = hybrid.plan(instance)
    second = hybrid.plan(instance, warm_start=first)  # carries IPOPT's multipliers
    assert first.dual is not None and second.status.is_success
    assert (first.diagnostics["multipliers"], second.diagnostics["multipliers"]) == ("none", "previous step")
    assert second.iterations < first.iterations
    np.testing.assert_allclose(second.states, first.states, atol=1e-5)


def test_hybrid_first_steps_with_estimated_multipliers_reach_the_same_plans_in_fewer_iterations():
    """Without a previous step, multipliers estimated at DCIL's plan: the same IPOPT solutions, and
    fewer iterations over these first steps than from DCIL's primal point alone."""
    policy, _ = trained("robot", "dcil")
    plain = make_planner("hybrid", policy=policy, estimate_multipliers=False)
    estimated = make_planner("hybrid", policy=policy)
    iterations = {"none": 0, "estimated": 0}
    for seed in range(6):
        _, instance = robot_step(seed)
        a, b = plain.plan(instance), estimated.plan(instance)
        assert a.status is b.status is SolveStatus.SOLVED and b.diagnostics["multipliers"] == "estimated"
        np.testing.assert_allclose(b.states, a.states, atol=1e-5)
        np.testing.assert_allclose(b.controls, a.controls, atol=1e-5)
        iterations["none"] += a.iterations
        iterations["estimated"] += b.iterations
    assert iterations["estimated"] < iterations["none"]
    soft = make_planner("hybrid-soft", policy=policy).plan(instance)  # slacks' multipliers: not estimated
    assert soft.diagnostics["multipliers"] == "none"


def test_qp_with_a_model_projects_that_models_plan():
    policy, _ = trained("robot", "dkm")
    _, instance = robot_step(5)
    proposal = make_planner("dkm", policy=policy).plan(instance)
    layered = make_planner("qp", policy=policy).plan(instance)
    assert layered.status.is_success and not layered.fallback_used
    assert layered.diagnostics["learned_method"] == "dkm"
    assert max(layered.violations.values()) <= max(max(proposal.violations.values()), 1e-5)
    # The layer alone, handed the same plan as warm start, gives the same projection.
    alone = make_planner("qp").plan(instance, proposal)
    np.testing.assert_allclose(layered.states, alone.states, atol=1e-9)
