"""The ``oma`` command line: a thin typer layer over library functions.

Every command lives in its own module under :mod:`pipelines.commands` and
registers itself on the application through ``register(app)``.  Neither this
module nor the command modules import the library at module level (numpy,
scipy, pandas, matplotlib, the pipeline): a command imports what it needs
inside its function, after its inputs have been checked, so that ``oma
--help`` and a mistyped option answer at once.

Exit status of every command: 0 success, 1 a failed analysis, 2 bad input
(:mod:`pipelines.commands._common`).
"""

from __future__ import annotations

import importlib
from typing import Optional

import typer

from pipelines.commands._common import APP_SETTINGS

app = typer.Typer(
    name="oma",
    help="Operational modal analysis of ropeway roller batteries from IMU SD-card dumps.",
    no_args_is_help=True,
    **APP_SETTINGS,
)

#: command modules, registered in this order
COMMAND_MODULES: tuple[str, ...] = ("ingest", "identify", "diagnose", "batch", "model", "report", "export")


def _version_callback(value: bool) -> None:
    if value:
        from pipelines import __version__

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


if __name__ == "__main__":
    main()
