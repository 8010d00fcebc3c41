"""Ego-centred rasters for the learned planners: robot occupancy and driving bird's-eye view.

Image convention (both): the ego heading points up (towards row 0), the ego's left is image left.
``RasterSpec.pixel_centres`` gives each pixel's centre in the ego frame (x forward, y left, m).
A bird's-eye view is drawn from a plain :class:`BevScene`: :func:`town_scene` builds it from a
:class:`TownFrame` (town, route, arclength, time, pose; :func:`bev_raster` draws that directly),
:func:`corridor_scene` from a lane corridor alone, and :func:`render_bev` draws it.
"""

from .bev import STATIC_OVERSAMPLING, bev_raster, render_bev
from .scene import Band, BevScene, Disc, Polygon, StaticLayers, TownFrame, corridor_scene, town_layers, town_scene
from .spec import BEV_COLOURS, DRIVING_RASTER, RasterSpec, occupancy_raster

__all__ = [
    "RasterSpec", "occupancy_raster", "BEV_COLOURS", "DRIVING_RASTER",
    "Band", "Polygon", "Disc", "StaticLayers", "BevScene", "TownFrame", "town_layers", "town_scene", "corridor_scene",
    "render_bev", "bev_raster", "STATIC_OVERSAMPLING",
]
