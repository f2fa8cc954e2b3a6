"""``aptmd version``: aptmd's version and the libraries that shape its outputs."""

from __future__ import annotations

import typer

from pipeline.cli.app import app


@app.command()
def version() -> None:
    """Print aptmd's version and those of the libraries it builds on.

    Example: aptmd version
    """
    from pipeline.store import package_versions

    for name, value in package_versions().items():
        typer.echo(f"{name} {value}")
