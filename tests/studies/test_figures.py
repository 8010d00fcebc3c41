"""Every study figure draws each method in its catalogue colour, line style, marker and label, no two
methods of a figure look alike, and a finished study's report is drawn again from its results.json
(``--replot``, the gallery) without training or running anything."""

from __future__ import annotations

import json
import shutil
from collections import defaultdict

import matplotlib.pyplot as plt
import pytest
from matplotlib.collections import PatchCollection, PolyCollection
from matplotlib.colors import to_hex
from matplotlib.lines import Line2D
from matplotlib.patches import Rectangle
from matplotlib.text import Text

import studies.tools.gallery
from dcil_opt.methods import METHODS
from reports import TrajectoryFigure, method_style, report_from_record, report_style
from studies import closed_loop, infeasible_start

from .conftest import STUDIES
LABELS = {method_style(name).label: name for m in METHODS for name in (m, f"{m}/unsquared", f"{m}/squared")}
# Legend entries that are no method: a trajectory path's role (the panel's title names the method),
# the scene's outlines and the budget study's Pareto front.
NOT_METHODS = {"executed", "planned", "safety distance", "boxes", "Pareto front"}


def _figures(smoke_runs):
    for study, out in smoke_runs.items():
        report = report_from_record(json.loads((out / "results.json").read_text())["report"])
        for item in report.figures:
            with report_style():
                figure = item.spec.draw()
            yield f"{study}/{item.name}", item.spec, figure
            plt.close(figure)


def _colour(artist) -> str:
    if isinstance(artist, Line2D):
        return to_hex(artist.get_color())
    if isinstance(artist, Rectangle):
        return to_hex(artist.get_facecolor())
    if isinstance(artist, PatchCollection):
        return to_hex(artist.get_edgecolor()[0])
    if isinstance(artist, PolyCollection):
        return to_hex(artist.get_facecolor()[0])
    raise AssertionError(f"a method artist of an unexpected kind: {type(artist).__name__}")


def test_every_method_artist_has_its_catalogue_colour_and_label(smoke_runs):
    seen = set()
    for name, spec, figure in _figures(smoke_runs):
        artists = figure.findobj(lambda a: a.get_gid() is not None)
        assert artists, f"{name}: no artist says which method it draws"
        for artist in artists:
            style = method_style(artist.get_gid())  # raises for a name outside the catalogue
            seen.add(artist.get_gid().split("/")[0])
            if not isinstance(artist, Text):  # tick labels stay black, legible in every colour
                assert _colour(artist) == style.colour.lower(), f"{name}: {artist} is not {style.method}'s colour"
            if isinstance(artist, Line2D) and not isinstance(spec, TrajectoryFigure):
                assert artist.get_label() == style.label, f"{name}: line of {style.method} labelled {artist.get_label()}"
                assert artist.get_marker() == style.marker
            if isinstance(artist, Text):  # a bar's or a grid row's tick label
                assert artist.get_text() == style.label
            if isinstance(artist, Rectangle):
                assert (artist.get_hatch() or "") == style.hatch
        if isinstance(spec, TrajectoryFigure):
            for axis, panel in zip(figure.axes, spec.panels):
                methods = {a.get_gid() for a in axis.findobj(lambda a: a.get_gid() is not None)}
                assert len(methods) == 1 and panel.title.startswith(method_style(methods.pop()).label)
        for legend in figure.legends:
            for text, handle in zip(legend.get_texts(), legend.legend_handles):
                if text.get_text() in NOT_METHODS:
                    continue
                assert text.get_text() in LABELS, f"{name}: legend entry {text.get_text()!r} is no method's label"
                style = method_style(LABELS[text.get_text()])
                assert to_hex(handle.get_color()) == style.colour.lower(), f"{name}: legend {text.get_text()!r}"
                assert handle.get_linestyle() == Line2D([], [], linestyle=style.linestyle).get_linestyle()
                assert handle.get_marker() == style.marker
    # Every planner of the catalogue was drawn and checked in some figure.
    assert seen >= set(METHODS) - {"expert"}


def test_no_two_methods_of_a_figure_share_an_encoding(smoke_runs):
    for name, _, figure in _figures(smoke_runs):
        encodings = defaultdict(set)
        for artist in figure.findobj(lambda a: a.get_gid() is not None):
            if isinstance(artist, (Line2D, Rectangle)):
                style = method_style(artist.get_gid())
                drawn = (_colour(artist), str(artist.get_linestyle()) if isinstance(artist, Line2D) else "",
                         artist.get_marker() if isinstance(artist, Line2D) else "",
                         (artist.get_hatch() or "") if isinstance(artist, Rectangle) else "")
                encodings[drawn].add(style.method)
        shared = {encoding: methods for encoding, methods in encodings.items() if len(methods) > 1}
        assert not shared, f"{name}: methods drawn alike: {shared}"


@pytest.mark.parametrize("study", sorted(STUDIES))
def test_replot_draws_a_finished_report_again_from_results_json(study, smoke_runs, tmp_path, monkeypatch):
    out = tmp_path / study
    shutil.copytree(smoke_runs[study], out)
    for path in (out / "figures").glob("*.pdf"):
        path.unlink()
    (out / "report.pdf").unlink()

    def no_study(*_, **__):
        raise AssertionError("--replot ran the study")

    monkeypatch.setattr("studies.framework.runner.StudyRun", no_study)
    assert STUDIES[study].main(["--profile", "smoke", "--out", str(out), "--replot"]) == 0
    names = {p.stem for p in (smoke_runs[study] / "figures").glob("*.pdf")}
    assert names and {p.stem for p in (out / "figures").glob("*.pdf")} == names
    assert (out / "report.pdf").stat().st_size > 0


def test_replot_and_the_gallery_refuse_a_folder_without_a_record(smoke_runs, tmp_path, capsys):
    assert infeasible_start.main(["--profile", "smoke", "--out", str(tmp_path), "--replot"]) == 2
    assert "--replot" in capsys.readouterr().err
    assert closed_loop.main(["--profile", "smoke", "--out", str(smoke_runs["infeasible_start"]), "--replot"]) == 2
    assert "not 'closed_loop'" in capsys.readouterr().err
    assert studies.tools.gallery.main([str(tmp_path), "--out", str(tmp_path / "png")]) == 2
    assert "RUN" in capsys.readouterr().err


def test_the_gallery_writes_a_png_per_figure(smoke_runs, tmp_path):
    assert studies.tools.gallery.main([str(smoke_runs["infeasible_start"]), "--out", str(tmp_path)]) == 0
    names = {p.stem for p in (smoke_runs["infeasible_start"] / "figures").glob("*.pdf")}
    assert {p.name for p in tmp_path.glob("*.png")} == {f"infeasible_start-{n}.png" for n in names}
    assert all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in tmp_path.glob("*.png"))


def test_the_gallery_takes_a_prefix_and_refuses_two_runs_writing_one_file(smoke_runs, tmp_path, capsys):
    run = str(smoke_runs["runtime"])
    assert studies.tools.gallery.main([run, "--out", str(tmp_path), "--prefix", "table1"]) == 0
    assert {p.name for p in tmp_path.glob("*.png")} == {"table1-latency.png"}
    assert studies.tools.gallery.main([run, run, "--out", str(tmp_path / "twice")]) == 2
    assert "both write runtime-latency.png" in capsys.readouterr().err and not (tmp_path / "twice").exists()
    assert studies.tools.gallery.main([run, "--out", str(tmp_path), "--prefix", "../up"]) == 2
    assert "--prefix" in capsys.readouterr().err
    assert studies.tools.gallery.main([run, "--out", str(tmp_path / "none"), "--figures", "latncy"]) == 2
    assert "'latncy'" in capsys.readouterr().err and not (tmp_path / "none").exists()
