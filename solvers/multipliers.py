"""Multiplier estimates for a primal warm start that has none: the duals of one SQP step's QP.

At a point y0 (e.g. DCIL's plan, the hybrid's first step of an episode) solve

    min_d  grad f(y0)' d + 1/2 d' (hess f(y0) + eps I) d
    s.t.   h(y0) + J_h(y0) d = 0,   g(y0) + J_g(y0) d <= 0

with Clarabel's interior-point method (ADMM, as in OSQP, converged too slowly on these duals: 4 000
iterations did not reach 1e-6 on a robot step whose multipliers reach 85). Its duals are first-order
estimates of the NLP's multipliers of h and g, in IPOPT's convention (grad f + J_h' lam_h + J_g' lam_g = 0, lam_g >= 0 on active rows), exact when the
constraints are linear and f is quadratic. The objective's Hessian alone stands in for the
Lagrangian's (whose multipliers are what is sought); it must be positive semi-definite, as the
hybrid's imitation distance is at its own reference: otherwise no estimate is made.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import clarabel
import numpy as np

from dcil_opt import DualSolution, Plan, ProblemInstance, World

from .base import plan_vector
from .qp_backends import SparseAssembly, jacobian_pattern

REGULARISATION = 1e-6  # eps: makes the Hessian definite on the variables f does not weigh (controls)


@dataclass(frozen=True)
class _Structure:
    """The QP's fixed sparsity for one NLP: A = [J_h; J_g] and P = triu(hess f) + eps I."""

    constraints: SparseAssembly
    hessian: SparseAssembly
    upper: np.ndarray  # which of the Hessian's structural non-zeros are on or above the diagonal


@functools.lru_cache(maxsize=16)
def _structure(world: World) -> _Structure:
    nlp = world.nlp()
    rows_h, columns_h = jacobian_pattern(nlp.casadi.jacobian_equalities)
    rows_g, columns_g = jacobian_pattern(nlp.casadi.jacobian_inequalities)
    rows, columns = (np.asarray(a, int) for a in nlp.casadi.objective_derivatives.sparsity_out(1).get_triplet())
    upper = rows <= columns
    diagonal = np.arange(nlp.n_y)
    return _Structure(
        SparseAssembly.of(np.concatenate([rows_h, rows_g + nlp.n_h]), np.concatenate([columns_h, columns_g]),
                          (nlp.n_h + nlp.n_g, nlp.n_y)),
        SparseAssembly.of(np.concatenate([rows[upper], diagonal]), np.concatenate([columns[upper], diagonal]),
                          (nlp.n_y, nlp.n_y)),
        upper)


def sqp_multipliers(instance: ProblemInstance, plan: Plan, regularisation: float = REGULARISATION) -> DualSolution | None:
    """Estimated multipliers of ``instance``'s h and g rows at ``plan`` (variables' bounds: zero), or
    None when the QP has no solution (infeasible linearisation, non-convex objective, non-finite data)."""
    nlp = instance.world.nlp()
    structure = _structure(instance.world)
    p, y = instance.parameter_vector, plan_vector(nlp, plan)
    h, g, jac_h, jac_g = nlp.casadi.linearisation(y, p)
    gradient, hessian = nlp.casadi.objective_derivatives(y, p)
    h, g, gradient = (np.asarray(a).ravel() for a in (h, g, gradient))
    constraint_values = np.concatenate([np.asarray(jac_h.nonzeros()), np.asarray(jac_g.nonzeros())])
    hessian_values = np.concatenate([np.asarray(hessian.nonzeros())[structure.upper], np.full(nlp.n_y, regularisation)])
    if not all(np.all(np.isfinite(a)) for a in (h, g, gradient, constraint_values, hessian_values)):
        return None
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    # Rows J_h d + s = -h with s = 0 and J_g d + s = -g with s >= 0; the duals z then satisfy
    # P d + q + A' z = 0 with z >= 0 on the inequalities: IPOPT's lam_g.
    solver = clarabel.DefaultSolver(structure.hessian.matrix(hessian_values), gradient,
                                    structure.constraints.matrix(constraint_values), np.concatenate([-h, -g]),
                                    [clarabel.ZeroConeT(nlp.n_h), clarabel.NonnegativeConeT(nlp.n_g)], settings)
    solution = solver.solve()
    if solution.status != clarabel.SolverStatus.Solved:
        return None
    return DualSolution(constraints=np.array(solution.z, float), variables=np.zeros(nlp.n_y))
