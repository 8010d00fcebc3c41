"""Command-line tools beside the studies: train one learned planner, diagnose and compare trained
models, probe the size limits, and draw the report figures again (``python -m studies.tools.NAME``)."""
