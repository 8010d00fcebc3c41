"""Worlds, simulator, experts, rasters, metrics and data sets (issue 3; not built yet)."""
