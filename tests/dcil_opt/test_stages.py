"""The stage-by-stage form of the NLP (dcil_opt.stages): the same objective and rows, each stage
touching only its own variables, and a coupling it cannot carry refused."""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from dcil_opt import RobotWorld, TrajectoryNLP, load_instance
from dcil_opt.stages import stagewise, sum_terms
from dcil_opt.worlds import WORLDS

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


@pytest.mark.parametrize("world", WORLDS)
def test_the_stagewise_nlp_has_the_nlps_objective_and_rows(world):
    instance = load_instance(EXAMPLES / f"{world}.json")
    nlp, p = instance.world.nlp(), instance.parameter_vector
    softened = np.arange(0, nlp.n_g, 3)
    stages = stagewise(nlp, softened)
    function = ca.Function("stagewise", [stages.z, stages.p], [stages.objective, stages.constraints])
    rng = np.random.default_rng(0)
    for _ in range(3):
        y, slack = rng.normal(size=nlp.n_y), rng.uniform(size=softened.size)
        objective, rows = function(stages.initial_point(y, instance.parameters["previous_control"], slack), p)
        rows = np.asarray(rows).ravel()
        expected_objective, h, g = nlp.evaluate_plans(y[None], p[None])
        expected_g = g[0].copy()
        expected_g[softened] -= slack
        assert float(objective) == pytest.approx(expected_objective[0], rel=1e-10, abs=1e-10)
        np.testing.assert_allclose(rows[stages.h_rows], h[0], atol=1e-10)
        np.testing.assert_allclose(rows[stages.g_rows], expected_g, atol=1e-10)
        # The rows that carry the previous control (v_0 = u_prev, v_{k+1} = u_k) hold at this z.
        others = np.setdiff1d(np.arange(rows.size), np.concatenate([stages.h_rows, stages.g_rows]))
        np.testing.assert_allclose(rows[others], 0.0, atol=1e-12)
    assert sum(stages.stage_sizes) == stages.n_z == nlp.n_y + softened.size + stages.previous_control_index.size
    assert sorted(stages.equality) == sorted([True] * (rows.size - nlp.n_g) + [False] * nlp.n_g)


@pytest.mark.parametrize("world", ["robot", "driving"])
def test_every_row_and_stage_cost_touches_one_stage(world):
    """What FATROP's structure detection assumes: z stage by stage, each row after the variables
    it reads, and a Hessian without blocks between stages (the detection never checks it)."""
    instance = load_instance(EXAMPLES / f"{world}.json")
    stages = stagewise(instance.world.nlp(), np.arange(0, instance.world.nlp().n_g, 2))
    stage_of_z = np.repeat(np.arange(len(stages.stage_sizes)), stages.stage_sizes)
    jacobian = ca.jacobian(stages.constraints, stages.z).sparsity()
    rows, columns = np.asarray(jacobian.row()), np.asarray(jacobian.get_col())
    for row in range(int(stages.constraints.numel())):
        touched = np.unique(stage_of_z[columns[rows == row]])
        # A dynamics row reads stage k and k + 1; every other row one stage.
        assert touched.size == 1 or (touched.size == 2 and touched[1] == touched[0] + 1 and stages.equality[row])
    hessian = ca.hessian(stages.objective, stages.z)[0].sparsity()
    h_rows, h_columns = np.asarray(hessian.row()), np.asarray(hessian.get_col())
    assert np.all(stage_of_z[h_rows] == stage_of_z[h_columns])
    # The rate terms (robot: rate rows; driving: jerk and steering-rate costs) need v_k.
    assert stages.previous_control_index.shape == (instance.world.horizon + 1, instance.world.nlp().dynamics.n_u)


def test_sum_terms_adds_up_to_the_expression():
    x, w = ca.SX.sym("x", 3), ca.SX.sym("w")
    expression = w * (x[0] ** 2 + ca.sin(x[1])) - (x[2] - x[0]) ** 2 + 4.0 - (-x[1])
    terms = sum_terms(expression, x)
    assert len(terms) == 5
    total = ca.Function("total", [x, w], [ca.sum1(ca.vertcat(*terms)) - expression])
    for point in np.random.default_rng(1).normal(size=(5, 4)):
        assert abs(float(total(point[:3], point[3]))) <= 1e-12


def test_a_cost_that_couples_distant_stages_is_refused():
    world = RobotWorld()
    base = world.nlp()

    def final_minus_first(trajectory, params, ops):
        gap = trajectory.states[..., -1, 0:1] - trajectory.states[..., 1, 0:1]
        return ops.sqrt(gap * gap + 1.0)

    coupled = TrajectoryNLP(base.dynamics, base.horizon, base.dt, base.groups, final_minus_first)
    with pytest.raises(ValueError, match="objective term couples stage"):
        stagewise(coupled)
