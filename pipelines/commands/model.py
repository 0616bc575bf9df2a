"""``oma model``: the parametric model's modes and transit simulations (thin typer layer)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Optional

import typer

from pipelines.commands._common import APP_SETTINGS, EXIT_ANALYSIS_FAILED, fail, writable_file

__all__ = ["register", "model_app", "SPEED_RANGE_M_S", "PAPER_LENGTH_M", "PAPER_TIME_S", "speed_nd"]

model_app = typer.Typer(name="model", help="The roller-battery model: modes (Table 4) and cabin transits.",
                        no_args_is_help=True, **APP_SETTINGS)

#: the paper's scales: L_b, the equivalent hoisting-beam length (m), and t_c (s)
PAPER_LENGTH_M = 4.13
PAPER_TIME_S = 0.01157
#: cable speeds accepted by ``simulate`` (m/s).  Monocable ropeways run at up to 6-7 m/s (the paper: "up
#: to 28 km/h", 7.8 m/s) and creep at about 0.5 m/s for inspection; the top is the paper's highest
#: nondimensional speed, 0.028 = 10.0 m/s at its scales (its range 0.0071-0.028 is 2.5-10.0 m/s).
#: Mistaking one unit for the other falls far outside: 5 taken as nondimensional is 1785 m/s, 0.014
#: taken as m/s is 1.4 cm/s.
SPEED_RANGE_M_S = (0.5, 10.0)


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


def speed_nd(speed_ms: Optional[float], speed_nd_value: Optional[float], length_m: float, time_s: float,
             default_nd: float) -> float:
    """The nondimensional speed ``V_c = v t_c / L_b`` of ``simulate``'s options, checked against the ropeway range.

    Raises
    ------
    typer.BadParameter
        Naming the option: both speeds given, non-positive scales, or a speed
        outside :data:`SPEED_RANGE_M_S` once in m/s.
    """
    for name, v in (("--length-m", length_m), ("--time-s", time_s)):
        if not (math.isfinite(v) and v > 0):
            raise typer.BadParameter(f"a scale must be finite and > 0, got {v:g}", param_hint=name)
    if speed_ms is not None and speed_nd_value is not None:
        raise typer.BadParameter("give the speed once: --speed-ms (m/s) or --speed-nd (nondimensional)",
                                 param_hint="--speed-nd")
    to_nd = time_s / length_m
    lo, hi = SPEED_RANGE_M_S
    rng = (f"the ropeway range {lo:g}-{hi:g} m/s (nondimensional {lo * to_nd:.2g}-{hi * to_nd:.2g} "
           f"with L_b = {length_m:g} m, t_c = {time_s:g} s)")
    if speed_ms is not None:
        if not (math.isfinite(speed_ms) and lo <= speed_ms <= hi):
            raise typer.BadParameter(f"{speed_ms:g} m/s is outside {rng}", param_hint="--speed-ms")
        return speed_ms * to_nd
    nd = default_nd if speed_nd_value is None else speed_nd_value
    v = nd / to_nd
    if not (math.isfinite(nd) and lo <= v <= hi):
        where = "--speed-nd" if speed_nd_value is not None else "--params (V_c)"
        raise typer.BadParameter(f"{nd:g} is {v:.4g} m/s, outside {rng}", param_hint=where)
    return nd


def _old_speed(value: Optional[float]) -> Optional[float]:
    if value is not None:
        raise typer.BadParameter("the unit is ambiguous: give --speed-ms in m/s (e.g. 5.0) or --speed-nd "
                                 "nondimensional V_c = v t_c / L_b (e.g. 0.014)")
    return value


@model_app.command("simulate")
def simulate(
    out: Path = typer.Option(..., "--out", dir_okay=False, help="Output Parquet file (.parquet)."),
    cabins: int = typer.Option(1, "--cabins", min=1, help="Number of successive cabins."),
    speed_ms: Optional[float] = typer.Option(
        None, "--speed-ms", show_default="the model's V_c, 0.014 = 5.0 m/s",
        help=f"Cable speed in m/s, {SPEED_RANGE_M_S[0]:g} to {SPEED_RANGE_M_S[1]:g} m/s: monocable ropeways run at "
             f"up to 6-7 m/s (the paper: up to 28 km/h) and creep at about 0.5 m/s; the top is the paper's "
             f"highest nondimensional speed 0.028 at its scales. Converted with --length-m and --time-s."),
    speed_nd_value: Optional[float] = typer.Option(
        None, "--speed-nd", show_default="the model's V_c",
        help="Nondimensional speed V_c = v t_c / L_b instead (the paper's range 0.0071-0.028); refused where it "
             "is outside the m/s range above once converted."),
    speed_old: Optional[float] = typer.Option(None, "--speed", hidden=True, callback=_old_speed),
    length_m: float = typer.Option(PAPER_LENGTH_M, "--length-m", help="L_b in m, the length scale."),
    time_s: float = typer.Option(PAPER_TIME_S, "--time-s", help="t_c in s, the time scale."),
    params: Optional[Path] = typer.Option(None, "--params", exists=True, dir_okay=False,
                                          help="TOML file overriding model parameters."),
    rate: float = typer.Option(11.57, "--rate", help="Output samples per unit nondimensional time "
                               "(11.57 = 1 kHz with t_c = 0.01157 s)."),
    tail: float = typer.Option(100.0, "--tail", help="Free oscillation after the last cabin (nondim. time)."),
    spacing: Optional[float] = typer.Option(None, "--spacing", show_default="the model's, 24.65",
                                            help="Cabin spacing (nondimensional)."),
) -> None:
    """Time histories of cabin transits (nondimensional) written to Parquet, one column per quantity."""
    writable_file("model simulate", out, "--out", suffixes=(".parquet",))
    parameters = _load(params)
    speed = speed_nd(speed_ms, speed_nd_value, length_m, time_s, parameters.V_c)

    from model.transit import simulate_transits

    try:
        result = simulate_transits(parameters, n_cabins=cabins, speed=speed, spacing=spacing,
                                   tail=tail, sample_rate=rate)
    except ValueError as exc:
        raise typer.BadParameter(str(exc))
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        result.to_parquet(out)
    except OSError as exc:
        fail("model simulate", f"--out {out}: {exc}", EXIT_ANALYSIS_FAILED)
    typer.echo(f"wrote {out}: {len(result.t)} samples x {len(result.channels) + 1} columns, "
               f"{cabins} transit(s) of {result.transits[0][1] - result.transits[0][0]:.2f} each "
               f"at V_c = {speed:.4g} ({speed * length_m / time_s:.2f} m/s)")


def register(app: typer.Typer) -> None:
    """Add the ``model`` sub-command group to ``app``."""
    app.add_typer(model_app, name="model")
