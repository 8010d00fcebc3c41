"""What every world provides: its NLP structure, its task cost and its instance schema."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import Any, ClassVar, Mapping

import numpy as np

from ..dynamics import Dynamics
from ..limits import LIMITS, MAX_IMAGE_CHANNELS, MAX_IMAGE_SIDE_PX, check_list_length
from ..observation import ObservationSpec, pixel_centres
from ..transcription import TrajectoryNLP
from ..types import Observation, Plan, ProblemInstance
from ..validation import InstanceError, check_dataclass_fields, read_image, read_integer, read_number, read_rows, read_vector

# Fields every world's instance JSON accepts (docs/design.md §10).
COMMON_FIELDS = {"world", "horizon", "dt", "state", "previous_control", "reference", "measurement", "image",
                 "image_px_per_m", "image_ego_row"}
MAX_MEASUREMENT_ENTRIES = 64  # the worlds' measurements have 4 and 5


@dataclass(frozen=True)
class SegmentCandidates:
    """The candidate segments of a world's :meth:`World.candidate_nlp`, chosen on one plan."""

    blocks: Mapping[str, np.ndarray]  # p's candidate blocks, by name
    first: np.ndarray  # each searched point's first candidate segment (order of closest_segment_indices)
    count: int  # candidates per point

    def hold(self, closest: np.ndarray) -> bool:
        """Whether every point's closest segment (:meth:`World.closest_segment_indices`) is among
        its candidates: where it is, the candidate NLP's values and derivatives are the NLP's."""
        return bool(np.all((closest >= self.first) & (closest < self.first + self.count)))


class World(ABC):
    """A world's fixed structure (frozen dataclass subclasses; hashable, so the NLP is cached)."""

    name: ClassVar[str]
    horizon: int
    dt: float
    # What the learned planners of this world observe (see dcil_opt.observation).
    measurement_names: ClassVar[tuple[str, ...]]
    image_channels: ClassVar[int]
    image_value_range: ClassVar[tuple[float, float]]

    @property
    @abstractmethod
    def dynamics(self) -> Dynamics: ...

    @abstractmethod
    def build_nlp(self) -> TrajectoryNLP:
        """Transcribe this structure; use :meth:`nlp` to get the cached one."""

    def nlp(self) -> TrajectoryNLP:
        """The world's NLP, built once per structure."""
        return _cached_nlp(self)

    def candidate_nlp(self, candidates: int) -> TrajectoryNLP:
        """The NLP whose closest-segment searches look at ``candidates`` segments per point, given
        in p (0: :meth:`nlp`). A world without such a search has only its NLP."""
        return self.nlp()

    def segment_candidates(self, parameters: Mapping[str, np.ndarray], states: np.ndarray,
                           candidates: int) -> SegmentCandidates:
        """The candidate blocks of :meth:`candidate_nlp` chosen on planned ``states`` (none here)."""
        return SegmentCandidates({}, np.zeros(0, dtype=int), candidates)

    def candidate_guess(self, instance: ProblemInstance) -> Plan | None:
        """Where to choose candidates, and start the first candidate solve, when a solve has no
        warm start (None: the solver's own initial guess)."""
        return None

    def closest_segment_indices(self, parameters: Mapping[str, np.ndarray], states: np.ndarray) -> np.ndarray:
        """Each searched point's closest segment at ``states`` (none here)."""
        return np.zeros(0, dtype=int)

    @classmethod
    @abstractmethod
    def instance_from_fields(cls, data: Mapping[str, Any]) -> ProblemInstance:
        """Parse and validate instance JSON (docs/design.md §10); raises :class:`InstanceError`."""

    @abstractmethod
    def instance_fields(self, instance: ProblemInstance) -> dict[str, Any]:
        """The JSON fields of an instance of this world (inverse of :meth:`instance_from_fields`)."""

    def observation_spec(self, size_px: int, px_per_m: float, ego_row: float | None = None,
                         measurement_inputs: tuple[int, ...] | None = None) -> ObservationSpec:
        """The spec of this world's images at ``size_px`` and ``px_per_m`` (ego row: px from the top)."""
        return ObservationSpec(self.name, size_px, float(px_per_m), self.image_channels, self.image_value_range,
                               self.measurement_names, None if ego_row is None else float(ego_row),
                               measurement_inputs)

    def observe(self, instance: ProblemInstance, spec: ObservationSpec) -> Observation:
        """The observation a learned planner sees of ``instance`` alone, rendered at ``spec``: what the
        instance describes is drawn (the simulator's own view may show more)."""
        if spec.world != self.name:
            raise ValueError(f"observation spec of world {spec.world!r} for a {self.name!r} instance")
        points = pixel_centres(spec, instance.initial_state[:3])
        return Observation(self.render_image(instance, points), self.measurement(instance),
                           spec.px_per_m, spec.ego_pixel[0])

    @abstractmethod
    def render_image(self, instance: ProblemInstance, points: np.ndarray) -> np.ndarray:
        """The image ``(C, S, S)`` of ``instance`` at the pixel centres ``points`` ``(S, S, 2)`` (world, m)."""

    @abstractmethod
    def measurement(self, instance: ProblemInstance) -> np.ndarray:
        """The measurement vector (entries :attr:`measurement_names`) of ``instance``."""

    def parameter_feature_names(self) -> tuple[str, ...]:
        """Names of :meth:`parameter_features`' entries; empty: this world offers none."""
        return ()

    def parameter_features(self, params: Mapping[str, Any], ops: Any) -> Any:
        """A network input read from p itself, in the frame of x_init: ``(..., len(parameter_feature_names))``,
        O(1) in size. ``params``: the unpacked blocks of p (:meth:`ParameterLayout.unpack`); ``ops``: the
        backend (:mod:`dcil_opt.ops`)."""
        raise ValueError(f"the {self.name!r} world offers no parameter features")

    def _check_structure(self) -> None:
        check_dataclass_fields(self, integers={"horizon": 1}, positive=("dt",))

    def base_parameters(
        self,
        state: np.ndarray,
        previous_control: np.ndarray | None,
        reference_states: np.ndarray | None,
    ) -> dict[str, np.ndarray]:
        """The blocks every world shares; the objective is d when a reference is given, else J."""
        n_x, n_u = self.dynamics.n_x, self.dynamics.n_u
        state = np.asarray(state, float).reshape(n_x)
        if reference_states is None:
            reference, weights = np.tile(state, (self.horizon + 1, 1)), [0.0, 1.0]
        else:
            reference, weights = np.asarray(reference_states, float), [1.0, 0.0]
        control = np.zeros(n_u) if previous_control is None else np.asarray(previous_control, float)
        return {
            "initial_state": state,
            "previous_control": control.reshape(n_u),
            "reference_states": reference,
            "objective_weights": np.array(weights),
        }

    def structure_from_fields(self, data: Mapping[str, Any], **counts: int):
        """This structure with the instance's horizon, dt and constraint counts."""
        horizon = read_integer(data, "horizon", self.horizon, minimum=1, maximum=LIMITS[self.name].horizon)
        dt = read_number(data, "dt", self.dt, positive=True)
        return replace(self, horizon=horizon, dt=dt, **counts)

    def common_fields(self, data: Mapping[str, Any]) -> dict[str, Any]:
        """Parse state, previous control, reference and measurement (shared by every world)."""
        n_x, n_u = self.dynamics.n_x, self.dynamics.n_u
        if "state" not in data:
            raise InstanceError("state", f"is required ({n_x} numbers: {list(self.dynamics.state_names)})")
        reference = data.get("reference")
        reference_states = None
        if reference is not None:
            if not isinstance(reference, Mapping):
                raise InstanceError("reference", "must be an object with a 'states' list")
            if set(reference) - {"states"}:
                raise InstanceError(f"reference.{sorted(set(reference) - {'states'})[0]}", "unknown field")
            if "states" not in reference:
                raise InstanceError("reference.states", "is required")
            reference_states = read_rows(reference["states"], "reference.states", n_x, max_rows=self.horizon + 1)
            if reference_states.shape[0] != self.horizon + 1:
                raise InstanceError(
                    "reference.states",
                    f"must have horizon + 1 = {self.horizon + 1} rows, got {reference_states.shape[0]}",
                )
        observation = None
        if data.get("measurement") is not None:
            measurement = data["measurement"]
            if not isinstance(measurement, list):
                raise InstanceError("measurement", f"must be a list of numbers, got {type(measurement).__name__}")
            check_list_length(measurement, "measurement", MAX_MEASUREMENT_ENTRIES, "entries")
            observation = Observation(measurement=read_vector(measurement, "measurement", len(measurement)))
        if data.get("image") is not None:
            # The raster the image was drawn at; a learned planner checks it against its model's.
            px_per_m = read_number(data, "image_px_per_m", positive=True) if "image_px_per_m" in data else None
            ego_row = read_number(data, "image_ego_row", nonnegative=True) if "image_ego_row" in data else None
            observation = Observation(read_image(data["image"], "image", MAX_IMAGE_SIDE_PX, MAX_IMAGE_CHANNELS),
                                      None if observation is None else observation.measurement, px_per_m, ego_row)
        return {
            "state": read_vector(data["state"], "state", n_x),
            "previous_control": (
                read_vector(data["previous_control"], "previous_control", n_u)
                if data.get("previous_control") is not None
                else None
            ),
            "reference_states": reference_states,
            "observation": observation,
        }

    def common_instance_fields(self, instance: ProblemInstance) -> dict[str, Any]:
        params = instance.parameters
        fields: dict[str, Any] = {
            "world": self.name,
            "horizon": self.horizon,
            "dt": self.dt,
            "state": params["initial_state"].tolist(),
            "previous_control": params["previous_control"].tolist(),
        }
        if instance.has_reference:
            fields["reference"] = {"states": params["reference_states"].tolist()}
        if instance.observation is not None and instance.observation.measurement is not None:
            fields["measurement"] = np.asarray(instance.observation.measurement, float).tolist()
        observation = instance.observation
        if observation is not None and observation.image is not None:
            fields["image"] = np.asarray(observation.image, float).tolist()
            if observation.px_per_m is not None:
                fields["image_px_per_m"] = float(observation.px_per_m)
            if observation.ego_row is not None:
                fields["image_ego_row"] = float(observation.ego_row)
        return fields


# Dummy obstacles fill unused slots this far (m) from the robot: their constraints stay inactive.
DUMMY_OBSTACLE_DISTANCE = 1.0e3


def padded_obstacles(obstacles: Any, state: np.ndarray, n_slots: int) -> np.ndarray:
    """Obstacles ``[x, y, radius]`` (m), at most ``n_slots``, padded with far-away zero-radius dummies."""
    obstacles = np.asarray(obstacles, float).reshape(-1, 3)
    if obstacles.shape[0] > n_slots:
        raise ValueError(f"got {obstacles.shape[0]} obstacles, the structure has {n_slots} slots")
    dummy = [state[0] + DUMMY_OBSTACLE_DISTANCE, state[1] + DUMMY_OBSTACLE_DISTANCE, 0.0]
    return np.vstack([obstacles, np.tile(dummy, (n_slots - obstacles.shape[0], 1))])


@lru_cache(maxsize=64)
def _cached_nlp(world: World) -> TrajectoryNLP:
    return world.build_nlp()
