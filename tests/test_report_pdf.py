"""The PDF report: pages, extracted text, rendering to PNG with pdftoppm, and byte-identical
output from separate processes (different hash seeds)."""

from __future__ import annotations

import base64
import os
import re
import shutil
import subprocess
import sys
from io import BytesIO
from pathlib import Path

import numpy as np
import pytest
from test_report_fixtures import shared_context, shared_html, shared_store  # noqa: F401

from pipeline.report.render import print_html, render_pdf


@pytest.fixture(scope="module")
def pdf(shared_context, shared_html) -> bytes:  # noqa: F811
    return render_pdf(shared_html)


def _reader(data: bytes):
    from pypdf import PdfReader

    return PdfReader(BytesIO(data))


@pytest.mark.slow
def test_pdf_pages_and_text(pdf: bytes) -> None:
    reader = _reader(pdf)
    assert 3 <= len(reader.pages) <= 8
    text = "\n".join(page.extract_text() for page in reader.pages)
    for needle in (
        "Demo series",
        "Table 1.",
        "Figure 1.",
        "Best tuned length at 5.00 Hz: 2.0 cm",
        "Provenance",
        f"Page 1 of {len(reader.pages)}",
    ):
        assert needle in text, needle
    first = reader.pages[0].mediabox
    assert (round(float(first.width)), round(float(first.height))) == (595, 842)  # A4 in pt


@pytest.mark.slow
def test_pdf_metadata_dates_are_pinned_to_the_data(pdf: bytes, shared_context) -> None:  # noqa: F811
    info = _reader(pdf).metadata or {}
    assert shared_context["source_date_epoch"] == 1741083630  # 2025-03-04T10:20:30Z
    for key in ("/CreationDate", "/ModDate"):
        assert info[key].startswith("D:20250304102030"), (key, info.get(key))


@pytest.mark.slow
def test_pdf_pages_render_to_png(pdf: bytes, tmp_path: Path) -> None:
    if shutil.which("pdftoppm") is None:
        pytest.skip("pdftoppm not installed (Debian package poppler-utils)")
    from matplotlib.image import imread

    source = tmp_path / "report.pdf"
    source.write_bytes(pdf)
    subprocess.run(
        ["pdftoppm", "-r", "40", "-png", str(source), str(tmp_path / "page")], check=True
    )
    pages = sorted(tmp_path.glob("page-*.png"))
    assert len(pages) == len(_reader(pdf).pages)
    for page in pages:
        pixels = imread(page)
        ink = np.mean(pixels[..., :3] < 0.5)
        assert 0.002 < ink < 0.5, (page.name, ink)  # neither blank nor black


def test_pdf_gets_each_inline_figure_as_the_same_svg_image(shared_html) -> None:  # noqa: F811
    svg = re.compile(r"<svg\b.*?</svg>", flags=re.DOTALL)
    inline = svg.findall(shared_html)
    printed = print_html(shared_html)
    images = re.findall(r'<img alt="" src="data:image/svg\+xml;base64,([^"]+)">', printed)
    assert len(inline) == 9 and "<svg" not in printed  # 8 figures, one of them in 2 rows
    assert [base64.b64decode(data).decode("utf-8") for data in images] == inline
    assert re.sub(r"<img [^>]*>", "", printed) == svg.sub("", shared_html)  # nothing else


def test_a_figure_that_is_not_a_standalone_svg_stays_inline() -> None:
    html = '<p>a</p><svg width="1"><path d="M 0 0"/></svg><svg xmlns="http://www.w3.org/2000/svg"><b></svg>'
    assert print_html(html) == html


def test_rendering_leaves_the_cycle_collector_as_it_found_it(monkeypatch) -> None:
    """The collector is paused while WeasyPrint renders, and running again afterwards, also
    when rendering fails; a caller that had paused it keeps it paused."""
    import gc

    import weasyprint

    assert render_pdf("<p>a</p>").startswith(b"%PDF-") and gc.isenabled()

    def fail(*args, **kwargs):
        assert not gc.isenabled()
        raise RuntimeError("broken")

    monkeypatch.setattr(weasyprint.HTML, "write_pdf", fail)
    with pytest.raises(RuntimeError, match="broken"):
        render_pdf("<p>a</p>")
    assert gc.isenabled()
    gc.disable()
    try:
        with pytest.raises(RuntimeError):
            render_pdf("<p>a</p>")
        assert not gc.isenabled()
    finally:
        gc.enable()


@pytest.mark.slow
def test_pdf_figures_keep_their_text_as_text(pdf: bytes) -> None:
    text = "\n".join(page.extract_text() for page in _reader(pdf).pages)
    for label in ("Time (s)", "Frequency (Hz)", "Pendulum length (cm)", "transient"):
        assert label in text, label


SCRIPT = """
import sys
from pipeline.config import load_campaign
from pipeline.layout import Layout
from pipeline.stages.report import report_campaign
campaign = load_campaign(sys.argv[1])
for path in report_campaign(campaign, Layout(sys.argv[2])):
    print(path)
"""


@pytest.mark.slow
def test_separate_processes_give_identical_html_and_pdf(shared_store, tmp_path) -> None:  # noqa: F811
    campaign, layout = shared_store
    outputs = []
    for seed in ("1", "2"):
        env = {**os.environ, "PYTHONHASHSEED": seed}
        env.pop("SOURCE_DATE_EPOCH", None)
        subprocess.run(
            [sys.executable, "-c", SCRIPT, str(campaign.path), str(layout.root)],
            check=True,
            env=env,
            capture_output=True,
        )
        outputs.append(
            (layout.report_html("demo").read_bytes(), layout.report_pdf("demo").read_bytes())
        )
    assert outputs[0][0] == outputs[1][0]
    assert outputs[0][1] == outputs[1][1]
    assert outputs[0][1].startswith(b"%PDF-")


def test_missing_pango_is_one_clear_error(
    shared_store,  # noqa: F811
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import importlib.abc

    from typer.testing import CliRunner

    from pipeline.cli import app

    class NoPango(importlib.abc.MetaPathFinder):  # as WeasyPrint fails without Pango
        def find_spec(self, name, path, target=None):
            if name == "weasyprint":
                print("WeasyPrint could not import some external libraries.")  # its banner
                raise OSError("cannot load library 'libgobject-2.0-0'")
            return None

    for name in [m for m in sys.modules if m == "weasyprint" or m.startswith("weasyprint.")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setattr(sys, "meta_path", [NoPango(), *sys.meta_path])
    campaign, layout = shared_store
    result = CliRunner().invoke(app, ["--root", str(layout.root), "report", campaign.id])
    assert result.exit_code == 1
    assert result.output.strip().splitlines() == [
        "Error: a PDF needs WeasyPrint's system libraries (Pango 1.44 or newer, with HarfBuzz "
        "and fontconfig), which did not load (cannot load library 'libgobject-2.0-0'); install "
        "them (Debian or Ubuntu: apt install libpango-1.0-0 libpangoft2-1.0-0; Windows and "
        "macOS: https://doc.courtbouillon.org/weasyprint/stable/first_steps.html), or write "
        "the HTML report only (aptmd report CAMPAIGN --format html)"
    ]
    assert layout.report_html(campaign.id).exists()  # the HTML is written all the same
