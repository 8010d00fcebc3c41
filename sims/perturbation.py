"""Expert data that covers the learner's mistakes: perturbed execution while collecting (DART).

A learner trained only on the expert's own states never sees the states its small errors lead to
(covariate shift). DART (Laskey et al. 2017) perturbs the *executed* control while the expert is
being recorded, so the roll-out visits states next to the expert's path, and labels each visited
state with what the expert would do from there. Both halves are here:

- :class:`PerturbedExpert` wraps any expert and adds an Ornstein-Uhlenbeck noise (correlated over
  ``time_constant_s``, so it drifts the vehicle rather than jitters it) to the control it executes;
- :func:`expert_future` rolls a copy of the expert and of the environment forward from a reached
  state without noise: the label "what the expert would do from here".

Which future becomes the training label is :class:`LabelSource`: the clean expert's
(``EXPERT``, DART) or the perturbed one that was executed (``EXECUTED``, the paper's "Roach +
noise" demonstrations).
"""

from __future__ import annotations

import copy
import enum
from dataclasses import dataclass
from typing import Any

import numpy as np

from .environment import Environment
from .simulator import Decision, advance


class LabelSource(str, enum.Enum):
    """Which future of a recorded state is its training label."""

    EXECUTED = "executed"  # the future as executed, perturbations included
    EXPERT = "expert"  # the unperturbed expert's roll-out from the reached state (DART)


@dataclass(frozen=True)
class ControlPerturbation:
    """Noise added to the executed control while collecting.

    ``control_std`` holds one standard deviation per control component, in the world's control
    units (robot: [m/s, rad/s]; car: [m/s^2, rad]); an empty tuple means no perturbation.
    """

    control_std: tuple[float, ...] = ()
    time_constant_s: float = 0.5  # correlation time of the Ornstein-Uhlenbeck noise
    labels: LabelSource = LabelSource.EXPERT

    def __post_init__(self) -> None:
        if not all(np.isfinite(s) and s >= 0 for s in self.control_std):
            raise ValueError(f"ControlPerturbation.control_std must be finite and >= 0, got {self.control_std!r}")
        if not (np.isfinite(self.time_constant_s) and self.time_constant_s > 0):
            raise ValueError(f"ControlPerturbation.time_constant_s must be > 0 s, got {self.time_constant_s!r}")
        object.__setattr__(self, "labels", LabelSource(self.labels))

    @property
    def active(self) -> bool:
        return any(s > 0 for s in self.control_std)


class PerturbedExpert:
    """An expert whose executed control carries seeded Ornstein-Uhlenbeck noise.

    The expert's own (clean) choice of every step is kept in ``clean_controls``; before each step
    a copy of the expert is kept in ``snapshots`` so that :func:`expert_future` can continue it
    from any recorded state.
    """

    def __init__(self, expert: Any, perturbation: ControlPerturbation, seed: int):
        self.expert, self.perturbation, self.seed = expert, perturbation, seed
        self.name = getattr(expert, "name", "expert")
        self.snapshots: list[Any] = []
        self._rng = np.random.default_rng(seed)
        self._noise = np.zeros(len(perturbation.control_std))

    keeps_failed_episodes = False  # only successful demonstrations are imitated

    @property
    def labels_from_expert(self) -> bool:
        """Whether a sample's label is the clean expert's roll-out from it (DART), not the executed future."""
        return self.perturbation.active and self.perturbation.labels is LabelSource.EXPERT

    def reset(self, env: Environment) -> None:
        self.expert.reset(env)
        self.snapshots = []
        self._rng = np.random.default_rng(self.seed)
        self._noise = np.zeros(len(self.perturbation.control_std))

    def act(self, env: Environment, state, previous_control, time_s) -> Decision:
        self.snapshots.append(copy.deepcopy(self.expert))
        decision = self.expert.act(env, state, previous_control, time_s)
        control = np.asarray(decision.control, float)
        if not self.perturbation.active:
            return decision
        if len(self._noise) != len(control):
            raise ValueError(f"ControlPerturbation.control_std has {len(self._noise)} entries; "
                             f"the {env.world.name} world has {len(control)} controls")
        decay = np.exp(-env.sim_dt / self.perturbation.time_constant_s)
        scale = np.asarray(self.perturbation.control_std, float)
        self._noise = decay * self._noise + np.sqrt(1.0 - decay**2) * scale * self._rng.normal(size=len(control))
        return Decision(control + self._noise, decision.plan, decision.fallback)


def expert_future(env: Environment, expert: Any, state: np.ndarray, previous_control: np.ndarray,
                  time_s: float, n_steps: int, integration_dt: float) -> tuple[np.ndarray, np.ndarray]:
    """The unperturbed expert's roll-out of ``n_steps`` simulator steps from ``state``.

    Runs on copies, so neither ``env`` nor ``expert`` changes. Returns the states ``(n_steps + 1,
    n_x)`` (the first is ``state``) and the controls that took effect ``(n_steps, n_u)``
    (:meth:`~sims.environment.Environment.effective_control`).
    """
    env, expert = copy.copy(env), copy.deepcopy(expert)
    x, u, t = np.asarray(state, float), np.asarray(previous_control, float), float(time_s)
    states, controls = [x], []
    for _ in range(n_steps):
        u = env.saturate(np.asarray(expert.act(env, x, u, t).control, float), u)
        x_next = advance(env, x, u, integration_dt)
        env.judge(x, x_next, t + env.sim_dt)  # environments that track progress update it here
        controls.append(env.effective_control(x, u))
        x, t = x_next, t + env.sim_dt
        states.append(x)
    return np.array(states), np.array(controls)
