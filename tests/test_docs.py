"""The README documents every command, every command's help ends with an example, and the help
shows what its source says."""

from __future__ import annotations

import itertools
import re
from pathlib import Path

import pytest
import typer.main
from typer.testing import CliRunner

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


BRACKETED = re.compile(r"\[+[\w.]+\]+|<[\w.]+>")  # [stand], [[studies]], <id>


@pytest.mark.parametrize(("name", "command"), COMMANDS, ids=[n for n, _ in COMMANDS])
def test_help_keeps_brackets_and_reflows_paragraphs(name: str, command: object) -> None:
    """Rich markup would swallow "[stand]" and "[[studies]]"; the docstrings' own line breaks
    would leave ragged lines. Every bracketed word of the source is shown, and each paragraph is
    wrapped to the terminal."""
    helps = [command.help] + [getattr(p, "help", None) for p in command.params]
    source = " ".join(h or "" for h in helps)
    shown = CliRunner().invoke(app, [name, "--help"], env={"COLUMNS": "80"}).output
    flat = " ".join(re.sub(r"[│╭╮╰╯─]", " ", shown).split())
    for word in BRACKETED.findall(source):
        assert word in flat, f"aptmd {name} --help lost {word!r}"
    body = [line.strip() for line in shown.splitlines() if "│" not in line]
    ragged = [a for a, b in itertools.pairwise(body) if 0 < len(a) < 50 and b[:1].islower()]
    assert not ragged, f"aptmd {name} --help breaks a paragraph early: {ragged}"
