"""The generated correction gradient (CasADi forward and vector-Jacobian product) against the
autograd reference: the same y, the same gradients, and which backend a policy uses."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from dcil_opt import WORLDS as REGISTERED
from dcil_opt import DrivingWorld, RobotWorld
from dcil_opt.correction import (CorrectionConfig, FastCorrection, complete, correct, generated_completion,
                                 generated_correction)
from dcil_opt.policy import Policy, normalisation_from

from studies.framework.profiles import training_setup
from studies.worlds import study_world

from ..learned_fixtures import smoke_data

WORLDS = {name: world() for name, world in REGISTERED.items()}


def perturbed_batch(world: str, n: int, seed: int = 0):
    """Smoke p and expert controls moved off the expert's plan, so the correction has work to do."""
    train_data, _, _ = smoke_data(world)
    nlp = WORLDS[world].nlp()
    index = np.arange(n) % len(train_data.parameters)
    _, controls = nlp.variables.split(train_data.targets[index])
    controls = controls + np.random.default_rng(seed).normal(size=controls.shape) * 0.3
    return nlp, torch.tensor(train_data.parameters[index]), torch.tensor(controls)


def reference_completion(nlp, controls: torch.Tensor, p: torch.Tensor, config: CorrectionConfig) -> torch.Tensor:
    corrected = correct(nlp, controls, p, config, create_graph=True)
    return complete(nlp, p[:, nlp.parameters.slice("initial_state")], corrected)


@pytest.mark.parametrize("world", REGISTERED)
def test_generated_forward_and_gradient_equal_autograd(world):
    nlp, p, controls = perturbed_batch(world, 8)
    config = CorrectionConfig(step_size=study_world(world).correction_step, n_steps=5)
    weights = torch.randn(8, nlp.n_y, dtype=torch.float64, generator=torch.Generator().manual_seed(1))
    results = []
    for completion in (lambda u: reference_completion(nlp, u, p, config),
                       lambda u: generated_completion(FastCorrection(nlp, config), u, p)):
        u = controls.clone().requires_grad_(True)
        y = completion(u)
        (weights * y).sum().backward()
        results.append((y.detach(), u.grad))
    (y_reference, g_reference), (y_generated, g_generated) = results
    uncorrected = complete(nlp, p[:, nlp.parameters.slice("initial_state")], controls)
    assert torch.abs(y_reference - uncorrected).max() > 1e-6  # the correction did move the plan
    assert torch.abs(y_generated - y_reference).max() <= 1e-9
    torch.testing.assert_close(g_generated, g_reference, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("world", REGISTERED)
def test_gradcheck_of_the_generated_function(world):
    nlp, p, controls = perturbed_batch(world, 2)
    p.requires_grad_(True)  # p is data: no gradient, and none computed
    fast = FastCorrection(nlp, CorrectionConfig(step_size=study_world(world).correction_step, n_steps=3))
    u = controls.clone().requires_grad_(True)
    assert torch.autograd.gradcheck(lambda v: generated_completion(fast, v, p.detach()), (u,), eps=1e-6, atol=1e-5)
    generated_completion(fast, u, p).sum().backward()
    assert p.grad is None and u.grad is not None


@pytest.mark.parametrize("world", REGISTERED)
def test_a_policy_gets_the_same_parameter_gradients_from_both_backends(world):
    train_data, _, _ = smoke_data(world)
    config = training_setup(world, "dcil", "smoke").training
    nlp = WORLDS[world].nlp()
    batch = np.arange(6)  # an index array copies: the cached arrays are read-only
    normalisation = normalisation_from(nlp, "dcil", train_data.images, train_data.measurements, train_data.targets,
                                       train_data.parameters)
    torch.manual_seed(0)
    policy = Policy(WORLDS[world], config.policy_config(WORLDS[world], train_data), normalisation)
    policy.train()
    image, p = torch.as_tensor(train_data.images[batch]), torch.as_tensor(train_data.parameters[batch])
    measurement = torch.as_tensor(train_data.measurements[batch], dtype=torch.float32)
    target = torch.as_tensor(train_data.targets[batch])
    gradients = {}
    for backend in ("autograd", "generated"):
        policy.config = dataclasses.replace(policy.config,
                                            correction=dataclasses.replace(policy.config.correction, backend=backend))
        policy.zero_grad()
        torch.manual_seed(1)  # the same dropout masks
        loss, _ = policy.loss(policy(image, measurement, p, training_step=True), target, p)
        loss.backward()
        gradients[backend] = {name: parameter.grad.clone() for name, parameter in policy.named_parameters()}
    assert any(float(g.abs().max()) > 0 for g in gradients["autograd"].values())
    for name, gradient in gradients["autograd"].items():
        torch.testing.assert_close(gradients["generated"][name], gradient, rtol=1e-5, atol=1e-7, msg=name)


def test_the_backend_a_policy_corrects_with():
    robot, driving = RobotWorld().nlp(), DrivingWorld().nlp()
    cpu = torch.device("cpu")
    assert generated_correction(robot, CorrectionConfig(), cpu) is generated_correction(robot, CorrectionConfig(), cpu)
    assert generated_correction(robot, CorrectionConfig(backend="autograd"), cpu) is None
    assert generated_correction(robot, CorrectionConfig(backend="generated"), torch.device("cuda")) is None
    assert generated_correction(driving, CorrectionConfig(step_size=1e-5), cpu) is None  # auto: too large to win
    assert generated_correction(driving, CorrectionConfig(step_size=1e-5, backend="generated"), cpu) is not None
    with pytest.raises(ValueError, match="CorrectionConfig.backend"):
        CorrectionConfig(backend="jit")


def test_evaluation_without_a_graph_returns_detached_corrected_plans():
    train_data, _, _ = smoke_data("robot")
    config = training_setup("robot", "dcil", "smoke").training
    nlp = WORLDS["robot"].nlp()
    normalisation = normalisation_from(nlp, "dcil", train_data.images, train_data.measurements, train_data.targets,
                                       train_data.parameters)
    policy = Policy(WORLDS["robot"], config.policy_config(WORLDS["robot"], train_data), normalisation)
    raw = (3 * torch.randn(4, nlp.horizon * nlp.dynamics.n_u, generator=torch.Generator().manual_seed(0)))
    raw.requires_grad_(True)
    p = torch.as_tensor(train_data.parameters[np.arange(4)])
    plans = {}
    for backend in ("generated", "autograd"):
        policy.config = dataclasses.replace(policy.config,
                                            correction=dataclasses.replace(policy.config.correction, backend=backend))
        plans[backend] = policy.decode(raw, p, correct_now=True, create_graph=False)
        assert not plans[backend].requires_grad
    uncorrected = policy.decode(raw, p, correct_now=False, create_graph=False)
    assert torch.abs(plans["autograd"] - uncorrected).max() > 1e-6
    assert torch.abs(plans["generated"] - plans["autograd"]).max() <= 1e-9
