"""Runnable studies (python -m studies.NAME) and the Python API (``studies.api``); the framework they
are built on, the tools and benchmarks beside them, and the worlds' and model zoo's suites are its
subpackages."""
