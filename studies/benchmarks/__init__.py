"""Benchmarks that measure, never assert: the direct solvers, the simulator parts, training throughput
and the start-up of the solvers' CLI (``python -m studies.benchmarks.NAME``)."""
