"""The training benchmark runs and reports every method and both DCIL backends (no timing asserted)."""

from __future__ import annotations

from studies.benchmarks import training as training_benchmark


def test_the_training_benchmark_reports_every_method(tmp_path, capsys):
    assert training_benchmark.main(["--samples", "8", "--epochs", "1", "--worlds", "robot",
                                    "--cache", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    for method in training_benchmark.METHODS:
        assert f"  {method} " in out
    assert "with the autograd correction gradient" in out and "with the generated correction gradient" in out
    assert "DCIL / IL = " in out and "generated / autograd = " in out


def test_bad_sizes_are_a_usage_error(capsys):
    assert training_benchmark.main(["--samples", "1"]) == 2
    assert "--samples" in capsys.readouterr().err
