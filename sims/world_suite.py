"""What a world brings to the simulator layer: one :class:`SimWorld` per world, registered in
:data:`sims.worlds.SIM_WORLDS` beside ``dcil_opt.WORLDS``; and the failure label every world's
result record carries.

Data sets and the studies' closed loop ask a world's suite; they never branch on the
world's name. A suite builds the expert episodes of a data set, redraws a stored sample's image,
and gives the closed loop its expert, its tracker and its per-episode metrics.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import asdict
from typing import Any, ClassVar, Mapping

import numpy as np

from dcil_opt import WORLDS, World

from .environment import Environment, EpisodeRecord
from .raster import RasterSpec
from .simulator import Controller
from .trackers import Tracker

# A data set's spec (sims.datasets.DatasetSpec), typed loosely: the data sets import this module.
DataSpec = Any
PLANNER_ERROR = "planner_error"  # the failure label of an episode that ended in a planner error


class SimWorld(ABC):
    """One world in the simulator layer (stateless; one instance per world is registered)."""

    name: ClassVar[str]
    default_raster: ClassVar[RasterSpec]  # what the world's environment renders when not told otherwise
    animation_view_m: ClassVar[float]  # side of an animation's view around the ego, m
    # Per-episode arrays a data set stores to redraw its samples' images: name -> (name of the
    # offsets array, width). Stored concatenated over the episodes, with offsets per episode.
    scene_arrays: ClassVar[Mapping[str, tuple[str, int]]] = {}
    # The frozen dataclass of the world's entries in an episode's result row (episode_metrics).
    metrics_type: ClassVar[type]
    gym_id: ClassVar[str]  # registered with gymnasium as dcil/GYM_ID-v0 (sims.gym_envs)
    # The frozen dataclass of how the world draws a data set's episodes (DatasetSpec.episode_config;
    # its defaults when the spec gives none).
    episode_config_type: ClassVar[type]
    # Whether every data set's cache key holds this world's default episode fields (the robot's and
    # the driving world's did before each world had its own type; see DatasetSpec.key).
    keyed_in_every_dataset: ClassVar[bool] = False

    def structure(self) -> World:
        """The world's NLP structure (``dcil_opt.WORLDS``)."""
        return WORLDS[self.name]()

    def check_dataset_spec(self, spec: DataSpec) -> None:
        """Raise ``ValueError`` naming the field when ``spec`` is inconsistent for this world."""

    def episode_key_fields(self, config: Any) -> dict[str, Any]:
        """The data-set cache key's entries for an episode configuration of this world."""
        return {f"{self.name}_episodes": asdict(config)}

    def dataset_key_extras(self, spec: DataSpec) -> dict[str, Any]:
        """What else determines this world's data sets besides the spec's fields (hashed into the
        cache key, so that changing it never reuses an old data set)."""
        return {}

    @abstractmethod
    def data_episode(self, spec: DataSpec, index: int) -> tuple[Environment, Controller]:
        """Expert episode ``index`` of a data set: its environment and its (unperturbed) expert,
        seeded from the spec and the index alone."""

    def label_expert(self, spec: DataSpec, index: int) -> Controller:
        """The expert that labels on-policy episode ``index`` (``sims.on_policy``): the episode's
        expert without the noise of its own demonstrations (none by default)."""
        return self.data_episode(spec, index)[1]

    def episode_scene(self, env: Environment) -> dict[str, np.ndarray]:
        """The :attr:`scene_arrays` of one finished data-set episode."""
        return {}

    @abstractmethod
    def sample_image(self, spec: DataSpec, episode: int, scene: Mapping[str, np.ndarray], arclength_m: float,
                     time_s: float, state: np.ndarray) -> np.ndarray:
        """A stored sample's image ``(C, S, S)`` uint8, redrawn at ``spec.raster_spec``: the sample
        of episode ``episode`` (its :meth:`episode_scene` arrays ``scene``) at ``state``, where the
        environment had it ``arclength_m`` along its task and ``time_s`` into the episode."""

    @abstractmethod
    def expert(self) -> Controller:
        """The closed loop's expert."""

    @abstractmethod
    def tracker(self) -> Tracker:
        """What turns a plan into the control of one simulator step."""

    @abstractmethod
    def gym_environment(self, seed: int, **options: Any) -> Environment:
        """A seeded random episode for the gymnasium wrapper (``options``: the world's episode options)."""

    @abstractmethod
    def action_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper bounds of the controls (the gymnasium action space)."""

    @abstractmethod
    def measurement_bounds(self, **options: Any) -> tuple[np.ndarray, np.ndarray]:
        """Bounds that hold every measurement of the episodes :meth:`gym_environment` draws with ``options``."""

    @abstractmethod
    def episode_metrics(self, env: Environment, record: EpisodeRecord) -> Any:
        """The world's entries of an episode's result row: an instance of :attr:`metrics_type`
        (its failure label among them)."""

    @abstractmethod
    def failed_episode_metrics(self) -> Any:
        """The same record for an episode that ended in a planner error before it began."""
