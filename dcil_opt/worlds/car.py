"""What the car worlds (driving, parking) share: a kinematic bicycle covered by footprint circles."""

from __future__ import annotations

from ..dynamics import KinematicBicycle
from ..geometry import Footprint


class CarBody:
    """Mixin of a world whose body is a kinematic car: its dynamics are the vehicle's, and its
    clearance constraints keep ``n_footprint_circles`` circles along the car's axis clear."""

    vehicle: KinematicBicycle
    n_footprint_circles: int

    def _check_vehicle(self) -> None:
        if not isinstance(self.vehicle, KinematicBicycle):
            raise ValueError(f"{type(self).__name__}.vehicle must be a KinematicBicycle, "
                             f"got {type(self.vehicle).__name__}")

    @property
    def dynamics(self) -> KinematicBicycle:
        return self.vehicle

    @property
    def footprint(self) -> Footprint:
        return Footprint.vehicle(self.vehicle.length, self.vehicle.width, self.n_footprint_circles)
