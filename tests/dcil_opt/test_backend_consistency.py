"""h, g, d, J and their Jacobians agree between CasADi (SX, MX), torch and NumPy (DESIGN §1)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
import torch

from dcil_opt import WORLDS as REGISTERED
from dcil_opt import DrivingWorld
from dcil_opt.ops import CASADI, array_to_symbolic, symbolic_to_array

# Every registered world (smaller where its default structure is slow to build), and variants.
SMALLER = {"driving": dict(n_segments=6)}
WORLDS = {
    **{name: world(**SMALLER.get(name, {})) for name, world in REGISTERED.items()},
    "driving_with_obstacles": DrivingWorld(n_segments=4, n_obstacles=2, horizon=8),
}
RTOL = 1e-9


def random_point(world, seed: int, batch: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """Random (y, p) where constraints are active and inactive alike (positions within ~10 m)."""
    nlp = world.nlp()
    rng = np.random.default_rng(seed)
    y = rng.normal(scale=3.0, size=(batch, nlp.n_y))
    p = rng.normal(scale=3.0, size=(batch, nlp.n_p))
    layout = nlp.parameters
    if "obstacles" in layout:
        radii = p[:, layout.slice("obstacles")].reshape(batch, -1, 3)
        radii[..., 2] = np.abs(radii[..., 2])
        p[:, layout.slice("obstacles")] = radii.reshape(batch, -1)
    for name in ("lane_left", "lane_right"):
        if name in layout:  # monotone x so segments have length, a lateral offset per side
            n = layout.blocks[name].shape[0]
            xs = np.sort(rng.uniform(-15, 25, size=(batch, n)), axis=1) + np.arange(n)
            ys = rng.normal(scale=1.0, size=(batch, n)) + (2.0 if name == "lane_left" else -2.0)
            p[:, layout.slice(name)] = np.stack([xs, ys], axis=-1).reshape(batch, -1)
    if "v_max" in layout:
        p[:, layout.slice("v_max")] = np.abs(p[:, layout.slice("v_max")]) + 1.0
    return y, p


def close(a, b) -> None:
    a, b = np.asarray(a, float), np.asarray(b, float)
    assert a.shape == b.shape
    scale = np.maximum(1.0, np.abs(b))
    assert np.max(np.abs(a - b) / scale) <= RTOL, np.max(np.abs(a - b) / scale)


FUNCTIONS = ("equalities", "inequalities", "imitation_distance", "task_cost", "objective")


@pytest.mark.parametrize("world_name", WORLDS)
@pytest.mark.parametrize("function", FUNCTIONS)
def test_numpy_torch_casadi_agree(world_name, function):
    world = WORLDS[world_name]
    nlp = world.nlp()
    y, p = random_point(world, seed=hash((world_name, function)) % 2**32)
    reference = getattr(nlp, function)(y, p)
    torch_value = getattr(nlp, function)(torch.tensor(y), torch.tensor(p)).numpy()
    close(torch_value, reference)
    compiled = {
        "equalities": nlp.casadi.equalities, "inequalities": nlp.casadi.inequalities,
        "objective": nlp.casadi.objective,
    }
    for kind in (ca.SX, ca.MX):
        y_sym, p_sym = kind.sym("y", nlp.n_y), kind.sym("p", nlp.n_p)
        expression = array_to_symbolic(
            getattr(nlp, function)(symbolic_to_array(y_sym), symbolic_to_array(p_sym)), kind
        )
        evaluate = ca.Function("f", [y_sym, p_sym], [expression])
        for i in range(y.shape[0]):
            close(np.asarray(evaluate(y[i], p[i])).ravel(), np.atleast_1d(reference[i]))
            if function in compiled:
                close(np.asarray(compiled[function](y[i], p[i])).ravel(), np.atleast_1d(reference[i]))


@pytest.mark.parametrize("world_name", WORLDS)
@pytest.mark.parametrize("batch", (1, 4))
def test_generated_plan_evaluation_matches_numpy(world_name, batch):
    """The learned planners' one-call objective, h and g (the fast path) against NumPy's."""
    world = WORLDS[world_name]
    nlp = world.nlp()
    y, p = random_point(world, seed=7, batch=batch)
    objective, h, g = nlp.evaluate_plans(y, p)
    close(objective, nlp.objective(y, p))
    close(h, nlp.equalities(y, p))
    close(g, nlp.inequalities(y, p))


@pytest.mark.parametrize("world_name", WORLDS)
def test_every_group_agrees_and_is_labelled(world_name):
    world = WORLDS[world_name]
    nlp = world.nlp()
    y, p = random_point(world, seed=7)
    numpy_groups = nlp.group_values(y, p)
    torch_groups = nlp.group_values(torch.tensor(y), torch.tensor(p))
    y_sym, p_sym = ca.SX.sym("y", nlp.n_y), ca.SX.sym("p", nlp.n_p)
    symbolic = nlp.group_values(symbolic_to_array(y_sym), symbolic_to_array(p_sym))
    assert list(numpy_groups) == list(nlp.group_names)
    for name, values in numpy_groups.items():
        assert values.shape == (y.shape[0], nlp.group_slices[name].stop - nlp.group_slices[name].start)
        close(torch_groups[name].numpy(), values)
        evaluate = ca.Function("g", [y_sym, p_sym], [array_to_symbolic(symbolic[name])])
        for i in range(y.shape[0]):
            close(np.asarray(evaluate(y[i], p[i])).ravel(), values[i])
        # Each group is exercised on both sides of its boundary by the random point.
        assert np.any(values > 0) and np.any(values < 0), name
    assert len(nlp.inequality_labels) == nlp.n_g


@pytest.mark.parametrize("world_name", WORLDS)
@pytest.mark.parametrize("function", ("equalities", "inequalities", "objective"))
def test_casadi_jacobian_matches_torch_autograd(world_name, function):
    world = WORLDS[world_name]
    nlp = world.nlp()
    y, p = random_point(world, seed=11, batch=2)
    casadi_jacobian = {
        "equalities": nlp.casadi.jacobian_equalities,
        "inequalities": nlp.casadi.jacobian_inequalities,
    }
    y_sym, p_sym = ca.SX.sym("y", nlp.n_y), ca.SX.sym("p", nlp.n_p)
    objective = array_to_symbolic(nlp.objective(symbolic_to_array(y_sym), symbolic_to_array(p_sym)))
    casadi_jacobian["objective"] = ca.Function("jf", [y_sym, p_sym], [ca.jacobian(objective, y_sym)])
    for i in range(y.shape[0]):
        p_t = torch.tensor(p[i])
        auto = torch.autograd.functional.jacobian(
            lambda y_t: getattr(nlp, function)(y_t, p_t), torch.tensor(y[i])
        ).numpy()
        close(np.asarray(casadi_jacobian[function](y[i], p[i])).reshape(auto.shape), auto)


@pytest.mark.parametrize("world_name", REGISTERED)
def test_casadi_jacobian_matches_finite_differences(world_name):
    """An independent check of the derivative: central differences on the NumPy evaluation."""
    world = WORLDS[world_name]
    nlp = world.nlp()
    y, p = random_point(world, seed=3, batch=1)
    y, p = y[0], p[0]
    jacobian = np.asarray(nlp.casadi.jacobian_inequalities(y, p))
    step = 1e-6
    numeric = np.stack(
        [(nlp.inequalities(y + step * e, p) - nlp.inequalities(y - step * e, p)) / (2 * step) for e in np.eye(nlp.n_y)],
        axis=1,
    )
    # Points next to a kink (closest-segment switch, clamp) would differ; random points are not.
    assert np.max(np.abs(jacobian - numeric)) < 1e-5


@pytest.mark.parametrize("world_name", REGISTERED)
def test_torch_float32_and_batch_shapes(world_name):
    world = WORLDS[world_name]
    nlp = world.nlp()
    y, p = random_point(world, seed=5, batch=6)
    g64 = nlp.inequalities(y, p)
    g32 = nlp.inequalities(torch.tensor(y, dtype=torch.float32), torch.tensor(p, dtype=torch.float32))
    assert g32.dtype == torch.float32
    np.testing.assert_allclose(g32.numpy(), g64, rtol=1e-4, atol=1e-3)
    # Extra leading batch axes and a single unbatched point give the same numbers.
    g_nested = nlp.inequalities(y.reshape(2, 3, -1), p.reshape(2, 3, -1))
    np.testing.assert_allclose(g_nested.reshape(6, -1), g64, rtol=0, atol=0)
    np.testing.assert_allclose(nlp.inequalities(y[0], p[0]), g64[0], rtol=0, atol=0)


@pytest.mark.parametrize("world_name", REGISTERED)
def test_dynamics_step_agrees_across_backends(world_name):
    world = WORLDS[world_name]
    dynamics, rng = world.dynamics, np.random.default_rng(2)
    x = rng.normal(size=(8, dynamics.n_x))
    u = rng.normal(size=(8, dynamics.n_u)) * 0.5
    reference = dynamics.step(x, u, 0.1)
    close(dynamics.step(torch.tensor(x), torch.tensor(u), 0.1).numpy(), reference)
    for kind in (ca.SX, ca.MX):
        xs, us = kind.sym("x", dynamics.n_x), kind.sym("u", dynamics.n_u)
        step = ca.Function("f", [xs, us], [array_to_symbolic(
            dynamics.step(symbolic_to_array(xs), symbolic_to_array(us), 0.1, CASADI), kind)])
        for i in range(8):
            close(np.asarray(step(x[i], u[i])).ravel(), reference[i])


def test_unroll_satisfies_the_equalities():
    world = WORLDS["driving"]
    nlp = world.nlp()
    y, p = random_point(world, seed=9, batch=3)
    controls = torch.tensor(np.random.default_rng(1).normal(size=(3, nlp.horizon, 2)))
    x_init = torch.tensor(p[:, nlp.parameters.slice("initial_state")])
    states = nlp.unroll(x_init, controls)
    from dcil_opt import TORCH

    y_complete = nlp.variables.join(states, controls, TORCH)
    assert torch.max(torch.abs(nlp.equalities(y_complete, torch.tensor(p)))) < 1e-12
