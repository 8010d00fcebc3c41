"""Raster specifications, the robot's occupancy raster and the bird's-eye view's colour classes.

Image convention (both rasters): the ego heading points up (towards row 0), the ego's left is image
left. ``pixel_centres`` gives each pixel's centre in the ego frame (x forward, y left, m).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from dcil_opt.rendering import BEV_COLOURS  # one colour table for the town BEV and an instance's BEV

from ..geometry import to_local, to_world


@dataclass(frozen=True)
class RasterSpec:
    """Size (px), resolution (px/m) and where the ego sits: ``ego_row`` px from the top."""

    size_px: int = 128
    px_per_m: float = 10.0
    ego_row: float | None = None  # None: the image centre

    def __post_init__(self) -> None:
        if isinstance(self.size_px, bool) or not isinstance(self.size_px, int) or self.size_px < 4:
            raise ValueError(f"RasterSpec.size_px must be an integer >= 4, got {self.size_px!r}")
        if not self.px_per_m > 0:
            raise ValueError(f"RasterSpec.px_per_m must be > 0, got {self.px_per_m!r}")

    @property
    def ego_pixel(self) -> tuple[float, float]:
        row = self.size_px / 2 if self.ego_row is None else self.ego_row
        return row, self.size_px / 2

    @property
    def reach_m(self) -> float:
        """No pixel centre is farther from the ego than this (m): the window's diagonal."""
        return float(np.sqrt(2.0) * self.size_px / self.px_per_m)

    def pixel_centres(self) -> np.ndarray:
        """``(size, size, 2)`` ego-frame coordinates (m) of the pixel centres (read-only: the
        array is computed once per spec and shared by every frame)."""
        return _pixel_centres(self)

    def world_to_pixel(self, points: np.ndarray, pose: np.ndarray) -> np.ndarray:
        """(row, col) floats of world points ``(n, 2)`` in the image of an ego at ``pose``."""
        local = to_local(np.atleast_2d(points), pose)
        ego_row, ego_col = self.ego_pixel
        return np.stack([ego_row - local[:, 0] * self.px_per_m, ego_col - local[:, 1] * self.px_per_m], axis=1)


@lru_cache(maxsize=32)
def _pixel_centres(spec: RasterSpec) -> np.ndarray:
    cells = np.arange(spec.size_px) + 0.5
    ego_row, ego_col = spec.ego_pixel
    forward = (ego_row - cells) / spec.px_per_m  # per row
    left = (ego_col - cells) / spec.px_per_m  # per column
    centres = np.stack(np.meshgrid(forward, left, indexing="ij"), axis=-1)
    centres.flags.writeable = False
    return centres


def occupancy_raster(obstacles: np.ndarray, pose: np.ndarray, spec: RasterSpec = RasterSpec()) -> np.ndarray:
    """Binary ``(1, size, size)`` float32 image: 1 where a pixel centre lies inside an obstacle."""
    centres = to_world(spec.pixel_centres(), pose)
    image = np.zeros((spec.size_px, spec.size_px), dtype=bool)
    for cx, cy, radius in np.asarray(obstacles, float).reshape(-1, 3):
        if np.hypot(cx - pose[0], cy - pose[1]) > spec.reach_m + radius:
            continue
        image |= (centres[..., 0] - cx) ** 2 + (centres[..., 1] - cy) ** 2 <= radius**2
    return image[None].astype(np.float32)


DRIVING_RASTER = RasterSpec(size_px=192, px_per_m=5.0, ego_row=152.0)  # paper: ego 40 px above the bottom
