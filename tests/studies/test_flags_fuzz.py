"""Hostile command lines for the studies' common flags (studies.framework.runner).

Generated argument lists mix every flag (spelled right, abbreviated, misspelled) with values of
every kind: numbers as text (huge, negative, non-finite, of 5000 digits), any text, paths to files,
folders and nothing. Each ends in options that satisfy the documented constraints, or in one line
``error: ...`` and exit 2 from the study's ``main`` (which then runs nothing); ``--help`` prints the
help and exits 0.
"""

from __future__ import annotations

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from studies.framework.executors import EXECUTORS
from studies.framework.profiles import PROFILES
from studies.framework.runner import UsageError, parse_options

from .conftest import STUDIES

FLAGS = ["--profile", "--out", "--seeds", "--executor", "--scheduler", "--workers", "--device", "--cache", "--quiet",
         "--animate", "--dry-run", "--prof", "--seed", "--exec", "--profile=smoke", "--seeds=2", "-q", "--", "-"]
NUMBER_TEXT = st.one_of(st.integers(-5, 5).map(str), st.sampled_from(
    ["0", "-1", "1e400", "nan", "inf", "-inf", "1.5", "0x10", "9" * 5000, "", " ", "+3", "٣"]))


@st.composite
def command_lines(draw, folder: str) -> list[str]:
    paths = st.sampled_from([f"{folder}/a-file", folder, f"{folder}/missing/deeper", "", "/", "\x00"])
    values = st.one_of(NUMBER_TEXT, st.sampled_from(PROFILES + EXECUTORS + ("cpu", "cuda", "tcp://h:1")),
                       st.text(max_size=8), paths)
    argv: list[str] = []
    for _ in range(draw(st.integers(0, 5))):
        argv.append(draw(st.sampled_from(FLAGS)))
        if draw(st.integers(0, 3)):
            argv.append(draw(values))
    return argv


@settings(max_examples=200, derandomize=True, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data(), study=st.sampled_from(sorted(STUDIES)))
def test_study_flags_give_valid_options_or_one_line_exit_2(data, study, tmp_path_factory, capsys):
    folder = tmp_path_factory.getbasetemp() / "flags"
    folder.mkdir(exist_ok=True)
    (folder / "a-file").write_text("x")
    argv = data.draw(command_lines(str(folder)))
    module = STUDIES[study]
    try:
        options = parse_options(study, "a study", argv, module.DEFAULT_SEEDS)
    except UsageError:
        assert module.main(argv) == 2  # the same line the study prints, and it runs nothing
        captured = capsys.readouterr()
        lines = captured.err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: ") and "Traceback" not in captured.err
        return
    except SystemExit as exit_:  # --help (or -h) prints the help and exits 0
        assert exit_.code == 0 and "usage:" in capsys.readouterr().out
        return
    assert options.profile in PROFILES and options.executor in EXECUTORS
    assert options.seeds and min(options.seeds) == 0 and options.animate >= 0
    assert options.workers is None or options.workers >= 1
    assert options.scheduler is None or options.executor == "dask"
    assert not options.out.exists() or options.out.is_dir()
    assert options.device == "cpu"  # no GPU here: cuda is refused
