"""``python -m solvers METHOD --instance FILE.json [--model M] [--out PLAN.json]``.

Every method plans from the same instance file (formats: ``docs/guide.md`` "Instances and plans",
and ``docs/design.md`` "Instance and plan formats"; ``examples/`` holds one per world); a learned method renders its observation from the
instance when the file carries none. User errors (unknown method, malformed or invalid instance, an
observation that does not match the model, an instance beyond the size limits of docs/design.md §9)
print one line naming the field and exit 2; a solve that fails is a plan with its status (exit 0).
``--time-limit`` bounds the whole call, building the structure included: past it the plan has
status ``time_limit`` (see :mod:`solvers.deadline`). Only the chosen backend's modules are imported.
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Sequence

import numpy as np

from dcil_opt import InstanceError, Plan, SolveStatus, load_instance
from dcil_opt.atomic import write_atomic
from dcil_opt.methods import METHODS, SolverOptions
from dcil_opt.validation import file_path, one_line

from . import deadline
from .base import MODEL_METHODS, OPTIONAL_MODEL_METHODS, available_planners, held_control_plan, make_planner

EXIT_USAGE = 2
DEFAULT_TIME_LIMIT_S = 60.0
# The methods whose solver the CLI stops from within at its deadline, and its options class.
DEADLINE_OPTIONS = {SolverOptions.IPOPT: ("solvers.ipopt", "IpoptOptions"),
                    SolverOptions.FATROP: ("solvers.fatrop", "FatropOptions")}


class UsageError(Exception):
    """A user error: reported as one line, exit code 2."""


class _ArgumentParser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line instead of usage + message
        raise UsageError(message)


def build_parser() -> argparse.ArgumentParser:
    parser = _ArgumentParser(
        prog="python -m solvers",
        description="Solve one planning step and print the plan as JSON (formats: docs/guide.md, 'Instances "
                    "and plans'; docs/design.md, 'Instance and plan formats').",
    )
    parser.add_argument("method", help=f"backend: {', '.join(available_planners())}")
    parser.add_argument("--instance", required=True, type=file_path, help="instance JSON file (docs/guide.md, 'Instances and plans'; examples/ has one per world)")
    parser.add_argument("--out", type=file_path, help="write the plan JSON here instead of stdout")
    parser.add_argument("--model", type=file_path, help=f"checkpoint of python -m studies.tools.train: required by "
                        f"{', '.join(MODEL_METHODS)}; optional for {', '.join(OPTIONAL_MODEL_METHODS)} (the safety "
                        "layer on that model's plan)")
    parser.add_argument(
        "--warm-start", type=file_path, dest="warm_start",
        help="plan JSON (as this command writes) to start from; the plan 'qp' corrects",
    )
    parser.add_argument(
        "--time-limit", type=float, dest="time_limit", default=DEFAULT_TIME_LIMIT_S, metavar="SECONDS",
        help=f"wall-clock bound of the whole call: reading the instance, building the structure (seconds for "
             f"a large driving instance) and solving; past it the plan has status time_limit "
             f"(default {DEFAULT_TIME_LIMIT_S:g})",
    )
    return parser


def read_plan(path: Path) -> Plan:
    """A plan JSON written by this command, as a warm start."""
    try:
        data = json.loads(path.read_text())
        if not isinstance(data, dict):
            raise ValueError(f"a JSON {type(data).__name__}, not an object")
        return Plan(
            states=_matrix(data["states"]),
            controls=_matrix(data["controls"]),
            status=SolveStatus(data.get("status", "solved")),
        )
    except OSError as error:
        raise UsageError(f"--warm-start: cannot read {str(path)!r}: {error.strerror}") from None
    except (ValueError, KeyError, TypeError, RecursionError) as error:
        raise UsageError(f"--warm-start: not a plan JSON ({str(error)[:80]})") from None


def _matrix(rows) -> np.ndarray:
    matrix = np.asarray(rows, dtype=float)
    if matrix.ndim != 2 or not np.all(np.isfinite(matrix)):
        raise ValueError("states and controls must be finite 2-D lists")
    return matrix


def run(argv: Sequence[str]) -> int:
    """The command on ``argv``: 0 with a plan, or :class:`UsageError` / ``InstanceError``."""
    started = time.monotonic()
    args = build_parser().parse_args(argv)
    if args.method not in available_planners():
        raise UsageError(f"method: unknown method {args.method!r}; available: {', '.join(available_planners())}")
    if args.method in MODEL_METHODS and args.model is None:
        raise UsageError(f"--model: method {args.method!r} needs a checkpoint "
                         "(python -m studies.tools.train ... --out DIR)")
    if not (math.isfinite(args.time_limit) and args.time_limit > 0):
        raise UsageError(f"--time-limit: must be a finite number of seconds > 0, got {args.time_limit!r}")
    instance = load_instance(args.instance)
    warm_start = read_plan(args.warm_start) if args.warm_start else None
    try:
        with deadline.wall_clock_limit(args.time_limit - (time.monotonic() - started)):
            plan = _plan(args, instance, warm_start)
    except deadline.DeadlineExceeded:
        plan = held_control_plan(instance, SolveStatus.TIME_LIMIT, {
            "return_status": f"--time-limit of {args.time_limit:g} s passed before a solver answered",
            "held_previous_control": True})
        plan = replace(plan, solve_time_s=time.monotonic() - started)
    text = json.dumps(plan.to_dict(), indent=2) + "\n"
    if args.out:
        try:
            write_atomic(args.out, text)
        except OSError as error:
            raise UsageError(f"--out: cannot write {str(args.out)!r}: {error.strerror}") from None
    else:
        sys.stdout.write(text)
    return 0


def _plan(args: argparse.Namespace, instance, warm_start: Plan | None) -> Plan:
    options = {}
    spec = METHODS.get(args.method)
    if spec is not None and spec.options in DEADLINE_OPTIONS:
        module, name = DEADLINE_OPTIONS[spec.options]
        options["options"] = getattr(importlib.import_module(module), name)(stop_at_deadline=True)
    try:
        takes_model = args.method in MODEL_METHODS or (args.method in OPTIONAL_MODEL_METHODS and args.model)
        if takes_model:
            options["model"] = args.model
        planner = make_planner(args.method, **options)
    except ValueError as error:  # an unreadable or mismatched checkpoint
        raise UsageError(f"--model: {error}") from None
    try:
        return planner.plan(instance, warm_start)
    except ValueError as error:  # input the planner cannot use: a warm start or an observation of the wrong shape
        raise UsageError(str(error)) from None


def main(argv: Sequence[str] | None = None) -> int:
    try:
        return run(sys.argv[1:] if argv is None else argv)
    except (UsageError, InstanceError) as error:
        print(f"error: {one_line(str(error))}", file=sys.stderr)
        return EXIT_USAGE
