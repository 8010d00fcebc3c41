"""DCIL's soft loss (paper Eq. 'sotloss', docs/design.md §5.4) and its terms, batched in torch."""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from .ops import TORCH
from .transcription import TrajectoryNLP, imitation_distance_terms

NORMS = ("unsquared", "squared")


@dataclass(frozen=True)
class SoftLossConfig:
    """L = d + lambda_g ||ReLU(alpha g)|| + lambda_h ||h|| (+ lambda_u sum_j w_j ||u_j - u_GT,j||^2).

    ``norm="unsquared"`` (default) is DC3's official code and the paper; ``"squared"`` squares the
    two norms (the ablation). ``lambda_u`` weighs the regulariser on the controls: the squared
    error to the expert's controls, i.e. to what an inverse dynamics model of the ground-truth
    states gives (the SDE's inverse-dynamics term).
    """

    lambda_g: float = 0.5
    lambda_h: float = 0.5
    lambda_u: float = 0.0
    norm: str = "unsquared"
    # One weight per control channel on its squared error in the lambda_u term (None: all 1). In
    # SI units one std of the driving labels' steering (0.09 rad) costs 1/246 of one std of their
    # acceleration (1.4 m/s^2), so a steering the positions do not pin down (at a standstill) is
    # almost free; weights of 1/std^2 (relative) count both in units of their spread.
    control_weights: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        if self.norm not in NORMS:
            raise ValueError(f"SoftLossConfig.norm must be one of {NORMS}, got {self.norm!r}")
        for name in ("lambda_g", "lambda_h", "lambda_u"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"SoftLossConfig.{name} must be >= 0, got {getattr(self, name)!r}")
        if self.control_weights is not None:
            weights = tuple(float(w) for w in self.control_weights)  # JSON gives lists
            if not weights or not all(math.isfinite(w) and w > 0 for w in weights):
                raise ValueError(f"SoftLossConfig.control_weights must be > 0, one per control, got "
                                 f"{self.control_weights!r}")
            object.__setattr__(self, "control_weights", weights)


def label_distance(nlp: TrajectoryNLP, y_hat: torch.Tensor, y_true: torch.Tensor) -> torch.Tensor:
    """d(y_GT, y_hat) of docs/design.md §5 per sample against the labels, ``(B,)`` (:meth:`TrajectoryNLP.imitation_distance`
    is the same d against the reference states in p)."""
    states_true, _ = nlp.variables.split(y_true)
    return imitation_distance_terms(nlp.trajectory(y_hat), states_true, TORCH)[..., 0]


def displacement_errors(nlp: TrajectoryNLP, y_hat: torch.Tensor, y_true: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Open-loop position errors of a plan against the expert's, per sample ``(B,)`` each, in m:
    the average displacement over k = 1..H (ADE) and the final one at k = H (FDE)."""
    states_hat, _ = nlp.variables.split(y_hat)
    states_true, _ = nlp.variables.split(y_true)
    error = torch.linalg.vector_norm(states_hat[..., 1:, :2] - states_true[..., 1:, :2], dim=-1)
    return error.mean(dim=-1), error[..., -1]


def other_state_error(nlp: TrajectoryNLP, y_hat: torch.Tensor, y_true: torch.Tensor) -> torch.Tensor:
    """Squared error over k = 1..H of the state components d leaves out (those after the position
    and the heading: the car's speed; none for the unicycle), per sample ``(B,)``."""
    states_hat, _ = nlp.variables.split(y_hat)
    states_true, _ = nlp.variables.split(y_true)
    return torch.sum((states_hat[..., 1:, 3:] - states_true[..., 1:, 3:]) ** 2, dim=(-2, -1))


def soft_loss(nlp: TrajectoryNLP, y_hat: torch.Tensor, y_true: torch.Tensor, p: torch.Tensor,
              alpha: torch.Tensor, config: SoftLossConfig,
              lambda_x: float = 0.0) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """Mean soft loss over the batch and its per-term means (for the training log).

    ``lambda_x`` > 0 adds the :func:`other_state_error` term (logged as ``states``): for a method
    whose network outputs the states and whose loss has no dynamics term (IL), nothing else
    trains those components, yet the tracker follows the planned speed."""
    distance = label_distance(nlp, y_hat, y_true)
    violation = torch.relu(alpha * nlp.inequalities(y_hat, p))
    residual = nlp.equalities(y_hat, p)
    if config.norm == "squared":
        g_term, h_term = torch.sum(violation**2, dim=-1), torch.sum(residual**2, dim=-1)
    else:  # sqrt(x + eps): the norm is not differentiable at 0, where a feasible plan sits
        g_term = torch.sqrt(torch.sum(violation**2, dim=-1) + 1e-12)
        h_term = torch.sqrt(torch.sum(residual**2, dim=-1) + 1e-12)
    _, controls_hat = nlp.variables.split(y_hat)
    _, controls_true = nlp.variables.split(y_true)
    squared = (controls_hat - controls_true) ** 2
    if config.control_weights is not None:
        if len(config.control_weights) != squared.shape[-1]:
            raise ValueError(f"SoftLossConfig.control_weights has {len(config.control_weights)} entries; the NLP has "
                             f"{squared.shape[-1]} controls {list(nlp.dynamics.control_names)}")
        squared = squared * torch.as_tensor(config.control_weights, dtype=squared.dtype, device=squared.device)
    u_term = torch.sum(squared, dim=(-2, -1))
    loss = distance + config.lambda_g * g_term + config.lambda_h * h_term + config.lambda_u * u_term
    terms = {"distance": distance.mean(), "inequality": g_term.mean(), "equality": h_term.mean(),
             "controls": u_term.mean()}
    if lambda_x > 0:
        x_term = other_state_error(nlp, y_hat, y_true)
        loss = loss + lambda_x * x_term
        terms["states"] = x_term.mean()
    return loss.mean(), terms
