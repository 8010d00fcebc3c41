"""``python -m solvers METHOD --instance FILE.json [--model M] [--out PLAN.json]``.

Every method plans from the same instance file (formats: README "Solving one instance", and
``docs/design.md`` "Instance and plan formats"); a learned method renders its observation from the
instance when the file carries none. User errors (unknown method, malformed or invalid instance, an
observation that does not match the model) print one line naming the field and exit 2; a solve that
fails is a plan with its status (exit 0). Only the chosen backend's modules are imported.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Sequence

import numpy as np

from dcil_opt import InstanceError, Plan, SolveStatus, load_instance
from dcil_opt.atomic import write_atomic

from .base import MODEL_METHODS, OPTIONAL_MODEL_METHODS, available_planners, make_planner

EXIT_USAGE = 2


class UsageError(Exception):
    """A user error: reported as one line, exit code 2."""


class _ArgumentParser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line instead of usage + message
        raise UsageError(message)


def build_parser() -> argparse.ArgumentParser:
    parser = _ArgumentParser(
        prog="python -m solvers",
        description="Solve one planning step and print the plan as JSON (formats: README, 'Solving one "
                    "instance'; docs/design.md, 'Instance and plan formats').",
    )
    parser.add_argument("method", help=f"backend: {', '.join(available_planners())}")
    parser.add_argument("--instance", required=True, type=Path, help="instance JSON file (README, 'Solving one instance')")
    parser.add_argument("--out", type=Path, help="write the plan JSON here instead of stdout")
    parser.add_argument("--model", type=Path, help="checkpoint of python -m studies.train: required by il, sl, dkm, dkm-corr, dcil, hybrid, "
             "hybrid-soft; optional for qp (the safety layer on that model's plan)")
    parser.add_argument(
        "--warm-start", type=Path, dest="warm_start",
        help="plan JSON (as this command writes) to start from; the plan 'qp' corrects",
    )
    return parser


def read_plan(path: Path) -> Plan:
    """A plan JSON written by this command, as a warm start."""
    try:
        data = json.loads(path.read_text())
        return Plan(
            states=_matrix(data["states"]),
            controls=_matrix(data["controls"]),
            status=SolveStatus(data.get("status", "solved")),
        )
    except OSError as error:
        raise UsageError(f"--warm-start: cannot read {str(path)!r}: {error.strerror}") from None
    except (ValueError, KeyError, TypeError) as error:
        raise UsageError(f"--warm-start: not a plan JSON ({error})") from None


def _matrix(rows) -> np.ndarray:
    matrix = np.asarray(rows, dtype=float)
    if matrix.ndim != 2 or not np.all(np.isfinite(matrix)):
        raise ValueError("states and controls must be finite 2-D lists")
    return matrix


def run(argv: Sequence[str]) -> int:
    args = build_parser().parse_args(argv)
    if args.method not in available_planners():
        raise UsageError(f"method: unknown method {args.method!r}; available: {', '.join(available_planners())}")
    if args.method in MODEL_METHODS and args.model is None:
        raise UsageError(f"--model: method {args.method!r} needs a checkpoint (python -m studies.train ... --out DIR)")
    instance = load_instance(args.instance)
    warm_start = read_plan(args.warm_start) if args.warm_start else None
    try:
        takes_model = args.method in MODEL_METHODS or (args.method in OPTIONAL_MODEL_METHODS and args.model)
        planner = make_planner(args.method, model=args.model) if takes_model else make_planner(args.method)
    except ValueError as error:  # an unreadable or mismatched checkpoint
        raise UsageError(f"--model: {error}") from None
    try:
        plan = planner.plan(instance, warm_start)
    except ValueError as error:  # input the planner cannot use: a warm start or an observation of the wrong shape
        raise UsageError(str(error)) from None
    text = json.dumps(plan.to_dict(), indent=2) + "\n"
    if args.out:
        write_atomic(args.out, text)
    else:
        sys.stdout.write(text)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    try:
        return run(sys.argv[1:] if argv is None else argv)
    except (UsageError, InstanceError) as error:
        print(f"error: {error}", file=sys.stderr)
        return EXIT_USAGE
