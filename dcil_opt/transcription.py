"""Direct transcription of a planning step into one parametric NLP (paper §IV-A, docs/design.md §1).

    min_y   w_imitation * d(y_ref, y) + w_task * J(y, p)
    s.t.    h(y, p) = 0     x_0 = x_init,  x_{k+1} = x_k + dt f_c(x_k, u_k)
            g(y, p) <= 0    the constraint groups, in order

:class:`TrajectoryNLP` knows nothing of solvers. Every function takes y ``(..., n_y)`` and p
``(..., n_p)`` of one backend (NumPy, torch, or CasADi object arrays; see :mod:`dcil_opt.ops`) and
is batched on the leading axes. :meth:`TrajectoryNLP.casadi` builds the CasADi functions once.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Callable, Mapping, Sequence

import casadi as ca
import numpy as np

from .constraints import ConstraintGroup, Trajectory
from .dynamics import Dynamics
from .ops import CASADI, Array, ArrayOps, array_to_symbolic, ops_for, symbolic_to_array
from .parameters import ParameterBlock, ParameterLayout, TrajectoryLayout

TaskCost = Callable[[Trajectory, Mapping[str, Array], ArrayOps], Array]
"""A world's task cost J: ``(trajectory, parameter views, ops) -> (..., 1)``."""


def imitation_distance_terms(trajectory: Trajectory, reference_states: Array, ops: ArrayOps) -> Array:
    """Paper Eq. (loss): sum over k = 1..H of position error squared and heading error measured on
    the unit circle, ``(cos a - cos b)^2 + (sin a - sin b)^2``. Returns ``(..., 1)``."""
    states, reference = trajectory.states[..., 1:, :], reference_states[..., 1:, :]
    dx = states[..., 0:1] - reference[..., 0:1]
    dy = states[..., 1:2] - reference[..., 1:2]
    dcos = ops.cos(states[..., 2:3]) - ops.cos(reference[..., 2:3])
    dsin = ops.sin(states[..., 2:3]) - ops.sin(reference[..., 2:3])
    per_step = dx * dx + dy * dy + dcos * dcos + dsin * dsin
    return ops.sum(per_step, axis=-2)


@dataclass(frozen=True)
class CasadiFunctions:
    """Compiled CasADi functions of one NLP, all of signature ``(y, p)``."""

    objective: ca.Function
    equalities: ca.Function
    inequalities: ca.Function
    jacobian_equalities: ca.Function
    jacobian_inequalities: ca.Function
    linearisation: ca.Function
    """``(y, p) -> (h, g, jac_h, jac_g)`` in one call: the subexpressions g and its Jacobian share
    are evaluated once (the QP layer's linearisation)."""
    objective_derivatives: ca.Function
    """``(y, p) -> (gradient, Hessian)`` of the objective in y."""
    completion: ca.Function
    """``(x_init (n_x), controls (H * n_u, row-major)) -> y``: the unrolled trajectory."""
    evaluation: ca.Function
    """``(y, p) -> (objective, h, g)`` in one call: what a learned plan reports
    (:meth:`TrajectoryNLP.evaluate_plans`)."""


class TrajectoryNLP:
    """The transcribed NLP of one world structure; build once, evaluate many times."""

    def __init__(
        self,
        dynamics: Dynamics,
        horizon: int,
        dt: float,
        groups: Sequence[ConstraintGroup],
        task_cost: TaskCost,
        task_blocks: Sequence[ParameterBlock] = (),
    ):
        if not (isinstance(horizon, int) and horizon >= 1):
            raise ValueError(f"horizon must be an integer >= 1, got {horizon!r}")
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be > 0 s, got {dt!r}")
        names = [group.name for group in groups]
        if len(set(names)) != len(names):
            raise ValueError(f"constraint group names must be unique, got {names}")
        self.dynamics = dynamics
        self.horizon = horizon
        self.dt = float(dt)
        self.groups = tuple(groups)
        self.task_cost_terms = task_cost
        self.variables = TrajectoryLayout(horizon, dynamics.n_x, dynamics.n_u)
        common = [
            ParameterBlock("initial_state", (dynamics.n_x,), "measured state x_init"),
            ParameterBlock("previous_control", (dynamics.n_u,), "control applied before k = 0"),
            ParameterBlock("reference_states", (horizon + 1, dynamics.n_x), "y_ref states for d"),
            ParameterBlock("objective_weights", (2,), "[w_imitation, w_task]"),
        ]
        group_blocks = [block for group in groups for block in group.parameter_blocks()]
        self.parameters = ParameterLayout([*common, *group_blocks, *task_blocks])
        sizes = [group.size(horizon) for group in groups]
        offsets = np.cumsum([0, *sizes])
        self.group_slices: dict[str, slice] = {
            group.name: slice(int(offsets[i]), int(offsets[i + 1])) for i, group in enumerate(groups)
        }
        self.inequality_labels: list[str] = [label for g in groups for label in g.labels(horizon)]
        self._evaluation_maps: dict[int, ca.Function] = {}  # evaluate_plans' function per batch size

    # --- sizes -----------------------------------------------------------------------------
    @property
    def n_y(self) -> int:
        return self.variables.size

    @property
    def n_p(self) -> int:
        return self.parameters.size

    @property
    def n_h(self) -> int:
        return (self.horizon + 1) * self.dynamics.n_x

    @property
    def n_g(self) -> int:
        return len(self.inequality_labels)

    @property
    def group_names(self) -> tuple[str, ...]:
        return tuple(group.name for group in self.groups)

    # --- evaluation ------------------------------------------------------------------------
    def trajectory(self, y: Array) -> Trajectory:
        return Trajectory(*self.variables.split(y))

    def unroll(self, initial_state: Array, controls: Array, ops: ArrayOps | None = None) -> Array:
        """Completion: states ``(..., H + 1, n_x)`` from x_init ``(..., n_x)`` and controls
        ``(..., H, n_u)`` by iterating the discrete dynamics (differentiable in torch)."""
        return self.dynamics.unroll(initial_state, controls, self.dt, ops)

    def equalities(self, y: Array, p: Array) -> Array:
        """h(y, p): ``x_0 - x_init`` then ``x_{k+1} - f(x_k, u_k)``, shape ``(..., n_h)``."""
        ops = ops_for(y)
        params = self.parameters.unpack(p)
        states, controls = self.variables.split(y)
        successors = self.dynamics.step(states[..., :-1, :], controls, self.dt, ops)
        start = states[..., 0:1, :] - params["initial_state"][..., None, :]
        residual = ops.concatenate([start, states[..., 1:, :] - successors], axis=-2)
        return ops.flatten_trailing(residual, 2)

    def group_values(self, y: Array, p: Array) -> dict[str, Array]:
        """Each group's values ``(..., size)``, keyed by group name."""
        ops = ops_for(y)
        params = self.parameters.unpack(p)
        trajectory = self.trajectory(y)
        return {group.name: group.evaluate(trajectory, params, ops) for group in self.groups}

    def inequalities(self, y: Array, p: Array) -> Array:
        """g(y, p), shape ``(..., n_g)``, groups concatenated in order; feasible where <= 0."""
        return ops_for(y).concatenate(list(self.group_values(y, p).values()), axis=-1)

    def imitation_distance(self, y: Array, p: Array) -> Array:
        """d(y_ref, y) of docs/design.md §5 against the ``reference_states`` block, shape ``(...,)``."""
        ops = ops_for(y)
        reference = self.parameters.unpack(p)["reference_states"]
        return imitation_distance_terms(self.trajectory(y), reference, ops)[..., 0]

    def task_cost(self, y: Array, p: Array) -> Array:
        """The world's task cost J(y, p), shape ``(...,)``."""
        ops = ops_for(y)
        return self.task_cost_terms(self.trajectory(y), self.parameters.unpack(p), ops)[..., 0]

    def objective(self, y: Array, p: Array) -> Array:
        """``w_imitation * d + w_task * J`` with the weights from p, shape ``(...,)``."""
        ops = ops_for(y)
        params = self.parameters.unpack(p)
        trajectory = self.trajectory(y)
        weights = params["objective_weights"]
        imitation = imitation_distance_terms(trajectory, params["reference_states"], ops)
        task = self.task_cost_terms(trajectory, params, ops)
        return (weights[..., 0:1] * imitation + weights[..., 1:2] * task)[..., 0]

    def violations(self, y: np.ndarray, p: np.ndarray) -> dict[str, float]:
        """Largest violation per group (0 when satisfied) and the equality residual ``dynamics``
        (largest |h|), for one NumPy (y, p)."""
        y, p = np.asarray(y, float), np.asarray(p, float)
        return self.violations_of(self.inequalities(y, p), self.equalities(y, p))

    def violations_of(self, g: np.ndarray, h: np.ndarray) -> dict[str, float]:
        """:meth:`violations` from already evaluated g and h of one plan (e.g. a solver's own)."""
        g, h = np.asarray(g, float), np.asarray(h, float)
        result = {name: float(max(0.0, g[part].max())) if g[part].size else 0.0
                  for name, part in self.group_slices.items()}
        result["dynamics"] = float(np.abs(h).max()) if h.size else 0.0
        return result

    # --- CasADi ----------------------------------------------------------------------------
    def symbolic(self, kind: type = ca.SX) -> tuple[ca.SX | ca.MX, ...]:
        """``(y, p, objective, h, g)`` as CasADi expressions of ``kind`` (SX or MX); the SX graph
        is built once and shared by every solver of this structure."""
        if kind is ca.SX:
            return self._sx_graph
        return self._build_symbolic(kind)

    @cached_property
    def _sx_graph(self) -> tuple[ca.SX, ...]:
        return self._build_symbolic(ca.SX)

    def _build_symbolic(self, kind: type) -> tuple[ca.SX | ca.MX, ...]:
        y = kind.sym("y", self.n_y)
        p = kind.sym("p", self.n_p)
        y_arr, p_arr = symbolic_to_array(y), symbolic_to_array(p)
        objective = array_to_symbolic(self.objective(y_arr, p_arr), kind)
        h = array_to_symbolic(self.equalities(y_arr, p_arr), kind)
        g = array_to_symbolic(self.inequalities(y_arr, p_arr), kind)
        return y, p, objective, h, g

    @cached_property
    def casadi(self) -> CasadiFunctions:
        """CasADi (SX) functions of the NLP and its Jacobians, built on first use."""
        y, p, objective, h, g = self.symbolic(ca.SX)

        def function(name: str, output: ca.SX) -> ca.Function:
            return ca.Function(name, [y, p], [output], ["y", "p"], [name])

        x_init = ca.SX.sym("x_init", self.dynamics.n_x)
        controls = ca.SX.sym("controls", self.horizon * self.dynamics.n_u)
        control_array = symbolic_to_array(controls).reshape(self.horizon, self.dynamics.n_u)
        states = self.unroll(symbolic_to_array(x_init), control_array, CASADI)
        completed = array_to_symbolic(self.variables.join(states, control_array, CASADI))

        jac_h, jac_g = ca.jacobian(h, y), ca.jacobian(g, y)
        hessian, gradient = ca.hessian(objective, y)
        return CasadiFunctions(
            objective=function("objective", objective),
            equalities=function("h", h),
            inequalities=function("g", g),
            jacobian_equalities=function("jac_h", jac_h),
            jacobian_inequalities=function("jac_g", jac_g),
            linearisation=ca.Function("linearisation", [y, p], [h, g, jac_h, jac_g], ["y", "p"],
                                      ["h", "g", "jac_h", "jac_g"]),
            objective_derivatives=ca.Function("objective_derivatives", [y, p], [gradient, hessian], ["y", "p"],
                                              ["gradient", "hessian"]),
            completion=ca.Function("completion", [x_init, controls], [completed], ["x_init", "controls"], ["y"]),
            evaluation=ca.Function("evaluation", [y, p], [objective, h, g], ["y", "p"], ["objective", "h", "g"]),
        )

    def evaluate_plans(self, y: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The objective ``(B,)``, h ``(B, n_h)`` and g ``(B, n_g)`` of NumPy plans ``y (B, n_y)``
        with ``p (B, n_p)``, from the generated :attr:`CasadiFunctions.evaluation`: the values of
        :meth:`objective`, :meth:`equalities` and :meth:`inequalities` (to rounding) in one call
        instead of a few hundred NumPy operations (most of a learned planner's step after the network)."""
        y, p = np.asarray(y, float), np.asarray(p, float)
        batch = y.shape[0]
        if batch not in self._evaluation_maps:
            function = self.casadi.evaluation
            self._evaluation_maps[batch] = function if batch == 1 else function.map(batch)
        objective, h, g = self._evaluation_maps[batch](y.T, p.T)  # CasADi maps over columns
        return (np.asarray(objective).reshape(batch), np.asarray(h).T.reshape(batch, self.n_h),
                np.asarray(g).T.reshape(batch, self.n_g))
