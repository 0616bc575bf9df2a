"""The ``oma`` command line: a thin typer layer over library functions.

Every command lives in its own module under :mod:`pipelines.commands` and
registers itself on the application through ``register(app)``.
"""

from __future__ import annotations

import importlib
from typing import Optional

import typer

from pipelines import __version__

app = typer.Typer(
    name="oma",
    help="Operational modal analysis of ropeway roller batteries from IMU SD-card dumps.",
    no_args_is_help=True,
    add_completion=False,
)

#: command modules, registered in this order
COMMAND_MODULES: tuple[str, ...] = ("ingest", "identify", "model", "report")


def _version_callback(value: bool) -> None:
    if value:
        typer.echo(f"oma (ropeway-oma) {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: Optional[bool] = typer.Option(
        None, "--version", callback=_version_callback, is_eager=True, help="Print the version and exit."
    ),
) -> None:
    """Operational modal analysis of ropeway roller batteries."""


for _name in COMMAND_MODULES:
    importlib.import_module(f"pipelines.commands.{_name}").register(app)


def main() -> None:
    """Console-script entry point."""
    app()
