"""Ingest: dump -> decoded, oriented, aligned Parquet files + ``ingest_report.json``.

Output (``out_dir``)
--------------------
``Sxx.parquet``, one per sensor with data, columns:

=============== ======= ===================================================
sample          int64   sample index on the reference logger's clock
time_s          float64 sample / nominal rate: seconds since the start beacon
acc_normal      float64 m/s^2, body frame (float32 with ``float_dtype="float32"``) (see sensors.orientation); NaN if missing
acc_along       float64
acc_lateral     float64
gyro_normal     float64 rad/s, body frame
gyro_along      float64
gyro_lateral    float64
temperature     float64 degC
valid           bool    sample present (False: missing, never interpolated)
saturated       bool    accelerometer or gyroscope flagged at full scale
acc_saturated   bool
gyro_saturated  bool
=============== ======= ===================================================

The schema metadata holds ``sensor_id``, ``body``, ``at``, ``fraction``,
``rotation`` (JSON), ``ppm`` and ``start_beacon_us``.

``ingest_report.json``: ``sensors`` (id, name, body, at, fraction, samples =
valid samples, first_sample/last_sample = first/last valid sample on the
logger's own clock, rows, tilt_deg, misalignment_deg, gravity_cosines,
rotation, orientation_method, ppm, clock = reference|estimated|failed|skipped|given|none,
parquet), ``faults`` (Fault.to_dict: sensor,
file, offset, kind, first_sample, last_sample, message), ``fault_counts``,
``alignment``, ``acquisition``, ``start_beacon_us``, ``sample_rate_hz``.
"""

from __future__ import annotations

import json
import os
import warnings
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Optional, Union

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from sensors.dump import Dump, read_dump
from sensors.faults import FAULT_KINDS
from sensors.format import card_dir_name
from sensors.orientation import COMPONENTS

REPORT_NAME = "ingest_report.json"


@dataclass(frozen=True)
class IngestResult:
    """What :func:`ingest_dump` wrote."""

    out_dir: Path
    report_path: Path
    parquet_files: dict[int, Path]
    report: dict
    dump: Dump


def ingest_dump(
    dump: Union[str, os.PathLike, Dump],
    out_dir: Union[str, os.PathLike],
    *,
    inclination_deg: Optional[Mapping[str, float]] = None,
    align: bool = True,
    reference: Optional[int] = None,
    compression: str = "snappy",
    float_dtype: str = "float64",
    chunk_rows: int = 1 << 20,
) -> IngestResult:
    """Decode a dump and write one Parquet file per sensor plus ``ingest_report.json``.

    Parameters
    ----------
    dump : dump folder or an already read :class:`Dump`.
    out_dir : created if needed.
    inclination_deg : body kind -> nominal inclination (e.g. ``{"battery": phi_R}``), default 0.
    align : estimate clock drift and resample onto the reference logger's index.
    reference : reference sensor id (default: lowest id with data).
    compression : Parquet compression codec.
    float_dtype : ``"float64"`` (default) or ``"float32"`` for the signal columns (half the
        size; the counts are int16, so float32 loses nothing measurable).
    chunk_rows : rows decoded and written per Parquet row group (memory O(chunk_rows), not O(record)).

    Returns
    -------
    IngestResult

    Raises
    ------
    DumpError (ManifestError, CardFormatError) if the dump cannot be read.
    """
    if float_dtype not in ("float64", "float32"):
        raise ValueError(f"float_dtype must be 'float64' or 'float32', got {float_dtype!r}")
    d = dump if isinstance(dump, Dump) else read_dump(dump, inclination_deg=inclination_deg)
    if isinstance(dump, Dump) and inclination_deg is not None:
        d.inclination_deg = dict(inclination_deg)
        d._orient.clear()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if align:
        al = d.align(reference)
    else:
        from sensors.alignment import Alignment

        al = Alignment(reference or d.sensor_ids[0], "none", {s: 0.0 for s in d.sensor_ids}, 0.0,
                       sample_rate_hz=d.sample_rate_hz)
        d._alignment = al
    files: dict[int, Path] = {}
    sensors = []
    for s in d.sensor_ids:
        r = d.recordings[s]
        pl = r.placement
        entry = {"id": s, "name": card_dir_name(s), "body": pl.body, "at": list(pl.at), "fraction": pl.fraction,
                 "samples": r.n_valid, "first_sample": None, "last_sample": None, "rows": 0,
                 "tilt_deg": None, "misalignment_deg": None, "gravity_cosines": None, "rotation": None,
                 "orientation_method": None, "ppm": float(al.ppm.get(s, 0.0)), "clock": _clock_status(al, s),
                 "parquet": None}
        if r.n_valid:
            entry["first_sample"] = int(r.first_sample + r.first_valid)
            entry["last_sample"] = int(r.first_sample + r.last_valid)
            o = d.orientation(s)
            entry.update(tilt_deg=o.tilt_deg, misalignment_deg=o.misalignment_deg,
                         gravity_cosines=np.asarray(o.gravity_cosines).tolist(), rotation=np.asarray(o.rotation).tolist(),
                         orientation_method=o.method)
            meta = {"sensor_id": str(s), "body": pl.body, "at": json.dumps(list(pl.at)), "fraction": repr(pl.fraction),
                    "rotation": json.dumps(np.asarray(o.rotation).tolist()), "ppm": repr(entry["ppm"]),
                    "start_beacon_us": str(d.start_beacon_us), "sample_rate_hz": repr(d.sample_rate_hz)}
            p = out / f"{card_dir_name(s)}.parquet"
            lo, hi = d._span([s], align, "union")
            rows = 0
            writer = None
            try:
                # one row group per chunk: memory O(chunk) whatever the record length
                for c0 in range(lo, max(hi, lo + 1), chunk_rows):
                    c1 = min(hi, c0 + chunk_rows)
                    sig = d.body_signals(s, align=align, first_sample=c0, n_samples=c1 - c0)
                    table = pa.table(_columns(sig, d.sample_rate_hz, float_dtype)).replace_schema_metadata(meta)
                    if writer is None:
                        # dictionary encoding only costs time on high-cardinality float columns
                        writer = pq.ParquetWriter(p, table.schema, compression=compression, use_dictionary=False)
                    writer.write_table(table)
                    rows += table.num_rows
                    del sig, table
            finally:
                if writer is not None:
                    writer.close()
            files[s] = p
            entry["rows"] = rows
            entry["parquet"] = p.name
        sensors.append(entry)
    counts = Counter(f.kind for f in d.faults)
    report = {
        "dump": str(d.path),
        "acquisition": {"name": d.manifest.acquisition.name, "kind": d.manifest.acquisition.kind,
                        "direction": d.manifest.acquisition.direction},
        "start_beacon_us": d.start_beacon_us,
        "sample_rate_hz": d.sample_rate_hz,
        "inclination_deg": d.inclination_deg,
        "alignment": al.to_dict(),
        "sensors": sensors,
        "faults": [f.to_dict() for f in d.faults],
        "fault_counts": {k: counts[k] for k in FAULT_KINDS if counts[k]},
    }
    rp = out / REPORT_NAME
    rp.write_text(json.dumps(report, indent=2, allow_nan=False, default=_json_default), encoding="utf-8")
    return IngestResult(out, rp, files, report, d)


def _columns(sig: dict, rate: float, float_dtype: str) -> dict:
    cols = {"sample": sig["sample"], "time_s": sig["sample"] / rate}
    for q in ("acc", "gyro"):
        for i, c in enumerate(COMPONENTS):
            cols[f"{q}_{c}"] = sig[q][i].astype(float_dtype, copy=False)
    cols["temperature"] = sig["temperature"].astype(float_dtype, copy=False)
    cols["valid"] = sig["valid"]
    cols["saturated"] = sig["acc_saturated"] | sig["gyro_saturated"]
    cols["acc_saturated"] = sig["acc_saturated"]
    cols["gyro_saturated"] = sig["gyro_saturated"]
    return cols


def _clock_status(al, s: int) -> str:
    """How the sensor's ppm came about: reference | estimated | failed | skipped | given | none."""
    if al.method in ("skipped", "given", "none"):
        return "reference" if s == al.reference and al.method == "given" else al.method
    if s == al.reference:
        return "reference"
    return "failed" if s in al.failed else "estimated"


def _json_default(o):
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")
