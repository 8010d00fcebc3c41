"""The result tables that README.md and docs/results.md show are the ones a study wrote: every
table that follows a ``<!-- written by the study: PATH -->`` line is, row for row, the Markdown
table in PATH (a study output committed under docs/results/, beside the results.json whose
``git_commit`` says which code wrote it)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCUMENTS = [ROOT / "README.md", ROOT / "docs" / "results.md"]
MARKER = re.compile(r"<!-- written by the study: (\S+) -->")


def table_after(lines: list[str], start: int) -> list[str]:
    """The table rows (lines starting with ``|``) from line ``start`` on."""
    rows = []
    for line in lines[start:]:
        if not line.startswith("|"):
            break
        rows.append(line.rstrip())
    return rows


def marked_tables() -> list[tuple[str, int, str]]:
    """(document relative to the root, line of the marker, the table file it names)."""
    found = []
    for document in DOCUMENTS:
        lines = document.read_text().splitlines()
        for number, line in enumerate(lines):
            match = MARKER.search(line)
            if match:
                found.append((str(document.relative_to(ROOT)), number + 1, match.group(1)))
    return found


def test_the_readme_shows_study_written_tables():
    assert any(name == "README.md" for name, _, _ in marked_tables())


@pytest.mark.parametrize("document, line, path", marked_tables())
def test_a_shown_table_is_the_one_its_study_wrote(document, line, path):
    source = ROOT / path
    assert source.is_file(), f"{document}:{line}: {path} does not exist"
    shown = table_after((ROOT / document).read_text().splitlines(), line)
    written = [row for row in source.read_text().splitlines() if row.startswith("|")]
    assert shown and shown == written, f"{document}:{line}: the table differs from {path}"
    # The study output it came from names the commit that wrote it, clean (no uncommitted changes).
    result = json.loads((source.parent.parent / "results.json").read_text())
    assert re.fullmatch(r"[0-9a-f]{40}", result["git_commit"]), result["git_commit"]
