"""Matplotlib report builders (issue 5; not built yet)."""
