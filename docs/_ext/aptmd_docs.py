"""Pages generated from the code at every build, so that nothing is written twice.

- ``_generated/cli.md``: every command of the Typer app, in the pipeline's order, with its help
  as ``aptmd COMMAND --help`` prints it;
- ``_generated/campaign-keys.md``: the campaign file's keys as the loader reads them
  (:mod:`pipeline.campaign_schema`).

The pages that show them (``cli.md``, ``campaign-file.md``) include these files.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

HELP_COLUMNS = "88"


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


def write_generated(app: Any) -> None:
    from pipeline.campaign_schema import reference_markdown

    folder = Path(app.srcdir) / "_generated"
    folder.mkdir(exist_ok=True)
    pages = {"cli.md": cli_markdown(), "campaign-keys.md": reference_markdown()}
    for name, text in pages.items():
        path = folder / name
        if not path.exists() or path.read_text(encoding="utf-8") != text:
            path.write_text(text, encoding="utf-8")


FIRST = ("tutorial",)  # executed first: the notebook page reads the project it makes


def tutorial_first(app: Any, env: Any, docnames: list[str]) -> None:
    docnames.sort(key=lambda name: (name not in FIRST, name))


def setup(app: Any) -> dict[str, Any]:
    os.environ.setdefault("COLUMNS", HELP_COLUMNS)
    app.connect("builder-inited", write_generated)
    app.connect("env-before-read-docs", tutorial_first)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
