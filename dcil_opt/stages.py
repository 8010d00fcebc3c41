"""The NLP of :class:`~dcil_opt.transcription.TrajectoryNLP` rewritten stage by stage, for solvers
that exploit the optimal-control structure (FATROP).

Such a solver wants the decision variables ordered stage by stage, each stage's rows right after
them (the initial state at k = 0, the dynamics ``x_{k+1} - f(x_k, u_k)``, then the path rows), and
no coupling between stages other than the dynamics: neither in the constraint Jacobian nor in the
Lagrangian's Hessian. Two things in the worlds couple stages: control-rate rows and rate costs
(``u_k - u_{k-1}``). They go through an augmented state ``v_k`` that holds the previous control
(``v_0 = previous_control``, ``v_{k+1} = u_k``): a row or cost term is put at the last stage it
touches, and ``u_{k-1}`` in it is replaced by ``v_k``.

Nothing is written twice: rows and cost terms are taken from the NLP's CasADi graph. The objective
is split into its top-level sum (parameter factors distributed over it); each term, like each row,
must then touch one stage, or one stage and the previous control. Anything else raises.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import casadi as ca
import numpy as np

from .ops import array_to_symbolic, symbolic_to_array
from .transcription import TrajectoryNLP


@dataclass(frozen=True)
class StagewiseNLP:
    """One NLP, stage by stage: ``min f(z, p)  s.t.  lbg <= c(z, p) <= ubg,  lbz <= z``.

    z holds per stage k = 0..H: x_k, then v_k (the previous control; only where something
    couples stages), then u_k (k < H), then the slacks of the stage's softened rows.
    """

    z: ca.SX
    p: ca.SX
    objective: ca.SX
    constraints: ca.SX
    equality: tuple[bool, ...]  # per row of ``constraints``
    lbg: np.ndarray
    ubg: np.ndarray
    lbz: np.ndarray  # slacks >= 0; -inf elsewhere
    y_index: np.ndarray  # z[y_index] is the NLP's y
    slack_index: np.ndarray  # z[slack_index] are the slacks of ``slack_rows``, in that order
    previous_control_index: np.ndarray  # (H + 1, n_u) positions of v_k in z; empty without them
    control_index: np.ndarray  # (H, n_u) positions of u_k in y
    h_rows: np.ndarray  # constraints[h_rows] is the NLP's h
    g_rows: np.ndarray  # constraints[g_rows] is the NLP's g (minus the slack, on softened rows)
    stage_sizes: tuple[int, ...]  # entries of z per stage

    @property
    def n_z(self) -> int:
        return int(self.z.numel())

    def initial_point(self, y: np.ndarray, previous_control: np.ndarray, slack: np.ndarray) -> np.ndarray:
        """The z of a plan's y (``v_k`` filled from its controls) and given slacks."""
        z = np.zeros(self.n_z)
        z[self.y_index] = y
        z[self.slack_index] = slack
        if self.previous_control_index.size:
            z[self.previous_control_index[0]] = previous_control
            z[self.previous_control_index[1:]] = y[self.control_index]
        return z


def sum_terms(expression: ca.SX, variables: ca.SX) -> list[ca.SX]:
    """The terms of a scalar expression's top-level sum; a factor free of ``variables`` (a weight
    from p) is distributed over the sum it multiplies."""
    terms: list[ca.SX] = []
    stack: list[tuple[ca.SX, ca.SX | None]] = [(expression, None)]
    while stack:
        term, factor = stack.pop()
        if term.is_op(ca.OP_ADD) or term.is_op(ca.OP_SUB):
            second = factor if term.is_op(ca.OP_ADD) else (-1 if factor is None else -factor)
            stack += [(term.dep(0), factor), (term.dep(1), second)]
        elif term.is_op(ca.OP_NEG):
            stack.append((term.dep(0), -1 if factor is None else -factor))
        elif term.is_op(ca.OP_MUL) and not ca.depends_on(term.dep(0), variables):
            stack.append((term.dep(1), term.dep(0) if factor is None else factor * term.dep(0)))
        elif term.is_op(ca.OP_MUL) and not ca.depends_on(term.dep(1), variables):
            stack.append((term.dep(0), term.dep(1) if factor is None else factor * term.dep(1)))
        else:
            terms.append(term if factor is None else factor * term)
    return terms


def stagewise(nlp: TrajectoryNLP, slack_rows: Sequence[int] = ()) -> StagewiseNLP:
    """``nlp`` stage by stage; every inequality in ``slack_rows`` gets a slack s >= 0 (g - s <= 0),
    which the caller prices in the objective."""
    y, p, objective, h, g = nlp.symbolic(ca.SX)
    horizon, n_x, n_u = nlp.horizon, nlp.dynamics.n_x, nlp.dynamics.n_u
    layout = nlp.variables
    stage_of_y = np.empty(nlp.n_y, dtype=int)
    stage_of_y[layout.state_index] = np.arange(horizon + 1)[:, None]
    stage_of_y[layout.control_index] = np.arange(horizon)[:, None]

    def stage_and_coupling(dependencies: np.ndarray, what: str) -> tuple[int, bool]:
        # The last stage touched; True where the previous control is touched too.
        if dependencies.size == 0:
            return 0, False
        stage = int(stage_of_y[dependencies].max())
        earlier = dependencies[stage_of_y[dependencies] < stage]
        if earlier.size and not set(earlier.tolist()) <= set(layout.control_index[stage - 1].tolist()):
            raise ValueError(f"{what} couples stage {stage} with more than the previous control")
        return stage, bool(earlier.size)

    jacobian = ca.jacobian(g, y).sparsity()
    rows, columns = np.asarray(jacobian.row()), np.asarray(jacobian.get_col())
    row_stage, coupled = np.zeros(nlp.n_g, dtype=int), False
    for i in range(nlp.n_g):
        row_stage[i], couples = stage_and_coupling(columns[rows == i], f"inequality row {nlp.inequality_labels[i]!r}")
        coupled |= couples
    terms = sum_terms(objective, y)
    term_stage = []
    for term in terms:
        dependencies = np.unique(np.asarray(ca.jacobian(term, y).sparsity().get_col(), dtype=int))
        stage, couples = stage_and_coupling(dependencies, "an objective term")
        term_stage.append(stage)
        coupled |= couples
    slack_rows = np.asarray(slack_rows, dtype=int)
    slack_stage = row_stage[slack_rows]

    # z, stage by stage; the positions of y, v and the slacks in it.
    blocks, sizes = [], []
    y_index = np.empty(nlp.n_y, dtype=int)
    v_index = np.empty((horizon + 1, n_u), dtype=int) if coupled else np.empty((0, n_u), dtype=int)
    slack_index = np.empty(slack_rows.size, dtype=int)
    slack_symbols = ca.SX.sym("s", slack_rows.size)
    previous = [ca.SX.sym(f"v{k}", n_u) for k in range(horizon + 1)] if coupled else []
    offset = 0
    for k in range(horizon + 1):
        parts = [(y[layout.state_index[k]], layout.state_index[k], y_index)]
        if coupled:
            parts.append((previous[k], np.arange(n_u), v_index[k]))
        if k < horizon:
            parts.append((y[layout.control_index[k]], layout.control_index[k], y_index))
        mine = np.nonzero(slack_stage == k)[0]
        if mine.size:
            parts.append((slack_symbols[mine.tolist()], mine, slack_index))
        start = offset
        for symbol, where, target in parts:
            count = int(symbol.numel())
            target[where] = np.arange(offset, offset + count)
            blocks.append(symbol)
            offset += count
        sizes.append(offset - start)
    z = ca.vertcat(*blocks)

    def at_stage(expressions: ca.SX, stage: int) -> ca.SX:
        # u_{stage-1} -> v_stage, so the expressions touch this stage only.
        if not coupled or stage == 0:
            return expressions
        return ca.substitute(expressions, y[layout.control_index[stage - 1]], previous[stage])

    previous_control = array_to_symbolic(nlp.parameters.unpack(symbolic_to_array(p))["previous_control"])
    g_soft = g - ca.mtimes(slack_selection(nlp.n_g, slack_rows), slack_symbols) if slack_rows.size else g
    pieces, equality = [], []
    h_rows, g_rows = np.empty(nlp.n_h, dtype=int), np.empty(nlp.n_g, dtype=int)
    row = 0

    def append(expression: ca.SX, is_equality: bool, target: np.ndarray | None = None, where=None) -> None:
        nonlocal row
        count = int(expression.numel())
        if count == 0:
            return
        pieces.append(expression)
        equality.extend([is_equality] * count)
        if target is not None:
            target[where] = np.arange(row, row + count)
        row += count

    for k in range(horizon + 1):
        if k == 0:
            append(h[0:n_x], True, h_rows, np.arange(n_x))
            if coupled:
                append(previous[0] - previous_control, True)
        if k < horizon:
            dynamics = np.arange((k + 1) * n_x, (k + 2) * n_x)
            append(h[dynamics.tolist()], True, h_rows, dynamics)
            if coupled:
                append(previous[k + 1] - y[layout.control_index[k]], True)
        mine = np.nonzero(row_stage == k)[0]
        if mine.size:
            append(at_stage(g_soft[mine.tolist()], k), False, g_rows, mine)
    stage_costs = [at_stage(ca.sum1(ca.vertcat(*[t for t, s in zip(terms, term_stage) if s == k])), k)
                   for k in range(horizon + 1) if k in term_stage]
    constraints = ca.vertcat(*pieces)
    n_rows = int(constraints.numel())
    is_equality = np.asarray(equality)
    return StagewiseNLP(
        z=z, p=p, objective=ca.sum1(ca.vertcat(*stage_costs)), constraints=constraints,
        equality=tuple(bool(e) for e in equality),
        lbg=np.where(is_equality, 0.0, -np.inf), ubg=np.zeros(n_rows),
        lbz=np.where(np.isin(np.arange(offset), slack_index), 0.0, -np.inf),
        y_index=y_index, slack_index=slack_index, previous_control_index=v_index,
        control_index=layout.control_index,
        h_rows=h_rows, g_rows=g_rows, stage_sizes=tuple(sizes),
    )


def slack_selection(n_rows: int, slack_rows: Sequence[int]) -> ca.DM:
    """The ``(n_rows, len(slack_rows))`` matrix S with a 1 at (slack_rows[j], j): g - S s gives
    each softened row its slack."""
    selection = ca.DM.zeros(n_rows, len(slack_rows))
    for j, row in enumerate(slack_rows):
        selection[int(row), j] = 1.0
    return selection
