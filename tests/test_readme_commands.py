"""Every ``python -m MODULE ...`` command that README.md and docs/*.md show (in fenced code blocks
and in inline code) names a module that exists, that module answers ``--help`` with exit 0, and the
command's flags are ones its parser accepts.

The documents are read as they are at test time, so the test follows their rewrites: nothing here
names a command. ``python -m pip``, ``-m pytest`` and ``-m venv`` are not the project's commands and
are skipped, and so is a fragment that names no module (a bare ``python -m studies.``, a placeholder
``python -m studies.NAME``).

A command's flags are checked with the parser the module itself builds: the module is run as
``python -m`` runs it, in this process, and stopped as its parser is about to parse (nothing past
that point runs). A command line of a shell code block with no placeholder in it (``MODEL.pt``,
``S``, ``[--out plan.json]``, ``...``) is parsed whole; a placeholder command and inline code (often
a fragment such as ``--method`` without its value) have each flag's name checked, in the sub-command
it follows. A module whose ``--help`` is not argparse's is checked with ``--help`` only.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import io
import os
import re
import runpy
import shlex
import subprocess
import sys
import warnings
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import pytest

ROOT = Path(__file__).resolve().parents[1]
NOT_OURS = {"pip", "pytest", "venv"}  # tools a document runs, not the project's commands
PYTHON = re.compile(r"(?:\S*/)?python(?:3(?:\.\d+)?)?")
# Lowercase dotted names: `studies.NAME` is a placeholder, `studies.` a fragment.
MODULE = re.compile(r"[a-z_][a-z0-9_]*(?:\.[a-z_][a-z0-9_]*)*")
# What may stand before `python` at the start of a command: a prompt, a wrapper, VAR=value.
PREFIX = re.compile(r"\$|time|nohup|exec|env|[A-Za-z_][A-Za-z0-9_]*=\S*")
# MODEL.pt, S, FILE.json; [--out plan.json], <file>, {a,b}, a|b, ..., …
PLACEHOLDER = re.compile(r"[A-Z][A-Z0-9_]*(?:\.\w+)?|.*[\[\]<>{}|…].*|.*\.\.\..*")
SEPARATOR = re.compile(r"&&|\|\||;|\|")
REDIRECT = re.compile(r"\d*>.*|<|&>.*")
FENCE = re.compile(r"\s*(`{3,}|~{3,})(.*)")
INLINE = re.compile(r"(?<!`)(`+)(?!`)(.+?)(?<!`)\1(?!`)", re.S)
HELP_TIMEOUT_S = 180


@dataclass(frozen=True)
class Command:
    """One ``python -m MODULE ARGV`` of a document."""

    file: str  # relative to the repository root
    line: int
    text: str  # as written (the shell command it is part of)
    module: str
    argv: tuple[str, ...]
    kind: str  # "command": a line of a code block; "inline": inline code; "mention": inside other text of a code block

    @property
    def where(self) -> str:
        return f"{self.file}:{self.line}: `{self.text}`"

    @property
    def placeholders(self) -> bool:
        return any(PLACEHOLDER.fullmatch(token) for token in self.argv)


def _tokens(text: str) -> list[str]:
    try:
        return shlex.split(text, comments=True)
    except ValueError:  # an unbalanced quote: take the words as they are
        return text.split("#")[0].split()


def commands_in_text(text: str, file: str, line: int, code_block: bool) -> list[Command]:
    """The ``python -m`` commands of one code-block line or inline code span."""
    found = []
    for segment in SEPARATOR.split(text):
        tokens = _tokens(segment)
        for i in range(len(tokens) - 2):
            if not (PYTHON.fullmatch(tokens[i]) and tokens[i + 1] == "-m"):
                continue
            module = tokens[i + 2]
            if not MODULE.fullmatch(module) or module.split(".")[0] in NOT_OURS:
                break
            at_start = all(PREFIX.fullmatch(token) for token in tokens[:i])
            argv = []
            for token in tokens[i + 3:] if at_start else ():
                if REDIRECT.fullmatch(token):
                    break
                argv.append(token)
            kind = ("command" if code_block else "inline") if at_start else "mention"
            written = re.sub(r"\s#.*", "", segment)  # without a trailing comment
            found.append(Command(file, line, " ".join(written.split()), module, tuple(argv), kind))
            break
    return found


def commands_in(path: Path) -> list[Command]:
    """The ``python -m`` commands of a Markdown document: each line of its fenced code blocks
    (a line ending in a backslash continues on the next) and each inline code span."""
    file = path.relative_to(ROOT).as_posix() if path.is_relative_to(ROOT) else str(path)
    lines = path.read_text(encoding="utf-8").splitlines()
    found: list[Command] = []
    prose = []  # the lines outside code blocks; a code block's lines are blank here
    fence = None
    pending, pending_line = "", 0
    for number, line in enumerate(lines, 1):
        opening = FENCE.match(line)
        if fence is None:
            if opening:
                fence = opening.group(1)
                prose.append("")
            else:
                prose.append(line)
            continue
        prose.append("")
        if opening and opening.group(1).startswith(fence[0]) and len(opening.group(1)) >= len(fence) \
                and not opening.group(2).strip():
            fence = None
            continue
        if not pending:
            pending_line = number
        if line.rstrip().endswith("\\"):
            pending += line.rstrip()[:-1] + " "
            continue
        found += commands_in_text(pending + line, file, pending_line, code_block=True)
        pending = ""
    # Inline code: a span does not cross a blank line (a paragraph's end).
    paragraph, start = [], 1
    for number, line in enumerate(prose + [""], 1):
        if line.strip():
            if not paragraph:
                start = number
            paragraph.append(line)
            continue
        text = "\n".join(paragraph)
        for span in INLINE.finditer(text):
            line_of_span = start + text.count("\n", 0, span.start())
            found += commands_in_text(" ".join(span.group(2).split()), file, line_of_span, code_block=False)
        paragraph = []
    return sorted(found, key=lambda command: command.line)


def documented_commands() -> list[Command]:
    documents = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
    commands = [command for path in documents if path.is_file() for command in commands_in(path)]
    return list(dict.fromkeys(commands))


def _exists(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):  # a parent that is no package, or not importable
        return False


# --- the module's own parser ---------------------------------------------------------------------

class _Captured(BaseException):  # not an Exception: a CLI's `except Exception` lets it through
    def __init__(self, parser: argparse.ArgumentParser):
        super().__init__("parser captured")
        self.parser = parser


def _capture(self, *args, **kwargs):
    raise _Captured(self)


def module_parser(module: str) -> argparse.ArgumentParser:
    """The parser ``python -m module`` builds: the module runs as ``-m`` runs it and is stopped
    where it first asks a parser to parse. Raises ``LookupError`` where it never does."""
    with pytest.MonkeyPatch.context() as patch:
        for name in ("parse_args", "parse_known_args", "parse_intermixed_args", "parse_known_intermixed_args"):
            patch.setattr(argparse.ArgumentParser, name, _capture)
        try:
            with warnings.catch_warnings(), contextlib.redirect_stdout(io.StringIO()):
                warnings.simplefilter("ignore", RuntimeWarning)  # "found in sys.modules" where a test imported it
                runpy.run_module(module, run_name="__main__", alter_sys=True)
        except _Captured as captured:
            return captured.parser
        except SystemExit:
            pass
    raise LookupError(f"python -m {module} ran without parsing its arguments with argparse")


def parse_problem(parser: argparse.ArgumentParser, argv: Sequence[str]) -> str | None:
    """Why ``parser`` refuses ``argv``, or None where it takes it."""
    stderr = io.StringIO()
    try:
        with contextlib.redirect_stderr(stderr), contextlib.redirect_stdout(io.StringIO()):
            parser.parse_args(list(argv))
    except SystemExit as exit_:
        if exit_.code not in (0, None):
            return " ".join(stderr.getvalue().split()[-30:]) or f"exit {exit_.code}"
    except Exception as error:  # a parser whose error() raises (the projects' one-line usage errors)
        return f"{type(error).__name__}: {error}"
    return None


def _subcommands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    return {name: sub for action in parser._actions if isinstance(action, argparse._SubParsersAction)
            for name, sub in action.choices.items()}


def _accepts(parser: argparse.ArgumentParser, flag: str) -> bool:
    options = parser._option_string_actions
    if flag in options:
        return True
    # argparse takes an unambiguous prefix of a long option unless the parser says otherwise
    return parser.allow_abbrev and flag.startswith("--") and len([o for o in options if o.startswith(flag)]) == 1


def unknown_flags(parser: argparse.ArgumentParser, argv: Sequence[str]) -> list[str]:
    """The flags of ``argv`` that the (sub-)parser they follow does not define; after a
    placeholder where a sub-command stands, a flag any sub-command defines is taken."""
    parsers, unknown = [parser], []
    for token in argv:
        if token == "--":
            break
        if token.startswith("-") and len(token) > 1 and not re.fullmatch(r"-\.?\d.*", token):
            flag = token.split("=", 1)[0]
            if not any(_accepts(p, flag) for p in parsers):
                unknown.append(flag)
            continue
        subcommands = [_subcommands(p) for p in parsers]
        if any(token in subs for subs in subcommands):
            parsers = [subs[token] for subs in subcommands if token in subs]
        elif PLACEHOLDER.fullmatch(token) and any(subcommands):
            parsers = [sub for subs in subcommands for sub in subs.values()]
    return unknown


# --- the tests -----------------------------------------------------------------------------------

def test_the_extractor_reads_code_blocks_and_inline_code(tmp_path):
    document = tmp_path / "doc.md"
    document.write_text("\n".join([
        "Run `python -m studies.runtime --seeds 2` or `python -m studies.`, `python -m studies.NAME` and",
        "`python -m pip install x`; a span across a line: `python -m studies.tools.train",
        "--method`.",
        "",
        "```bash",
        "python3 -m venv .venv && . .venv/bin/activate && python -m studies.closed_loop --worlds robot  # Table I",
        "python -m pytest -q",
        "DCIL_OPT_CACHE=/tmp/c python -m solvers dcil --instance a.json \\",
        "    --model MODEL.pt > plan.json",
        "```",
        "",
        "```",
        "solvers/   the CLI python -m solvers",
        "```",
    ]) + "\n")
    found = [(c.line, c.module, c.argv, c.kind, c.placeholders) for c in commands_in(document)]
    assert found == [
        (1, "studies.runtime", ("--seeds", "2"), "inline", False),
        (2, "studies.tools.train", ("--method",), "inline", False),
        (6, "studies.closed_loop", ("--worlds", "robot"), "command", False),
        (8, "solvers", ("dcil", "--instance", "a.json", "--model", "MODEL.pt"), "command", True),
        (13, "solvers", (), "mention", False),
    ]


def test_the_flag_checks_follow_sub_commands_and_placeholders():
    parser = argparse.ArgumentParser(prog="demo")
    parser.add_argument("--seeds", type=int)
    commands = parser.add_subparsers(dest="command")
    commands.add_parser("build").add_argument("--budget-min", type=int)
    commands.add_parser("status").add_argument("--zoo")
    assert unknown_flags(parser, ["--seeds", "3", "build", "--budget-min", "5", "--zoo", "z"]) == ["--zoo"]
    assert unknown_flags(parser, ["--seed", "3", "COMMAND", "--zoo", "z", "--budget", "1", "--nope"]) == ["--nope"]
    assert parse_problem(parser, ["build", "--budget-min", "5"]) is None
    assert "invalid int value" in parse_problem(parser, ["build", "--budget-min", "five"])


COMMANDS = documented_commands()
MODULES = sorted({command.module for command in COMMANDS})


def test_the_documents_show_python_m_commands():
    assert COMMANDS, "no `python -m MODULE` command found in README.md or docs/*.md (has the extractor broken?)"


def test_every_documented_module_exists():
    missing = [f"{command.where}: no module {command.module!r}" for command in COMMANDS if not _exists(command.module)]
    assert not missing, "documented commands name modules that do not exist:\n" + "\n".join(missing)


@pytest.fixture(scope="module")
def help_runs() -> dict[str, subprocess.CompletedProcess]:
    """``python -m MODULE --help`` of every documented module that exists, run side by side."""
    def run(module: str) -> subprocess.CompletedProcess:
        try:
            return subprocess.run([sys.executable, "-m", module, "--help"], cwd=ROOT, capture_output=True, text=True,
                                  timeout=HELP_TIMEOUT_S)
        except subprocess.TimeoutExpired as expired:
            return subprocess.CompletedProcess(expired.cmd, -1, "", f"timed out after {HELP_TIMEOUT_S} s")

    modules = [module for module in MODULES if _exists(module)]
    with ThreadPoolExecutor(max_workers=max(2, min(4, os.cpu_count() or 1))) as pool:
        return dict(zip(modules, pool.map(run, modules)))


@pytest.mark.slow
@pytest.mark.xdist_group("readme_commands")
def test_every_documented_module_answers_help(help_runs):
    failed = []
    for module, result in help_runs.items():
        if result.returncode != 0:
            first = next(c for c in COMMANDS if c.module == module)
            tail = " ".join((result.stderr or result.stdout).split()[-40:])
            failed.append(f"{first.where}: python -m {module} --help exited {result.returncode}: {tail}")
    assert not failed, "\n".join(failed)


@pytest.mark.slow
@pytest.mark.xdist_group("readme_commands")
def test_documented_flags_are_accepted(help_runs):
    parsers, problems = {}, []
    for module, result in help_runs.items():
        if result.returncode == 0 and result.stdout.lstrip().startswith("usage:"):  # argparse's --help
            try:
                parsers[module] = module_parser(module)
            except Exception as error:
                problems.append(f"python -m {module}: its parser could not be reached: {error}")
    for command in COMMANDS:
        parser = parsers.get(command.module)
        if parser is None or command.kind == "mention":
            continue
        if command.kind == "command" and not command.placeholders:
            problem = parse_problem(parser, command.argv)
            if problem:
                problems.append(f"{command.where}: refused by the parser of python -m {command.module}: {problem}")
        else:
            unknown = unknown_flags(parser, command.argv)
            if unknown:
                problems.append(f"{command.where}: python -m {command.module} has no flag {', '.join(unknown)}")
    assert not problems, "\n".join(problems)
