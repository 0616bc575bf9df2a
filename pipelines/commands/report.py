"""``oma report RESULTS... --out FILE``: one batch report over several results folders."""

from __future__ import annotations

from pathlib import Path
from typing import List

import typer

from pipelines.batch import batch_report


def report(
    results: List[Path] = typer.Argument(..., help="Results folders written by 'oma identify' (the first is the reference)."),
    out: Path = typer.Option(..., "--out", "-o", help="Output file, .html or .pdf."),
) -> None:
    """Build one report over several acquisitions (e.g. one tower at several cable speeds)."""
    try:
        path = batch_report(results, out)
    except (FileNotFoundError, ValueError) as exc:
        typer.echo(f"oma report: {exc}", err=True)
        raise typer.Exit(code=2) from exc
    typer.echo(str(path))


def register(app: typer.Typer) -> None:
    """Add the ``report`` command to ``app``."""
    app.command("report")(report)
