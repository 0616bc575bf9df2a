"""``oma identify DUMP``: modes, model comparison and report of one acquisition."""

from __future__ import annotations

import json
from pathlib import Path
from typing import List, Optional, Tuple

import typer

from pipelines.identify import IdentifySettings, dump_error_types, parse_frequencies, run_identify


def identify(
    dump: Path = typer.Argument(..., help="Dump folder: campaign.toml and the Sxx card folders."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="Results folder [default: DUMP/oma-results]."),
    params: Optional[Path] = typer.Option(None, "--params", help="Model parameters (TOML) overriding the paper's."),
    band: Optional[Tuple[float, float]] = typer.Option(None, "--band", help="Search band FMIN FMAX in Hz."),
    freqs: Optional[str] = typer.Option(None, "--freqs", help="Manual peak picking: F1,F2,... in Hz."),
    report: str = typer.Option("html,pdf", "--report", help="Report formats: html, pdf, both, or 'none'."),
    segment: Optional[int] = typer.Option(None, "--segment", help="Welch segment length in samples [default: from the record]."),
    keep_transits: bool = typer.Option(False, "--keep-transits", help="Do not leave the cabin transits out."),
    no_align: bool = typer.Option(False, "--no-align", help="Do not correct the loggers' clock walk."),
    method: str = typer.Option("ssi-cov", "--method",
                               help="Mode estimates after FDD peak picking: 'ssi-cov' (stable SSI poles, "
                                    "EFDD where none) or 'efdd' (the paper's procedure alone)."),
    no_diagnosis: bool = typer.Option(False, "--no-diagnosis",
                                      help="Skip the transit diagnosis (model's crossing against the measurement)."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress messages."),
    as_json: bool = typer.Option(False, "--json", help="Print a machine-readable summary on stdout."),
) -> None:
    """Identify the battery and cabin modes of a dump and compare them with the model."""
    formats: List[str] = [] if report.strip().lower() == "none" else [f.strip().lower() for f in report.split(",") if f.strip()]

    def progress(msg: str) -> None:
        if not quiet and not as_json:
            typer.echo(f"[oma] {msg}", err=True)

    try:
        settings = IdentifySettings(
            band_hz=tuple(band) if band else None,
            frequencies_hz=parse_frequencies(freqs),
            params_file=params,
            segment_length=segment,
            exclude_transits=not keep_transits,
            align=not no_align,
            report_formats=tuple(formats),
            method=method,
            diagnose=not no_diagnosis,
        )
        outcome, files = run_identify(dump, out, settings, progress=progress)
    except (ValueError, *dump_error_types()) as exc:
        typer.echo(f"oma identify: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}", err=True)
        raise typer.Exit(code=2) from exc
    if as_json:
        typer.echo(json.dumps(json.loads(files["summary"].read_text()), indent=2))
        return
    if not quiet:
        n = len(outcome.battery.modes)
        typer.echo(f"{n} battery mode(s): " + ", ".join(f"{m.frequency_hz:.2f} Hz ({100 * m.damping_ratio:.1f} %)"
                                                      for m in outcome.battery.modes))
        if outcome.faults:
            typer.echo(f"{len(outcome.faults)} card fault(s), listed in the report")
        d = outcome.discrepancy
        if d is not None and d.unexplained:
            typer.echo("transit response: the model misses " + "; ".join(
                f"{e.cause} event {e.peak_s:.2f} s after each grip entry" for e in d.unexplained)
                + (f" (extended model: coupling {d.coupling:.3g}, {100 * d.gain:.0f} % of it explained)"
                   if d.extended is not None else ""))
        typer.echo(f"results in {files['modes'].parent}")


def register(app: typer.Typer) -> None:
    """Add the ``identify`` command to ``app``."""
    app.command("identify")(identify)
