"""What a world brings to the studies: one :class:`StudyWorld` per world, registered in
:data:`studies.worlds.STUDY_WORLDS` beside ``dcil_opt.WORLDS`` and ``sims.worlds.SIM_WORLDS``.

Profiles, scenarios, closed-loop environments and the studies' metric lists ask a world's suite;
they never branch on the world's name.
"""

from __future__ import annotations

import dataclasses
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, ClassVar, Mapping, Sequence

import numpy as np

from dcil_opt.losses import SoftLossConfig
from reports import Table
from sims.environment import Environment
from sims.raster import RasterSpec
from sims.world_suite import SimWorld
from sims.worlds import sim_world

from ..framework.scenario import Scenario


@dataclass(frozen=True)
class ProfileSizes:
    """How big a profile's data and training are for one world."""

    episodes: int  # expert episodes (robot) or routes (driving) of the data set
    sample_every: int  # simulator steps between samples
    image_px: int  # side of the raster
    epochs: int
    # DAgger (studies.framework.profiles.DaggerStage): this many on-policy episodes per round; 0: none.
    dagger_episodes: int = 0
    dagger_rounds: int = 1


@dataclass(frozen=True)
class MarginStart:
    """A start of a world whose infeasible starts spawn the ego inside an added obstacle's safety
    margin (the robot's and the parking world's ``Scenario.start``)."""

    margin_depth_m: float = 0.0  # how deep inside the margin; 0: no obstacle added

    def __post_init__(self) -> None:
        if not (np.isfinite(self.margin_depth_m) and self.margin_depth_m >= 0):
            raise ValueError(f"Scenario.start.margin_depth_m must be finite and >= 0 m, got {self.margin_depth_m!r}")


def mean_line(summary: Mapping[str, Any], scale: float = 1.0) -> str:
    """A summary's mean for the printed summaries (n/a where undefined)."""
    return "   n/a" if summary["mean"] is None else f"{summary['mean'] * scale:6.1f}"


class StudyWorld(ABC):
    """One world in the studies (stateless; one instance per world is registered)."""

    name: ClassVar[str]
    loss: ClassVar[SoftLossConfig]  # the soft loss' weights (the paper's, per world)
    correction_step: ClassVar[float | tuple[float, ...]]  # gamma of the correction (or one per control)
    sizes: ClassVar[dict[str, ProfileSizes]]  # per profile
    # Closed-loop metrics summarised per method, the headline rate and score (e.g. for diagnose).
    metrics: ClassVar[tuple[str, ...]]
    rate: ClassVar[str]
    score: ClassVar[str]
    # The paired comparisons' metrics (loss ablation; closed loop against the reference method),
    # (table header, metric), the first one its headline.
    key_metrics: ClassVar[tuple[tuple[str, str], ...]]
    # The infeasible starts' task column (header, metric, scale), how far outside the feasible set a
    # start is (its axis label), and what the robustness figure shows.
    task_column: ClassVar[tuple[str, str, float]]
    start_offset_label: ClassVar[str]
    robustness_caption: ClassVar[str]
    view_margin_m: ClassVar[float]  # space around a trajectory panel's paths
    # The closed-loop study's printed summary, (header, metric, scale) per column; the first two are
    # the short table's (the headline rate and its partner).
    summary_columns: ClassVar[tuple[tuple[str, str, float], ...]]
    # The paper's values of those first two columns per method (its Table I or II), in the columns'
    # units, for the short table beside ours; empty where the paper has no counterpart.
    paper_values: ClassVar[dict[str, tuple[float, float]]] = {}
    # The closed-loop study's bar chart: (panel title, metric, scale).
    headline: ClassVar[tuple[str, str, float]]
    # The budget study's quality axes, its headline first: (axis label, metric, scale, higher is better).
    budget_quality: ClassVar[tuple[tuple[str, str, float, bool], ...]]
    # Closed-loop metrics taken as % of the expert's on the same episode: name -> metric (the
    # robot's Time: its duration).
    expert_relative: ClassVar[dict[str, str]] = {}
    # The values a continuous metric can take, (lowest, highest) in its units: its Student-t
    # interval is intersected with them (studies.framework.results.summarise), e.g. a score of at most 100.
    value_ranges: ClassVar[dict[str, tuple[float, float]]] = {}
    # Whether a study runs this world when --worlds does not name the worlds.
    default_study: ClassVar[bool] = True
    # The frozen dataclass of the world's own start fields (Scenario.start), all with defaults.
    start_type: ClassVar[type]

    def scenario(self, seed: int, time_limit_s: float | None = None, **start: Any) -> Scenario:
        """A scenario of this world: ``start`` names fields of :attr:`start_type` (the others at
        their defaults)."""
        return Scenario(self.name, seed, self.start_type(**start), time_limit_s)

    def scenario_of_record(self, record: Mapping[str, Any]) -> Scenario:
        """The scenario of a results row's ``scenario`` record (``Scenario.as_record``)."""
        start = {f.name: record[f.name] for f in dataclasses.fields(self.start_type)}
        return self.scenario(record["seed"], record["time_limit_s"], **start)

    def start_of(self, scenario: Scenario) -> Any:
        """``scenario.start``, checked to be this world's."""
        if scenario.world != self.name or type(scenario.start) is not self.start_type:
            raise ValueError(f"Scenario.start of a {self.name} scenario must be a {self.start_type.__name__}, "
                             f"got {type(scenario.start).__name__} ({scenario.world} scenario)")
        return scenario.start

    @property
    def sim(self) -> SimWorld:
        return sim_world(self.name)

    @abstractmethod
    def raster(self, size_px: int) -> RasterSpec:
        """The profiles' field of view at ``size_px``."""

    @abstractmethod
    def network(self, profile: str) -> dict[str, Any]:
        """The ``TrainingConfig`` fields of the network at ``profile``: its ``network`` (a
        ``NetworkShape``) and what it sees (``measurement_inputs``, ``parameter_features``)."""

    def dataset_fields(self, profile: str) -> dict[str, Any]:
        """The ``DatasetSpec`` fields the world sets at ``profile`` (its ``episode_config`` among them)."""
        return {}

    @abstractmethod
    def environment(self, scenario: Scenario) -> Environment:
        """The closed-loop environment of ``scenario``."""

    @abstractmethod
    def scenario_label(self, scenario: Scenario) -> str:
        """The episode id of ``scenario`` in results."""

    @abstractmethod
    def closed_loop_scenarios(self, profile: str) -> list[Scenario]:
        """The closed-loop study's (feasible) starts of this world at ``profile``."""

    @abstractmethod
    def infeasible_starts(self, profile: str) -> list[Scenario]:
        """The infeasible-start study's starts of this world at ``profile``."""

    @abstractmethod
    def start_offset(self, scenario: Scenario) -> float:
        """How far outside the feasible set ``scenario`` starts (units of :attr:`start_offset_label`)."""

    def figure_start(self, starts: Sequence[Scenario]) -> Scenario:
        """The start the robustness figure draws: the one farthest outside the feasible set."""
        return max(starts, key=self.start_offset)

    @abstractmethod
    def panel_scene(self, env: Environment) -> dict[str, Any]:
        """What a trajectory panel draws of ``env`` besides the ego: ``boundaries`` (polylines),
        ``obstacles`` ((n, 3) discs) and ``paths`` (``reports.Path2D``), as keyword arguments of
        ``reports.TrajectoryPanel``."""

    def aggregate(self, rows: Sequence[Mapping[str, Any]]) -> dict[str, float] | None:
        """Rates over all of a method's episodes together (e.g. infractions per km), or None."""
        return None

    @abstractmethod
    def closed_loop_table(self, section: Mapping[str, Any]) -> Table:
        """The closed-loop study's table of this world (paper Table I or II) from its results section."""

    def summary_lines(self, section: Mapping[str, Any]) -> list[str]:
        """The closed-loop study's printed summary of this world: :attr:`summary_columns` per method."""
        lines = [f"{self.name}: method  " + "  ".join(header for header, _, _ in self.summary_columns)]
        for method, entry in section["methods"].items():
            values = " ".join(mean_line(entry["metrics"][metric], scale) for _, metric, scale in self.summary_columns)
            lines.append(f"  {method:<16} {values}")
        return lines

    @abstractmethod
    def test_scenario(self, index: int, time_limit_s: float | None = None,
                      length_m: float | None = None) -> Scenario:
        """Unseen test episode ``index`` (an episode, or a test-town route of ``length_m``)."""


@dataclass(frozen=True)
class StartCounts:
    """How many scenarios a study of a profile starts, their time limit and the margin depths
    cycled over them."""

    count: int
    time_limit_s: float
    margin_depths_m: tuple[float, ...] = (0.0,)  # cycled over the scenarios (0: a feasible start)


class MarginStartWorld(StudyWorld):
    """A world whose unseen episodes are its generator's episodes at seeds beyond the data sets',
    and whose infeasible starts add an obstacle beside the ego, ``MarginStart.margin_depth_m``
    inside its safety margin (the robot and the parking world). A subclass gives its counts per
    profile, :meth:`test_episode`, :meth:`with_margin` and :meth:`environment_of`."""

    start_type: ClassVar[type] = MarginStart
    start_offset_label = "depth inside the safety margin [m]"
    test_seed_offset: ClassVar[int] = 900_000  # unseen episodes never share a seed with the data sets'
    closed_loop_counts: ClassVar[dict[str, StartCounts]]  # per profile
    infeasible_counts: ClassVar[dict[str, StartCounts]]  # per profile

    @abstractmethod
    def test_episode(self, seed: int, time_limit_s: float | None) -> Any:
        """The generator's episode of ``seed`` (already offset past the data sets') with the time
        limit, or the world's own where None."""

    @abstractmethod
    def with_margin(self, episode: Any, depth_m: float) -> Any:
        """``episode`` with an obstacle added whose safety margin the start is ``depth_m`` inside."""

    @abstractmethod
    def environment_of(self, episode: Any) -> Environment:
        """The closed-loop environment of an episode."""

    def environment(self, scenario: Scenario) -> Environment:
        depth = self.start_of(scenario).margin_depth_m
        episode = self.test_episode(self.test_seed_offset + scenario.seed, scenario.time_limit_s)
        return self.environment_of(self.with_margin(episode, depth) if depth > 0 else episode)

    def _scenarios(self, counts: StartCounts) -> list[Scenario]:
        depths = counts.margin_depths_m
        return [self.scenario(i, time_limit_s=counts.time_limit_s, margin_depth_m=depths[i % len(depths)])
                for i in range(counts.count)]

    def closed_loop_scenarios(self, profile: str) -> list[Scenario]:
        return self._scenarios(self.closed_loop_counts[profile])

    def infeasible_starts(self, profile: str) -> list[Scenario]:
        return self._scenarios(self.infeasible_counts[profile])

    def start_offset(self, scenario: Scenario) -> float:
        return self.start_of(scenario).margin_depth_m

    def scenario_label(self, scenario: Scenario) -> str:
        depth = self.start_of(scenario).margin_depth_m
        return f"{self.name}-{scenario.seed}" + (f"-margin{depth:.2f}" if depth else "")

    def test_scenario(self, index: int, time_limit_s: float | None = None, length_m: float | None = None) -> Scenario:
        return self.scenario(index, time_limit_s)
