"""The Typer application and what every command shares: root, verbosity, error handling.

Commands live one per module beside this one; each is a thin shell that parses its options,
calls the library and prints. An ``AptmdError`` becomes one ``Error: ...`` line on stderr and
exit status 1; usage errors exit 2 (Typer's own handling).
"""

from __future__ import annotations

import copy
import inspect
import os
import signal
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer
from typer.core import TyperArgument, TyperGroup, TyperOption

from pipeline.errors import AptmdError, os_error_message, out_of_memory, out_of_memory_message
from pipeline.stages.worker import STOPS

if TYPE_CHECKING:
    from types import FrameType

    # Typer (0.29) vendors Click as typer._click and passes its classes, not the click
    # package's: contexts, commands, parameters and help formatters are typer._click's.
    from typer import _click

    from pipeline.config import Campaign
    from pipeline.layout import Layout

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


REDELIVER_S = 0.05
"""How soon a stop that came during an import whose errors are dropped is delivered again."""


def _importing_pandas(frame: FrameType | None) -> bool:
    """Whether ``frame`` runs within the import of pandas. pyarrow imports pandas from C++ on
    its first conversion of a column to numpy and drops any exception raised meanwhile (it
    only learns that pandas is not available), so a ``KeyboardInterrupt`` raised there would
    be lost and the command would run on to its end with exit status 0."""
    while frame is not None:
        if (
            frame.f_code.co_name == "<module>"
            and str(frame.f_globals.get("__name__", "")).partition(".")[0] == "pandas"
        ):
            return True
        frame = frame.f_back
    return False


def _raise_stop(signum: int, frame: FrameType | None) -> None:
    """Raise the exception of signal ``signum``; within an import that would drop it, deliver
    the signal again a moment later instead (the import takes about a second)."""
    if _importing_pandas(frame):
        timer = threading.Timer(REDELIVER_S, os.kill, (os.getpid(), signum))
        timer.daemon = True
        timer.start()
        return
    if signum == signal.SIGINT:
        raise KeyboardInterrupt
    raise Terminated(signum)


@contextmanager
def sigterm_stops() -> Iterator[None]:
    """Within this block a stop signal raises ``Terminated`` and Ctrl-C ``KeyboardInterrupt``,
    so that clean-up code runs (only the main thread can handle signals; elsewhere this does
    nothing)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {signum: signal.signal(signum, _raise_stop) for signum in (signal.SIGINT, *STOPS)}
    try:
        yield
    finally:
        for signum, before in previous.items():
            signal.signal(signum, before)


_CLICK_TYPES = {"str": "TEXT", "int": "INTEGER", "float": "FLOAT", "bool": "BOOLEAN",
                "dir": "DIRECTORY", "file": "FILE", "path": "PATH"}  # fmt: skip


def _click_type(param: TyperOption | TyperArgument, ctx: _click.Context) -> str:
    """A parameter's value as Click names it (TEXT, FLOAT, INTEGER RANGE, [a|b], FILE)."""
    shown = param.display_type(ctx).strip("<>")
    if shown.startswith("list[") and shown.endswith("]"):
        shown = shown[5:-1]
    if "|" in shown:
        return f"[{shown}]"
    if shown.endswith(" range"):
        return f"{_CLICK_TYPES.get(shown[:-6], shown.upper())} RANGE"
    return _CLICK_TYPES.get(shown, shown.upper())


class _ClickStyleOption(TyperOption):
    """An option shown as Click shows it: ``--run TEXT``, ``--jobs INTEGER RANGE``, a flag
    with nothing after it."""

    def display_type_rich(self, ctx: _click.Context) -> str | None:
        if self.metavar is not None:
            return self.metavar
        if self.is_flag or self.type_descriptor.annotation is bool:
            return ""
        return _click_type(self, ctx)


class _ClickStyleArgument(TyperArgument):
    """An argument shown as Click shows it: ``CAMPAIGN`` in the usage line (``[CAMPAIGN]``
    when optional, ``CAMPAIGNS...`` when repeated) and in its errors, its type beside it."""

    def _metavar(self) -> str:
        return self.metavar or (self.name or "").upper()

    def _usage_display_name(self) -> str:
        name = self._metavar() if self.required else f"[{self._metavar()}]"
        return name + ("..." if self.nargs != 1 else "")

    def get_error_hint(self) -> str:
        return f"'{self._metavar()}'"

    def display_type_rich(self, ctx: _click.Context) -> str | None:
        return _click_type(self, ctx)


def _click_style(command: _click.Command, ctx: _click.Context) -> None:
    """Show the command's parameters with Click's metavars (Typer writes ``{campaign}``,
    ``<bool>`` and ``<list[str]>``)."""
    help_option = command.get_help_option(ctx)
    for param in [*command.params, *([help_option] if help_option else [])]:
        if type(param) is TyperOption:
            param.__class__ = _ClickStyleOption
        elif type(param) is TyperArgument:
            param.__class__ = _ClickStyleArgument


def _set_verbosity(ctx: _click.Context, param: _click.Parameter, value: bool) -> None:
    if value:
        state(ctx).verbosity = 1 if param.name == "verbose" else -1


def _verbosity_options(group: _click.Command, command: _click.Command) -> None:
    """``-v`` and ``-q`` after the command as before it (``aptmd report -q X`` as
    ``aptmd -q report X``): the app's own options, copied onto the command, setting the same
    verbosity and passing nothing to the command's function."""
    if getattr(command, "_aptmd_verbosity", False):
        return
    taken = {opt for p in command.params for opt in (*p.opts, *p.secondary_opts)}
    for param in group.params:
        if param.name in ("verbose", "quiet") and not taken & set(param.opts):
            option = copy.copy(param)
            option.expose_value, option.callback = False, _set_verbosity
            command.params.append(option)
    command._aptmd_verbosity = True  # type: ignore[attr-defined]  # a marker of our own


def plain_help(command: _click.Command) -> None:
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
        if isinstance(param, TyperOption | TyperArgument) and param.help:
            param.help = escape(param.help)
    command._aptmd_plain = True  # type: ignore[attr-defined]  # a marker of our own


def one_line(text: object) -> str:
    """An error message as one line: a control character (a line break in a file name) is
    shown as its escape (``\\n``), so that the message stays the one ``Error:`` line."""
    return "".join(
        c if not (ord(c) < 32 or 127 <= ord(c) < 160) or c == "\t" else repr(c)[1:-1]
        for c in str(text)
    )


class _AptmdGroup(TyperGroup):
    def invoke(self, ctx: _click.Context) -> Any:
        handler = signal.getsignal(signal.SIGINT)
        if getattr(handler, "__name__", "") == "_interrupted_while_starting":
            signal.signal(signal.SIGINT, signal.default_int_handler)  # the command's own now
        try:
            with sigterm_stops():  # clean-up code runs: no temporary file is left behind
                return super().invoke(ctx)
        except AptmdError as exc:
            typer.echo(f"Error: {one_line(exc)}", err=True)
            raise typer.Exit(1) from None
        except BrokenPipeError:  # the reader left (aptmd ... | head): Click ends quietly
            raise
        except OSError as exc:  # a read-only folder, a full disk: the path and the fix
            message = out_of_memory_message(exc) if out_of_memory(exc) else os_error_message(exc)
            typer.echo(f"Error: {one_line(message)}", err=True)
            raise typer.Exit(1) from None
        except Terminated as stop:
            typer.echo(f"Error: {STOPS[signal.Signals(stop.signum)]}", err=True)
            raise typer.Exit(128 + stop.signum) from None
        except KeyboardInterrupt:
            typer.echo("Error: interrupted", err=True)
            raise typer.Exit(130) from None
        except Exception as exc:  # memory ran out (MemoryError), or a library could not load
            if not out_of_memory(exc):
                raise
            typer.echo(f"Error: {out_of_memory_message(exc)}", err=True)
            raise typer.Exit(1) from None

    def get_command(self, ctx: _click.Context, name: str) -> _click.Command | None:
        command = super().get_command(ctx, name)
        if command is not None:
            plain_help(command)
            _verbosity_options(self, command)
            _click_style(command, ctx)
        return command

    def format_help(self, ctx: _click.Context, formatter: _click.HelpFormatter) -> None:
        plain_help(self)
        _click_style(self, ctx)
        super().format_help(ctx, formatter)

    def list_commands(self, ctx: _click.Context) -> list[str]:
        # the pipeline's order, not alphabetical
        rank = {name: i for i, name in enumerate(COMMAND_ORDER)}
        return sorted(self.commands, key=lambda name: (rank.get(name, len(rank)), name))


app = typer.Typer(
    cls=_AptmdGroup,
    help="aptmd: shake-table experiments on adaptive pendulum tuned mass dampers, from "
    "acquisition to report.",
    no_args_is_help=True,
    add_completion=True,
    pretty_exceptions_enable=False,
)


@dataclass
class State:
    root: Path
    verbosity: int = 0

    def layout(self) -> Layout:
        from pipeline.layout import Layout

        return Layout(self.root)

    def campaign(self, arg: str) -> Campaign:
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


def state(ctx: _click.Context) -> State:
    obj = ctx.find_root().obj
    if not isinstance(obj, State):  # a command invoked without the callback (tests)
        obj = State(Path.cwd())
        ctx.find_root().obj = obj
    return obj


def _print_version(value: bool) -> None:
    if value:
        from importlib.metadata import version

        typer.echo(f"aptmd {version('aptmd')}")
        raise typer.Exit()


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
    version: Annotated[
        bool,
        typer.Option(
            "--version", callback=_print_version, is_eager=True, help="Print the version and exit."
        ),
    ] = False,
) -> None:
    ctx.obj = State(root=root, verbosity=1 if verbose else -1 if quiet else 0)
