"""The Typer application and what every command shares: root, verbosity, error handling.

Commands live one per module beside this one; each is a thin shell that parses its options,
calls the library and prints. An ``AptmdError`` becomes one ``Error: ...`` line on stderr and
exit status 1; usage errors exit 2 (Typer's own handling).
"""

from __future__ import annotations

import inspect
import signal
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

import click
import typer
from typer.core import TyperGroup

from pipeline.errors import AptmdError, os_error_message
from pipeline.stages.worker import STOPS

COMMAND_ORDER = (
    "acquire",
    "devices",
    "ingest",
    "inspect",
    "simulate",
    "process",
    "fit",
    "tune",
    "report",
    "run",
    "version",
)


class Terminated(KeyboardInterrupt):
    """A stop signal (``worker.STOPS``): a command stops as it does on Ctrl-C, with exit status
    128 + the signal's number (``aptmd acquire`` ends its run cleanly)."""

    def __init__(self, signum: int = signal.SIGTERM) -> None:
        super().__init__(signum)
        self.signum = signum


@contextmanager
def sigterm_stops() -> Iterator[None]:
    """Within this block a stop signal raises ``Terminated``, so that clean-up code runs (only
    the main thread can handle signals; elsewhere this does nothing)."""

    def handler(signum: int, _frame: Any) -> None:
        raise Terminated(signum)

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {signum: signal.signal(signum, handler) for signum in STOPS}
    try:
        yield
    finally:
        for signum, before in previous.items():
            signal.signal(signum, before)


def plain_help(command: click.Command) -> None:
    """Help texts shown as written: brackets (``[stand]``, ``[[studies]]``) kept rather than read
    as Rich markup, and the docstrings' line breaks inside a paragraph joined, so that the
    terminal's width wraps them."""
    from rich.markup import escape

    if getattr(command, "_aptmd_plain", False):
        return
    if command.help:
        paragraphs = inspect.cleandoc(command.help).split("\n\n")
        command.help = "\n\n".join(escape(" ".join(p.split("\n"))) for p in paragraphs)
    for param in command.params:
        if getattr(param, "help", None):
            param.help = escape(param.help)  # type: ignore[attr-defined]
    command._aptmd_plain = True  # type: ignore[attr-defined]


class _AptmdGroup(TyperGroup):
    def invoke(self, ctx: click.Context) -> Any:
        try:
            with sigterm_stops():  # clean-up code runs: no temporary file is left behind
                return super().invoke(ctx)
        except AptmdError as exc:
            typer.echo(f"Error: {exc}", err=True)
            raise typer.Exit(1) from None
        except OSError as exc:  # a read-only folder, a full disk: the path and the fix
            typer.echo(f"Error: {os_error_message(exc)}", err=True)
            raise typer.Exit(1) from None
        except Terminated as stop:
            typer.echo(f"Error: {STOPS[stop.signum]}", err=True)
            raise typer.Exit(128 + stop.signum) from None
        except KeyboardInterrupt:
            typer.echo("Error: interrupted", err=True)
            raise typer.Exit(130) from None

    def get_command(self, ctx: click.Context, name: str) -> click.Command | None:
        command = super().get_command(ctx, name)
        if command is not None:
            plain_help(command)
        return command

    def format_help(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        plain_help(self)
        super().format_help(ctx, formatter)

    def list_commands(self, ctx: click.Context) -> list[str]:
        # the pipeline's order, not alphabetical
        rank = {name: i for i, name in enumerate(COMMAND_ORDER)}
        return sorted(self.commands, key=lambda name: (rank.get(name, len(rank)), name))


app = typer.Typer(
    cls=_AptmdGroup,
    help="aptmd: shake-table experiments on adaptive pendulum tuned mass dampers, from "
    "acquisition to report.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


@dataclass
class State:
    root: Path
    verbosity: int = 0

    def layout(self) -> Any:
        from pipeline.layout import Layout

        return Layout(self.root)

    def campaign(self, arg: str) -> Any:
        """Load a CAMPAIGN argument: a campaign file path or an id under campaigns/."""
        from pipeline.config import load_campaign, resolve_campaign

        return load_campaign(resolve_campaign(arg, self.root))

    def info(self, message: str) -> None:
        if self.verbosity >= 0:
            typer.echo(message)

    def warn(self, message: str) -> None:
        if self.verbosity >= 0:
            typer.echo(f"Warning: {message}", err=True)

    @property
    def show_progress(self) -> bool:
        return self.verbosity >= 0 and sys.stderr.isatty()


def state(ctx: typer.Context) -> State:
    obj = ctx.find_root().obj
    if not isinstance(obj, State):  # a command invoked without the callback (tests)
        obj = State(Path.cwd())
        ctx.find_root().obj = obj
    return obj


@app.callback()
def main(
    ctx: typer.Context,
    root: Annotated[
        Path,
        typer.Option(
            help="Project root holding campaigns/, raw/, processed/, reports/.", file_okay=False
        ),
    ] = Path("."),
    verbose: Annotated[bool, typer.Option("--verbose", "-v", help="Say more.")] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="Only errors.")] = False,
) -> None:
    ctx.obj = State(root=root, verbosity=1 if verbose else -1 if quiet else 0)
