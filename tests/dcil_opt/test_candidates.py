"""Candidate segments: the driving NLP with each point's closest-segment search restricted to a
few segments given in p has the NLP's values and derivatives wherever the candidates hold, on
every backend; the check says when they do not."""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from dcil_opt import NUMPY, TORCH, DrivingWorld, RobotWorld, load_instance, parse_instance
from dcil_opt.geometry import closest_segments, segment_window, signed_distance_to_candidates, signed_distance_to_polyline
from solvers import make_planner

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def polyline_of(seed: int, vertices: int = 8) -> np.ndarray:
    """A wavy boundary of ``vertices`` points, ~4 m apart."""
    rng = np.random.default_rng(seed)
    x = np.cumsum(rng.uniform(3.0, 5.0, vertices))
    return np.stack([x, rng.uniform(-1.0, 1.0, vertices)], axis=-1)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 10_000), count=st.integers(1, 7))
def test_candidates_around_the_closest_segment_give_the_polyline_distance(seed, count):
    polyline = polyline_of(seed)
    rng = np.random.default_rng(seed + 1)
    px, py = rng.uniform(-2.0, 40.0, 25), rng.uniform(-6.0, 6.0, 25)
    candidates, first = segment_window(polyline, px, py, count)
    closest = closest_segments(px, py, polyline)
    assert np.all((first <= closest) & (closest < first + count))
    for ops, wrap in ((NUMPY, np.asarray), (TORCH, lambda a: torch.as_tensor(a, dtype=torch.float64))):
        expected = np.asarray(signed_distance_to_polyline(wrap(px), wrap(py), wrap(polyline), ops))
        got = np.asarray(signed_distance_to_candidates(wrap(px), wrap(py), wrap(candidates), ops))
        np.testing.assert_array_equal(got, expected)


def lagrangian_hessian(nlp) -> ca.Function:
    """``(y, p, multipliers) ->`` the Hessian in y of f + multipliers . g (what IPOPT evaluates)."""
    y, p, objective, _, g = nlp.symbolic(ca.SX)
    multipliers = ca.SX.sym("multipliers", nlp.n_g)
    return ca.Function("hess_l", [y, p, multipliers], [ca.hessian(objective + ca.dot(multipliers, g), y)[0]])


def driving_step():
    instance = load_instance(EXAMPLES / "driving.json")
    plan = make_planner("ipopt").plan(instance)
    return instance, plan


def test_the_candidate_nlp_has_the_nlps_values_and_derivatives_where_the_candidates_hold():
    instance, plan = driving_step()
    world, nlp = instance.world, instance.world.nlp()
    y, p = nlp.variables.join(plan.states, plan.controls, NUMPY), instance.parameter_vector
    weights = np.random.default_rng(0).uniform(0.0, 1.0, nlp.n_g)  # multipliers of g
    for count in (1, 3):
        chosen = world.segment_candidates(instance.parameters, plan.states, count)
        assert chosen.hold(world.closest_segment_indices(instance.parameters, plan.states))
        candidate = world.candidate_nlp(count)
        assert candidate.n_y == nlp.n_y and candidate.inequality_labels == nlp.inequality_labels
        p_candidate = candidate.parameters.pack({**instance.parameters, **chosen.blocks})
        full, restricted = nlp.casadi, candidate.casadi
        for name in ("objective", "inequalities", "jacobian_inequalities", "equalities"):
            np.testing.assert_array_equal(np.asarray(getattr(restricted, name)(y, p_candidate)),
                                          np.asarray(getattr(full, name)(y, p)), err_msg=name)
        for got, expected in zip(restricted.objective_derivatives(y, p_candidate), full.objective_derivatives(y, p)):
            np.testing.assert_allclose(np.asarray(got), np.asarray(expected), rtol=0, atol=1e-12)
        np.testing.assert_allclose(np.asarray(lagrangian_hessian(candidate)(y, p_candidate, weights)),
                                   np.asarray(lagrangian_hessian(nlp)(y, p, weights)), rtol=0, atol=1e-12)
        # The NumPy evaluation of the same function agrees with CasADi's.
        np.testing.assert_allclose(candidate.inequalities(y, p_candidate), nlp.inequalities(y, p), rtol=0, atol=1e-12)
        # Candidates chosen at the start state alone do not hold at a plan that drives on.
        stay = np.repeat(plan.states[:1], len(plan.states), axis=0)
        assert not world.segment_candidates(instance.parameters, stay, count).hold(
            world.closest_segment_indices(instance.parameters, plan.states))


def test_the_guess_without_a_warm_start_drives_along_the_lane():
    instance, plan = driving_step()
    guess = instance.world.candidate_guess(instance)
    states = guess.states
    assert states.shape == plan.states.shape and guess.controls.shape == plan.controls.shape
    assert np.isfinite(states).all() and np.isfinite(guess.controls).all()
    # Along the lane at no more than the speed limit: ahead of the start, inside the corridor, on
    # the start's heading branch (a heading 2 pi away would ask the car to turn on the spot).
    assert np.all(np.diff(states[:, 0] * np.cos(states[0, 2]) + states[:, 1] * np.sin(states[0, 2])) >= 0)
    assert np.all(states[:, 3] <= instance.parameters["v_max"][0] + 1e-12)
    assert np.all(np.abs(states[:, 2] - instance.initial_state[2]) < np.pi / 2)
    inside_left = -signed_distance_to_polyline(states[:, 0], states[:, 1], instance.parameters["lane_left"], NUMPY)
    inside_right = signed_distance_to_polyline(states[:, 0], states[:, 1], instance.parameters["lane_right"], NUMPY)
    assert np.all(inside_left > 0) and np.all(inside_right > 0)
    for heading in (np.pi - 0.05, -np.pi + 0.05, 3 * np.pi):  # the lane turned to face -x, heading on any branch
        turned = rotated_about_the_start(instance, heading)
        assert np.all(np.abs(turned.world.candidate_guess(turned).states[:, 2] - heading) < np.pi / 2)


def rotated_about_the_start(instance, heading: float):
    """``instance`` rotated about its start so that its initial heading is ``heading`` (rad)."""
    state = instance.initial_state
    angle = heading - state[2]
    rotation = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    turn = lambda points: (np.asarray(points) - state[:2]) @ rotation.T + state[:2]
    fields = instance.world.instance_fields(instance)
    fields.update(state=[*state[:2], heading, *state[3:]], lane_left=turn(fields["lane_left"]).tolist(),
                  lane_right=turn(fields["lane_right"]).tolist(), stop_line=turn(fields["stop_line"]).tolist())
    return parse_instance(fields)


def test_a_world_without_segment_searches_has_only_its_nlp():
    world = RobotWorld()
    assert world.candidate_nlp(3) is world.nlp()
    assert DrivingWorld().candidate_nlp(0) is DrivingWorld().nlp()
