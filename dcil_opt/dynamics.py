"""Robot dynamics, each written once against an :class:`~dcil_opt.ops.ArrayOps` namespace.

A model gives the continuous-time derivative ``xdot = f_c(x, u)``; the planner's discrete model
is the explicit Euler step ``x_{k+1} = x_k + dt * f_c(x_k, u_k)`` (docs/design.md §3). States and
controls are arrays whose last axis holds the components; leading axes are batch axes.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import ClassVar


from .ops import Array, ArrayOps, ops_for


class Dynamics(ABC):
    """Continuous-time kinematics ``xdot = f_c(x, u)`` with named state and control components.

    Convention shared by every model (used by the imitation distance and the footprint): state
    components 0 and 1 are the planar position in m, component 2 the heading in rad.
    """

    state_names: ClassVar[tuple[str, ...]]
    control_names: ClassVar[tuple[str, ...]]
    # Groups of state components in an order where each group's derivative depends only on the
    # controls and on the groups before it (the unicycle: phi, then x and y). Explicit Euler is
    # then one running sum per group over the horizon: a few array operations instead of a few
    # per step (torch's graph of DCIL's correction was mostly the step-by-step unroll). None:
    # :meth:`unroll` steps.
    integration_stages: ClassVar[tuple[tuple[int, ...], ...] | None] = None

    @property
    def n_x(self) -> int:
        return len(self.state_names)

    @property
    def n_u(self) -> int:
        return len(self.control_names)

    @abstractmethod
    def derivative_components(
        self, state: tuple[Array, ...], control: tuple[Array, ...], ops: ArrayOps
    ) -> tuple[Array, ...]:
        """Time derivative of each state component, from the state and control components."""

    def derivative(self, state: Array, control: Array, ops: ArrayOps | None = None) -> Array:
        """``f_c(x, u)`` for arrays ``(..., n_x)`` and ``(..., n_u)``."""
        ops = ops or ops_for(state)
        components = self.derivative_components(
            _split(state, self.n_x), _split(control, self.n_u), ops
        )
        return ops.concatenate(components, axis=-1)

    def step(self, state: Array, control: Array, dt: float, ops: ArrayOps | None = None) -> Array:
        """One explicit Euler step of length ``dt`` (s): the planner's transition ``f``."""
        return state + dt * self.derivative(state, control, ops)

    def unroll(self, initial_state: Array, controls: Array, dt: float, ops: ArrayOps | None = None) -> Array:
        """States ``(..., H + 1, n_x)`` from x_0 ``(..., n_x)`` and controls ``(..., H, n_u)``: the
        same numbers as ``H`` applications of :meth:`step` (the same additions in the same order)."""
        ops = ops or ops_for(controls)
        if self.integration_stages is None:
            states = [initial_state]
            for k in range(controls.shape[-2]):
                states.append(self.step(states[-1], controls[..., k, :], dt, ops))
            return ops.stack(states, axis=-2)
        inputs = tuple(controls[..., i] for i in range(self.n_u))  # (..., H) each
        # Every component at steps 0..H-1, as far as it is known; a component not integrated yet
        # stands in as its initial value, which no derivative evaluated before its stage reads.
        start = _split(initial_state, self.n_x)  # (..., 1) each
        current = list(start)
        trajectories: list[Array] = list(start)
        for stage in self.integration_stages:
            derivative = self.derivative_components(tuple(current), inputs, ops)
            for i in stage:
                trajectories[i] = ops.cumsum(ops.concatenate([start[i], dt * derivative[i]], axis=-1), axis=-1)
                current[i] = trajectories[i][..., :-1]
        return ops.stack(trajectories, axis=-1)

    def index(self, state_name: str) -> int:
        """Position of a named state component, with a clear error for an unknown name."""
        if state_name not in self.state_names:
            raise ValueError(f"unknown state component {state_name!r}; have {self.state_names}")
        return self.state_names.index(state_name)

    def control_index(self, control_name: str) -> int:
        if control_name not in self.control_names:
            raise ValueError(
                f"unknown control component {control_name!r}; have {self.control_names}"
            )
        return self.control_names.index(control_name)


def _split(array: Array, n: int) -> tuple[Array, ...]:
    # Keep a trailing axis of length 1 so components never collapse to bare scalars (ops rule).
    if array.shape[-1] != n:
        raise ValueError(f"expected last axis of length {n}, got shape {tuple(array.shape)}")
    return tuple(array[..., i : i + 1] for i in range(n))


@dataclass(frozen=True)
class Unicycle(Dynamics):
    """Unicycle: state [x (m), y (m), phi (rad)], controls [v (m/s), omega (rad/s)]."""

    state_names: ClassVar[tuple[str, ...]] = ("x", "y", "phi")
    control_names: ClassVar[tuple[str, ...]] = ("v", "omega")
    integration_stages: ClassVar[tuple[tuple[int, ...], ...] | None] = ((2,), (0, 1))

    def derivative_components(self, state, control, ops):
        _, _, phi = state
        v, omega = control
        return (v * ops.cos(phi), v * ops.sin(phi), omega)


@dataclass(frozen=True)
class KinematicBicycle(Dynamics):
    """Kinematic bicycle at the vehicle centre (Cui et al. 2020).

    State [x (m), y (m), psi (rad), v (m/s)], controls [a (m/s^2), delta (rad)];
    beta = atan(l_r / (l_f + l_r) * tan(delta)). Defaults: Lincoln MKZ.
    """

    state_names: ClassVar[tuple[str, ...]] = ("x", "y", "psi", "v")
    control_names: ClassVar[tuple[str, ...]] = ("a", "delta")
    integration_stages: ClassVar[tuple[tuple[int, ...], ...] | None] = ((3,), (2,), (0, 1))  # v, psi, x and y

    length: float = 4.909  # m
    width: float = 2.112  # m
    front_axle_to_centre: float = 1.4775  # l_f, m
    rear_axle_to_centre: float = 1.3936  # l_r, m

    def __post_init__(self) -> None:
        for name in ("length", "width", "front_axle_to_centre", "rear_axle_to_centre"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not (0 < value < 1e6):
                raise ValueError(f"KinematicBicycle.{name} must be a positive length in m (below 1000 km), got {value!r:.60}")

    def derivative_components(self, state, control, ops):
        _, _, psi, v = state
        a, delta = control
        l_r = self.rear_axle_to_centre
        ratio = l_r / (self.front_axle_to_centre + l_r)
        beta = ops.atan(ratio * ops.tan(delta))
        heading = psi + beta
        return (v * ops.cos(heading), v * ops.sin(heading), v / l_r * ops.sin(beta), a)
