"""Completion, correction, soft loss and training (issue 4)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from dcil_opt import DrivingWorld, RobotWorld
from dcil_opt.correction import (CorrectionConfig, FastCorrection, alpha_vector, complete, correct, inequality_penalty,
                                 step_vector)
from dcil_opt.losses import SoftLossConfig, displacement_errors, soft_loss
from dcil_opt.ops import TORCH
from dcil_opt.training import TrainingConfig, load_checkpoint, save_checkpoint, train

from studies.worlds import study_world

from ..conftest import straight_lane
from ..learned_fixtures import smoke_data, trained


def driving_batch(n: int = 6, seed: int = 0):
    """Realistic driving parameters (lane, some stop lines) and controls that violate them."""
    world, rng = DrivingWorld(horizon=6, n_segments=4), np.random.default_rng(seed)
    left, right = straight_lane(n_points=5)
    p = np.stack([world.instance([0, rng.uniform(-1.5, 1.5), rng.uniform(-0.3, 0.3), rng.uniform(2, 9)], left, right,
                                 stop_line=[[12, -2], [12, 2]] if k % 2 else None).parameter_vector for k in range(n)])
    controls = rng.normal(size=(n, world.horizon, 2)) * [2.0, 0.3]
    return world.nlp(), p, controls


def test_gradcheck_through_completion_and_correction():
    nlp, p, controls = driving_batch(n=2)
    p_t = torch.tensor(p)
    config = CorrectionConfig(step_size=1e-2, n_steps=3)

    def corrected_y(u):
        corrected = correct(nlp, u, p_t, config, create_graph=True)
        return complete(nlp, p_t[:, nlp.parameters.slice("initial_state")], corrected)

    assert torch.autograd.gradcheck(corrected_y, (torch.tensor(controls, requires_grad=True),), eps=1e-6, atol=1e-5)


def test_training_time_correction_changes_the_gradient():
    nlp, p, controls = driving_batch()
    p_t = torch.tensor(p)
    alpha = torch.tensor(alpha_vector(nlp))
    gradients = []
    for n_steps in (0, 5):
        u = torch.tensor(controls, requires_grad=True)
        corrected = correct(nlp, u, p_t, CorrectionConfig(step_size=1e-3, n_steps=n_steps), create_graph=True)
        y = complete(nlp, p_t[:, nlp.parameters.slice("initial_state")], corrected)
        inequality_penalty(nlp, y, p_t, alpha).sum().backward()
        gradients.append(u.grad.clone())
    assert torch.max(torch.abs(gradients[0] - gradients[1])) > 1e-3


def test_fast_path_equals_autograd():
    nlp, p, controls = driving_batch(n=8)
    config = CorrectionConfig()  # gamma = 1e-3, n_grad = 5
    autograd = correct(nlp, torch.tensor(controls), torch.tensor(p), config, create_graph=False).numpy()
    fast, y = FastCorrection(nlp, config)(controls, p)
    assert np.abs(autograd - controls).max() > 1e-2  # the correction did move the controls
    assert np.abs(fast - autograd).max() <= 1e-9
    np.testing.assert_allclose(y, complete(nlp, torch.tensor(p[:, nlp.parameters.slice("initial_state")]),
                                           torch.tensor(fast)).numpy(), atol=1e-12)


def test_per_channel_step_sizes():
    """gamma per control channel: equal entries are the scalar step bit for bit, on both paths;
    each channel moves by its own gamma; JSON's lists become tuples; a wrong count or a
    non-positive entry is refused, naming the field."""
    nlp, p, controls = driving_batch(n=4)
    p_t, u = torch.tensor(p), torch.tensor(controls)
    one_step = lambda step: correct(nlp, u, p_t, CorrectionConfig(step_size=step, n_steps=1), False)  # noqa: E731
    assert torch.equal(one_step(1e-3), one_step((1e-3, 1e-3)))
    fast_scalar, _ = FastCorrection(nlp, CorrectionConfig(step_size=1e-3))(controls, p)
    fast_tuple, _ = FastCorrection(nlp, CorrectionConfig(step_size=(1e-3, 1e-3)))(controls, p)
    assert np.array_equal(fast_scalar, fast_tuple)
    moved_by_scalar = (one_step(1e-3) - u).numpy()
    moved = (one_step((1e-3, 1e-5)) - u).numpy()  # one step: gamma_c times the same gradient
    np.testing.assert_allclose(moved[..., 0], moved_by_scalar[..., 0], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(moved[..., 1], 1e-2 * moved_by_scalar[..., 1], rtol=1e-10, atol=1e-15)
    fast, _ = FastCorrection(nlp, CorrectionConfig(step_size=(3e-3, 1e-5)))(controls, p)
    reference = correct(nlp, u, p_t, CorrectionConfig(step_size=(3e-3, 1e-5)), False).numpy()
    assert np.abs(fast - reference).max() <= 1e-9
    assert CorrectionConfig(step_size=[3e-3, 1e-5]).step_size == (3e-3, 1e-5)
    with pytest.raises(ValueError, match="step_size has 3 entries; the NLP has 2 controls"):
        correct(nlp, u, p_t, CorrectionConfig(step_size=(1e-3, 1e-3, 1e-3)), False)
    for bad in ((1e-3, 0.0), (), (1e-3, float("nan")), -1.0):
        with pytest.raises(ValueError, match="CorrectionConfig.step_size"):
            CorrectionConfig(step_size=bad)


def test_correction_lowers_the_violation():
    nlp, p, controls = driving_batch()
    p_t, alpha = torch.tensor(p), torch.tensor(alpha_vector(nlp))
    x0 = p_t[:, nlp.parameters.slice("initial_state")]
    before = inequality_penalty(nlp, complete(nlp, x0, torch.tensor(controls)), p_t, alpha)
    corrected = correct(nlp, torch.tensor(controls), p_t, CorrectionConfig(step_size=1e-3, n_steps=5), False)
    after = inequality_penalty(nlp, complete(nlp, x0, corrected), p_t, alpha)
    assert torch.all(after <= before + 1e-12) and torch.sum(after) < 0.5 * torch.sum(before)


def test_soft_loss_norms():
    nlp, p, controls = driving_batch()
    p_t = torch.tensor(p)
    y = complete(nlp, p_t[:, nlp.parameters.slice("initial_state")], torch.tensor(controls))
    alpha = torch.tensor(alpha_vector(nlp))
    unsquared, terms = soft_loss(nlp, y, y, p_t, alpha, SoftLossConfig(lambda_g=1.0, lambda_h=1.0))
    squared, terms_sq = soft_loss(nlp, y, y, p_t, alpha, SoftLossConfig(lambda_g=1.0, lambda_h=1.0, norm="squared"))
    assert terms["distance"] == 0 and terms["equality"] < 1e-5
    violation = torch.relu(alpha * nlp.inequalities(y, p_t))
    assert torch.isclose(unsquared, torch.norm(violation, dim=-1).mean(), rtol=1e-6)
    assert torch.isclose(squared, (torch.norm(violation, dim=-1) ** 2).mean(), rtol=1e-6)
    with pytest.raises(ValueError, match="norm"):
        SoftLossConfig(norm="cubed")


def test_the_control_term_weighs_each_control_channel():
    nlp, p, controls = driving_batch()
    p_t, alpha = torch.tensor(p), torch.tensor(alpha_vector(nlp))
    x0 = p_t[:, nlp.parameters.slice("initial_state")]
    y = complete(nlp, x0, torch.tensor(controls))
    # The same states, other controls: only the lambda_u term sees them (a 0.1 m/s^2, 0.01 rad offset).
    states, u = nlp.variables.split(y)
    other = nlp.variables.join(states, u + torch.tensor([0.1, 0.01]), TORCH)
    terms = {weights: soft_loss(nlp, other, y, p_t, alpha, SoftLossConfig(0.0, 0.0, 1.0, control_weights=weights))[1]
             for weights in (None, (1.0, 1.0), (1.0, 250.0), (0.5, 1e-9))}
    per_step = {None: 0.01 + 1e-4, (1.0, 1.0): 0.01 + 1e-4, (1.0, 250.0): 0.01 + 250 * 1e-4, (0.5, 1e-9): 0.005}
    for weights, expected in per_step.items():
        assert float(terms[weights]["controls"]) == pytest.approx(nlp.horizon * expected, rel=1e-6, abs=1e-12), weights
    for bad in ((), (1.0, -1.0), (1.0, float("nan"))):
        with pytest.raises(ValueError, match="control_weights"):
            SoftLossConfig(control_weights=bad)
    with pytest.raises(ValueError, match="control_weights has 3 entries"):
        soft_loss(nlp, other, y, p_t, alpha, SoftLossConfig(control_weights=(1.0, 1.0, 1.0)))
    assert SoftLossConfig(control_weights=[1, 2]).control_weights == (1.0, 2.0)  # as read back from JSON


def test_displacement_errors_of_a_shifted_plan():
    # Every planned position 3 m east and 4 m north of the expert's: ADE = FDE = 5 m; a plan that
    # drifts linearly to 5 m at k = H has FDE 5 m and ADE the mean of the ramp.
    nlp, p, controls = driving_batch()
    y = complete(nlp, torch.tensor(p)[:, nlp.parameters.slice("initial_state")], torch.tensor(controls))
    states, u = nlp.variables.split(y)
    shifted = nlp.variables.join(states + torch.tensor([3.0, 4.0, 0.0, 0.0]), u, TORCH)
    ade, fde = displacement_errors(nlp, shifted, y)
    assert torch.allclose(ade, torch.full_like(ade, 5.0)) and torch.allclose(fde, torch.full_like(fde, 5.0))
    ramp = torch.arange(nlp.horizon + 1, dtype=y.dtype)[:, None] / nlp.horizon * torch.tensor([3.0, 4.0, 0.0, 0.0])
    ade, fde = displacement_errors(nlp, nlp.variables.join(states + ramp, u, TORCH), y)
    assert torch.allclose(fde, torch.full_like(fde, 5.0))
    assert torch.allclose(ade, torch.full_like(ade, 5.0 * (nlp.horizon + 1) / (2 * nlp.horizon)))


@pytest.mark.parametrize("world, method", [("robot", "il"), ("robot", "sl"), ("robot", "dkm"), ("robot", "dcil"),
                                           ("driving", "il"), ("driving", "sl"), ("driving", "dkm"),
                                           ("driving", "dcil")])
def test_training_reduces_the_validation_loss(world, method):
    _, log = trained(world, method)
    losses = [entry["val_loss"] for entry in log]
    assert min(losses[1:]) < losses[0]
    assert all(entry["val_fde_m"] >= 0 and np.isfinite(entry["val_ade_m"]) for entry in log)


def test_dcil_plans_after_correction_on_held_out_samples():
    policy, _ = trained("robot", "dcil")
    _, _, test = smoke_data("robot")
    with torch.no_grad():
        image, measurement = torch.as_tensor(test.images), torch.as_tensor(test.measurements, dtype=torch.float32)
        p = torch.as_tensor(test.parameters)
        raw = policy.raw_output(image, measurement, p)
        before = policy.decode(raw, p, correct_now=False, create_graph=False)
        after = policy.decode(raw, p, correct_now=True, create_graph=False)
    nlp, alpha = policy.nlp, policy.alpha.double()
    assert torch.abs(nlp.equalities(after, p)).max() <= 1e-5  # paper footnote
    assert inequality_penalty(nlp, after, p, alpha).sum() < inequality_penalty(nlp, before, p, alpha).sum()


def test_a_fixed_seed_gives_the_identical_checkpoint(tmp_path):
    train_data, validation, _ = smoke_data("robot")
    states = []
    for _ in range(2):
        policy, _ = train(RobotWorld(), TrainingConfig("dcil", epochs=2, batch_size=16, seed=3, progress=False),
                          train_data, validation)
        states.append(policy.state_dict())
    for name in states[0]:
        assert torch.equal(states[0][name], states[1][name]), name
    assert not torch.are_deterministic_algorithms_enabled()  # train() restores the caller's setting


def test_checkpoints_round_trip_and_refuse_another_world(tmp_path):
    policy, log = trained("robot", "dkm")
    path = tmp_path / "dkm.pt"
    save_checkpoint(path, policy, RobotWorld(), log)
    loaded, world, loaded_log = load_checkpoint(path, RobotWorld())
    assert world == RobotWorld() and loaded_log == log
    for name, value in policy.state_dict().items():
        assert torch.equal(value, loaded.state_dict()[name])
    with pytest.raises(ValueError, match="trained for"):
        load_checkpoint(path, RobotWorld(horizon=12))
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="cannot read checkpoint"):
        load_checkpoint(tmp_path / "junk.pt")


def test_driving_correction_step_is_stable():
    """Per channel gamma_c * lambda_max,c < 2, and the preconditioned Hessian's spectral radius
    < 2: the driving correction must not amplify errors (one gamma of 1e-3 did, ~1e10-fold over
    five steps, and training diverged). The acceleration's step is large enough to move a plan
    (gamma_a * lambda_max,a > 0.1), which one gamma of 1e-5 is not."""
    train_data, _, _ = smoke_data("driving")
    nlp = DrivingWorld().nlp()
    alpha = torch.as_tensor(alpha_vector(nlp), dtype=torch.float64)
    steps = step_vector(nlp, study_world("driving").correction_step)
    generator = torch.Generator().manual_seed(0)
    largest = np.zeros(nlp.dynamics.n_u)
    radius = 0.0
    for i in range(0, len(train_data.targets), max(1, len(train_data.targets) // 6)):
        p = torch.as_tensor(train_data.parameters[i:i + 1])
        _, controls = nlp.variables.split(train_data.targets[i])
        x0 = p[:, nlp.parameters.slice("initial_state")]
        u = torch.as_tensor(controls) + 0.3 * torch.randn(controls.shape, generator=generator, dtype=torch.float64)
        penalty = lambda v: inequality_penalty(nlp, complete(nlp, x0, v[None]), p, alpha).sum()  # noqa: E731
        hessian = torch.autograd.functional.hessian(penalty, u).reshape(u.numel(), u.numel()).numpy()
        for channel in range(nlp.dynamics.n_u):  # u is time-major: channel c at c, c + n_u, ...
            block = hessian[channel::nlp.dynamics.n_u, channel::nlp.dynamics.n_u]
            largest[channel] = max(largest[channel], np.abs(np.linalg.eigvalsh(block)).max())
        root = np.sqrt(np.tile(steps, nlp.horizon))
        radius = max(radius, np.abs(np.linalg.eigvalsh(root[:, None] * hessian * root[None, :])).max())
    assert np.all(steps * largest < 2.0) and radius < 2.0
    acceleration = nlp.dynamics.control_names.index("a")
    assert steps[acceleration] * largest[acceleration] > 0.1
    assert 1e-3 * largest.max() > 2.0  # the paper's one gamma would be unstable here, which is why it differs


def test_the_network_sees_only_the_chosen_measurement_entries():
    """The robot profiles drop the previous control (v, omega) from what the network sees."""
    policy, _ = trained("robot", "dcil")
    assert policy.config.measurement_inputs == (2, 3) and policy.measurement_size == 4
    train_data, _, _ = smoke_data("robot")
    image = torch.as_tensor(train_data.images[:3])
    measurement = torch.as_tensor(train_data.measurements[:3], dtype=torch.float32)
    p = torch.as_tensor(train_data.parameters[:3])
    with torch.no_grad():
        reference = policy.raw_output(image, measurement, p)
        other_control = measurement.clone()
        other_control[:, :2] += 0.5
        assert torch.equal(policy.raw_output(image, other_control, p), reference)
        other_goal = measurement.clone()
        other_goal[:, 2] += 2.0
        assert not torch.equal(policy.raw_output(image, other_goal, p), reference)


@pytest.mark.parametrize("inputs", [(), (2, 2), (0, 9)])
def test_bad_measurement_inputs_are_refused_naming_the_field(inputs):
    train_data, _, _ = smoke_data("robot")
    with pytest.raises(ValueError, match="TrainingConfig.measurement_inputs"):
        TrainingConfig("dcil", measurement_inputs=inputs).policy_config(RobotWorld(), train_data)


@pytest.mark.parametrize("method", ["il", "sl", "dkm", "dcil"])
def test_only_il_regresses_the_speed_that_its_loss_otherwise_leaves_untrained(method):
    # IL outputs the states and has no dynamics term: without the states term its planned speed,
    # which the vehicle tracker follows, would get no gradient at all.
    from dcil_opt.policy import regresses_states

    nlp, p, controls = driving_batch(n=3)
    p_t = torch.tensor(p)
    y_true = complete(nlp, p_t[:, nlp.parameters.slice("initial_state")], torch.tensor(controls))
    states, planned_controls = nlp.variables.split(y_true)
    states = states.clone()
    states[..., 1:, 3] += 0.5  # every planned speed 0.5 m/s off, positions and headings exact
    y_hat = nlp.variables.join(states, planned_controls, TORCH).requires_grad_(True)
    alpha = torch.as_tensor(alpha_vector(nlp))
    config = SoftLossConfig(lambda_g=0.0, lambda_h=0.0)
    loss, terms = soft_loss(nlp, y_hat, y_true, p_t, alpha, config, lambda_x=1.0 if regresses_states(method) else 0.0)
    (gradient,) = torch.autograd.grad(loss, y_hat)
    speed_gradient = nlp.variables.split(gradient)[0][..., 1:, 3]
    if method == "il":
        assert terms["states"].item() == pytest.approx(nlp.horizon * 0.25)
        assert torch.all(speed_gradient > 0)
    else:
        assert "states" not in terms and torch.all(speed_gradient == 0)


def test_the_other_state_error_is_zero_for_the_unicycle():
    from dcil_opt.losses import other_state_error

    nlp = RobotWorld().nlp()
    y = torch.randn(2, nlp.n_y, dtype=torch.float64)
    assert torch.all(other_state_error(nlp, y, torch.zeros_like(y)) == 0)
