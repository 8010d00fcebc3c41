"""Size limits of an instance (docs/design.md §9), so that no single input holds a worker for long.

Building a structure (the NLP's CasADi graph and IPOPT's ``nlpsol``) grows linearly with the
horizon, the obstacle count and the boundary segments, and IPOPT's solve with them; the limits are
where one build and solve stays within seconds on a 2-core machine. ``python -m studies.tools.size_limits``
prints the build and solve times they were chosen from (``docs/guide.md``, "Reliability", lists
the figures). A breach is an :class:`~dcil_opt.validation.InstanceError` naming the field, raised
while the instance is parsed, before anything is built.
"""

from __future__ import annotations

from dataclasses import dataclass

from .validation import InstanceError

# An instance file larger than this is refused before it is read (JSON decoding alone grows with it).
MAX_INSTANCE_BYTES = 8 * 2**20
# The side (px) of an explicit observation image; the models here use 64-192 px, the paper 128-192.
MAX_IMAGE_SIDE_PX = 512
MAX_IMAGE_CHANNELS = 3


@dataclass(frozen=True)
class WorldLimits:
    """The largest structure one instance of a world may ask for."""

    horizon: int
    obstacles: int
    boundary_points: int | None = None  # per lane boundary polyline (driving only)
    # Obstacle rows of the NLP, horizon x obstacles: building grows with their product.
    obstacle_rows: int | None = None
    # Lane-corridor terms, horizon x boundary segments: building grows with their product.
    corridor_terms: int | None = None


# Robot: at 200 steps (3 obstacles) or 200 obstacles (10 steps) a cold build took 0.9 s and the
# solve 0.3 s; 2 000 obstacle rows are that size.
ROBOT_LIMITS = WorldLimits(horizon=200, obstacles=200, obstacle_rows=2000)
# Driving builds its corridor terms in Python: 20 steps of 10 segments took 5.8 s, 40 steps 11.6 s.
DRIVING_LIMITS = WorldLimits(horizon=40, obstacles=40, boundary_points=41, obstacle_rows=800, corridor_terms=400)
# Parking: box rows cost more than circle rows. 400 rows (40 steps x 10 boxes, or 100 x 4) took
# 3.7-5.4 s to build and solve once, with a training job beside it; 1 500 rows took 13-15 s.
PARKING_LIMITS = WorldLimits(horizon=100, obstacles=30, obstacle_rows=400)
LIMITS = {"robot": ROBOT_LIMITS, "driving": DRIVING_LIMITS, "parking": PARKING_LIMITS}


def check_count(field: str, count: int, limit: int, what: str) -> None:
    """Raise :class:`InstanceError` naming ``field`` when ``count`` exceeds ``limit``."""
    if count > limit:
        raise InstanceError(field, f"{count} {what}; at most {limit} (size limits: docs/design.md §9)")


def check_list_length(value: object, field: str, limit: int, what: str) -> None:
    """A list longer than ``limit`` is refused before its entries are read."""
    if isinstance(value, (list, tuple)):
        check_count(field, len(value), limit, what)


def check_structure(world: str, horizon: int, obstacles: int, segments: int = 0,
                    boundary_field: str = "lane_left", obstacle_field: str = "obstacles") -> None:
    """The products of the world's sizes (each field's own limit is checked where it is read);
    ``boundary_field`` is the boundary a breach of the corridor terms is reported on, and
    ``obstacle_field`` the instance field that holds the obstacles (parking: ``boxes``)."""
    limits = LIMITS[world]
    if limits.obstacle_rows is not None and obstacles:
        check_count(obstacle_field, horizon * obstacles, limits.obstacle_rows,
                    f"obstacle rows (horizon {horizon} x {obstacles} {obstacle_field})")
    if limits.corridor_terms is not None and segments:
        check_count(boundary_field, horizon * segments, limits.corridor_terms,
                    f"corridor terms (horizon {horizon} x {segments} boundary segments)")
