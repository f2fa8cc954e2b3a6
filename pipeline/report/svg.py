"""A figure as inline SVG: deterministic and light.

A fixed hash salt, no date, text kept as text, ids prefixed per figure so that several figures
can live in one HTML document; coordinates rounded to 0.01 pt and matplotlib's id-only wrapper
groups dropped, so that browsers and WeasyPrint have half the elements to draw.
"""

from __future__ import annotations

import io
import re
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import xml.etree.ElementTree as ET

    from matplotlib.figure import Figure

SVG_FONTTYPE = "none"  # text stays text: searchable, and 3x faster in WeasyPrint than glyph paths
SVG_NS = "http://www.w3.org/2000/svg"
XLINK_NS = "http://www.w3.org/1999/xlink"
_ID = re.compile(r'(\bid="|url\(#|href="#)([^")]+)')


_PATH = re.compile(r'(<path\b[^>]*?\sd=")([^"]*)"')  # lines, and collections' paths (with ids)
_TOKEN = re.compile(r"[A-Za-z]|-?\d+(?:\.\d+)?(?:e-?\d+)?")


def _compact_path(d: str) -> str:
    """A path's data with coordinates rounded and each lineto letter that repeats the previous
    command (after M or L) left out, as SVG allows: a third of the bytes, the same drawing."""
    out, previous = [], ""
    for token in _TOKEN.findall(d):
        if token.isalpha():
            if token == "L" and previous in ("M", "L"):
                previous = "L"
                continue
            previous = token
            out.append(token)
        else:
            out.append(_round_number(token))
    return " ".join(out)


def _round_number(token: str) -> str:
    """A coordinate to 0.01 pt: far below what print or screen resolves."""
    if "." not in token or "e" in token:
        return token
    text = f"{round(float(token), 2):.2f}".rstrip("0").rstrip(".")
    return "0" if text in ("-0", "") else text


def figure_svg(fig: Figure, prefix: str) -> str:
    """The figure as deterministic inline SVG (no XML prolog, no date, ids prefixed)."""
    import matplotlib

    buffer = io.StringIO()
    with matplotlib.rc_context({"svg.hashsalt": "aptmd", "svg.fonttype": SVG_FONTTYPE}):
        fig.savefig(buffer, format="svg", metadata={"Date": None, "Creator": None})
    text = buffer.getvalue()
    text = text[text.index("<svg") :]
    text = re.sub(r"<metadata>.*?</metadata>", "", text, flags=re.DOTALL)
    text = _PATH.sub(lambda m: m.group(1) + _compact_path(m.group(2)) + '"', text)
    return _ID.sub(lambda m: f"{m.group(1)}{prefix}-{m.group(2)}", _without_bare_groups(text))


def _without_bare_groups(svg: str) -> str:
    """The SVG without the groups that carry nothing but an id (matplotlib wraps every artist,
    tick and label in one; nothing refers to them): the same drawing with half the elements,
    which is what WeasyPrint's time for a figure goes with."""
    import xml.etree.ElementTree as ET

    ET.register_namespace("", SVG_NS)
    ET.register_namespace("xlink", XLINK_NS)
    root = ET.fromstring(svg)
    group = f"{{{SVG_NS}}}g"

    def splice(element: ET.Element) -> None:
        children: list[ET.Element] = []
        for child in element:
            splice(child)
            if child.tag == group and set(child.attrib) <= {"id"}:
                children.extend(child)
            else:
                children.append(child)
        element[:] = children

    splice(root)
    return ET.tostring(root, encoding="unicode")
