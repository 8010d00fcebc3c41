"""DCIL's completion and inequality correction (paper §IV-B, IV-C; docs/design.md §5), batched in torch.

Completion unrolls the NLP's dynamics from x_init, so h(y) = 0 by construction. Correction takes
``n_steps`` gradient steps on the controls,

    u <- u - gamma * grad_u || ReLU(alpha * g(u, f_compl(u))) ||_2^2,

with the states following the unroll. At training time the steps are part of the graph
(``create_graph=True``), so the loss sees through them; at test time :class:`FastCorrection`
evaluates the same gradient from a generated CasADi function, with no autograd graph.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

import casadi as ca
import numpy as np
import torch

from .ops import CASADI, TORCH, array_to_symbolic, symbolic_to_array
from .transcription import TrajectoryNLP


@dataclass(frozen=True)
class CorrectionConfig:
    """gamma (step size), n_steps (n_grad) and per-group alpha overrides (else the groups' own)."""

    step_size: float = 1e-3
    n_steps: int = 5
    alpha: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not (np.isfinite(self.step_size) and self.step_size > 0):
            raise ValueError(f"CorrectionConfig.step_size must be > 0, got {self.step_size!r}")
        if isinstance(self.n_steps, bool) or not isinstance(self.n_steps, int) or self.n_steps < 0:
            raise ValueError(f"CorrectionConfig.n_steps must be an integer >= 0, got {self.n_steps!r}")


def alpha_vector(nlp: TrajectoryNLP, overrides: Mapping[str, float] = {}) -> np.ndarray:
    """alpha for every row of g: each group's weight (or its override)."""
    unknown = sorted(set(overrides) - set(nlp.group_names))
    if unknown:
        raise ValueError(f"alpha overrides for unknown groups {unknown}; groups are {list(nlp.group_names)}")
    alpha = np.empty(nlp.n_g)
    for group in nlp.groups:
        alpha[nlp.group_slices[group.name]] = overrides.get(group.name, group.alpha)
    return alpha


def complete(nlp: TrajectoryNLP, initial_state: torch.Tensor, controls: torch.Tensor) -> torch.Tensor:
    """y ``(B, n_y)`` from x_init ``(B, n_x)`` and controls ``(B, H, n_u)`` (differentiable)."""
    return nlp.variables.join(nlp.unroll(initial_state, controls, TORCH), controls, TORCH)


def inequality_penalty(nlp: TrajectoryNLP, y: torch.Tensor, p: torch.Tensor, alpha: torch.Tensor) -> torch.Tensor:
    """``||ReLU(alpha * g(y, p))||_2^2`` per sample, shape ``(B,)``."""
    return torch.sum(torch.relu(alpha * nlp.inequalities(y, p)) ** 2, dim=-1)


def correct(nlp: TrajectoryNLP, controls: torch.Tensor, p: torch.Tensor, config: CorrectionConfig,
            create_graph: bool) -> torch.Tensor:
    """The corrected controls after ``config.n_steps`` steps (autograd path).

    ``create_graph=True`` keeps the steps differentiable (training); ``False`` gives the same
    numbers without a graph to backpropagate through afterwards.
    """
    initial_state = p[..., nlp.parameters.slice("initial_state")]
    alpha = torch.as_tensor(alpha_vector(nlp, config.alpha), dtype=p.dtype, device=p.device)
    for _ in range(config.n_steps):
        if not controls.requires_grad:
            controls = controls.detach().requires_grad_(True)
        with torch.enable_grad():
            penalty = inequality_penalty(nlp, complete(nlp, initial_state, controls), p, alpha).sum()
            (gradient,) = torch.autograd.grad(penalty, controls, create_graph=create_graph)
        controls = controls - config.step_size * gradient
        if not create_graph:
            controls = controls.detach()
    return controls


class FastCorrection:
    """The correction at test time from a generated CasADi gradient (no autograd), batched.

    All ``n_steps`` steps and the completion are one generated function, so a plan costs one call
    into CasADi (at batch 1 the calls, not the arithmetic, dominate). Built once per NLP and alpha;
    ``__call__`` takes NumPy controls ``(B, H, n_u)`` and p ``(B, n_p)`` and returns the corrected
    controls and the completed y.
    """

    def __init__(self, nlp: TrajectoryNLP, config: CorrectionConfig = CorrectionConfig()):
        self.nlp, self.config = nlp, config
        n_u = nlp.dynamics.n_u
        controls = ca.SX.sym("u", nlp.horizon * n_u)
        p = ca.SX.sym("p", nlp.n_p)
        x_init = symbolic_to_array(p)[nlp.parameters.slice("initial_state")]

        def completed(u: ca.SX) -> ca.SX:
            control_array = symbolic_to_array(u).reshape(nlp.horizon, n_u)
            states = nlp.unroll(x_init, control_array, CASADI)
            return array_to_symbolic(nlp.variables.join(states, control_array, CASADI))

        alpha = ca.DM(alpha_vector(nlp, config.alpha))
        # One step's gradient as a function of u, so the unrolled steps share its graph.
        penalty = ca.sumsqr(ca.fmax(alpha * nlp.casadi.inequalities(completed(controls), p), 0))
        step = ca.Function("correction_step", [controls, p],
                           [controls - config.step_size * ca.gradient(penalty, controls)])
        corrected = controls
        for _ in range(config.n_steps):
            corrected = step(corrected, p)
        self._function = ca.Function("correct_and_complete", [controls, p], [corrected, completed(corrected)])
        self._maps: dict[int, ca.Function] = {}

    def _mapped(self, batch: int) -> ca.Function:
        if batch not in self._maps:
            self._maps[batch] = self._function if batch == 1 else self._function.map(batch)
        return self._maps[batch]

    def __call__(self, controls: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        controls = np.asarray(controls, float)
        batch = controls.shape[0]
        u = controls.reshape(batch, -1).T  # CasADi maps over columns
        p_columns = np.asarray(p, float).reshape(batch, -1).T
        corrected, y = self._mapped(batch)(u, p_columns)
        return np.asarray(corrected).T.reshape(controls.shape), np.asarray(y).T
