"""The staged unroll (one running sum per integration stage) against explicit Euler step by step."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
import torch

from dcil_opt.dynamics import Dynamics, KinematicBicycle, Unicycle
from dcil_opt.ops import CASADI, NUMPY, TORCH, array_to_symbolic, symbolic_to_array

MODELS = [Unicycle(), KinematicBicycle()]
DT, HORIZON = 0.2, 20


def stepped(model: Dynamics) -> Dynamics:
    """The same model with its stages removed: ``unroll`` then applies ``step`` H times."""
    return type("Stepped" + type(model).__name__, (type(model),), {"integration_stages": None})()


def draws(model: Dynamics, batch: tuple[int, ...], seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    return rng.normal(size=batch + (model.n_x,)), rng.normal(size=batch + (HORIZON, model.n_u))


@pytest.mark.parametrize("model", MODELS, ids=lambda m: type(m).__name__)
@pytest.mark.parametrize("batch", [(), (7,), (2, 3)])
def test_the_staged_unroll_is_bit_identical_to_stepping_in_numpy_and_in_torch(model, batch):
    assert model.integration_stages is not None
    state, controls = draws(model, batch)
    reference = stepped(model).unroll(state, controls, DT, NUMPY)
    assert reference.shape == batch + (HORIZON + 1, model.n_x)
    np.testing.assert_array_equal(model.unroll(state, controls, DT, NUMPY), reference)
    # Each backend against itself: torch's sin and tan may differ from NumPy's in the last bit.
    state, controls = torch.tensor(state), torch.tensor(controls)
    torch.testing.assert_close(model.unroll(state, controls, DT, TORCH), stepped(model).unroll(state, controls, DT, TORCH),
                               rtol=0.0, atol=0.0)


@pytest.mark.parametrize("model", MODELS, ids=lambda m: type(m).__name__)
def test_the_staged_unroll_is_the_same_casadi_function(model):
    x = ca.SX.sym("x", model.n_x)
    u = ca.SX.sym("u", HORIZON * model.n_u)

    def function(dynamics: Dynamics) -> ca.Function:
        states = dynamics.unroll(symbolic_to_array(x), symbolic_to_array(u).reshape(HORIZON, model.n_u), DT, CASADI)
        return ca.Function("unroll", [x, u], [array_to_symbolic(states.reshape(-1))])

    state, controls = draws(model, (), seed=1)
    values = [np.asarray(function(m)(state, controls.reshape(-1))).ravel() for m in (model, stepped(model))]
    np.testing.assert_array_equal(values[0], values[1])
    np.testing.assert_array_equal(values[0], stepped(model).unroll(state, controls, DT, NUMPY).ravel())


@pytest.mark.parametrize("model", MODELS, ids=lambda m: type(m).__name__)
def test_the_staged_unroll_has_the_gradients_of_stepping(model):
    # DCIL's correction differentiates through the unroll twice (its steps, then the loss).
    state, controls = (torch.tensor(a, requires_grad=True) for a in draws(model, (4,), seed=2))
    weights = torch.tensor(np.random.default_rng(3).normal(size=(4, HORIZON + 1, model.n_x)))

    def derivatives(dynamics: Dynamics) -> list[torch.Tensor]:
        value = torch.sum(weights * torch.sin(dynamics.unroll(state, controls, DT, TORCH)))
        first = torch.autograd.grad(value, (state, controls), create_graph=True)
        second = torch.autograd.grad(sum(g.square().sum() for g in first), (state, controls))
        return [*first, *second]

    for a, b in zip(derivatives(model), derivatives(stepped(model))):
        torch.testing.assert_close(a, b, rtol=1e-12, atol=1e-12)
