"""Fast bird's-eye views: a :class:`~sims.raster.scene.BevScene` drawn as an ego-centred RGB image.

Static layers with a cache key (a town's road surface and lane markings) are drawn once into a
world-aligned label raster at :data:`STATIC_OVERSAMPLING` times the image's resolution; each frame
looks its pixel centres up in that raster (nearest cell). The rest (route, stop lines, ego box) is
painted per frame by scanline fills over each shape's bounding box. Classes are painted as labels in
:data:`BEV_COLOURS` order, later classes on top, and coloured at the end.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Hashable, Sequence

import numpy as np

from ..geometry import to_world
from .paint import fill_disc, fill_polygons
from .scene import Band, BevScene, Disc, Polygon, Shape, StaticLayers, TownFrame, town_scene
from .spec import BEV_COLOURS, DRIVING_RASTER, RasterSpec

# World-raster cells per image pixel (per axis): a looked-up pixel centre is then at most a quarter
# of a pixel (per axis) from the cell centre that decides its class.
STATIC_OVERSAMPLING = 2
_LABEL = {name: index + 1 for index, name in enumerate(BEV_COLOURS)}  # 0: nothing (black)
_PALETTE_BY_CHANNEL = np.array([(0, 0, 0), *BEV_COLOURS.values()], dtype=np.uint8).T.copy()  # (3, labels)
_RASTERS_KEPT = 8  # world rasters are ~1-10 MB; a data set renders town after town


@dataclass(frozen=True)
class _WorldRaster:
    """Labels of static layers on a world-aligned grid: row along +y, column along +x."""

    labels: np.ndarray  # (rows, cols) uint8, an empty border all round
    origin: np.ndarray  # world (x, y) of the grid's corner
    px_per_m: float

    def to_grid(self, points: np.ndarray) -> np.ndarray:
        return (np.asarray(points, float)[..., ::-1] - self.origin[::-1]) * self.px_per_m

    def view(self, spec: RasterSpec, pose: np.ndarray) -> np.ndarray:
        """``(size, size)`` labels of the cells holding the pixel centres of the image of an ego at
        ``pose`` (nearest cell); 0 outside the grid."""
        centres = spec.pixel_centres()
        forward, left = centres[:, 0, 0], centres[0, :, 1]  # per row, per column
        c, s = np.cos(pose[2]) * self.px_per_m, np.sin(pose[2]) * self.px_per_m
        x0, y0 = (pose[:2] - self.origin) * self.px_per_m
        # The pixel centres' grid coordinates, each the sum of a per-row and a per-column term;
        # float32 (sub-millicell at a town's size) halves the memory traffic.
        rows = np.add.outer((y0 + s * forward).astype(np.float32), (c * left).astype(np.float32))
        cols = np.add.outer((x0 + c * forward).astype(np.float32), (-s * left).astype(np.float32))
        # Points outside the grid land on its empty border; the truncation is then the floor.
        height, width = self.labels.shape
        np.clip(rows, 0, height - 1, out=rows)
        np.clip(cols, 0, width - 1, out=cols)
        return self.labels.ravel().take(rows.astype(np.int32) * np.int32(width) + cols.astype(np.int32))


_WORLD_RASTERS: dict[Hashable, _WorldRaster] = {}


def _world_raster(static: StaticLayers, px_per_m: float) -> _WorldRaster:
    key = (static.cache_key, px_per_m)
    raster = _WORLD_RASTERS.get(key)
    if raster is None:
        if len(_WORLD_RASTERS) >= _RASTERS_KEPT:
            del _WORLD_RASTERS[next(iter(_WORLD_RASTERS))]  # the oldest
        raster = _WORLD_RASTERS[key] = _draw_world_raster(static, px_per_m)
    return raster


def _draw_world_raster(static: StaticLayers, px_per_m: float) -> _WorldRaster:
    shapes = static.road + static.lane_marking
    lower = np.min([_bounds(shape)[0] for shape in shapes], axis=0)
    upper = np.max([_bounds(shape)[1] for shape in shapes], axis=0)
    border = 2.0 / px_per_m  # two empty cells all round
    origin = lower - border
    cols, rows = np.ceil((upper + border - origin) * px_per_m).astype(int)
    raster = _WorldRaster(np.zeros((rows, cols), dtype=np.uint8), origin, px_per_m)
    for layer in ("road", "lane_marking"):
        for shape in getattr(static, layer):  # one shape at a time: the fill's buffers hold one box
            _paint_shapes(raster.labels, ((shape, _LABEL[layer]),), raster.to_grid, px_per_m)
    raster.labels.flags.writeable = False
    return raster


def _bounds(shape: Shape) -> tuple[np.ndarray, np.ndarray]:
    if isinstance(shape, Disc):
        return shape.centre - shape.radius, shape.centre + shape.radius
    points = shape.polyline if isinstance(shape, Band) else shape.vertices
    margin = shape.half_width if isinstance(shape, Band) else 0.0
    return points.min(axis=0) - margin, points.max(axis=0) + margin


def _paint_shapes(labels: np.ndarray, shapes: Sequence[tuple[Shape, int]], to_grid: Callable[[np.ndarray], np.ndarray],
                  px_per_m: float) -> None:
    """Paint (shape, label) pairs: the polygons (bands' outlines included) in one scanline fill."""
    outlines, values = [], []
    for shape, label in shapes:
        if isinstance(shape, Band):
            outlines.append(shape.outline())
        elif isinstance(shape, Polygon):
            outlines.append(shape.vertices)
        elif isinstance(shape, Disc):
            fill_disc(labels, to_grid(shape.centre[None])[0], shape.radius * px_per_m, label)
            continue
        else:
            raise TypeError(f"a BEV shape must be a Band, Polygon or Disc, got {type(shape).__name__}")
        values.append(label)
    if outlines:
        # One transform for all outlines, split back per polygon.
        grid = to_grid(np.concatenate(outlines))
        fill_polygons(labels, np.split(grid, np.cumsum([len(o) for o in outlines])[:-1]), values)


def render_bev(scene: BevScene, spec: RasterSpec = DRIVING_RASTER) -> np.ndarray:
    """The ego-centred RGB bird's-eye view ``(3, size, size)`` uint8 of a scene: ego heading up, the
    ego's left on the image's left, the ego at ``spec.ego_pixel``."""
    pose = np.asarray(scene.ego_pose, float)
    half_length, half_width = scene.ego_size[0] / 2, scene.ego_size[1] / 2
    box = Polygon(to_world(np.array([[half_length, half_width], [half_length, -half_width],
                                     [-half_length, -half_width], [-half_length, half_width]]), pose))
    shapes = [(shape, _LABEL["route"]) for shape in scene.route]
    shapes += [(shape, _LABEL[f"light_{light}"]) for shape, light in scene.stop_lines]
    shapes.append((box, _LABEL["ego"]))
    static = scene.static
    if static.cache_key is None:
        labels = np.zeros((spec.size_px, spec.size_px), dtype=np.uint8)
        shapes += [(shape, _LABEL["road"]) for shape in static.road]
        shapes += [(shape, _LABEL["lane_marking"]) for shape in static.lane_marking]
    else:
        labels = _world_raster(static, STATIC_OVERSAMPLING * spec.px_per_m).view(spec, pose)  # a new array
    _paint_shapes(labels, shapes, lambda points: spec.world_to_pixel(points, pose), spec.px_per_m)
    return _PALETTE_BY_CHANNEL.take(labels, axis=1)


def bev_raster(frame: TownFrame, spec: RasterSpec = DRIVING_RASTER) -> np.ndarray:
    """Ego-centred RGB bird's-eye view ``(3, size, size)`` uint8 of a town ``frame``."""
    return render_bev(town_scene(frame, spec.reach_m), spec)
