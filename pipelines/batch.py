"""One report over several results folders (e.g. one tower at three cable speeds).

Natural frequencies do not depend on the cable speed; forcing lines (cabin
spacing, roller spacing, wire pitch) move in proportion to it. The batch report
pairs the modes of every acquisition with those of the first one, shows how
much each paired frequency spreads across acquisitions, and plots every line
against the cable speed.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np
import pandas as pd

from oma.modes import compare_modes
from pipelines.figures import plot_speed_tracking
from pipelines.report import Report
from pipelines.results import ResultsFolder, read_results

__all__ = ["mode_tracking_table", "speed_rows", "build_batch_report", "batch_report"]


def mode_tracking_table(results: Sequence[ResultsFolder], *, max_frequency_error: float = 0.05) -> pd.DataFrame:
    """Pair the modes of each acquisition with those of the first one.

    Returns
    -------
    DataFrame
        One row per mode of the first acquisition; one ``f_hz:<name>`` column
        per acquisition (NaN where unpaired), ``mean_hz`` and ``spread_pct``
        (``100 (max - min) / mean`` over the acquisitions where it was found).
    """
    if not results:
        raise ValueError("no results folders given")
    ref = results[0].mode_set()
    table = pd.DataFrame({"mode": np.arange(1, len(ref) + 1)})
    for res in results:
        col = np.full(len(ref), np.nan)
        other = res.mode_set()
        for p in compare_modes(ref, other, max_frequency_error=max_frequency_error, mac_weight=0.3):
            col[p.index_a] = p.frequency_b_hz
        table[f"f_hz:{res.name}"] = col
    freq = table[[c for c in table.columns if c.startswith("f_hz:")]].to_numpy(float)
    with np.errstate(invalid="ignore"):
        mean = np.nanmean(freq, axis=1) if freq.size else np.array([])
        spread = 100 * (np.nanmax(freq, axis=1) - np.nanmin(freq, axis=1)) / mean
    table["mean_hz"] = mean
    table["spread_pct"] = spread
    table["found_in"] = np.sum(np.isfinite(freq), axis=1)
    return table


def speed_rows(results: Sequence[ResultsFolder]) -> pd.DataFrame:
    """Every identified mode and forcing line with the cable speed of its acquisition."""
    rows = []
    for res in results:
        v = res.cable_speed_m_s
        for f in res.modes["frequency_hz"]:
            rows.append({"acquisition": res.name, "cable_speed_m_s": v, "frequency_hz": float(f), "kind": "mode"})
        for _, r in res.forcing.iterrows():
            rows.append({"acquisition": res.name, "cable_speed_m_s": v, "frequency_hz": float(r["frequency_hz"]),
                         "kind": str(r["source"])})
    return pd.DataFrame(rows, columns=["acquisition", "cable_speed_m_s", "frequency_hz", "kind"])


def build_batch_report(results: Sequence[ResultsFolder]) -> Report:
    """The batch :class:`~pipelines.report.Report` over ``results`` (first one is the reference)."""
    rep = Report("Batch identification report", subtitle=f"{len(results)} acquisitions")
    rep.add_heading("Acquisitions")
    summary = pd.DataFrame(
        {
            "acquisition": [r.name for r in results],
            "folder": [str(r.path) for r in results],
            "kind": [r.summary.get("acquisition", {}).get("kind", "") for r in results],
            "cable speed [m/s]": [r.cable_speed_m_s for r in results],
            "modes": [len(r.modes) for r in results],
            "forcing lines": [len(r.forcing) for r in results],
            "card faults": [len(r.summary.get("faults", [])) for r in results],
            "record used [%]": [100 * float(r.summary.get("used_fraction") or np.nan) for r in results],
        }
    )
    rep.add_table(summary, caption="Acquisitions in this report")
    rep.add_heading("Natural frequencies across acquisitions")
    tracking = mode_tracking_table(results)
    rep.add_text(
        "Each acquisition's modes are paired with those of the first one (frequency within 5 % and MAC). "
        "A natural frequency should stay within its uncertainty whatever the cable speed; a line that "
        "moves in proportion to the speed is forcing, not a mode."
    )
    rep.add_table(tracking, caption="Paired natural frequencies [Hz] and their spread across acquisitions")
    rows = speed_rows(results)
    if rows["cable_speed_m_s"].notna().any():
        rep.add_figure(plot_speed_tracking(rows), caption="Identified modes and forcing lines against cable speed")
    else:
        rep.add_text("No acquisition states its cable speed: the speed plot is omitted.")
    rep.add_heading("Forcing lines")
    forcing = rows[rows["kind"] != "mode"].copy()
    if len(forcing):
        forcing["frequency / speed [1/m]"] = forcing["frequency_hz"] / forcing["cable_speed_m_s"]
        rep.add_table(forcing.reset_index(drop=True), caption="Forcing lines; a constant frequency/speed ratio is "
                                                              "a spatial period of the line (1/ratio in m)")
    else:
        rep.add_text("No forcing lines were flagged.")
    return rep


def batch_report(folders: Sequence[str | Path], out_file: str | Path) -> Path:
    """Read results folders and write the batch report (``.html`` or ``.pdf`` by suffix).

    Raises
    ------
    ValueError
        On an unknown suffix or no folders.
    """
    out_file = Path(out_file)
    if out_file.suffix.lower() not in (".html", ".pdf"):
        raise ValueError(f"{out_file}: the batch report is written as .html or .pdf")
    results = [read_results(f) for f in folders]
    rep = build_batch_report(results)
    try:
        if out_file.suffix.lower() == ".html":
            rep.save_html(out_file)
        else:
            rep.save_pdf(out_file)
    finally:
        rep.close_figures()
    return out_file
