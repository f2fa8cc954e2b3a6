"""HTML and PDF from the same Jinja2 templates, reproducible byte for byte.

The HTML is one self-contained file (inline SVG, embedded CSS, no network). The PDF is the same
document through WeasyPrint with the print rules of the stylesheet (A4, running header, page
numbers), each inline figure handed over as an SVG image (``data:`` URL): the same vector drawing
and text, without WeasyPrint parsing thousands of SVG elements as HTML and styling them with the
document's CSS (a fifth to a third of the PDF time on the example campaign). The document's
dates come from the data (see ``inputs.source_date_epoch``); WeasyPrint may fetch nothing.
"""

from __future__ import annotations

import base64
import gc
import hashlib
import re
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pipeline.errors import StageError
from pipeline.report.svg import SVG_NS
from pipeline.report.typefaces import font_face_css, isolated_fontconfig, url_fetcher

if TYPE_CHECKING:
    import jinja2

TEMPLATES = Path(__file__).with_name("templates")


def environment() -> jinja2.Environment:
    """The Jinja2 environment: autoescaping everywhere, strict undefined, stable whitespace."""
    import jinja2

    env = jinja2.Environment(
        loader=jinja2.FileSystemLoader(TEMPLATES),
        autoescape=True,
        undefined=jinja2.StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
        keep_trailing_newline=True,
    )
    env.globals["stylesheet"] = (TEMPLATES / "report.css").read_text(encoding="utf-8")
    return env


def render_html(context: dict[str, Any]) -> str:
    """The report as one self-contained HTML document."""
    html: str = environment().get_template("report.html.j2").render(**context)
    return html


_INLINE_SVG = re.compile(r"<svg\b.*?</svg>", re.DOTALL)


def _svg_image(match: re.Match[str]) -> str:
    """An inline figure as an ``<img>`` of the same SVG; the figure stays inline when it is not
    a standalone SVG document (no namespace, not well-formed XML), so it is never lost."""
    import xml.etree.ElementTree as ET

    svg = match.group(0)
    try:
        root = ET.fromstring(svg)
    except ET.ParseError:
        return svg
    if root.tag != f"{{{SVG_NS}}}svg":
        return svg
    data = base64.b64encode(svg.encode("utf-8")).decode("ascii")
    return f'<img alt="" src="data:image/svg+xml;base64,{data}">'


def print_html(html: str) -> str:
    """The HTML WeasyPrint renders: the report with each inline SVG figure as an image."""
    return _INLINE_SVG.sub(_svg_image, html)


def source_id(html: str) -> str:
    """The id a report's PDF carries as the first part of its document id: the first 32 hex
    digits of the sha256 of the report's HTML, so that a PDF names the HTML it was drawn from."""
    return hashlib.sha256(html.encode("utf-8")).hexdigest()[:32]


_PDF_ID = re.compile(rb"/ID \[\(([0-9a-f]{32})\)")


def pdf_source_id(pdf: bytes) -> str | None:
    """The :func:`source_id` a PDF written by :func:`render_pdf` carries (None for another
    PDF). Two PDFs with the same one were drawn from the same HTML, whatever their bytes."""
    found = _PDF_ID.findall(pdf)
    return found[-1].decode("ascii") if found else None


def render_pdf(html: str) -> bytes:
    """The report as PDF (WeasyPrint, print CSS). Its only dates are the document's
    ``dcterms.created`` / ``modified`` (pinned by the context); WeasyPrint adds none, and its
    document id is the HTML's :func:`source_id` and a hash of the content, and its fonts are
    the package's (:mod:`pipeline.report.typefaces`), so the same HTML gives the same bytes
    with the same libraries on any machine."""
    import logging

    weasyprint = _weasyprint()
    from weasyprint.text.fonts import FontConfiguration

    logging.getLogger("weasyprint").setLevel(logging.ERROR)
    logging.getLogger("fontTools").setLevel(logging.ERROR)
    # A report is self-contained: WeasyPrint may resolve data: URLs and the shipped fonts.
    fetcher = url_fetcher()
    identifier = source_id(html).encode("ascii")
    with _collector_paused(), isolated_fontconfig(), warnings.catch_warnings():
        # no installed font is meant to be found: the shipped ones come with @font-face
        warnings.filterwarnings("ignore", "No fonts configured in FontConfig", UserWarning)
        fonts = FontConfiguration()
        faces = weasyprint.CSS(string=font_face_css(), font_config=fonts, url_fetcher=fetcher)
        document = weasyprint.HTML(string=print_html(html), url_fetcher=fetcher, base_url=None)
        pdf: bytes = document.write_pdf(
            stylesheets=[faces],
            font_config=fonts,
            pdf_identifier=identifier,
            uncompressed_pdf=False,
        )
        return pdf


NO_PANGO = (
    "a PDF needs WeasyPrint's system libraries (Pango 1.44 or newer, with HarfBuzz and "
    "fontconfig), which did not load ({error}); install them (Debian or Ubuntu: apt install "
    "libpango-1.0-0 libpangoft2-1.0-0; Windows and macOS: "
    "https://doc.courtbouillon.org/weasyprint/stable/first_steps.html), or write the HTML "
    "report only (aptmd report CAMPAIGN --format html)"
)


def _weasyprint() -> Any:
    """WeasyPrint, or one clear error when its system libraries are missing (it raises OSError
    from loading them, after printing its own banner, which is kept off the output)."""
    import io
    from contextlib import redirect_stdout

    try:
        with redirect_stdout(io.StringIO()):
            import weasyprint
    except OSError as exc:
        raise StageError(NO_PANGO.format(error=exc)) from None
    return weasyprint


@contextmanager
def _collector_paused() -> Iterator[None]:
    """Python's cycle collector paused: WeasyPrint allocates millions of small objects and
    leaves almost no cyclic garbage, so the collector's passes over them were a fifth of the
    PDF time (an 8-run campaign: about 2.1 -> 1.75 s, for 4 MB more at the peak)."""
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was_enabled:
            gc.enable()
