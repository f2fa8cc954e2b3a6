"""The report's fonts, shipped in the package, so that its PDF is the same on every machine.

The DejaVu fonts (the ones matplotlib ships, licence in ``fonts/LICENSE_DEJAVU``) live in
``pipeline/report/fonts/``. The PDF is drawn with them alone: WeasyPrint reads them from the
``@font-face`` rules of :func:`font_face_css` under a fontconfig configuration that holds no
other font (:func:`isolated_fontconfig`), so the fonts installed on the machine, and its
fontconfig rules, cannot change a byte of it. The figures measure their text with the same
files (:func:`use_in_matplotlib`).
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, NamedTuple

FONTS_DIR = Path(__file__).with_name("fonts")


class Face(NamedTuple):
    family: str
    weight: str
    style: str
    file: str


FACES = (
    Face("DejaVu Sans", "normal", "normal", "DejaVuSans.ttf"),
    Face("DejaVu Sans", "bold", "normal", "DejaVuSans-Bold.ttf"),
    Face("DejaVu Sans", "normal", "italic", "DejaVuSans-Oblique.ttf"),
    Face("DejaVu Sans", "bold", "italic", "DejaVuSans-BoldOblique.ttf"),
    Face("DejaVu Sans Mono", "normal", "normal", "DejaVuSansMono.ttf"),
    Face("DejaVu Sans Mono", "bold", "normal", "DejaVuSansMono-Bold.ttf"),
    Face("DejaVu Serif", "normal", "normal", "DejaVuSerif.ttf"),
    Face("DejaVu Serif", "normal", "italic", "DejaVuSerif-Italic.ttf"),
    Face("DejaVu Serif", "bold", "normal", "DejaVuSerif-Bold.ttf"),
)

# fontconfig with no font directory: only the @font-face fonts exist for WeasyPrint
EMPTY_FONTS_CONF = """<?xml version="1.0"?>
<!DOCTYPE fontconfig SYSTEM "urn:fontconfig:fonts.dtd">
<fontconfig>
  <cachedir>{cache}</cachedir>
</fontconfig>
"""


def font_files() -> list[Path]:
    """The shipped font files, in the order of :data:`FACES`."""
    return [FONTS_DIR / face.file for face in FACES]


def font_face_css() -> str:
    """``@font-face`` rules declaring every shipped face under its own family name."""
    rules = []
    for face, path in zip(FACES, font_files(), strict=True):
        rules.append(
            f'@font-face {{ font-family: "{face.family}"; src: url("{path.as_uri()}"); '
            f"font-weight: {face.weight}; font-style: {face.style}; }}"
        )
    return "\n".join(rules) + "\n"


@contextmanager
def isolated_fontconfig() -> Iterator[None]:
    """Within this block, fontconfig configurations made anew (WeasyPrint makes one per
    document) know no installed font and no rule of the machine's: ``FONTCONFIG_FILE`` names
    an empty configuration. The environment is restored afterwards."""
    names = ("FONTCONFIG_FILE", "FONTCONFIG_PATH")
    before = {name: os.environ.get(name) for name in names}
    with tempfile.TemporaryDirectory(prefix="aptmd-fonts-") as folder:
        conf = Path(folder) / "fonts.conf"
        conf.write_text(EMPTY_FONTS_CONF.format(cache=Path(folder) / "cache"), encoding="utf-8")
        os.environ["FONTCONFIG_FILE"] = str(conf)
        os.environ.pop("FONTCONFIG_PATH", None)
        try:
            yield
        finally:
            for name, value in before.items():
                if value is None:
                    os.environ.pop(name, None)
                else:
                    os.environ[name] = value


def url_fetcher() -> Any:
    """WeasyPrint's URL fetcher for a report: ``data:`` URLs, and the shipped font files
    (nothing else: a report is self-contained and fetches nothing from the machine or the
    network)."""
    from weasyprint.urls import URLFetcher, URLFetcherResponse

    allowed = {path.as_uri(): path for path in font_files()}

    class ReportFetcher(URLFetcher):  # type: ignore[misc]  # WeasyPrint ships no type hints
        def fetch(self, url: str, headers: Any = None) -> Any:
            if url in allowed:
                return URLFetcherResponse(url, body=allowed[url].read_bytes())
            return super().fetch(url, headers)

    return ReportFetcher(allowed_protocols=("data",))


_REGISTERED = False


def use_in_matplotlib() -> None:
    """Make matplotlib measure the figures' text with the shipped files: they go first in its
    font list, so a DejaVu of another version installed on the machine never wins a tie."""
    global _REGISTERED
    if _REGISTERED:
        return
    from matplotlib import font_manager

    manager = font_manager.fontManager
    before = len(manager.ttflist)
    for path in font_files():
        manager.addfont(path)  # appends the entries (and clears the lookup cache)
    added = manager.ttflist[before:]
    del manager.ttflist[before:]
    manager.ttflist[:0] = added
    _REGISTERED = True
