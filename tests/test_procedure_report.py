"""The self-contained HTML report: every plot embedded, nothing fetched from outside, text escaped."""

from __future__ import annotations

import base64
import re

import matplotlib.pyplot as plt
import pytest

from pedcert.procedure.report import (
    Image,
    ReportInputError,
    Section,
    Table,
    Text,
    render_report,
    write_report,
)


def _figure_png():
    fig, ax = plt.subplots(figsize=(3, 2))
    ax.plot([0, 1, 2], [0, 1, 4])
    image = Image.from_figure(fig, "a parabola")
    plt.close(fig)
    return image


def test_report_is_one_self_contained_page(tmp_path):
    image = _figure_png()
    table = Table(("vehicle", "speed_kmh", "hct_ms"), [("FC", 40, 139.04), ("SUV", 40, None)], caption="HCT")
    sections = [
        Section("Load-case matrix", [Text("HCT per vehicle & speed <b>"), table, image]),
        Section("Failures", [Text("SUV 40 km/h: no head impact", css_class="warn")]),
    ]
    path = write_report(tmp_path / "out" / "report.html", "pedcert report", sections, subtitle="demo")
    page = path.read_text(encoding="utf-8")
    assert page.startswith("<!DOCTYPE html>")
    # Self-contained: no link, script or image that points outside the page.
    assert not re.search(r"<(link|script)\b", page)
    sources = re.findall(r'src="([^"]+)"', page)
    assert len(sources) == 1 and sources[0].startswith("data:image/png;base64,")
    assert base64.b64decode(sources[0].split(",", 1)[1]) == image.png
    assert "http://" not in page and "https://" not in page
    # Escaped text, formatted numbers, missing values shown as a dash.
    assert "&amp; speed &lt;b&gt;" in page
    assert "<td>139.0</td>" in page and "<td>&ndash;</td>" in page
    assert page.count("<section") == 2 and 'href="#s0-load-case-matrix"' in page
    assert not list(path.parent.glob(".*tmp*")), "atomic write left a temporary file"


def test_table_markdown_and_validation():
    table = Table(("a", "b_mm"), [("x", 1.25), ("y", None)], digits=2)
    assert table.markdown() == "| a | b_mm |\n|---|---|\n| x | 1.25 |\n| y | - |\n"
    with pytest.raises(ReportInputError, match="row 0 has 1 cells but there are 2 columns"):
        Table(("a", "b"), [("x",)])


def test_images_must_be_png(tmp_path):
    with pytest.raises(ReportInputError, match="not PNG"):
        Image(b"GIF89a....", "gif")
    with pytest.raises(ReportInputError, match="does not exist"):
        Image.from_file(tmp_path / "missing.png")
    with pytest.raises(ReportInputError, match="blocks must be Text, Table or Image"):
        Section("bad", ["just a string"])
    assert "<figure>" in render_report("t", [Section("s", [_figure_png()])])


def test_preformatted_text_keeps_alignment():
    page = render_report("t", [Section("s", [Text("a    b\n<c>", preformatted=True)])])
    assert "<pre>a    b\n&lt;c&gt;</pre>" in page
