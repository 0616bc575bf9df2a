"""The files ``oma identify`` writes into a results folder, and reading them back.

One folder per acquisition::

    modes.csv        mode, frequency_hz, frequency_nd, damping_ratio, frequency_std_hz,
                     damping_std, damping_method, mpc (+ frequency_method, label,
                     frequency_efdd_hz, damping_efdd: the paper's EFDD values)
    shapes.csv       mode, sensor, value   (real, unit-normalised, along the body normal)
    forcing.csv      frequency_hz, source  (cabin_spacing | roller_spacing | wire_pitch | harmonic)
    comparison.csv   mode, model_mode, frequency_nd, frequency_model_nd, frequency_error_pct, mac
    summary.json     acquisition metadata, counts, settings, the files written
    report.html, report.pdf
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import pandas as pd

from oma.modes import Mode, ModeSet

__all__ = [
    "MODES_COLUMNS",
    "SHAPES_COLUMNS",
    "FORCING_COLUMNS",
    "FORCING_SOURCES",
    "ResultsFolder",
    "modes_frame",
    "shapes_frame",
    "write_json",
    "read_results",
]

MODES_COLUMNS = (
    "mode",
    "frequency_hz",
    "frequency_nd",
    "damping_ratio",
    "frequency_std_hz",
    "damping_std",
    "damping_method",
    "mpc",
    "frequency_method",
    "label",
    "frequency_efdd_hz",
    "damping_efdd",
)
#: written since the SSI-cov estimates: older folders may lack them
MODES_OPTIONAL_COLUMNS = ("frequency_efdd_hz", "damping_efdd")
SHAPES_COLUMNS = ("mode", "sensor", "value")
FORCING_COLUMNS = ("frequency_hz", "source")
FORCING_SOURCES = ("cabin_spacing", "roller_spacing", "wire_pitch", "harmonic")


def modes_frame(modes: ModeSet, time_scale_s: float,
                efdd: Sequence[tuple[float, float] | None] | None = None) -> pd.DataFrame:
    """``modes.csv`` content: one row per mode by frequency (damping as a fraction).

    ``efdd`` gives, per mode, the EFDD frequency (Hz) and damping (fraction) of
    the paper's procedure (columns ``frequency_efdd_hz``, ``damping_efdd``;
    empty where None), next to the reported values of ``damping_method``.
    """
    rows = []
    efdd = list(efdd) if efdd is not None else [None] * len(modes)
    if len(efdd) != len(modes):
        raise ValueError(f"{len(efdd)} EFDD entries for {len(modes)} modes")
    for i, (m, e) in enumerate(zip(modes, efdd), start=1):
        rows.append(
            {
                "mode": i,
                "frequency_hz": m.frequency_hz,
                "frequency_nd": m.frequency_hz * time_scale_s,
                "damping_ratio": m.damping_ratio,
                "frequency_std_hz": m.frequency_std_hz,
                "damping_std": m.damping_std,
                "damping_method": m.damping_method,
                "mpc": m.mpc,
                "frequency_method": m.frequency_method,
                "label": m.label,
                "frequency_efdd_hz": e[0] if e is not None else float("nan"),
                "damping_efdd": e[1] if e is not None else float("nan"),
            }
        )
    return pd.DataFrame(rows, columns=list(MODES_COLUMNS))


def shapes_frame(modes: ModeSet) -> pd.DataFrame:
    """``shapes.csv`` content: long format, one row per mode and sensor."""
    rows = [
        {"mode": i, "sensor": p, "value": float(v)}
        for i, m in enumerate(modes, start=1)
        if m.shape.size
        for p, v in zip(modes.points, m.shape)
    ]
    return pd.DataFrame(rows, columns=list(SHAPES_COLUMNS))


def write_json(path: Path, payload: dict[str, Any]) -> Path:
    """Write ``payload`` as indented JSON; NaN becomes null."""

    def clean(x: Any) -> Any:
        if isinstance(x, dict):
            return {str(k): clean(v) for k, v in x.items()}
        if isinstance(x, (list, tuple)):
            return [clean(v) for v in x]
        if isinstance(x, (np.floating, float)):
            return None if not np.isfinite(x) else float(x)
        if isinstance(x, np.integer):
            return int(x)
        if isinstance(x, Path):
            return str(x)
        return x

    path.write_text(json.dumps(clean(payload), indent=2), encoding="utf-8")
    return path


@dataclass(frozen=True)
class ResultsFolder:
    """A results folder read back from disk.

    Attributes
    ----------
    path : Path
    summary : dict
        ``summary.json``.
    modes : DataFrame
        ``modes.csv``.
    shapes : DataFrame
        ``shapes.csv``.
    forcing : DataFrame
        ``forcing.csv``.
    comparison : DataFrame
        ``comparison.csv`` (empty when there was no model comparison).
    """

    path: Path
    summary: dict
    modes: pd.DataFrame
    shapes: pd.DataFrame
    forcing: pd.DataFrame
    comparison: pd.DataFrame

    @property
    def name(self) -> str:
        return str(self.summary.get("acquisition", {}).get("name") or self.path.name)

    @property
    def cable_speed_m_s(self) -> float:
        v = self.summary.get("acquisition", {}).get("cable_speed_m_s")
        return float("nan") if v is None else float(v)

    def mode_set(self) -> ModeSet:
        """The identified modes with their shapes, as a :class:`ModeSet`."""
        sensors = tuple(dict.fromkeys(self.shapes["sensor"].astype(str))) if len(self.shapes) else ()
        modes = []
        for _, r in self.modes.iterrows():
            sub = self.shapes[self.shapes["mode"] == r["mode"]]
            shape = (
                sub.set_index("sensor")["value"].reindex(list(sensors)).to_numpy(float) if len(sub) else np.zeros(0)
            )
            modes.append(
                Mode(
                    float(r["frequency_hz"]),
                    float(r["damping_ratio"]),
                    shape,
                    float(r["frequency_std_hz"]),
                    float(r["damping_std"]),
                    float(r["mpc"]),
                    str(r.get("frequency_method", "") if pd.notna(r.get("frequency_method", "")) else ""),
                    str(r["damping_method"]) if pd.notna(r["damping_method"]) else "",
                )
            )
        return ModeSet(tuple(modes), sensors, self.name)


def read_results(path: str | Path) -> ResultsFolder:
    """Read a folder written by ``oma identify``.

    Raises
    ------
    FileNotFoundError
        Naming the first missing file.
    ValueError
        If a CSV lacks a documented column (naming file and column).
    """
    path = Path(path)
    needed = {"summary.json": None,
              "modes.csv": tuple(c for c in MODES_COLUMNS if c not in MODES_OPTIONAL_COLUMNS), "shapes.csv": SHAPES_COLUMNS,
              "forcing.csv": FORCING_COLUMNS}
    for name in needed:
        if not (path / name).is_file():
            raise FileNotFoundError(f"{path / name}: missing; is {path} a folder written by 'oma identify'?")
    frames = {}
    for name, cols in needed.items():
        if cols is None:
            continue
        frame = pd.read_csv(path / name)
        missing = [c for c in cols if c not in frame.columns]
        if missing:
            raise ValueError(f"{path / name}: missing column(s) {missing}")
        frames[name] = frame
    comp_path = path / "comparison.csv"
    comparison = pd.read_csv(comp_path) if comp_path.is_file() else pd.DataFrame()
    summary = json.loads((path / "summary.json").read_text(encoding="utf-8"))
    return ResultsFolder(path, summary, frames["modes.csv"], frames["shapes.csv"], frames["forcing.csv"], comparison)
