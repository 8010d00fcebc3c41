"""A path flag the operating system cannot take is the flag's one-line error and exit 2."""

import pytest

from studies import closed_loop
from studies.tools import train


@pytest.mark.parametrize("main, argv, flag", [
    (closed_loop.main, ["--profile", "smoke", "--dry-run", "--out", "a\0b"], "--out"),
    (closed_loop.main, ["--profile", "smoke", "--dry-run", "--cache", "a\0b"], "--cache"),
    (train.main, ["--world", "robot", "--method", "il", "--out", "a\0b"], "--out"),
])
def test_a_null_byte_in_a_path_is_refused_naming_the_flag(main, argv, flag, capsys):
    assert main(argv) == 2
    assert capsys.readouterr().err.strip() == f"error: argument {flag}: the path contains a null byte"
