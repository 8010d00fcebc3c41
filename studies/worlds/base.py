"""What a world brings to the studies: one :class:`StudyWorld` per world, registered in
:data:`studies.worlds.STUDY_WORLDS` beside ``dcil_opt.WORLDS`` and ``sims.worlds.SIM_WORLDS``.

Profiles, scenarios, closed-loop environments and the studies' metric lists ask a world's suite;
they never branch on the world's name.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, ClassVar

from dcil_opt.losses import SoftLossConfig
from sims.environment import Environment
from sims.raster import RasterSpec
from sims.world_suite import SimWorld
from sims.worlds import sim_world

from ..scenario import Scenario


@dataclass(frozen=True)
class ProfileSizes:
    """How big a profile's data and training are for one world."""

    episodes: int  # expert episodes (robot) or routes (driving) of the data set
    sample_every: int  # simulator steps between samples
    image_px: int  # side of the raster
    epochs: int


class StudyWorld(ABC):
    """One world in the studies (stateless; one instance per world is registered)."""

    name: ClassVar[str]
    loss: ClassVar[SoftLossConfig]  # the soft loss' weights (the paper's, per world)
    correction_step: ClassVar[float]  # gamma of the correction
    sizes: ClassVar[dict[str, ProfileSizes]]  # per profile
    # Closed-loop metrics summarised per method, the headline rate and score (e.g. for diagnose).
    metrics: ClassVar[tuple[str, ...]]
    rate: ClassVar[str]
    score: ClassVar[str]

    @property
    def sim(self) -> SimWorld:
        return sim_world(self.name)

    @abstractmethod
    def raster(self, size_px: int) -> RasterSpec:
        """The profiles' field of view at ``size_px``."""

    @abstractmethod
    def network(self, profile: str) -> dict[str, Any]:
        """The network fields of ``TrainingConfig`` at ``profile``."""

    def dataset_fields(self, profile: str) -> dict[str, Any]:
        """The world's own ``DatasetSpec`` fields at ``profile``."""
        return {}

    @abstractmethod
    def environment(self, scenario: Scenario) -> Environment:
        """The closed-loop environment of ``scenario``."""

    @abstractmethod
    def scenario_label(self, scenario: Scenario) -> str:
        """The episode id of ``scenario`` in results."""

    @abstractmethod
    def test_scenario(self, index: int, time_limit_s: float | None = None,
                      length_m: float | None = None) -> Scenario:
        """Unseen test episode ``index`` (an episode, or a test-town route of ``length_m``)."""
