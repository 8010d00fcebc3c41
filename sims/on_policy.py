"""On-policy data (DAgger): a trained learner drives, the clean expert labels every state reached.

DART (:mod:`sims.perturbation`) only guesses which states a learner will reach, by noise around
the expert's path. DAgger (Ross et al. 2011) visits them: the learner's own closed loop drives the
episode, and every visited state is labelled with the unperturbed expert's roll-out from there
(:func:`~sims.perturbation.expert_future`). Training on the expert's episodes plus these is one
DAgger iteration.

The learner is any :class:`~sims.simulator.Controller` (the studies build it from a trained
model), so this module knows nothing of networks or solvers. With ``expert_share`` β > 0 each
step executes the expert's control with probability β instead (DAgger's mixture policy
π = β π* + (1 - β) π̂), seeded per episode.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any

import numpy as np

from .environment import Environment
from .simulator import Decision


@dataclass(frozen=True)
class OnPolicyEpisodes:
    """Episodes driven by a trained model, added to a data set after its expert episodes.

    ``method`` and ``model_key`` name the model in the study cache (its content key, so the data
    set's key changes with the model); ``n_episodes`` more episodes of the same generator follow
    the expert's, on new seeds.
    """

    method: str
    model_key: str
    n_episodes: int
    expert_share: float = 0.0  # β: probability that a step executes the expert's control
    # A learner that stands still in an unchanged scene yields the same sample (p, measurement)
    # at every sampled step, dozens of times while it is stuck: with drop_repeats it is kept once.
    drop_repeats: bool = False

    def __post_init__(self) -> None:
        if not (isinstance(self.method, str) and self.method):
            raise ValueError(f"OnPolicyEpisodes.method must name a trained method, got {self.method!r}")
        if not (isinstance(self.model_key, str) and self.model_key):
            raise ValueError(f"OnPolicyEpisodes.model_key must be a model's cache key, got {self.model_key!r}")
        if isinstance(self.n_episodes, bool) or not isinstance(self.n_episodes, int) or self.n_episodes < 1:
            raise ValueError(f"OnPolicyEpisodes.n_episodes must be an integer >= 1, got {self.n_episodes!r}")
        if not (np.isfinite(self.expert_share) and 0.0 <= self.expert_share < 1.0):
            raise ValueError(f"OnPolicyEpisodes.expert_share must be in [0, 1), got {self.expert_share!r}")
        if not isinstance(self.drop_repeats, bool):
            raise ValueError(f"OnPolicyEpisodes.drop_repeats must be a bool, got {self.drop_repeats!r}")


class LearnerInTheLoop:
    """Executes the learner's control (or, with probability β, the expert's) while the expert
    decides every step too, so that a copy of the expert before each step is kept in
    ``snapshots`` for :func:`~sims.perturbation.expert_future` to label the state from."""

    labels_from_expert = True  # every sample's label is the clean expert's roll-out
    keeps_failed_episodes = True  # the states before a learner's failure are the point

    def __init__(self, expert: Any, learner: Any, expert_share: float, seed: int):
        self.expert, self.learner, self.expert_share, self.seed = expert, learner, expert_share, seed
        self.name = f"{getattr(learner, 'name', 'learner')}+expert"
        self.snapshots: list[Any] = []
        self._rng = np.random.default_rng(seed)

    def reset(self, env: Environment) -> None:
        self.expert.reset(env)
        self.learner.reset(env)
        self.snapshots = []
        self._rng = np.random.default_rng(self.seed)

    def act(self, env: Environment, state, previous_control, time_s) -> Decision:
        self.snapshots.append(copy.deepcopy(self.expert))
        expert = self.expert.act(env, state, previous_control, time_s)  # keeps the expert's own state current
        learner = self.learner.act(env, state, previous_control, time_s)
        return expert if self._rng.random() < self.expert_share else learner
