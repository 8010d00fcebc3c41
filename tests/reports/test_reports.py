"""Report builders: tables in three formats, vector figures, the multi-page PDF with captions."""

from __future__ import annotations

import csv
import io

import numpy as np
import pypdf
import pytest

from reports import (Bar, BarChart, FamilyLines, Interval, LinePlot, MeanStd, Path2D, RateGrid, RatePanel, Report,
                     Series, Table, TrajectoryFigure, TrajectoryPanel, method_colour, method_label, report_from_record,
                     report_record, report_style)
from reports.style import METHOD_COLOURS


def _table() -> Table:
    return Table("demo", "Demo table with 5 % and under_score.", ("method", "GRR [%]", "count"),
                 (("dcil", MeanStd(97.5, 1.25), 3), ("ipopt", None, float("nan"))))


def test_latex_is_booktabs_with_escaped_text_and_label():
    latex = _table().to_latex()
    for piece in (r"\toprule", r"\midrule", r"\bottomrule", r"\label{tab:demo}", r"GRR [\%]", r"under\_score",
                  r"97.50 $\pm$ 1.25"):
        assert piece in latex
    assert latex.count(r"\\") == 3  # header + two rows


def test_csv_keeps_numbers_and_splits_mean_and_std():
    rows = list(csv.reader(io.StringIO(_table().to_csv())))
    assert rows[0] == ["method", "GRR [%]", "GRR [%] std", "count"]
    assert rows[1] == ["dcil", "97.5", "1.25", "3"]
    assert rows[2] == ["ipopt", "", "", ""]


def test_markdown_has_the_pdfs_cells_and_the_caption():
    lines = _table().to_markdown().splitlines()
    assert lines[0] == "| method | GRR [%] | count |" and lines[1] == "|---|---|---|"
    assert lines[2] == "| dcil | 97.50 ± 1.25 | 3 |" and lines[3] == "| ipopt | – | – |"
    assert lines[-1] == _table().caption and Table("t", "c", ("a",), (("x|y",),)).to_markdown().splitlines()[2] == r"| x\|y |"


def test_table_rejects_ragged_rows_and_bad_names():
    with pytest.raises(ValueError, match="cells"):
        Table("t", "c", ("a", "b"), (("x",),))
    with pytest.raises(ValueError, match="file stem"):
        Table("a/b", "c", ("a",), ())


def test_every_method_has_its_own_colour_and_unknown_ones_raise():
    assert len(set(METHOD_COLOURS.values())) == len(METHOD_COLOURS)
    assert method_colour("dcil/squared") == method_colour("dcil")
    for unknown in ("my-planner", "DCIL", "dcil/cubed"):  # no made-up colour, nor a label taken for a name
        with pytest.raises(ValueError, match="unknown"):
            method_colour(unknown)
    with pytest.raises(ValueError, match="unknown"):
        BarChart([("robot", [Bar("DKM≤", 1.0)])], "rate [%]").draw()


def test_report_pdf_has_title_page_pages_captions_and_vector_figures(tmp_path):
    report = Report("A study", {"study": "demo", "profile": "smoke", "git commit": "abc"})
    report.add_table(_table())
    report.add_figure("bars", BarChart([("robot", [Bar("dcil", 1.0, 0.2), Bar("dcil/squared", 2.0)])], "rate [%]"),
                      "Bar caption here.")
    report.add_figure("lines", LinePlot([("a", [Series("dcil", np.arange(4), np.arange(4.0),
                                                       band=(np.zeros(4), np.ones(4) * 3))])], "t [s]", "v [m]"),
                      "Line caption here.")
    report.add_figure("paths", TrajectoryFigure([TrajectoryPanel(
        "t = 0 s", boundaries=[np.c_[np.arange(5.0), np.full(5, 2.0)]], obstacles=np.array([[2.0, 0.0, 1.0]]),
        footprints=[(np.array([[0.0, 0.0]]), 1.0, "dcil")],
        paths=[Path2D(np.c_[np.arange(3.0), np.ones(3)], "executed", "dcil")])]), "Paths caption here.")
    with pytest.raises(ValueError, match="caption"):
        report.add_figure("x", BarChart([("a", [])], "y"), " ")
    with pytest.raises(TypeError, match="spec"):
        report.add_figure("x", object(), "A caption.")
    written = report.write(tmp_path)
    assert {p.name for p in written} >= {"report.pdf", "bars.pdf", "lines.pdf", "paths.pdf", "demo.tex", "demo.csv", "demo.md"}
    reader = pypdf.PdfReader(tmp_path / "report.pdf")
    assert len(reader.pages) == report.page_count == 5
    text = [page.extract_text() for page in reader.pages]
    assert "A study" in text[0] and "abc" in text[0]
    assert "Demo table" in text[1]
    for page, caption in zip(text[2:], ("Bar caption", "Line caption", "Paths caption")):
        assert caption in page
    for name in ("bars", "lines", "paths"):
        figure = pypdf.PdfReader(tmp_path / "figures" / f"{name}.pdf")
        assert _image_count(figure) == 0  # vector: no raster images inside
    assert not list(tmp_path.rglob("*.tmp"))


def test_each_figure_is_drawn_once_per_file_and_cropped_as_tight_would(tmp_path):
    """The report computes each figure's crop once (the fast path) instead of letting every save
    lay the figure out again ("tight", the reference): one draw per file, and the crop holds what
    "tight" would keep."""
    spec = BarChart([("robot", [Bar("dcil", 1.0, 0.2), Bar("il", 2.0)])], "rate [%]")
    with report_style():  # as the report draws it: in its style, laid out once, by the spec
        reference = spec.draw()
        reference.set_layout_engine(None)
        reference.savefig(tmp_path / "tight.pdf", bbox_inches="tight")
    draws, drawn = [], []

    class Counted(BarChart):
        def draw(self):
            figure = super().draw()
            figure.canvas.mpl_connect("draw_event", draws.append)
            drawn.append(figure)
            return figure

    report = Report("A study", {"study": "demo"})
    report.add_figure("bars", Counted(spec.panels, spec.ylabel), "A caption.")
    report.write(tmp_path / "report")
    assert len(drawn) == 1 and len(draws) == 2  # drawn once: the loose file and the report page
    tight = pypdf.PdfReader(tmp_path / "tight.pdf").pages[0].mediabox
    loose = pypdf.PdfReader(tmp_path / "report" / "figures" / "bars.pdf").pages[0].mediabox
    page = pypdf.PdfReader(tmp_path / "report" / "report.pdf").pages[1].mediabox
    for size in ("width", "height"):
        assert float(getattr(tight, size)) - 1.0 <= float(getattr(loose, size)) <= float(getattr(tight, size)) + 6.0
    assert float(page.height) > float(loose.height)  # the caption sits under the figure on its page


def _image_count(reader: pypdf.PdfReader) -> int:
    count = 0
    for page in reader.pages:
        resources = page.get("/Resources") or {}
        objects = resources.get("/XObject") or {}
        count += sum(1 for name in objects if objects[name].get_object().get("/Subtype") == "/Image")
    return count


def test_intervals_render_signed_and_split_in_csv():
    table = Table("diff", "Differences.", ("method", "DS [%]"), (("sl", Interval(-7.27, -13.5, -1.03)),
                                                                 ("dcil", None)))
    assert "-7.27 [-13.50, -1.03]" in table.to_latex()
    rows = list(csv.reader(io.StringIO(table.to_csv())))
    assert rows[0] == ["method", "DS [%]", "DS [%] ci95_low", "DS [%] ci95_high"]
    assert rows[1] == ["sl", "-7.27", "-13.5", "-1.03"] and rows[2] == ["dcil", "", "", ""]


def test_a_level_interval_renders_without_signs():
    table = Table("level", "Rates.", ("method", "GRR [%]"), (("dcil", Interval(84.44, 75.6, 90.5, signed=False)),
                                                              ("sl", Interval(4.0, None, None, signed=False))), digits=1)
    assert "| dcil | 84.4 [75.6, 90.5] |" in table.to_markdown() and "| sl | 4.0 [n/a] |" in table.to_markdown()


def test_undefined_intervals_and_stds_render_as_not_available():
    table = Table("undefined", "One pair.", ("method", "DS [%]", "GRR [%]"),
                  (("sl", Interval(4.0, None, None), MeanStd(100.0, None)),))
    assert "+4.00 [n/a]" in table.to_latex() and "100.00 $\\pm$ n/a" in table.to_latex()
    rows = list(csv.reader(io.StringIO(table.to_csv())))
    assert rows[1] == ["sl", "4.0", "", "", "100.0", ""]  # undefined, not a zero width


def test_bar_chart_draws_asymmetric_error_bars_and_omits_undefined_ones():
    bars = [Bar("dcil", 90.0, (20.0, 5.0)), Bar("sl", 50.0), Bar("il", 30.0, 4.0), Bar("dkm", float("nan"), 3.0)]
    axis = BarChart([("robot", bars)], "rate [%]").draw().axes[0]
    segments = [np.asarray(s) for c in axis.collections for s in c.get_segments()]
    assert len(segments) == 2  # sl (NaN error) and dkm (no value) have none
    spans = sorted((float(s[:, 1].min()), float(s[:, 1].max())) for s in segments)
    assert spans == [pytest.approx((26.0, 34.0)), pytest.approx((70.0, 95.0))]


def _demo_report() -> Report:
    report = Report("Demo", {"study": "demo"})
    report.add_table(_table())
    steps = np.arange(5) * 0.1
    report.add_figure("bars", BarChart([("robot", [Bar("dcil", 90.0, (20.0, 5.0)), Bar("il", float("nan"))])],
                                       "rate [%]", ylim=(0, 105)), "Bars.")
    report.add_figure("families", FamilyLines([("robot", [Series(m, steps, steps * k, band=(steps, steps * 2 * k))
                                                          for k, m in enumerate(("ipopt", "qp", "dcil", "il"), 1)])],
                                              "time [s]", "violation [m]"), "Families.")
    report.add_figure("grid", RateGrid([("robot", RatePanel(["ipopt", "dcil"], ["0-1", "1-2"], [[1, 0], [2, 1]],
                                                            [[2, 0], [2, 3]], "depth [m]"))], "recovered [%]"),
                      "Grid.")
    return report


def test_a_report_record_is_plain_json_and_draws_the_same_report(tmp_path):
    import json

    report = _demo_report()
    text = json.dumps(report_record(report), allow_nan=False)  # strict JSON: NaN is kept as a string
    again = report_from_record(json.loads(text))
    assert again.title == report.title and again.items[0].to_csv() == report.items[0].to_csv()
    assert [item.name for item in again.figures] == ["bars", "families", "grid"]
    assert np.isnan(again.figures[0].spec.panels[0][1][1].value)
    assert report_record(again) == report_record(report)
    again.write(tmp_path)
    assert (tmp_path / "figures" / "grid.pdf").exists()
    with pytest.raises(ValueError, match="unknown type"):
        report_from_record({**report_record(report), "items": [{"figure": "x", "caption": "c",
                                                               "spec": {"__type__": "Popen", "args": ["ls"]}}]})


def test_violation_lines_are_split_by_family_and_the_rate_grid_shows_counts():
    families = _demo_report().figures[1].spec.draw()
    titles = [axis.get_title() for axis in families.axes]
    assert titles == ["robot: direct", "robot: safety layer", "robot: learned"]
    assert [sorted(line.get_gid() for line in axis.get_lines()) for axis in families.axes] == [
        ["ipopt"], ["qp"], ["dcil", "il"]]
    grid = _demo_report().figures[2].spec.draw()
    cells = [text.get_text() for text in grid.axes[0].texts]
    assert cells == ["1/2", "2/2", "1/3"]  # the empty cell is blank
    assert [t.get_text() for t in grid.axes[0].get_yticklabels()] == [method_label("ipopt"), method_label("dcil")]
