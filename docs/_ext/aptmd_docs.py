"""The generated parts of the documentation: the CLI reference and the campaign-file keys.

They are written from the code into the pages that show them, between two marker comments, and
committed, so that the pages read whole on GitHub and in any Markdown viewer too:

- ``cli.md``: every command of the Typer app, in the pipeline's order, with its help as
  ``aptmd COMMAND --help`` prints it;
- ``campaign-file.md``: the campaign file's keys as the loader reads them
  (:func:`pipeline.campaign_schema.reference_markdown`).

``uv run python docs/_ext/aptmd_docs.py`` rewrites them after a change to a command's help or a
campaign key. The docs build warns (an error with ``-W``) and ``tests/test_docs.py`` fails when a
page's copy differs from what the code gives now.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

HELP_COLUMNS = "88"
DOCS = Path(__file__).resolve().parents[1]
REWRITE = "uv run python docs/_ext/aptmd_docs.py"
BEGIN = f"<!-- generated from the code: do not edit by hand; {REWRITE} rewrites it -->"
END = "<!-- end of the generated text -->"


def command_help(name: str | None) -> str:
    """``aptmd [NAME] --help`` as a terminal of 88 columns shows it, without colours."""
    from typer.testing import CliRunner

    from pipeline.cli import app

    args = [name, "--help"] if name else ["--help"]
    result = CliRunner().invoke(
        app, args, prog_name="aptmd", env={"COLUMNS": HELP_COLUMNS, "NO_COLOR": "1", "TERM": "dumb"}
    )
    if result.exit_code != 0:
        raise RuntimeError(f"aptmd {name} --help failed: {result.output}")
    return "\n".join(line.rstrip() for line in result.output.strip("\n").splitlines())


def commands() -> list[tuple[str, Any]]:
    """The app's commands as ``aptmd --help`` lists them."""
    import typer.main

    from pipeline.cli import app

    group = typer.main.get_command(app)
    ctx = group.make_context("aptmd", [], resilient_parsing=True)
    return [(name, group.get_command(ctx, name)) for name in group.list_commands(ctx)]


def example_of(command: Any) -> str:
    """The ``Example: aptmd ...`` line that ends a command's help (empty when there is none)."""
    text = " ".join((command.help or "").split())
    marker = "Example: "
    return text[text.rindex(marker) + len(marker) :].strip() if marker in text else ""


def cli_markdown() -> str:
    out = [
        "## `aptmd`",
        "",
        "```text",
        command_help(None),
        "```",
        "",
    ]
    for name, command in commands():
        summary = (command.help or "").strip().split("\n\n")[0]
        out += [f"## `aptmd {name}`", "", " ".join(summary.split()), ""]
        example = example_of(command)
        if example:
            out += ["```console", f"$ {example}", "```", ""]
        out += ["```text", command_help(name), "```", ""]
    return "\n".join(out)


def campaign_keys_markdown() -> str:
    from pipeline.campaign_schema import reference_markdown

    return reference_markdown()


GENERATED: dict[str, Callable[[], str]] = {
    "cli.md": cli_markdown,
    "campaign-file.md": campaign_keys_markdown,
}
"""The pages with a generated part, and what writes it."""


def spliced(page: str, text: str, name: str = "the page") -> str:
    """``page`` with the text between its markers replaced by ``text``."""
    if page.count(BEGIN) != 1 or page.count(END) != 1 or page.index(BEGIN) > page.index(END):
        raise ValueError(f"docs/{name}: needs one line {BEGIN!r} and, after it, one {END!r}")
    before, rest = page.split(BEGIN, 1)
    after = rest.split(END, 1)[1]
    return f"{before}{BEGIN}\n\n{text.strip()}\n\n{END}{after}"


def stale_pages(docs: Path = DOCS) -> list[str]:
    """The pages whose generated part differs from what the code gives now."""
    stale = []
    for name, make in GENERATED.items():
        page = (docs / name).read_text(encoding="utf-8")
        if spliced(page, make(), name) != page:
            stale.append(name)
    return stale


def write_pages(docs: Path = DOCS) -> list[str]:
    """Rewrite the generated parts that differ; the names of the pages rewritten."""
    written = []
    for name, make in GENERATED.items():
        path = docs / name
        page = path.read_text(encoding="utf-8")
        text = spliced(page, make(), name)
        if text != page:
            path.write_text(text, encoding="utf-8")
            written.append(name)
    return written


def check_generated(app: Any) -> None:
    from sphinx.util import logging

    for name in stale_pages(Path(app.srcdir)):
        logging.getLogger(__name__).warning(
            f"docs/{name}: its generated part differs from what the code gives now; run {REWRITE}"
        )


FIRST = ("tutorial",)  # executed first: the notebook page reads the project it makes


def tutorial_first(app: Any, env: Any, docnames: list[str]) -> None:
    docnames.sort(key=lambda name: (name not in FIRST, name))


def setup(app: Any) -> dict[str, Any]:
    os.environ.setdefault("COLUMNS", HELP_COLUMNS)
    app.connect("builder-inited", check_generated)
    app.connect("env-before-read-docs", tutorial_first)
    return {"parallel_read_safe": True, "parallel_write_safe": True}


if __name__ == "__main__":  # uv run python docs/_ext/aptmd_docs.py: rewrite the generated parts
    os.environ.setdefault("COLUMNS", HELP_COLUMNS)
    for name in write_pages():
        print(f"docs/{name}")
    sys.exit(0)
