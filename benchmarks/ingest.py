"""Ingest throughput on a generated 14-sensor dump, beside the raw read throughput of the same files.

    python benchmarks/ingest.py --size-gb 1.0 [--data-dir bench-data] [--regen] [--parquet]

Stages (each in a fresh subprocess, so peak RSS is per stage):
  raw      read every file's bytes (readinto a reusable buffer), twice: both passes are *warm
           page cache* (the dump was just written / read)
  cold     with --cold (root): ``sync; echo 3 > /proc/sys/vm/drop_caches`` before a raw read and
           before a read_dump, i.e. both from the disk (drops the page cache of the whole machine)
  crc      CRC-32 per 512-byte sector on one 64 MiB file: zlib loop, whole-run CRC with bisection
  read     sensors.read_dump (headers, CRC of every sector, block tables, faults; samples are
           decoded later, on request): MB/s of card bytes, tracemalloc peak and ru_maxrss
  channels Dump.channels("acc", "normal") for all sensors (orientation + alignment, then the lazy
           channels streamed once over the record, 2**18 columns at a time, as the oma functions read them)
  parquet  sensors.ingest.ingest_dump -> Parquet + report (optional, --parquet), float64 then float32,
           each into a new folder ``out-<size>GB.<random>`` of the data dir (removed after it is
           timed), with the wall time of each stage (read, orient, align, write)
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
import tracemalloc
import warnings
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve()


def _files(dump: Path) -> list[Path]:
    return sorted(dump.glob("S*/LOG*.BIN"))


def generate(dump: Path, size_gb: float, n_sensors: int = 14, seed: int = 0) -> None:
    from sensors.manifest import paper_layout
    from sensors.synthetic import logger_signals, tilted_rotation
    from sensors.writer import write_card

    dump.mkdir(parents=True, exist_ok=True)
    pls = paper_layout()[:n_sensors]
    per_card = size_gb * 1e9 / n_sensors
    n = int(per_card / 512 * 35)
    rng = np.random.default_rng(seed)
    for p in pls:
        ppm = float(rng.uniform(-30, 30))
        R = tilted_rotation(p.axis_normal, p.axis_along, float(rng.uniform(0.5, 3)))
        inc = -8.0 if p.body == "battery" else 0.0
        acc, gyro, temp = logger_signals(n, rotation=R, inclination_deg=inc, ppm=ppm, seed=p.id)
        write_card(dump / f"S{p.id:02d}", p.id, acc, gyro, temp)
        print(f"  wrote S{p.id:02d}: {n} samples, {ppm:+.1f} ppm", flush=True)
        del acc, gyro, temp
    from sensors.manifest import manifest_text

    (dump / "campaign.toml").write_text(manifest_text(pls, name="bench"), encoding="utf-8")


def read_files_s(files: list[Path]) -> float:
    """Seconds to read every byte of ``files`` (readinto one reusable buffer, unbuffered): the raw read."""
    mv = memoryview(bytearray(max(f.stat().st_size for f in files)))
    t = time.perf_counter()
    for f in files:
        with open(f, "rb", buffering=0) as fh:
            fh.readinto(mv)
    return time.perf_counter() - t


def stage_raw(dump: Path) -> dict:
    files = _files(dump)
    total = sum(f.stat().st_size for f in files)
    out = {"bytes": total}
    for k in (1, 2):
        dt = read_files_s(files)
        out[f"pass{k}_s"] = dt
        out[f"pass{k}_MB_s"] = total / dt / 1e6
    return out


def drop_caches() -> bool:
    """Drop the page cache (root only; affects the whole machine). True if it worked."""
    try:
        os.sync()
        with open("/proc/sys/vm/drop_caches", "w") as fh:
            fh.write("3\n")
        return True
    except OSError:
        return False


def stage_cold(dump: Path, threads: int) -> dict:
    from sensors import read_dump

    files = _files(dump)
    total = sum(f.stat().st_size for f in files)
    out = {"bytes": total}
    if not drop_caches():
        return {"bytes": total,
                "error": "cannot drop the page cache (needs root and a writable /proc/sys/vm/drop_caches)"}
    out["raw_cold_MB_s"] = total / read_files_s(files) / 1e6
    drop_caches()
    t = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        read_dump(dump, threads=threads)
    out["read_cold_MB_s"] = total / (time.perf_counter() - t) / 1e6
    return out


def stage_crc(dump: Path) -> dict:
    from sensors import crc

    f = max(_files(dump), key=lambda p: p.stat().st_size)
    raw = np.fromfile(f, dtype=np.uint8)
    sec = raw[512 : 512 + (raw.size // 512 - 1) * 512].reshape(-1, 512)
    out = {"sectors": int(len(sec))}
    for name, fn, sub in (("zlib_loop", crc.sector_crc_ok_loop, None), ("run_bisect_default", crc.sector_crc_ok, None)):
        s = sec if sub is None else sec[:sub]
        t = time.perf_counter()
        ok = fn(s)
        dt = time.perf_counter() - t
        assert ok.all()
        out[name] = {"us_per_sector": dt / len(s) * 1e6, "MB_s": s.nbytes / dt / 1e6, "sectors_timed": int(len(s))}
    return out


def stage_read(dump: Path, trace: bool, threads: int) -> dict:
    from sensors import read_dump

    total = sum(f.stat().st_size for f in _files(dump))
    if trace:
        tracemalloc.start()
    t = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        d = read_dump(dump, threads=threads)
    dt = time.perf_counter() - t
    out = {"threads": threads, "bytes": total, "s": dt, "MB_s": total / dt / 1e6, "faults": len(d.faults),
           "samples": int(sum(r.n_valid for r in d.recordings.values()))}
    if trace:
        cur, peak = tracemalloc.get_traced_memory()
        out["tracemalloc_peak_MB"] = peak / 1e6
        out["tracemalloc_retained_MB"] = cur / 1e6
    out["ru_maxrss_MB"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e3
    out["retained_tables_MB"] = sum(r._table.nbytes for r in d.recordings.values() if r._table is not None) / 1e6
    out["largest_file_MB"] = max(f.stat().st_size for f in _files(dump)) / 1e6
    return out


def stage_channels(dump: Path) -> dict:
    from sensors import read_dump

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        d = read_dump(dump)
        t = time.perf_counter()
        al = d.align()
        t_al = time.perf_counter() - t
        t = time.perf_counter()
        mc = d.channels("acc", "normal", lazy=True)
        n_valid = 0
        for _, _x, v, _ in mc.blocks(1 << 18):
            n_valid += int(v.sum())
        t_ch = time.perf_counter() - t
    return {"align_s": t_al, "channels_s": t_ch, "shape": list(mc.data.shape), "valid": n_valid,
            "ppm": {str(k): round(v, 3) for k, v in al.ppm.items()},
            "ru_maxrss_MB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e3, "cpu_s": _cpu_s()}


def stage_parquet(dump: Path, out_dir: Path, float_dtype: str = "float64") -> dict:
    from sensors.ingest import ingest_dump

    total = sum(f.stat().st_size for f in _files(dump))
    first: dict[str, float] = {}  # stage -> wall clock of its first progress call
    last: dict[str, float] = {}  # ... and of its last

    def progress(stage: str, done: float, n: float) -> None:
        first.setdefault(stage, time.perf_counter())
        last[stage] = time.perf_counter()

    # into a new folder: replacing the files of a previous run would time the kernel's writeback of
    # those (a file under writeback cannot be dropped at once), not this ingest
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    out_dir = Path(tempfile.mkdtemp(prefix=out_dir.name + ".", dir=out_dir.parent))
    t = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ingest_dump(dump, out_dir, float_dtype=float_dtype, progress=progress)
    end = time.perf_counter()
    dt = end - t
    # the stages follow one another: read (the cards' block tables, up to the last "read" call),
    # orient (up to the first "align" call), align, write (decode, convert, resample, Parquet)
    marks = [t, last.get("read", t), first.get("align", t), first.get("write", end), end]
    split = dict(zip(("read_s", "orient_s", "align_s", "write_s"), np.diff(marks).tolist()))
    return {"float_dtype": float_dtype, "s": dt, "MB_s": total / dt / 1e6, **split,
            "out_MB": sum(p.stat().st_size for p in out_dir.glob("*.parquet")) / 1e6,
            "ru_maxrss_MB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e3, "cpu_s": _cpu_s(),
            # the loggers are written in forked worker processes: the largest of them
            "worker_maxrss_MB": resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1e3,
            "out_dir": str(out_dir)}


def _cpu_s() -> float:
    """User + system CPU seconds of this process: on a machine shared with other jobs the wall time
    depends on them, this much less (an idle 2-core machine needs about half of it with 2 threads)."""
    ru, rc = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime + rc.ru_utime + rc.ru_stime


def _sub(stage: str, args, threads: int = 2, trace: bool = False) -> dict:
    cmd = [sys.executable, str(HERE), "--stage", stage, "--data-dir", str(args.data_dir),
           "--size-gb", str(args.size_gb), "--threads", str(threads)]
    if trace:
        cmd.append("--tracemalloc")
    res = subprocess.run(cmd, capture_output=True, text=True, check=True)
    return json.loads(res.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--size-gb", type=float, default=1.0, help="dump size in GB (1e9 bytes), split over 14 cards")
    ap.add_argument("--data-dir", type=Path, default=Path("bench-data"))
    ap.add_argument("--regen", action="store_true", help="regenerate the dump even if present")
    ap.add_argument("--parquet", action="store_true", help="also time ingest_dump to Parquet")
    ap.add_argument("--cold", action="store_true", help="also measure cold-cache reads (root: drops the page cache)")
    ap.add_argument("--tracemalloc", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--repeats", type=int, default=3, help="fresh-process repeats of the raw and read stages")
    ap.add_argument("--threads", type=int, default=2, help=argparse.SUPPRESS)
    ap.add_argument("--stage", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    dump = args.data_dir / f"dump-{args.size_gb:g}GB"
    if args.stage:
        fn = {"raw": lambda: stage_raw(dump), "crc": lambda: stage_crc(dump),
              "read": lambda: stage_read(dump, args.tracemalloc, args.threads),
              "channels": lambda: stage_channels(dump),
              "cold": lambda: stage_cold(dump, args.threads),
              "generate": lambda: (generate(dump, args.size_gb), {"generated": str(dump)})[1],
              "parquet": lambda: stage_parquet(dump, args.data_dir / f"out-{args.size_gb:g}GB", "float64"),
              "parquet32": lambda: stage_parquet(dump, args.data_dir / f"out-{args.size_gb:g}GB", "float32"),
              }[args.stage]
        print(json.dumps(fn()))
        return
    if args.regen or not (dump / "campaign.toml").exists():
        print(f"generating {dump} ...", flush=True)
        t = time.perf_counter()
        # in a subprocess: Linux keeps ru_maxrss across fork + exec, so a big parent would inflate
        # every stage's peak-memory figure
        _sub("generate", args)
        print(f"  generated in {time.perf_counter() - t:.1f} s")
    total = sum(f.stat().st_size for f in _files(dump))
    print(f"dump {dump}: {len(_files(dump))} files, {total / 1e6:.1f} MB, {os.cpu_count()} CPUs")
    crc = _sub("crc", args)
    for k in ("zlib_loop", "run_bisect_default"):
        print(f"CRC {k:16s}: {crc[k]['us_per_sector']:.3f} us/sector, {crc[k]['MB_s']:.0f} MB/s "
              f"({crc[k]['sectors_timed']} sectors)")
    # interleave raw and decode runs so that both see the same (shared, noisy) machine
    raws, reads = [], {1: [], 2: []}
    for _ in range(args.repeats):
        raws.append(_sub("raw", args))
        for th in (1, 2):
            reads[th].append(_sub("read", args, th))
    raw_mb = [max(r["pass1_MB_s"], r["pass2_MB_s"]) for r in raws]
    print(f"raw read (warm page cache, best of 2 passes) over {args.repeats} runs: "
          f"median {np.median(raw_mb):.0f} MB/s, range {min(raw_mb):.0f}..{max(raw_mb):.0f}")
    for th in (1, 2):
        mb = [r["MB_s"] for r in reads[th]]
        pct = [100 * a / b for a, b in zip(mb, raw_mb)]
        last = reads[th][-1]
        print(f"read_dump threads={th}: median {np.median(mb):.0f} MB/s (range {min(mb):.0f}..{max(mb):.0f}), "
              f"{np.median(pct):.0f}% of raw read (range {min(pct):.0f}..{max(pct):.0f}%); ru_maxrss "
              f"{max(r['ru_maxrss_MB'] for r in reads[th]):.0f} MB, retained block tables "
              f"{last['retained_tables_MB']:.0f} MB"
              )
    raw, rd = raws, reads
    tm = _sub("read", args, 2, trace=True)
    print(f"memory (separate run with tracemalloc, threads=2): peak traced {tm['tracemalloc_peak_MB']:.0f} MB, "
          f"retained {tm['tracemalloc_retained_MB']:.0f} MB for {tm['bytes'] / 1e6:.0f} MB of card files "
          f"(largest file {tm['largest_file_MB']:.0f} MB); ru_maxrss {tm['ru_maxrss_MB']:.0f} MB")
    ch = _sub("channels", args)
    print(f"align {ch['align_s']:.2f} s, channels('acc','normal') streamed in {ch['channels_s']:.2f} s "
          f"-> {ch['shape']}, "
          f"ru_maxrss {ch['ru_maxrss_MB']:.0f} MB, CPU {ch['cpu_s']:.1f} s")
    result = {"raw": raw, "crc": crc, "read": rd, "memory": tm, "channels": ch}
    if args.cold:
        cold = _sub("cold", args)
        if "error" in cold:
            print(f"cold cache: {cold['error']}")
        else:
            print(f"cold cache (page cache dropped before each): raw read {cold['raw_cold_MB_s']:.0f} MB/s, "
                  f"read_dump {cold['read_cold_MB_s']:.0f} MB/s "
                  f"({100 * cold['read_cold_MB_s'] / cold['raw_cold_MB_s']:.0f}% of raw)")
        result["cold"] = cold
    if args.parquet:
        for st in ("parquet", "parquet32"):
            pq_ = _sub(st, args)
            # this run's files only (a folder the stage made), after the timing
            shutil.rmtree(pq_["out_dir"], ignore_errors=True)
            print(f"ingest_dump to Parquet ({pq_['float_dtype']}): {pq_['s']:.1f} s, "
                  f"{pq_['MB_s']:.0f} MB/s of card bytes (read {pq_['read_s']:.2f} s, orient "
                  f"{pq_['orient_s']:.2f} s, align {pq_['align_s']:.2f} s, write {pq_['write_s']:.2f} s), "
                  f"CPU {pq_['cpu_s']:.1f} s, output {pq_['out_MB']:.0f} MB, ru_maxrss {pq_['ru_maxrss_MB']:.0f} MB "
                  f"+ 2 workers of at most {pq_['worker_maxrss_MB']:.0f} MB "
                  f"({pq_['ru_maxrss_MB'] / (total / 1e6):.2f} x the dump)")
            result[st] = pq_
    print(json.dumps(result))


if __name__ == "__main__":
    main()
