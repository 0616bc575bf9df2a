"""``oma model``: the parametric model's modes and transit simulations (thin typer layer)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Optional

import typer

__all__ = ["register", "model_app"]

model_app = typer.Typer(name="model", help="The roller-battery model: modes (Table 4) and cabin transits.",
                        no_args_is_help=True, add_completion=False)


def _load(params: Optional[Path]):
    from model.parameters import load_parameters

    try:
        return load_parameters(params)
    except (KeyError, ValueError, OSError) as exc:
        raise typer.BadParameter(str(exc.args[0] if isinstance(exc, KeyError) else exc), param_hint="--params")


@model_app.command("modes")
def modes(
    params: Optional[Path] = typer.Option(None, "--params", exists=True, dir_okay=False,
                                          help="TOML file overriding model parameters."),
    as_json: bool = typer.Option(False, "--json", help="Print JSON rows instead of a table."),
    length_m: Optional[float] = typer.Option(None, "--length-m", help="L_b in m (with --time-s)."),
    time_s: Optional[float] = typer.Option(None, "--time-s", help="t_c in s: adds frequency_hz."),
    n_modes: int = typer.Option(8, "--n-modes", min=1, help="Number of modes to list."),
) -> None:
    """Eigenfrequencies of the battery without the cabin (nondimensional f = omega t_c / 2 pi)."""
    from model.modal import compute_modes, format_modes_table

    if (length_m is None) != (time_s is None):
        raise typer.BadParameter("give both --length-m and --time-s, or neither", param_hint="--time-s")
    if time_s is not None and not (time_s > 0 and length_m > 0):
        raise typer.BadParameter("scales must be > 0", param_hint="--time-s")
    rows = compute_modes(_load(params)).table(time_scale_s=time_s, n_modes=n_modes)
    if as_json:
        typer.echo(json.dumps(rows, indent=2))
    else:
        typer.echo(format_modes_table(rows))


@model_app.command("simulate")
def simulate(
    out: Path = typer.Option(..., "--out", dir_okay=False, help="Output Parquet file."),
    cabins: int = typer.Option(1, "--cabins", min=1, help="Number of successive cabins."),
    speed: Optional[float] = typer.Option(None, "--speed", help="Nondimensional speed V_c (default 0.014)."),
    params: Optional[Path] = typer.Option(None, "--params", exists=True, dir_okay=False,
                                          help="TOML file overriding model parameters."),
    rate: float = typer.Option(11.57, "--rate", help="Output samples per unit nondimensional time "
                               "(11.57 = 1 kHz with t_c = 0.01157 s)."),
    tail: float = typer.Option(100.0, "--tail", help="Free oscillation after the last cabin (nondim. time)."),
    spacing: Optional[float] = typer.Option(None, "--spacing", help="Cabin spacing (default 24.65)."),
) -> None:
    """Time histories of cabin transits (nondimensional) written to Parquet, one column per quantity."""
    from model.transit import simulate_transits

    if speed is not None and not speed > 0:
        raise typer.BadParameter("speed must be > 0", param_hint="--speed")
    try:
        result = simulate_transits(_load(params), n_cabins=cabins, speed=speed, spacing=spacing,
                                   tail=tail, sample_rate=rate)
    except ValueError as exc:
        raise typer.BadParameter(str(exc))
    result.to_parquet(out)
    typer.echo(f"wrote {out}: {len(result.t)} samples x {len(result.channels) + 1} columns, "
               f"{cabins} transit(s) of {result.transits[0][1] - result.transits[0][0]:.2f} each")


def register(app: typer.Typer) -> None:
    """Add the ``model`` sub-command group to ``app``."""
    app.add_typer(model_app, name="model")
