"""PNG previews of study reports' figures: ``python -m studies.tools.gallery RUN [RUN ...] --out docs/figures``.

Each RUN is a study's output folder; its figures are drawn from its results.json (the report's
record, :mod:`reports.records`) with this version's figure code, as ``--replot`` draws them, and
written as ``OUT/STUDY-FIGURE.png`` (``--prefix`` in place of STUDY: e.g. two runs of one study) for
a README or a web page. Two runs that would write one file in one call are refused. The vector PDFs
stay the study's own ``figures/`` folder.
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path
from typing import Sequence

import matplotlib.pyplot as plt

from dcil_opt.atomic import atomic_path
from dcil_opt.validation import file_path, one_line
from reports import report_from_record, report_style

from ..framework.runner import EXIT_USAGE, OneLineParser, UsageError

DPI = 150  # sharp on a screen at the report's 6.3 in, and a few hundred kB per figure


def gallery(runs: Sequence[Path], out: Path, dpi: int = DPI, only: Sequence[str] = (),
            prefix: str | None = None) -> list[Path]:
    """Write every figure of every run (or those named in ``only``) as ``PREFIX-FIGURE.png`` under
    ``out``, PREFIX the run's study unless ``prefix`` is given. Raises :class:`UsageError` before
    writing anything when a run has no report record, two runs would write one file, a name in
    ``only`` is no run's figure, or ``prefix`` is not a plain name."""
    if prefix is not None and not re.fullmatch(r"[A-Za-z0-9_]+", prefix):
        raise UsageError(f"--prefix: letters, digits and underscores only, got {prefix!r}")
    planned, sources, available = [], {}, set()
    for run in runs:
        path = run / "results.json"
        try:
            result = json.loads(path.read_text())
            report = report_from_record(result["report"])
        except (OSError, ValueError, KeyError, TypeError) as error:
            raise UsageError(f"RUN: {str(path)!r} holds no report record ({error})") from error
        for item in report.figures:
            if only and item.name not in only:
                continue
            target = out / f"{prefix or result['study']}-{item.name}.png"
            if target in sources:
                raise UsageError(f"RUN: {str(sources[target])!r} and {str(run)!r} would both write {target.name}; "
                                 "give them in separate calls, or --prefix")
            sources[target] = run
            planned.append((item, target))
        available.update(item.name for item in report.figures)
    unknown = sorted(set(only) - available)
    if unknown:
        raise UsageError(f"--figures: no RUN has a figure {unknown[0]!r}; they have {sorted(available)}")
    written = []
    with report_style():
        for item, target in planned:
            figure = item.spec.draw()
            target.parent.mkdir(parents=True, exist_ok=True)
            with atomic_path(target) as temporary:
                figure.savefig(temporary, format="png", dpi=dpi, bbox_inches="tight")
            plt.close(figure)
            written.append(target)
    return written


def main(argv: Sequence[str] | None = None) -> int:
    parser = OneLineParser(prog="python -m studies.tools.gallery", description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", nargs="+", type=file_path, metavar="RUN", help="a study's output folder")
    parser.add_argument("--out", type=file_path, default=Path("docs/figures"), help="default: docs/figures")
    parser.add_argument("--dpi", type=int, default=DPI)
    parser.add_argument("--figures", nargs="+", default=(), metavar="NAME", help="only these figures")
    parser.add_argument("--prefix", help="the files' prefix in place of the study's name, for every RUN, e.g. table1")
    args = parser.parse_args(argv)
    try:
        if args.dpi < 10:
            raise UsageError(f"--dpi: must be >= 10, got {args.dpi}")
        written = gallery(args.runs, args.out, args.dpi, args.figures, args.prefix)
    except UsageError as error:
        print(f"error: {one_line(str(error))}", file=sys.stderr)
        return EXIT_USAGE
    for path in written:
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
