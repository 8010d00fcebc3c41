"""Runnable studies (python -m studies.NAME)."""
