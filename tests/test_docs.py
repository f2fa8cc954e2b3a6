"""The README documents every command, and every command's help ends with an example."""

from __future__ import annotations

from pathlib import Path

import pytest
import typer.main

from pipeline.cli import app

README = (Path(__file__).resolve().parents[1] / "README.md").read_text()
COMMANDS = sorted(typer.main.get_command(app).commands.items())


@pytest.mark.parametrize(("name", "command"), COMMANDS, ids=[n for n, _ in COMMANDS])
def test_every_command_has_a_readme_section_and_an_example(name: str, command: object) -> None:
    assert f"### `aptmd {name}" in README, f"README has no section for aptmd {name}"
    assert "Example: aptmd" in (command.help or ""), f"aptmd {name} --help shows no example"


def test_readme_test_command_is_the_one_ci_runs() -> None:
    ci = (Path(__file__).resolve().parents[1] / ".ci" / "run").read_text()
    command = "uv run ruff check . && uv run ruff format --check . && uv run pytest"
    assert command in README and command in ci
