"""DCIL's completion and inequality correction (paper §IV-B, IV-C; docs/design.md §5), batched in torch.

Completion unrolls the NLP's dynamics from x_init, so h(y) = 0 by construction. Correction takes
``n_steps`` gradient steps on the controls,

    u <- u - gamma * grad_u || ReLU(alpha * g(u, f_compl(u))) ||_2^2,

with the states following the unroll. gamma is one number, or one per control channel (a diagonal
preconditioner: where the penalty's curvature differs by orders of magnitude between the
channels, one common gamma that is stable in the stiff one does not move the others). Two
implementations give the same numbers:

* :func:`correct`, in torch: at training time the steps are part of the autograd graph
  (``create_graph=True``), so the loss sees through them. The reference, and the path on devices
  other than the CPU.
* :class:`FastCorrection`, one generated CasADi function for completion and correction (test
  time), and its generated vector-Jacobian product; :func:`generated_completion` makes the pair a
  torch function, so training on the CPU backpropagates through the steps without building a
  torch graph of them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property, lru_cache
from typing import Mapping, Sequence

import casadi as ca
import numpy as np
import torch
from torch.autograd.function import once_differentiable

from .ops import CASADI, TORCH, array_to_symbolic, symbolic_to_array
from .transcription import TrajectoryNLP


BACKENDS = ("auto", "generated", "autograd")

# "auto" takes the generated path on the CPU when one sample's correction is at most this many
# CasADi instructions. The CasADi VM costs ~3 ns per instruction and sample, torch's batched graph
# mostly per operation, so the generated path wins on small NLPs and loses on large ones. Forward +
# backward of the five steps at batch 64 on one core, generated over autograd time: the robot's
# (9.0e3 instructions) 0.2-0.25; the driving one's (4.3e5 since the closest segment is chosen before
# the distance is evaluated, 1.05e6 before) 1.45 (2.9 before). The limit stays below both.
GENERATED_INSTRUCTION_LIMIT = 100_000


@dataclass(frozen=True)
class CorrectionConfig:
    """gamma (step size: one for all controls, or a tuple with one per control channel, in the
    NLP's control order), n_steps (n_grad), per-group alpha overrides (else the groups' own) and
    the backend that evaluates the correction for a policy (``Policy.decode``): ``"autograd"``
    (:func:`correct`, a torch graph of the steps; the reference), ``"generated"``
    (:class:`FastCorrection` and its vector-Jacobian product; CPU only, elsewhere autograd) or
    ``"auto"`` (generated on the CPU for NLPs up to :data:`GENERATED_INSTRUCTION_LIMIT`). The two
    agree to rounding (~1e-15 relative), not bit for bit, so trained weights depend on it."""

    step_size: float | tuple[float, ...] = 1e-3
    n_steps: int = 5
    alpha: Mapping[str, float] = field(default_factory=dict)
    backend: str = "auto"

    def __post_init__(self) -> None:
        if isinstance(self.step_size, Sequence) and not isinstance(self.step_size, str):
            object.__setattr__(self, "step_size", tuple(float(step) for step in self.step_size))  # JSON gives lists
        steps = self.step_size if isinstance(self.step_size, tuple) else (self.step_size,)
        if not steps or not all(isinstance(step, (int, float)) and np.isfinite(step) and step > 0 for step in steps):
            raise ValueError(f"CorrectionConfig.step_size must be > 0 (or a tuple of such, one per control), "
                             f"got {self.step_size!r}")
        if isinstance(self.n_steps, bool) or not isinstance(self.n_steps, int) or self.n_steps < 0:
            raise ValueError(f"CorrectionConfig.n_steps must be an integer >= 0, got {self.n_steps!r}")
        if self.backend not in BACKENDS:
            raise ValueError(f"CorrectionConfig.backend must be one of {BACKENDS}, got {self.backend!r}")


def step_vector(nlp: TrajectoryNLP, step_size: float | tuple[float, ...]) -> np.ndarray:
    """gamma per control channel, ``(n_u,)``: a scalar repeated, or the per-channel tuple checked
    against the NLP's controls."""
    n_u = nlp.dynamics.n_u
    if not isinstance(step_size, tuple):
        return np.full(n_u, float(step_size))
    if len(step_size) != n_u:
        raise ValueError(f"CorrectionConfig.step_size has {len(step_size)} entries; the NLP has {n_u} controls "
                         f"{list(nlp.dynamics.control_names)}")
    return np.asarray(step_size, float)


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
    step = torch.as_tensor(step_vector(nlp, config.step_size), dtype=controls.dtype, device=controls.device)
    for _ in range(config.n_steps):
        if not controls.requires_grad:
            controls = controls.detach().requires_grad_(True)
        with torch.enable_grad():
            penalty = inequality_penalty(nlp, complete(nlp, initial_state, controls), p, alpha).sum()
            (gradient,) = torch.autograd.grad(penalty, controls, create_graph=create_graph)
        controls = controls - step * gradient
        if not create_graph:
            controls = controls.detach()
    return controls


class FastCorrection:
    """The correction from a generated CasADi gradient (no autograd), batched.

    All ``n_steps`` steps and the completion are one generated function, so a plan costs one call
    into CasADi (at batch 1 the calls, not the arithmetic, dominate). Built once per NLP and alpha;
    ``__call__`` takes NumPy controls ``(B, H, n_u)`` and p ``(B, n_p)`` and returns the corrected
    controls and the completed y; :meth:`vjp` is the reverse derivative of that y in the controls,
    for training (built on first use: a planner never needs it).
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
        step_size = ca.DM(np.tile(step_vector(nlp, config.step_size), nlp.horizon))  # u is time-major
        # One step's gradient as a function of u, so the unrolled steps share its graph.
        penalty = ca.sumsqr(ca.fmax(alpha * nlp.casadi.inequalities(completed(controls), p), 0))
        step = ca.Function("correction_step", [controls, p],
                           [controls - step_size * ca.gradient(penalty, controls)])
        corrected = controls
        for _ in range(config.n_steps):
            corrected = step(corrected, p)
        y = completed(corrected)
        self._function = ca.Function("correct_and_complete", [controls, p], [corrected, y])
        self._symbols = (controls, p, y)
        self._maps: dict[tuple[str, int, int], ca.Function] = {}

    @property
    def instructions(self) -> int:
        """Scalar instructions of one sample's correction and completion (what a call costs)."""
        return int(self._function.n_instructions())

    @cached_property
    def _vjp(self) -> ca.Function:
        controls, p, y = self._symbols
        adjoint = ca.SX.sym("adjoint_y", self.nlp.n_y)
        # Reverse mode through the steps: second derivatives of the penalty, no p adjoint (data).
        return ca.Function("correct_and_complete_vjp", [controls, p, adjoint],
                           [ca.jtimes(y, controls, adjoint, True)])

    def _mapped(self, function: ca.Function, batch: int, threads: int) -> ca.Function:
        """``function`` over ``batch`` columns, in ``threads`` threads (each column alone, so the
        numbers do not depend on the thread count)."""
        key = (function.name(), batch, threads)
        if key not in self._maps:
            if batch == 1:
                self._maps[key] = function
            else:
                self._maps[key] = function.map(batch, "thread", threads) if threads > 1 else function.map(batch)
        return self._maps[key]

    def __call__(self, controls: np.ndarray, p: np.ndarray, threads: int = 1) -> tuple[np.ndarray, np.ndarray]:
        controls = np.asarray(controls, float)
        batch = controls.shape[0]
        u = controls.reshape(batch, -1).T  # CasADi maps over columns
        p_columns = np.asarray(p, float).reshape(batch, -1).T
        corrected, y = self._mapped(self._function, batch, threads)(u, p_columns)
        return np.asarray(corrected).T.reshape(controls.shape), np.asarray(y).T

    def vjp(self, controls: np.ndarray, p: np.ndarray, adjoint_y: np.ndarray, threads: int = 1) -> np.ndarray:
        """``(dy/du)^T adjoint_y`` per sample, ``(B, H, n_u)``, for y of :meth:`__call__`."""
        controls = np.asarray(controls, float)
        batch = controls.shape[0]
        columns = [np.asarray(a, float).reshape(batch, -1).T for a in (controls, p, adjoint_y)]
        return np.asarray(self._mapped(self._vjp, batch, threads)(*columns)).T.reshape(controls.shape)


class _GeneratedCompletion(torch.autograd.Function):
    """y from controls and p through :class:`FastCorrection`; backward through its :meth:`vjp`."""

    @staticmethod
    def forward(ctx, controls: torch.Tensor, p: torch.Tensor, fast: FastCorrection) -> torch.Tensor:
        ctx.save_for_backward(controls, p)
        ctx.fast = fast
        _, y = fast(_float64(controls), _float64(p), torch.get_num_threads())
        return torch.as_tensor(np.ascontiguousarray(y), dtype=controls.dtype)

    @staticmethod
    @once_differentiable
    def backward(ctx, adjoint_y: torch.Tensor) -> tuple[torch.Tensor | None, None, None]:
        if not ctx.needs_input_grad[0]:
            return None, None, None
        controls, p = ctx.saved_tensors
        adjoint = ctx.fast.vjp(_float64(controls), _float64(p), _float64(adjoint_y), torch.get_num_threads())
        return torch.as_tensor(adjoint, dtype=controls.dtype), None, None  # p is data: no gradient


def _float64(tensor: torch.Tensor) -> np.ndarray:
    return tensor.detach().to(torch.float64).numpy()


def generated_completion(fast: FastCorrection, controls: torch.Tensor, p: torch.Tensor) -> torch.Tensor:
    """The corrected, completed y ``(B, n_y)`` of CPU controls ``(B, H, n_u)`` and p ``(B, n_p)``,
    differentiable in the controls: the numbers of ``complete(correct(...))`` (to rounding), with a
    generated CasADi forward and vector-Jacobian product in float64 instead of a torch graph of the
    steps. The gradient in p is not computed (p is data)."""
    return _GeneratedCompletion.apply(controls, p, fast)


def generated_correction(nlp: TrajectoryNLP, config: CorrectionConfig, device: torch.device) -> FastCorrection | None:
    """The generated correction ``config.backend`` asks for on ``device``, or None for the
    autograd path; built once per NLP and correction (the same object for every call)."""
    if config.backend == "autograd" or device.type != "cpu":
        return None  # on an accelerator the steps stay there, in torch
    fast = shared_fast_correction(nlp, config)
    if config.backend == "auto" and fast.instructions > GENERATED_INSTRUCTION_LIMIT:
        return None
    return fast


def shared_fast_correction(nlp: TrajectoryNLP, config: CorrectionConfig) -> FastCorrection:
    """The :class:`FastCorrection` of ``nlp`` and ``config``'s step size, step count and alpha,
    built once per process: the driving one's graph takes seconds to build, and every closed-loop
    episode makes a new planner."""
    return _fast_correction(nlp, config.step_size, config.n_steps, tuple(sorted(config.alpha.items())))


# 64: the budget study's correction-step levels (up to 6) of its two correcting methods in all
# three worlds fit in one process.
@lru_cache(maxsize=64)
def _fast_correction(nlp: TrajectoryNLP, step_size: float | tuple[float, ...], n_steps: int,
                     alpha: tuple[tuple[str, float], ...]) -> FastCorrection:
    return FastCorrection(nlp, CorrectionConfig(step_size, n_steps, dict(alpha)))
