"""Hypothesis strategies for hostile input: any JSON value in any field, and valid instances mutated.

Every field of a valid instance can be replaced by a value of any JSON type (object, array,
string, boolean, null, integers beyond float's range, huge and non-finite floats), deleted, or
kept with one of its numbers replaced, and unknown fields can be added; valid values stay likely
enough that solves are reached too. ``check_cli`` runs ``python -m solvers`` in this process on
one such instance and checks that it ends in a one-line error with exit 2 or a plan with a status.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Sequence

from hypothesis import strategies as st

from dcil_opt import SolveStatus
from solvers.cli import main

STATUSES = {status.value for status in SolveStatus}
HUGE_NUMBERS = st.sampled_from([10**20, -10**20, 10**400, -10**400, 1e308, -1e308, 5e-324, 1.7976931348623157e308,
                                math.inf, -math.inf, math.nan, 2**63, -2**63 - 1])
NUMBERS = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(), HUGE_NUMBERS,
                    st.floats(-50, 50))
SCALARS = st.one_of(st.none(), st.booleans(), NUMBERS, st.text(max_size=6))
ANY_JSON = st.recursive(SCALARS, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                         st.dictionaries(st.text(max_size=4), inner, max_size=3)),
                        max_leaves=10)

ROBOT = {"world": "robot", "horizon": 10, "dt": 0.3, "state": [0.0, 0.0, 0.0], "previous_control": [0.0, 0.0],
         "obstacles": [[3.0, 0.5, 1.0]], "goal": [8.0, 0.0]}
DRIVING = {"world": "driving", "horizon": 20, "dt": 0.2, "state": [0.0, 0.0, 0.0, 5.0],
           "previous_control": [0.0, 0.0], "lane_left": [[-10.0, 2.0], [70.0, 2.0]],
           "lane_right": [[-10.0, -2.0], [70.0, -2.0]], "stop_line": [[20.0, -2.0], [20.0, 2.0]], "v_max": 8.33}
# Fields that are valid in some instance but absent from the bases above.
OPTIONAL_FIELDS = ("reference", "measurement", "image", "image_px_per_m", "image_ego_row")


def _replace_one_number(value: Any, path: Sequence[int], new: Any) -> Any:
    """``value`` with the entry at ``path`` (indices into nested lists, cut to what exists) set to ``new``."""
    if not path or not isinstance(value, list) or not value:
        return new
    index = path[0] % len(value)
    copy = list(value)
    copy[index] = _replace_one_number(value[index], path[1:], new)
    return copy


@st.composite
def mutated_instances(draw, base: dict[str, Any], extra_fields: Sequence[str] = OPTIONAL_FIELDS) -> dict[str, Any]:
    """``base`` with some of its fields (and of ``extra_fields``) replaced by any JSON value,
    deleted or with one nested number changed, and maybe an unknown field or a non-object root."""
    data = dict(base)
    fields = list(base) + list(extra_fields)
    for name in draw(st.lists(st.sampled_from(fields), max_size=3, unique=True)):
        action = draw(st.sampled_from(["any", "any", "delete", "one number", "one number", "null"]))
        if action == "any":
            data[name] = draw(ANY_JSON)
        elif action == "delete":
            data.pop(name, None)
        elif action == "null":
            data[name] = None
        else:
            path = draw(st.lists(st.integers(0, 12), min_size=1, max_size=3))
            data[name] = _replace_one_number(data.get(name, []), path, draw(st.one_of(NUMBERS, SCALARS)))
    if draw(st.integers(0, 9)) == 0:
        data[draw(st.text(min_size=1, max_size=6))] = draw(ANY_JSON)
    if draw(st.integers(0, 19)) == 0:
        return draw(ANY_JSON)  # the whole document of another type
    return data


def check_cli(argv: Sequence[str], data: Any, folder: Path, capsys, out: bool = False) -> dict[str, Any] | None:
    """Run ``python -m solvers ARGV --instance FILE`` in this process on ``data`` (written as JSON,
    NaN and infinities included); assert one line and exit 2, or exit 0 and a plan with a status.
    With ``out``, the plan goes to a file, which must exist complete or not at all. Returns the plan."""
    instance = folder / "instance.json"
    instance.write_text(json.dumps(data, allow_nan=True))
    target = folder / "plan.json"
    target.unlink(missing_ok=True)
    arguments = [*argv, "--instance", str(instance)] + (["--out", str(target)] if out else [])
    code = main(arguments)
    captured = capsys.readouterr()
    assert code in (0, 2), (code, captured.err[-500:])
    assert not [p.name for p in folder.iterdir() if p.name.endswith(".tmp")]  # no partial file left
    if code == 2:
        lines = captured.err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: ") and captured.out == "", captured.err[-500:]
        assert not target.exists()
        return None
    plan = json.loads(target.read_text() if out else captured.out)
    assert plan["status"] in STATUSES
    assert len(plan["states"]) == len(plan["controls"]) + 1
    assert all(v is None or math.isfinite(v) for v in plan["violations"].values())
    return plan

