"""What a learned planner observes: the observation spec a checkpoint stores, and its check.

A model is trained on images of one raster (size, resolution, where the ego sits, channels, value
range) and on a measurement vector with named entries, of which the network may see a subset. The
spec records exactly that, so that a planner can render its own observation from a
:class:`~dcil_opt.types.ProblemInstance` (see :meth:`~dcil_opt.worlds.base.World.observe`) and refuse
an observation made for another raster. The design notes (``docs/design.md``, "Observations")
describe the conventions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .validation import InstanceError


@dataclass(frozen=True)
class Observation:
    """What the learned planners see: an image (C, H, W) and a measurement vector.

    ``px_per_m`` and ``ego_row`` say which raster the image was drawn at (see
    :class:`ObservationSpec`); a learned planner refuses an image drawn at
    another one.
    """

    image: np.ndarray | None = None
    measurement: np.ndarray | None = None
    px_per_m: float | None = None
    ego_row: float | None = None


class ObservationError(InstanceError):
    """An observation that does not match the model's spec; ``field`` names the instance field."""


@dataclass(frozen=True)
class ObservationSpec:
    """The raster and measurement a model was trained on.

    Image convention: ``(channels, size_px, size_px)``, the ego heading up (towards row 0), the ego's
    left on the image's left, the ego ``ego_row`` px from the top (``None``: the centre) and in the
    middle column; ``px_per_m`` pixels per metre; values in ``value_range``.
    """

    world: str
    size_px: int
    px_per_m: float
    channels: int
    value_range: tuple[float, float]
    measurement: tuple[str, ...]  # names of the measurement entries an observation holds
    ego_row: float | None = None
    measurement_inputs: tuple[int, ...] | None = None  # which of them the network sees; None: all

    def __post_init__(self) -> None:
        if isinstance(self.size_px, bool) or not isinstance(self.size_px, int) or self.size_px < 4:
            raise ValueError(f"ObservationSpec.size_px must be an integer >= 4, got {self.size_px!r}")
        if not (math.isfinite(self.px_per_m) and self.px_per_m > 0):
            raise ValueError(f"ObservationSpec.px_per_m must be > 0, got {self.px_per_m!r}")
        if self.channels not in (1, 3):
            raise ValueError(f"ObservationSpec.channels must be 1 or 3, got {self.channels!r}")
        low, high = self.value_range
        if not low < high:
            raise ValueError(f"ObservationSpec.value_range must be (low, high) with low < high, got {self.value_range}")
        inputs = self.measurement_inputs
        if inputs is not None and (not inputs or len(set(inputs)) != len(inputs)
                                   or not all(0 <= i < len(self.measurement) for i in inputs)):
            raise ValueError(f"ObservationSpec.measurement_inputs must be distinct indices into "
                             f"{self.measurement}, got {inputs!r}")

    @property
    def image_shape(self) -> tuple[int, int, int]:
        return self.channels, self.size_px, self.size_px

    @property
    def ego_pixel(self) -> tuple[float, float]:
        """(row, column) of the ego's reference point, in pixels from the top-left corner."""
        return (self.size_px / 2 if self.ego_row is None else float(self.ego_row)), self.size_px / 2

    @property
    def seen_measurement(self) -> tuple[str, ...]:
        """The measurement entries the network sees."""
        if self.measurement_inputs is None:
            return self.measurement
        return tuple(self.measurement[i] for i in self.measurement_inputs)

    def describe(self) -> str:
        """One line for error messages: the raster and the measurement."""
        row = "centre" if self.ego_row is None else f"row {self.ego_row:g}"
        return (f"{self.channels} x {self.size_px} x {self.size_px} px at {self.px_per_m:g} px/m, ego at {row}, "
                f"values in [{self.value_range[0]:g}, {self.value_range[1]:g}]")

    def check(self, observation: Observation) -> None:
        """Raise :class:`ObservationError` naming the field where ``observation`` does not match."""
        image, measurement = observation.image, observation.measurement
        if image is None or measurement is None:
            missing = "image" if image is None else "measurement"
            raise ObservationError(missing, "an explicit observation needs both image and measurement "
                                            "(or give neither and the planner renders its own)")
        shape = np.shape(image)
        if shape != self.image_shape:
            raise ObservationError("image", f"shape {shape}; the model expects {self.describe()}")
        if observation.px_per_m is None:
            raise ObservationError("image_px_per_m", f"is required with an image; the model expects {self.describe()}")
        if not math.isclose(observation.px_per_m, self.px_per_m, rel_tol=1e-6):
            raise ObservationError("image_px_per_m", f"{observation.px_per_m:g}; the model expects {self.describe()}")
        if observation.ego_row is not None and observation.ego_row != self.ego_pixel[0]:
            raise ObservationError("image_ego_row", f"{observation.ego_row:g}; the model expects {self.describe()}")
        values = np.asarray(image, dtype=float)
        low, high = self.value_range
        if values.size and np.all(np.isfinite(values)) and (values.min() < low or values.max() > high):
            raise ObservationError("image", f"values span [{values.min():g}, {values.max():g}]; "
                                            f"the model expects {self.describe()}")
        if np.shape(measurement) != (len(self.measurement),):
            raise ObservationError("measurement", f"{np.size(measurement)} numbers; the model expects "
                                                  f"{len(self.measurement)}: {list(self.measurement)}")

    def to_dict(self) -> dict:
        """Plain values (JSON, checkpoints that must not depend on this class)."""
        return {"world": self.world, "size_px": self.size_px, "px_per_m": self.px_per_m, "channels": self.channels,
                "value_range": list(self.value_range), "measurement": list(self.measurement),
                "ego_row": self.ego_row,
                "measurement_inputs": None if self.measurement_inputs is None else list(self.measurement_inputs)}

    @classmethod
    def from_dict(cls, data: dict) -> "ObservationSpec":
        inputs = data.get("measurement_inputs")
        return cls(world=data["world"], size_px=int(data["size_px"]), px_per_m=float(data["px_per_m"]),
                   channels=int(data["channels"]), value_range=tuple(data["value_range"]),
                   measurement=tuple(data["measurement"]), ego_row=data.get("ego_row"),
                   measurement_inputs=None if inputs is None else tuple(int(i) for i in inputs))


def pixel_centres(spec: ObservationSpec, pose: np.ndarray) -> np.ndarray:
    """``(size, size, 2)`` world coordinates (m) of the pixel centres of an ego at ``pose`` [x, y, heading]."""
    index = np.arange(spec.size_px) + 0.5
    ego_row, ego_col = spec.ego_pixel
    forward = (ego_row - index) / spec.px_per_m  # per row
    left = (ego_col - index) / spec.px_per_m  # per column
    forward, left = np.meshgrid(forward, left, indexing="ij")
    cos, sin = np.cos(pose[2]), np.sin(pose[2])
    return np.stack([pose[0] + cos * forward - sin * left, pose[1] + sin * forward + cos * left], axis=-1)
