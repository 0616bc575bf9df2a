"""Ingest: dump -> decoded, oriented, aligned Parquet files + ``ingest_report.json``.

Output (``out_dir``)
--------------------
``Sxx.parquet``, one per sensor with data, columns:

=============== ======= ===================================================
sample          int64   sample index on the reference logger's clock
time_s          float64 sample / nominal rate: seconds since the start beacon
acc_normal      float32 m/s^2, body frame (float64 with ``float_dtype="float64"``) (see sensors.orientation); NaN if missing
acc_along       float32
acc_lateral     float32
gyro_normal     float32 rad/s, body frame
gyro_along      float32
gyro_lateral    float32
temperature     float32 degC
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
rotation, orientation_method, orientation_note (why a logger has no tilt), ppm,
clock = reference|estimated|failed|skipped|given|none, parquet), ``faults`` (Fault.to_dict: sensor,
file, offset, kind, first_sample, last_sample, message), ``fault_counts``,
``alignment``, ``acquisition``, ``start_beacon_us``, ``sample_rate_hz``.
"""

from __future__ import annotations

import json
import os
import threading
from collections import Counter
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Callable, Mapping, Optional, Union

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from sensors.dump import Dump, read_dump
from sensors.faults import FAULT_KINDS
from sensors.format import card_dir_name
from sensors.orientation import COMPONENTS

if TYPE_CHECKING:
    from multiprocessing.queues import Queue

REPORT_NAME = "ingest_report.json"


@dataclass(frozen=True)
class IngestResult:
    """What :func:`ingest_dump` wrote."""

    out_dir: Path
    report_path: Path
    parquet_files: dict[int, Path]
    report: dict
    dump: Dump


#: a progress callback: ``progress(stage, done, total)`` (``stage`` a short name such as "read",
#: "align" or "write"; ``done``/``total`` in the stage's own units: bytes, loggers or rows)
Progress = Callable[[str, float, float], None]


def ingest_dump(
    dump: Union[str, os.PathLike, Dump],
    out_dir: Union[str, os.PathLike],
    *,
    inclination_deg: Optional[Mapping[str, float]] = None,
    align: bool = True,
    reference: Optional[int] = None,
    compression: str = "snappy",
    float_dtype: str = "float32",
    chunk_rows: int = 1 << 19,
    workers: int = 2,
    processes: bool = True,
    progress: Optional[Progress] = None,
) -> IngestResult:
    """Decode a dump and write one Parquet file per sensor plus ``ingest_report.json``.

    One pass over each card: decoded, oriented and resampled onto the reference clock
    ``chunk_rows`` rows at a time, each chunk a Parquet row group; memory is
    O(``workers`` x ``chunk_rows``), not O(record).

    Parameters
    ----------
    dump : dump folder or an already read :class:`Dump`.
    out_dir : created if needed.
    inclination_deg : body kind -> nominal inclination (e.g. ``{"battery": phi_R}``), default 0.
    align : estimate clock drift and resample onto the reference logger's index.
    reference : reference sensor id (default: lowest id with data).
    compression : Parquet compression codec.
    float_dtype : ``"float32"`` (default) or ``"float64"`` for the signal columns.  The signals
        are computed in that precision.  The counts are int16: float32 holds them times their
        scale, rotated into the body frame, to about 1e-6 relative (measured on the foreign
        example's cards: at most 7.8e-6 m/s^2 from float64, 1/600 of one 4.8e-3 m/s^2 count), in
        half the bytes (0.6 GB of cards: 1.1 GB of Parquet written in 11 s of CPU against 2.0 GB
        in 15 s with float64).
    chunk_rows : rows decoded and written per Parquet row group.
    workers : loggers written concurrently.
    processes : write them in forked worker processes (Linux; elsewhere, or False: threads).
        The decoding runs as many short numpy calls, so threads share one core through the GIL
        (measured on 0.6 GB: 6.7 s with 2 threads against 7.6 s with one); processes use both.
    progress : optional callback, see :data:`Progress`; stages ``"read"`` (bytes of card files,
        when ``dump`` is a folder), ``"align"`` (loggers) and ``"write"`` (rows).

    Returns
    -------
    IngestResult

    Raises
    ------
    DumpError (ManifestError, CardFormatError) if the dump cannot be read.
    """
    if float_dtype not in ("float64", "float32"):
        raise ValueError(f"float_dtype must be 'float64' or 'float32', got {float_dtype!r}")
    d = dump if isinstance(dump, Dump) else read_dump(dump, inclination_deg=inclination_deg, progress=progress)
    if isinstance(dump, Dump) and inclination_deg is not None:
        d.inclination_deg = dict(inclination_deg)
        d._orient.clear()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if align:
        have = d._alignment
        # a Dump already aligned (by the caller, on the same reference) is not estimated again
        if have is not None and have.method != "none" and (reference is None or have.reference == int(reference)):
            al = have
        else:
            al = d.align(reference, progress=progress)
    else:
        from sensors.alignment import Alignment

        al = Alignment(reference or d.sensor_ids[0], "none", {s: 0.0 for s in d.sensor_ids}, 0.0,
                       sample_rate_hz=d.sample_rate_hz)
        d._alignment = al
    entries: dict[int, dict] = {}
    spans: dict[int, tuple[int, int]] = {}
    for s in d.sensor_ids:
        r = d.recordings[s]
        pl = d._placement(s)
        entry = {"id": s, "name": card_dir_name(s), "body": pl.body, "at": list(pl.at), "fraction": pl.fraction,
                 "samples": r.n_valid, "first_sample": None, "last_sample": None, "rows": 0,
                 "tilt_deg": None, "misalignment_deg": None, "gravity_cosines": None, "rotation": None,
                 "orientation_method": None, "orientation_note": "", "ppm": float(al.ppm.get(s, 0.0)),
                 "clock": _clock_status(al, s), "parquet": None}
        o = d.orientation(s)
        entry["orientation_note"] = o.note
        if r.n_valid:
            entry["first_sample"] = int(r.first_sample + r.first_valid)
            entry["last_sample"] = int(r.first_sample + r.last_valid)
            entry.update(tilt_deg=_finite(o.tilt_deg), misalignment_deg=_finite(o.misalignment_deg),
                         gravity_cosines=np.asarray(o.gravity_cosines).tolist(), rotation=np.asarray(o.rotation).tolist(),
                         orientation_method=o.method)
            spans[s] = d._span([s], align, "union")
        entries[s] = entry
    total_rows = sum(hi - lo for lo, hi in spans.values())
    done = [0]
    lock = threading.Lock()

    def rows_written(k: int) -> None:
        with lock:
            done[0] += k
            if progress is not None:
                progress("write", done[0], total_rows)

    def write_one(s: int, on_rows: Callable[[int], None] = rows_written) -> tuple[int, Path, int]:
        p = out / f"{card_dir_name(s)}.parquet"
        rows = _write_sensor(d, s, p, spans[s], align, float_dtype, compression, chunk_rows, entries[s], on_rows)
        return s, p, rows

    if progress is not None:
        progress("write", 0, total_rows)
    files: dict[int, Path] = {}
    ids = list(spans)
    ctx = _fork_context() if processes else None
    if workers > 1 and len(ids) > 1 and ctx is not None:
        results = _write_in_processes(ctx, workers, ids, write_one, rows_written)
    elif workers > 1 and len(ids) > 1:
        with ThreadPoolExecutor(max_workers=workers) as ex:
            results = list(ex.map(write_one, ids))
    else:
        results = [write_one(s) for s in ids]
    for s, p, rows in results:
        files[s] = p
        entries[s]["rows"] = rows
        entries[s]["parquet"] = p.name
    sensors = [entries[s] for s in d.sensor_ids]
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


def _write_sensor(d: Dump, s: int, path: Path, span: tuple[int, int], align: bool, float_dtype: str,
                  compression: str, chunk_rows: int, entry: dict, on_rows: Callable[[int], None]) -> int:
    """One logger's Parquet file, ``chunk_rows`` rows (one row group) at a time; returns the rows written."""
    o = d.orientation(s)
    pl = d._placement(s)
    meta = {"sensor_id": str(s), "body": pl.body, "at": json.dumps(list(pl.at)), "fraction": repr(pl.fraction),
            "rotation": json.dumps(np.asarray(o.rotation).tolist()), "ppm": repr(entry["ppm"]),
            "start_beacon_us": str(d.start_beacon_us), "sample_rate_hz": repr(d.sample_rate_hz)}
    lo, hi = span
    rows = 0
    writer = None
    try:
        for c0 in range(lo, max(hi, lo + 1), chunk_rows):
            c1 = min(hi, c0 + chunk_rows)
            sig = d.body_signals(s, align=align, first_sample=c0, n_samples=c1 - c0, dtype=float_dtype)
            table = pa.table(_columns(sig, d.sample_rate_hz, float_dtype)).replace_schema_metadata(meta)
            if writer is None:
                # Dictionary encoding only costs time on high-cardinality float columns.  Statistics
                # only where a reader filters row groups (the time axis): on the signals they cost
                # 10-20 % of the write and serve nobody.  The float columns byte-stream-split: their
                # sign/exponent bytes then compress and the mantissa bytes are skipped quickly
                # (measured on 1M rows of float64: 51 MB in 132 ms against 59 MB in 221 ms plain).
                floats = [f.name for f in table.schema if pa.types.is_floating(f.type)]
                writer = pq.ParquetWriter(path, table.schema, compression=compression, use_dictionary=False,
                                          write_statistics=["sample", "time_s"], use_byte_stream_split=floats)
            writer.write_table(table)
            rows += table.num_rows
            on_rows(table.num_rows)
            del sig, table
    finally:
        if writer is not None:
            writer.close()
    return rows


#: (write function, row queue) of the ingest in progress, inherited by the forked workers
_FORKED: Optional[tuple[Callable[[int, Callable[[int], None]], tuple[int, Path, int]], Queue[int]]] = None


def _fork_context():
    """The "fork" multiprocessing context where the platform has it (the workers inherit the read
    Dump instead of reading the cards again), else None."""
    import multiprocessing as mp

    return mp.get_context("fork") if "fork" in mp.get_all_start_methods() else None


def _forked_write(s: int) -> tuple[int, Path, int]:
    if _FORKED is None:
        raise RuntimeError("_forked_write runs only in a worker forked by _write_in_processes")
    write_one, queue = _FORKED
    return write_one(s, lambda k: queue.put(k))


def _write_in_processes(ctx, workers: int, ids: list[int], write_one: Callable, on_rows: Callable[[int], None]) -> list:
    """``write_one(s, on_rows)`` for every logger in ``workers`` forked processes; the rows they
    report come back through a queue to ``on_rows`` (the progress bar)."""
    import queue as queue_mod
    from concurrent.futures import ProcessPoolExecutor, wait

    global _FORKED
    q = ctx.Queue()
    _FORKED = (write_one, q)
    try:
        with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as ex:
            futures = {ex.submit(_forked_write, s): s for s in ids}
            pending = set(futures)
            while pending:
                _, pending = wait(pending, timeout=0.2)
                while True:
                    try:
                        on_rows(q.get_nowait())
                    except queue_mod.Empty:
                        break
            results = {futures[f]: f.result() for f in futures}
        while True:  # the last chunks' rows
            try:
                on_rows(q.get(timeout=0.05))
            except queue_mod.Empty:
                break
    finally:
        _FORKED = None
    return [results[s] for s in ids]


def _finite(v: float) -> Optional[float]:
    return float(v) if np.isfinite(v) else None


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
