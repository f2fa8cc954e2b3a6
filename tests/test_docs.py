"""The documentation's CLI reference documents every command, every command's help ends with an
example, the help shows what its source says, the README's test command is CI's, and every docs
page has one title."""

from __future__ import annotations

import itertools
import re
import sys
from pathlib import Path

import pytest
import typer.main
from typer.testing import CliRunner

from pipeline.cli import app

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()
COMMANDS = sorted(typer.main.get_command(app).commands.items())
sys.path.insert(0, str(ROOT / "docs" / "_ext"))
import aptmd_docs  # noqa: E402  (the docs' generator of the CLI reference)

CLI_REFERENCE = aptmd_docs.cli_markdown()


@pytest.mark.parametrize(("name", "command"), COMMANDS, ids=[n for n, _ in COMMANDS])
def test_every_command_is_in_the_cli_reference_and_its_help_ends_with_an_example(
    name: str, command: object
) -> None:
    assert f"## `aptmd {name}`" in CLI_REFERENCE, f"the CLI reference has no aptmd {name}"
    last = " ".join((command.help or "").split("\n\n")[-1].split())
    assert last.startswith("Example: aptmd") or ". Example: aptmd" in last, (
        f"aptmd {name} --help does not end with an example"
    )
    example = aptmd_docs.example_of(command)
    assert example.startswith("aptmd ") and f"$ {example}" in CLI_REFERENCE


def test_the_cli_reference_shows_each_commands_help() -> None:
    for name, _ in COMMANDS:
        assert aptmd_docs.command_help(name) in CLI_REFERENCE


def test_the_pages_generated_parts_are_current() -> None:
    """docs/cli.md and docs/campaign-file.md carry the CLI reference and the campaign keys as
    the code gives them now, so that they read whole without a docs build."""
    stale = aptmd_docs.stale_pages()
    assert not stale, f"stale generated text in docs/{stale}: run {aptmd_docs.REWRITE}"
    cli = (ROOT / "docs" / "cli.md").read_text()
    assert CLI_REFERENCE.strip() in cli and "{include}" not in cli


def test_the_freshness_check_can_fail(tmp_path: Path) -> None:
    for name in aptmd_docs.GENERATED:
        page = (ROOT / "docs" / name).read_text()
        (tmp_path / name).write_text(
            page.replace("| `id` |", "| `ident` |").replace("## `aptmd run`", "## `aptmd rnu`")
        )
    assert aptmd_docs.stale_pages(tmp_path) == list(aptmd_docs.GENERATED)
    assert aptmd_docs.write_pages(tmp_path) == list(aptmd_docs.GENERATED)
    assert aptmd_docs.stale_pages(tmp_path) == []
    with pytest.raises(ValueError, match="needs one line"):
        aptmd_docs.spliced("# A page without markers\n", "text")


def test_readme_test_command_is_the_one_ci_runs() -> None:
    ci = (ROOT / ".ci" / "run").read_text()
    command = "uv run ruff check . && uv run ruff format --check . && uv run mypy && uv run pytest"
    assert command in README and command in ci
    docs = "uv run sphinx-build -W -b html docs docs/_build/html"
    assert docs in README and docs in ci


@pytest.mark.parametrize("page", sorted((ROOT / "docs").glob("*.md")), ids=lambda p: p.name)
def test_every_docs_page_starts_with_one_title(page: Path) -> None:
    text = page.read_text()
    if text.startswith("---\n"):  # MyST-NB front matter
        text = text.split("\n---\n", 1)[1]
    lines = [line for line in text.splitlines() if line.strip()]
    assert lines[0].startswith("# "), f"{page.name} does not start with a '# Title'"
    fenced, titles = False, 0
    for line in lines:
        fenced ^= line.startswith("```")
        titles += (not fenced) and line.startswith("# ")
    assert titles == 1, f"{page.name} has {titles} top-level titles"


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


GROUP = typer.main.get_command(app)
GLOBAL_OPTIONS = {o for p in GROUP.params for o in p.opts + p.secondary_opts} | {"--help"}
GLOBAL_VALUED = {o for p in GROUP.params if not getattr(p, "is_flag", False) for o in p.opts}
README_PAGES = [ROOT / "README.md", ROOT / "benchmarks" / "README.md"]
PAGES = [*sorted((ROOT / "docs").glob("*.md")), *README_PAGES]


def _command_lines(text: str) -> list[str]:
    """The aptmd command lines a page shows: inline code starting ``aptmd``, console lines
    ``$ aptmd ...`` and notebook cells' ``!aptmd ...``."""
    inline = re.findall(r"`(aptmd [^`]+)`", text)
    shown = re.findall(r"^\s*(?:\$ |!)(aptmd .+)$", text, re.M)
    return inline + shown


def _unknown(line: str) -> list[str]:
    # usage patterns are not commands: "[--root DIR]", "{campaign}", "<id>"
    words = [w for w in re.sub(r"\[[^\]]*\]", " ", line).split()[1:] if w[0] not in "{<"]
    values = {i + 1 for i, w in enumerate(words) if w in GLOBAL_VALUED}  # "--root DIR"
    command = next(
        (w for i, w in enumerate(words) if not w.startswith("-") and i not in values), None
    )
    if command is None:
        own = GLOBAL_OPTIONS
    elif command in GROUP.commands:
        params = GROUP.commands[command].params
        own = GLOBAL_OPTIONS | {o for p in params for o in p.opts + p.secondary_opts}
    elif re.fullmatch(r"[A-Z_]+|\.\.\.", command):  # a placeholder: "aptmd COMMAND --help"
        return []
    else:
        return [f"no command {command!r}"]
    options = {w.split("=")[0] for w in words if w.startswith("-") and w != "-"}
    return [f"aptmd {command or ''} has no option {o}" for o in sorted(options - own)]


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_every_command_and_option_the_docs_show_exists(page: Path) -> None:
    problems = [
        f"{line!r}: {p}" for line in _command_lines(page.read_text()) for p in _unknown(line)
    ]
    assert not problems, f"{page.name}: " + "; ".join(problems)


def test_the_command_lines_check_can_fail() -> None:
    assert _unknown("aptmd proces demo") == ["no command 'proces'"]
    assert _unknown("aptmd run demo --job 2") == ["aptmd run has no option --job"]
    assert _unknown("aptmd run demo --jobs 2 -q") == []


def _toml_blocks(text: str) -> list[str]:
    return re.findall(r"^```toml\n(.*?)^```", text, re.M | re.S)


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_every_campaign_file_the_docs_show_is_valid(page: Path) -> None:
    """TOML blocks that are whole campaign files (they have a [campaign] table) validate
    against the shipped JSON Schema, so every key they show exists."""
    import json
    import tomllib

    import jsonschema

    from pipeline.campaign_schema import SCHEMA_PATH

    validator = jsonschema.Draft202012Validator(json.loads(SCHEMA_PATH.read_text()))
    for block in _toml_blocks(page.read_text()):
        doc = tomllib.loads(block)
        if "campaign" in doc:
            validator.validate(doc)


@pytest.mark.parametrize("path", sorted((ROOT / "docs").glob("*.toml")), ids=lambda p: p.name)
def test_the_docs_campaign_files_are_valid(path: Path) -> None:
    import json
    import tomllib

    import jsonschema

    from pipeline.campaign_schema import SCHEMA_PATH

    schema = json.loads(SCHEMA_PATH.read_text())
    jsonschema.Draft202012Validator(schema).validate(tomllib.loads(path.read_text()))
    assert path.name in "".join(p.read_text() for p in (ROOT / "docs").glob("*.md"))
