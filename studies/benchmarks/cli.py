"""Start-up of ``python -m solvers`` for a direct method: ``python -m studies.benchmarks.cli``.

Runs the CLI on an instance with a bad field (it exits 2 after parsing, so the time is imports and
start-up, not solving) and ``python -c pass`` alternately in the same run, and prints the medians,
their ratio and the target (≤ 1 s). Before the backends were imported lazily the same command took
5.3–5.6 s on a loaded 2-core machine, torch's import alone 1.9 s of it.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Sequence

TARGET_S = 1.0
BEFORE_S = (5.3, 5.6)  # the same command with every backend imported eagerly


def wall_time(argv: list[str]) -> float:
    started = time.perf_counter()
    subprocess.run(argv, capture_output=True, check=False)
    return time.perf_counter() - started


def measure(repeats: int, method: str = "ipopt") -> dict[str, float]:
    """Median wall times (s) of the CLI on a malformed instance and of a bare interpreter."""
    with tempfile.TemporaryDirectory() as folder:
        bad = Path(folder) / "bad.json"
        bad.write_text(json.dumps({"world": "robot", "state": [0.0, 0.0]}))  # a state of 2 numbers
        cli = [sys.executable, "-m", "solvers", method, "--instance", str(bad)]
        bare = [sys.executable, "-c", "pass"]
        cli_times, bare_times = [], []
        for _ in range(repeats):  # alternated, so a load change hits both alike
            cli_times.append(wall_time(cli))
            bare_times.append(wall_time(bare))
    cli_s, bare_s = sorted(cli_times)[repeats // 2], sorted(bare_times)[repeats // 2]
    return {"cli_s": cli_s, "python_s": bare_s, "ratio": cli_s / bare_s}


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m studies.benchmarks.cli", description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=5, help="runs of each command (median reported)")
    args = parser.parse_args(argv)
    if args.repeats < 1:
        print("error: --repeats: must be >= 1", file=sys.stderr)
        return 2
    result = measure(args.repeats)
    verdict = "met" if result["cli_s"] <= TARGET_S else f"missed by {result['cli_s'] / TARGET_S:.2f}x"
    print(f"python -m solvers ipopt on a malformed instance: {result['cli_s']:.3f} s median of {args.repeats} "
          f"(before lazy imports: {BEFORE_S[0]}-{BEFORE_S[1]} s)")
    print(f"python -c pass: {result['python_s']:.3f} s; ratio CLI / bare interpreter: {result['ratio']:.1f}")
    print(f"target <= {TARGET_S:g} s: {verdict}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
