"""The report's fonts ship in the package: the PDF is the same bytes whatever fonts and fontconfig
rules the machine has, and the figures measure their text with the same files."""

from __future__ import annotations

import os
import subprocess
import sys
from io import BytesIO
from pathlib import Path

import matplotlib
import pytest
from test_report_fixtures import shared_context, shared_html, shared_store  # noqa: F401

from pipeline.report import typefaces

MPL_FONTS = Path(matplotlib.get_data_path()) / "fonts" / "ttf"
LIBERATION = Path("/usr/share/fonts/truetype/liberation")

RENDER = """
import sys
from pathlib import Path
from pipeline.report.render import render_pdf
Path(sys.argv[2]).write_bytes(render_pdf(Path(sys.argv[1]).read_text()))
"""

PLAIN_WEASYPRINT = """
import sys
from pathlib import Path
import weasyprint
from pipeline.report.render import print_html
html = print_html(Path(sys.argv[1]).read_text())
Path(sys.argv[2]).write_bytes(weasyprint.HTML(string=html).write_pdf())
"""


def _conf(folder: Path, body: str) -> Path:
    path = folder / "fonts.conf"
    path.write_text(
        '<?xml version="1.0"?>\n<!DOCTYPE fontconfig SYSTEM "urn:fontconfig:fonts.dtd">\n'
        f"<fontconfig>\n<cachedir>{folder / 'cache'}</cachedir>\n{body}\n</fontconfig>\n"
    )
    return path


@pytest.fixture(scope="module")
def configurations(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path | None]:
    """The machine's own configuration, one with no font at all, and (where Liberation is
    installed) one that knows only Liberation and sends "DejaVu Sans" to Liberation Serif."""
    empty = tmp_path_factory.mktemp("fc-empty")
    other = tmp_path_factory.mktemp("fc-other")
    alias = (
        f"<dir>{LIBERATION}</dir>\n<alias binding='strong'><family>DejaVu Sans</family>"
        "<prefer><family>Liberation Serif</family></prefer></alias>"
    )
    confs: dict[str, Path | None] = {"machine": None}
    if LIBERATION.is_dir():
        confs["other"] = _conf(other, alias)
    else:
        confs["empty"] = _conf(empty, "")
    return confs


def _render(script: str, html: Path, out: Path, conf: Path | None) -> bytes:
    env = dict(os.environ)
    env.pop("FONTCONFIG_PATH", None)
    if conf is None:
        env.pop("FONTCONFIG_FILE", None)
    else:
        env["FONTCONFIG_FILE"] = str(conf)
    subprocess.run(
        [sys.executable, "-W", "ignore", "-c", script, str(html), str(out)],
        check=True,
        env=env,
        capture_output=True,
    )
    return out.read_bytes()


def test_the_shipped_fonts_are_matplotlibs_with_their_licence() -> None:
    for path in typefaces.font_files():
        assert path.read_bytes() == (MPL_FONTS / path.name).read_bytes(), path.name
    licence = (typefaces.FONTS_DIR / "LICENSE_DEJAVU").read_text()
    assert "Bitstream Vera" in licence and "Permission is hereby granted" in licence


def test_font_face_rules_declare_every_face() -> None:
    css = typefaces.font_face_css()
    assert css.count("@font-face") == len(typefaces.FACES)
    for face, path in zip(typefaces.FACES, typefaces.font_files(), strict=True):
        assert f'font-family: "{face.family}"; src: url("{path.as_uri()}")' in css


def test_the_fetcher_gives_the_fonts_and_nothing_else_of_the_machine(tmp_path: Path) -> None:
    fetcher = typefaces.url_fetcher()
    path = typefaces.font_files()[0]
    assert fetcher.fetch(path.as_uri()).read() == path.read_bytes()
    other = tmp_path / "x.ttf"
    other.write_bytes(b"not a font")
    with pytest.raises(ValueError, match="disallowed protocol"):
        fetcher.fetch(other.as_uri())


def test_the_environment_is_restored_after_rendering(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("FONTCONFIG_FILE", "/somewhere/fonts.conf")
    with typefaces.isolated_fontconfig():
        assert Path(os.environ["FONTCONFIG_FILE"]).read_text().count("<dir>") == 0
    assert os.environ["FONTCONFIG_FILE"] == "/somewhere/fonts.conf"


def test_figures_measure_text_with_the_shipped_files() -> None:
    from matplotlib import font_manager

    from pipeline.report.figures import STYLE

    typefaces.use_in_matplotlib()
    found = font_manager.findfont(font_manager.FontProperties(family=STYLE["font.family"]))
    assert Path(found) == typefaces.FONTS_DIR / "DejaVuSans.ttf"
    bold = font_manager.findfont(font_manager.FontProperties(family="DejaVu Sans", weight="bold"))
    assert Path(bold) == typefaces.FONTS_DIR / "DejaVuSans-Bold.ttf"


@pytest.mark.slow
def test_pdf_is_byte_identical_under_any_font_configuration(
    shared_html: str,  # noqa: F811
    configurations: dict[str, Path | None],
    tmp_path: Path,
) -> None:
    html = tmp_path / "report.html"
    html.write_text(shared_html)
    pdfs = {
        name: _render(RENDER, html, tmp_path / f"{name}.pdf", conf)
        for name, conf in configurations.items()
    }
    assert len(set(pdfs.values())) == 1, {k: len(v) for k, v in pdfs.items()}
    from pypdf import PdfReader

    reader = PdfReader(BytesIO(pdfs["machine"]))
    names = set()
    for page in reader.pages:
        for font in (page.get("/Resources", {}).get("/Font") or {}).values():
            names.add(str(font.get_object()["/BaseFont"]).split("+")[-1])
    assert names and all(name.startswith("DejaVu") for name in names), names


@pytest.mark.slow
@pytest.mark.skipif(not LIBERATION.is_dir(), reason=f"no Liberation fonts in {LIBERATION}")
def test_without_the_shipped_fonts_the_configuration_would_change_the_pdf(
    configurations: dict[str, Path | None],
    tmp_path: Path,
) -> None:
    """The control: WeasyPrint left to the machine's fonts draws another PDF under the other
    configuration, so the test above can fail."""
    html = tmp_path / "page.html"
    html.write_text("<p style=\"font-family: 'DejaVu Sans'\">Acceleration (m/s²)</p>")
    machine = _render(PLAIN_WEASYPRINT, html, tmp_path / "a.pdf", configurations["machine"])
    other = _render(PLAIN_WEASYPRINT, html, tmp_path / "b.pdf", configurations["other"])
    assert machine != other
