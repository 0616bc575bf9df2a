"""Campaign-scale benchmark: dumps of 1, 3 and 6 hours with 14 loggers, on disk.

    python benchmarks/full_day.py [--hours 1,3,6] [--data-dir bench-data] [--steps ingest,channels,identify]
                                  [--float-dtype float32] [--window 10min] [--clean]

For each record length it generates (or reuses) a dump under ``DATA_DIR/full-day-<h>h``: the
paper's 14 loggers, each clock off by up to +-30 ppm, tilted by 0.5-3 deg, recording the
normal acceleration of six damped modes (5.2-23.9 Hz, 2-5 %) driven by one common white
excitation, plus noise, with a cabin transit every 20.4 s (102 m at 5 m/s: for 1.5 s the
excitation is 7 times stronger); the cabin loggers see their own motion.  Not a structural
simulation: realistic card bytes, with modes and transits in them.  Then every step runs in a fresh subprocess (so that
its peak RSS is its own) and is timed:

  raw       read every card byte once (``readinto`` a reused buffer): the bound
  ingest    ``sensors.ingest.ingest_dump`` -> Parquet + report (the output is deleted afterwards)
  channels  ``read_dump`` + ``align`` + lazy ``channels("acc", "normal")`` of every logger, streamed
            once over the record (per-channel mean and rms block by block): the reading pass the
            oma functions make
  identify  the whole ``oma identify DUMP --quiet`` (both reports; ``--window`` if given) in a child
            process: wall time, the child's own peak RSS (``RUSAGE_CHILDREN``), its steps' times

It prints, per step and length, the wall time, MB/s of card bytes, the share of the raw-read
bound and the peak RSS, then the growth from the shortest to the longest record and what it
implies for 18 hours (time linear in the record, memory extrapolated linearly from the shortest and
longest records).  Steps are entries of :data:`STEPS` (name -> function(dump, out_dir, args) -> dict
with at least ``s``): add one to time another stage on the same dumps.

Disk: 53 MB of cards per logger-hour, so 14 loggers x (1 + 3 + 6) h is 7.4 GB, plus the ingest
output while it runs (deleted after each run); ``--clean`` deletes the generated dumps at the end.
"""

from __future__ import annotations

import argparse
import json
import resource
import shutil
import subprocess
import sys
import time
import warnings
from pathlib import Path
from typing import Callable

import numpy as np

HERE = Path(__file__).resolve()
MODES_HZ = (5.2, 8.0, 10.1, 13.2, 16.0, 23.9)
MODES_ZETA = (0.05, 0.04, 0.044, 0.047, 0.038, 0.022)
CHUNK = 1 << 22
#: the cabins: one every cabin_spacing / cable_speed = 102 m / 5 m/s; each crossing (1.5 s) multiplies the
#: battery modes' excitation by TRANSIT_GAIN, with +-0.2 s of timing jitter
PERIOD_S = 102.0 / 5.0
CROSSING_S = 1.5
TRANSIT_GAIN = 6.0


def _files(dump: Path) -> list[Path]:
    return sorted(dump.glob("S*/LOG*.BIN"))


def _card_bytes(dump: Path) -> int:
    return sum(f.stat().st_size for f in _files(dump))


def _maxrss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e3


# ------------------------------------------------------------------ generation


def generate(dump: Path, hours: float, n_loggers: int = 14, seed: int = 0, rate: float = 1000.0) -> None:
    """Write the dump chunk by chunk (memory: one logger's int16 counts, 14 bytes per sample)."""
    from scipy import signal

    from sensors.format import DEFAULT_ACC_SCALE, DEFAULT_GYRO_SCALE, DEFAULT_TEMP_OFFSET, DEFAULT_TEMP_SCALE
    from sensors.manifest import manifest_text, paper_layout
    from sensors.orientation import body_up
    from sensors.synthetic import G, tilted_rotation
    from sensors.writer import write_card_counts

    n = int(round(hours * 3600 * rate))
    pad = 2048  # a clock 30 ppm off walks 650 samples in 6 h: the logger's chunk reads this far around
    dump.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    # modal coordinates on the true time grid, once for all loggers (float32 memmap beside the dump)
    modal_path = dump / "modal.npy"
    q = np.lib.format.open_memmap(modal_path, mode="w+", dtype=np.float32, shape=(len(MODES_HZ) + 1, n + 2 * pad))
    filters = [signal.iirpeak(f, 1 / (2 * z), rate) for f, z in zip(MODES_HZ, MODES_ZETA)]
    zi = [signal.lfilter_zi(b, a) * 0.0 for b, a in filters]
    ex_rng = np.random.default_rng(seed + 1)
    jitter = np.random.default_rng(seed + 2)
    starts = np.arange(5.0, n / rate, PERIOD_S)
    starts = np.round((starts + jitter.uniform(-0.2, 0.2, starts.size)) * rate).astype(np.int64) + pad
    for c0 in range(0, n + 2 * pad, CHUNK):
        c1 = min(n + 2 * pad, c0 + CHUNK)
        e = ex_rng.standard_normal(c1 - c0)
        for t0 in starts[(starts < c1) & (starts + int(CROSSING_S * rate) > c0)]:
            e[max(0, t0 - c0): max(0, min(c1, t0 + int(CROSSING_S * rate)) - c0)] *= 1.0 + TRANSIT_GAIN
        for k, (b, a) in enumerate(filters):
            q[k, c0:c1], zi[k] = signal.lfilter(b, a, e, zi=zi[k])
        q[-1, c0:c1] = signal.lfilter(*signal.iirpeak(3.6, 7.0, rate), ex_rng.standard_normal(c1 - c0))  # the cabin
    q.flush()
    pls = paper_layout()[:n_loggers]
    for p in pls:
        ppm = float(rng.uniform(-30, 30))
        R = tilted_rotation(p.axis_normal, p.axis_along, float(rng.uniform(0.5, 3)))
        up = body_up(-8.0 if p.body == "battery" else 0.0)
        shape = rng.uniform(-1.0, 1.0, len(MODES_HZ)).astype(np.float32) * 0.15
        noise = np.random.default_rng(100 + p.id)
        counts = np.empty((7, n), dtype=np.int16)
        for c0 in range(0, n, CHUNK):
            c1 = min(n, c0 + CHUNK)
            # logger sample m is at true time m / (rate (1 + ppm)): true-grid position m / (1 + ppm)
            pos = np.arange(c0, c1) / (1 + ppm * 1e-6) + pad
            i0 = int(np.floor(pos[0])) - 1
            i1 = int(np.ceil(pos[-1])) + 2
            grid = np.arange(i0, i1, dtype=np.float64)
            block = np.asarray(q[:, i0:i1], dtype=np.float64)
            if p.body == "cabin":
                normal = 0.3 * np.interp(pos, grid, block[-1])
            else:
                normal = np.interp(pos, grid, shape.astype(np.float64) @ block[:-1])
            a_body = np.empty((3, c1 - c0))
            a_body[:] = (G * up)[:, None]
            a_body[0] += normal
            acc = R.T @ a_body + 0.01 * noise.standard_normal((3, c1 - c0))
            counts[0:3, c0:c1] = np.clip(np.rint(acc / DEFAULT_ACC_SCALE), -32768, 32767)
            counts[3:6, c0:c1] = np.clip(np.rint(0.005 * noise.standard_normal((3, c1 - c0)) / DEFAULT_GYRO_SCALE),
                                         -32768, 32767)
            temp = 12.0 + 2.0 * np.arange(c0, c1) / rate / 3600.0
            counts[6, c0:c1] = np.rint((temp - DEFAULT_TEMP_OFFSET) / DEFAULT_TEMP_SCALE)
        write_card_counts(dump / f"S{p.id:02d}", p.id, counts)
        print(f"  wrote S{p.id:02d}: {n} samples, {ppm:+.1f} ppm", flush=True)
        del counts
    del q
    modal_path.unlink()
    (dump / "campaign.toml").write_text(manifest_text(pls, name=f"full-day-{hours:g}h", cable_speed_m_s=5.0,
                                                      cabin_spacing_m=102.0), encoding="utf-8")


# ------------------------------------------------------------------ steps (each in its own process)


def step_raw(dump: Path, out: Path, args) -> dict:
    sys.path.insert(0, str(HERE.parent))
    from ingest import read_files_s  # benchmarks/ingest.py: the same raw read

    return {"s": read_files_s(_files(dump))}


def step_ingest(dump: Path, out: Path, args) -> dict:
    from sensors.ingest import ingest_dump

    t = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = ingest_dump(dump, out, float_dtype=args.float_dtype)
    dt = time.perf_counter() - t
    res = {"s": dt, "rows": int(sum(s["rows"] for s in r.report["sensors"])),
           "out_MB": sum(p.stat().st_size for p in out.glob("*.parquet")) / 1e6}
    shutil.rmtree(out, ignore_errors=True)
    return res


def step_channels(dump: Path, out: Path, args) -> dict:
    from sensors import read_dump

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t0 = time.perf_counter()
        d = read_dump(dump)
        t1 = time.perf_counter()
        al = d.align()
        t2 = time.perf_counter()
        mc = d.channels("acc", "normal", lazy=True)
        s = np.zeros(mc.n_channels)
        ss = np.zeros(mc.n_channels)
        k = np.zeros(mc.n_channels)
        for _, x, v, _ in mc.blocks(1 << 18):
            x = np.where(v, x, 0.0)
            s += x.sum(axis=1)
            ss += (x * x).sum(axis=1)
            k += v.sum(axis=1)
        t3 = time.perf_counter()
    rms = np.sqrt(np.maximum(ss / k - (s / k) ** 2, 0))
    return {"s": t3 - t0, "read_s": t1 - t0, "align_s": t2 - t1, "stream_s": t3 - t2, "shape": list(mc.data.shape),
            "failed": list(al.failed), "rms_m_s2": [round(float(x), 4) for x in rms]}


def step_identify(dump: Path, out: Path, args) -> dict:
    """The whole ``oma identify`` (both reports, ``--window`` if given) in a child process: its wall time
    and its own peak RSS (``RUSAGE_CHILDREN`` of this process, which runs nothing else)."""
    oma = Path(sys.executable).with_name("oma")
    cmd = [str(oma), "identify", str(dump), "--out", str(out), "--quiet"]
    if args.window:
        cmd += ["--window", args.window]
    t = time.perf_counter()
    res = subprocess.run(cmd, capture_output=True, text=True)
    dt = time.perf_counter() - t
    if res.returncode != 0:
        raise SystemExit(f"oma identify {dump} failed:\n{res.stderr[-3000:]}")
    summary = json.loads((out / "summary.json").read_text())
    shutil.rmtree(out, ignore_errors=True)
    return {"s": dt, "peak_MB": resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1e3,
            "timings_s": {k: round(v, 1) for k, v in summary["timings_s"].items()},
            "battery_modes": [round(m["frequency_hz"], 3) for m in summary["modes"] if m["body"] == "battery"],
            "transits": len(summary["transits"])}


#: name -> function(dump folder, scratch output folder, args) -> dict with "s" (wall seconds)
STEPS: dict[str, Callable] = {"raw": step_raw, "ingest": step_ingest, "channels": step_channels,
                              "identify": step_identify}


def _sub(step: str, dump: Path, out: Path, args) -> dict:
    cmd = [sys.executable, str(HERE), "--run-step", step, "--dump", str(dump), "--out", str(out),
           "--float-dtype", args.float_dtype] + (["--window", args.window] if args.window else [])
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        raise SystemExit(f"step {step} on {dump} failed:\n{res.stderr[-3000:]}")
    return json.loads(res.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--hours", default="1,3,6", help="record lengths, comma-separated")
    ap.add_argument("--loggers", type=int, default=14)
    ap.add_argument("--data-dir", type=Path, default=Path("bench-data"))
    ap.add_argument("--steps", default="ingest,channels", help=f"among {', '.join(s for s in STEPS if s != 'raw')}")
    ap.add_argument("--float-dtype", default="float32", choices=("float64", "float32"), help="ingest's signal columns")
    ap.add_argument("--window", default=None, help="the identify step with --window (e.g. 10min)")
    ap.add_argument("--regen", action="store_true", help="regenerate the dumps even if present")
    ap.add_argument("--clean", action="store_true", help="delete the generated dumps at the end")
    ap.add_argument("--run-step", help=argparse.SUPPRESS)
    ap.add_argument("--generate", type=float, help=argparse.SUPPRESS)
    ap.add_argument("--dump", type=Path, help=argparse.SUPPRESS)
    ap.add_argument("--out", type=Path, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.generate is not None:
        generate(args.dump, args.generate, n_loggers=args.loggers)
        return
    if args.run_step:
        res = STEPS[args.run_step](args.dump, args.out, args)
        res["maxrss_MB"] = _maxrss_mb()
        # ingest writes in forked worker processes: the largest of them, and parent + 2 workers as an
        # upper bound of what the machine holds at once (pages shared with the parent count twice)
        res["worker_maxrss_MB"] = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1e3
        # the identify step runs one child, `oma identify`: its own peak is the step's
        res["total_maxrss_MB"] = res.get("peak_MB", res["maxrss_MB"] + 2 * res["worker_maxrss_MB"])
        ru = resource.getrusage(resource.RUSAGE_SELF)
        # CPU seconds of the step's process (user + system): on a shared machine the wall time
        # depends on the other jobs, this much less (an idle 2-core machine needs about cpu_s / 2)
        rc = resource.getrusage(resource.RUSAGE_CHILDREN)
        res["cpu_s"] = ru.ru_utime + ru.ru_stime + rc.ru_utime + rc.ru_stime
        print(json.dumps(res))
        return
    hours = [float(h) for h in args.hours.split(",")]
    steps = [s for s in args.steps.split(",") if s]
    for s in steps:
        if s not in STEPS:
            raise SystemExit(f"--steps: unknown step {s!r} (have {', '.join(STEPS)})")
    rows = []
    for h in hours:
        dump = args.data_dir / f"full-day-{h:g}h"
        if args.regen or not (dump / "campaign.toml").exists():
            print(f"generating {dump} ({args.loggers} loggers, {h:g} h) ...", flush=True)
            t = time.perf_counter()
            # in a subprocess: Linux keeps ru_maxrss across fork + exec, so a big parent would
            # inflate every step's peak-memory figure
            subprocess.run([sys.executable, str(HERE), "--generate", str(h), "--dump", str(dump),
                            "--loggers", str(args.loggers)], check=True)
            print(f"  generated in {time.perf_counter() - t:.0f} s", flush=True)
        total = _card_bytes(dump)
        # the raw-read bound, twice (the first pass may still fill the page cache): the faster
        raw = min(_sub("raw", dump, args.data_dir / "scratch", args)["s"] for _ in range(2))
        for s in steps:
            r = _sub(s, dump, args.data_dir / f"scratch-{s}", args)
            r.update(step=s, hours=h, card_MB=total / 1e6, raw_s=raw, MB_s=total / r["s"] / 1e6,
                     raw_share=raw / r["s"])
            rows.append(r)
            extra = "".join(f", {k} {r[k]:.1f} s" for k in ("read_s", "align_s", "stream_s") if k in r)
            if s == "identify":
                steps_s = ", ".join(f"{k} {v:.0f} s" for k, v in r["timings_s"].items())
                print(f"{h:>4g} h  {s:<9} {r['s']:7.1f} s  peak RSS {r['peak_MB']:.0f} MB (the oma process), "
                      f"CPU {r['cpu_s']:.0f} s; steps: {steps_s}; {r['transits']} transit intervals; "
                      f"{len(r['battery_modes'])} battery modes {r['battery_modes']}", flush=True)
                continue
            print(f"{h:>4g} h  {s:<9} {r['s']:7.1f} s  {r['MB_s']:6.0f} MB/s of {total / 1e9:.2f} GB of cards "
                  f"({100 * r['raw_share']:.0f} % of the raw read, {total / raw / 1e6:.0f} MB/s)  "
                  f"peak RSS {r['maxrss_MB']:.0f} MB" + (f" + workers {r['worker_maxrss_MB']:.0f} MB each"
                                                            if r.get("worker_maxrss_MB") else "")
                  + f", CPU {r['cpu_s']:.0f} s{extra}", flush=True)
    if len(hours) > 1:
        h0, h1 = min(hours), max(hours)
        print(f"growth from {h0:g} h to {h1:g} h ({h1 / h0:.1f} x the record):")
        for s in steps:
            a = next(r for r in rows if r["step"] == s and r["hours"] == h0)
            b = next(r for r in rows if r["step"] == s and r["hours"] == h1)
            t18 = b["s"] / h1 * 18
            m18 = b["total_maxrss_MB"] + (b["total_maxrss_MB"] - a["total_maxrss_MB"]) / (h1 - h0) * (18 - h1)
            what = "the oma process" if s == "identify" else ("parent + 2 workers" if s == "ingest" else "the process")
            print(f"  {s:<9} time x {b['s'] / a['s']:.2f}, peak RSS {a['total_maxrss_MB']:.0f} -> "
                  f"{b['total_maxrss_MB']:.0f} MB (x {b['total_maxrss_MB'] / a['total_maxrss_MB']:.2f}, {what}); "
                  f"18 h: about {t18 / 60:.1f} min, peak RSS about {m18:.0f} MB (extrapolated linearly)")
    print(json.dumps(rows))
    if args.clean:
        for h in hours:
            shutil.rmtree(args.data_dir / f"full-day-{h:g}h", ignore_errors=True)


if __name__ == "__main__":
    main()
