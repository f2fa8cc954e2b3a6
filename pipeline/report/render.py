"""HTML and PDF from the same Jinja2 templates, reproducible byte for byte.

The HTML is one self-contained file (inline SVG, embedded CSS, no network). The PDF is the same
document through WeasyPrint with the print rules of the stylesheet (A4, running header, page
numbers). The document's dates come from the data (see ``inputs.source_date_epoch``); WeasyPrint
may fetch nothing.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

TEMPLATES = Path(__file__).with_name("templates")


def environment() -> Any:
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
    return environment().get_template("report.html.j2").render(**context)


def render_pdf(html: str) -> bytes:
    """The report as PDF (WeasyPrint, print CSS). Its only dates are the document's
    ``dcterms.created`` / ``modified`` (pinned by the context); WeasyPrint adds none, and its
    document id is derived from the content, so the same HTML gives the same bytes."""
    import logging

    import weasyprint
    from weasyprint.urls import URLFetcher

    logging.getLogger("weasyprint").setLevel(logging.ERROR)
    logging.getLogger("fontTools").setLevel(logging.ERROR)
    # A report is self-contained: WeasyPrint may resolve data: URLs and nothing else.
    fetcher = URLFetcher(allowed_protocols=("data",))
    document = weasyprint.HTML(string=html, url_fetcher=fetcher, base_url=None)
    identifier = hashlib.sha256(html.encode("utf-8")).hexdigest()[:32].encode()
    return document.write_pdf(pdf_identifier=identifier, uncompressed_pdf=False)
