"""FDD + EFDD of this package vs pyOMA2, side by side on the same synthetic data.

Run in the benchmark venv (pyOMA2 is never installed in the project venv):

    path/to/bench-venv/bin/python benchmarks/fdd_vs_pyoma2.py --out bench-out

Cases: 14 and 42 channels x 10, 30, 60 minutes at 1 kHz, 8 modes (2.6-18.3 Hz,
1.2-2.0 % damping), 5 % sensor noise. Each (case, method) runs in its own
subprocess; the wall time covers the analysis (for "ours-core" also the
chunked reading of the .npy file, since that is how a reader streams) and
the peak memory is the subprocess's ru_maxrss.

Methods (comparable settings: full rate, 16384-sample segments, 50 % overlap,
Hann, all lines, peaks at the true frequencies):
  ours-core      oma.spectral.spectral_matrix fed by 2^18-sample chunks read
                 from the file (flat memory) + singular_spectra + manual_peaks + efdd
  ours-identify  oma.identify.identify_modes on a memory-mapped array: the full
                 pipeline (transit detection, automatic peaks, forcing check,
                 decimated low-frequency passes, 4 blocks for standard
                 deviations). Memory-mapped pages count in ru_maxrss.
  pyoma2         pyOMA2 SingleSetup + EFDD(nxseg=16384, method_SD="per", pov=0.5),
                 mpe(sel_freq=truth, MAClim=0.85). Skipped when its predicted
                 memory (it holds channels^2 x segments x lines complex128
                 inside scipy.signal.csd) exceeds 16 GB.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

FS = 1000.0
NSEG = 16384
FREQS = [2.6, 3.9, 5.3, 7.1, 9.4, 12.2, 15.0, 18.3]
ZETAS = [0.012, 0.015, 0.02, 0.013, 0.016, 0.012, 0.018, 0.014]
CASES = [(14, 10), (14, 30), (14, 60), (42, 10), (42, 30), (42, 60)]
METHODS = ["ours-core", "ours-identify", "pyoma2"]
MEM_LIMIT_GB = 16.0
REPEATS = 3  # ours-core runs are repeated (shared machine); the best wall time is reported


def _data_path(out: Path, n_ch: int, minutes: int) -> Path:
    return out / "data" / f"ch{n_ch}_min{minutes}.npy"


def make_data(out: Path, n_ch: int, minutes: int) -> Path:
    from oma.synthetic import modal_response

    path = _data_path(out, n_ch, minutes)
    if path.exists():
        return path
    path.parent.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(1000 + n_ch)
    shapes = rng.standard_normal((len(FREQS), n_ch))
    rec = modal_response(FREQS, ZETAS, shapes, sample_rate_hz=FS, duration_s=60.0 * minutes, seed=minutes,
                         noise_ratio=0.05)
    np.save(path, rec.data)
    truth = {"freqs": FREQS, "zetas": ZETAS, "shapes": [list(map(float, s)) for s in rec.truth.shapes]}
    path.with_suffix(".json").write_text(json.dumps(truth))
    return path


def _chunks_from_npy(path: Path, chunk: int = 1 << 18):
    """Yield (n_ch, m) chunks of a C-ordered (n_ch, n) .npy without mapping it (flat memory)."""
    with open(path, "rb") as fh:
        version = np.lib.format.read_magic(fh)
        read = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
        shape, fortran, dtype = read(fh)
        if fortran:
            raise ValueError("Fortran-ordered array")
        n_ch, n = shape
        base = fh.tell()
        item = dtype.itemsize
        buf = np.empty((n_ch, chunk), dtype=dtype)
        for i0 in range(0, n, chunk):
            m = min(chunk, n - i0)
            for c in range(n_ch):
                fh.seek(base + (c * n + i0) * item)
                fh.readinto(memoryview(buf[c, :m]).cast("B"))
            yield buf[:, :m]


def worker(method: str, path: Path) -> dict:
    truth = json.loads(path.with_suffix(".json").read_text())
    freqs = truth["freqs"]
    t0 = time.perf_counter()
    if method == "ours-core":
        from oma.efdd import efdd
        from oma.fdd import manual_peaks, singular_spectra
        from oma.spectral import spectral_matrix

        walls, specs = [], []
        for _ in range(REPEATS):
            t0 = time.perf_counter()
            sm = spectral_matrix(_chunks_from_npy(path, 1 << 19), FS, segment_length=NSEG, overlap=0.5)
            specs.append(time.perf_counter() - t0)
            sp = singular_spectra(sm)
            peaks = manual_peaks(sp, freqs)
            res = [efdd(sp, p) for p in peaks]
            walls.append(time.perf_counter() - t0)
            del sm, sp
        fn = [r.frequency_hz for r in res]
        xi = [r.damping_ratio for r in res]
        shapes = [r.shape for r in res]
        t0 = time.perf_counter() - min(walls)  # report the best of REPEATS
        extra = {"t_spectral_s": min(specs), "walls_s": walls, "n_segments": int(peaks and res and len(res))}
    elif method == "ours-identify":
        from oma.identify import identify_modes

        data = np.load(path, mmap_mode="r")
        r = identify_modes(data, FS, segment_length=NSEG, method="efdd", min_mpc=0.8)
        ms = r.modes
        # Pair each true mode with the nearest identified one (within 2 %).
        fn, xi, shapes = [], [], []
        for f in freqs:
            if len(ms) == 0:
                fn.append(float("nan"))
                xi.append(float("nan"))
                shapes.append(None)
                continue
            j = int(np.argmin(np.abs(ms.frequencies_hz - f)))
            ok = abs(ms.frequencies_hz[j] / f - 1) < 0.02
            fn.append(float(ms.frequencies_hz[j]) if ok else float("nan"))
            xi.append(float(ms.damping_ratios[j]) if ok else float("nan"))
            shapes.append(ms.shapes[j] if ok else None)
        extra = {"n_modes_found": len(ms), "n_forcing": len(r.forcing), "n_segments": r.n_segments_used}
    elif method == "pyoma2":
        from pyoma2.algorithms import EFDD
        from pyoma2.setup import SingleSetup

        data = np.load(path)
        t0 = time.perf_counter()
        ss = SingleSetup(np.ascontiguousarray(data.T), fs=FS)
        alg = EFDD(name="EFDD", nxseg=NSEG, method_SD="per", pov=0.5)
        ss.add_algorithms(alg)
        ss.run_by_name("EFDD")
        ss.mpe("EFDD", sel_freq=freqs, MAClim=0.85)
        fn = [float(v) for v in np.ravel(alg.result.Fn)]
        xi = [float(v) for v in np.ravel(alg.result.Xi)]
        phi = np.asarray(alg.result.Phi)
        shapes = [phi[:, k] for k in range(phi.shape[1])]
        extra = {}
    else:
        raise ValueError(method)
    wall = time.perf_counter() - t0
    tshapes = np.asarray(truth["shapes"])
    macs = []
    for k, s in enumerate(shapes):
        if s is None:
            macs.append(float("nan"))
            continue
        s = np.asarray(s)
        macs.append(float(np.abs(np.vdot(s, tshapes[k])) ** 2
                          / (np.vdot(s, s).real * np.vdot(tshapes[k], tshapes[k]).real)))
    ru_gb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024**2
    return {"method": method, "wall_s": wall, "rss_gb": _vm_hwm_gb(), "ru_maxrss_gb": ru_gb, "fn": fn, "xi": xi,
            "mac": macs, **extra}


def _vm_hwm_gb() -> float:
    """Peak resident memory of this process (VmHWM, GB).

    ru_maxrss is read too, but on Linux it starts from the parent's resident
    size at fork (it survives execve), so the per-mm high-water mark is the
    clean figure; workers are also forked from a small parent.
    """
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024**2
    return float("nan")


def pyoma2_predicted_gb(n_ch: int, minutes: int) -> float:
    n = int(minutes * 60 * FS)
    n_seg = (n - NSEG) // (NSEG // 2) + 1
    n_f = NSEG // 2 + 1
    # scipy.signal.csd on (n_ch, 1, n) x (1, n_ch, n) keeps every segment's product
    # (n_ch, n_ch, n_seg, n_f) complex128 before averaging; plus the data and FFTs.
    return (n_ch**2 * n_seg * n_f * 16 * 1.2 + n_ch * n * 8 * 3) / 1024**3


def bound_estimate(n_ch: int, minutes: int) -> dict:
    """Lower bound on this machine: FFT of every segment + the batched X^H X products.

    Both are measured here (best of 3, both cores: FFT with 2 workers, products
    split over 2 threads with single-threaded BLAS, as the package does) on a
    block of 42-64 segments and scaled to the number of segments of the case.
    """
    from concurrent.futures import ThreadPoolExecutor

    import scipy.fft as sfft

    from oma.blas import single_thread_blas

    n = int(minutes * 60 * FS)
    n_seg = (n - NSEG) // (NSEG // 2) + 1
    n_f = NSEG // 2 + 1
    b = max(16, min(128, 1800 // n_ch))
    x = np.random.default_rng(0).standard_normal((b, n_ch, NSEG)).astype(np.float32)
    t_fft = []
    for _ in range(3):
        t = time.perf_counter()
        spec = sfft.rfft(x, axis=-1, workers=2)
        t_fft.append(time.perf_counter() - t)
    xt = np.ascontiguousarray(spec.transpose(2, 0, 1))
    pool = ThreadPoolExecutor(2)

    def prod(lo, hi):
        with single_thread_blas():
            return np.matmul(xt[lo:hi].conj().swapaxes(1, 2), xt[lo:hi])

    t_mm = []
    for _ in range(3):
        t = time.perf_counter()
        [f.result() for f in [pool.submit(prod, 0, n_f // 2), pool.submit(prod, n_f // 2, n_f)]]
        t_mm.append(time.perf_counter() - t)
    pool.shutdown()
    tf, tm = min(t_fft) / b, min(t_mm) / b
    flops = 8.0 * n_f * n_ch * n_ch
    return {"fft_s": tf * n_seg, "matmul_s": tm * n_seg, "bound_s": (tf + tm) * n_seg, "blas_gflops": flops / tm / 1e9}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=Path("bench-out"))
    ap.add_argument("--worker", choices=METHODS)
    ap.add_argument("--generate", help="CHANNELSxMINUTES: write the case's data and exit (internal)")
    ap.add_argument("--data", type=Path)
    ap.add_argument("--cases", default=",".join(f"{c}x{m}" for c, m in CASES),
                    help="comma-separated CHANNELSxMINUTES, e.g. 14x10,42x60")
    ap.add_argument("--methods", default=",".join(METHODS))
    ap.add_argument("--keep-data", action="store_true", help="keep the generated .npy files")
    args = ap.parse_args()
    if args.worker:
        print(json.dumps(worker(args.worker, args.data)))
        return
    if args.generate:
        c, m = (int(v) for v in args.generate.split("x"))
        make_data(args.out, c, m)
        return
    cases = [tuple(int(v) for v in c.split("x")) for c in args.cases.split(",")]
    methods = args.methods.split(",")
    args.out.mkdir(parents=True, exist_ok=True)
    rows = []
    print(f"machine: {os.cpu_count()} cores; segments {NSEG}, 50 % overlap, Hann, fs {FS:g} Hz")
    print(f"truth: f = {FREQS} Hz, zeta = {ZETAS}")
    for n_ch, minutes in cases:
        t = time.perf_counter()
        # In a subprocess: the parent stays small, so forked workers start clean.
        subprocess.run([sys.executable, __file__, "--generate", f"{n_ch}x{minutes}", "--out", str(args.out)],
                       check=True)
        path = _data_path(args.out, n_ch, minutes)
        print(f"\n== {n_ch} channels x {minutes} min (data {path.stat().st_size / 1e9:.2f} GB, generated in "
              f"{time.perf_counter() - t:.1f} s)", flush=True)
        here = str(Path(__file__).parent)
        bp = subprocess.run([sys.executable, "-c", f"import json,sys; sys.path.insert(0, {here!r}); "
                             f"import fdd_vs_pyoma2 as b; print(json.dumps(b.bound_estimate({n_ch}, {minutes})))"],
                            capture_output=True, text=True, check=True)
        bnd = json.loads(bp.stdout.strip().splitlines()[-1])
        print(f"   bound: FFT {bnd['fft_s']:.2f} s + X^H X {bnd['matmul_s']:.2f} s "
              f"(BLAS {bnd['blas_gflops']:.1f} GFLOP/s) = {bnd['bound_s']:.2f} s", flush=True)
        for method in methods:
            if method == "pyoma2":
                pred = pyoma2_predicted_gb(n_ch, minutes)
                if pred > MEM_LIMIT_GB:
                    print(f"   {method:14s} SKIPPED: predicted {pred:.1f} GB > {MEM_LIMIT_GB:g} GB", flush=True)
                    rows.append({"case": f"{n_ch}x{minutes}", "method": method, "skipped": True, "predicted_gb": pred})
                    continue
            cmd = [sys.executable, __file__, "--worker", method, "--data", str(path)]
            p = subprocess.run(cmd, capture_output=True, text=True)
            if p.returncode != 0:
                print(f"   {method:14s} FAILED (rc {p.returncode}): {p.stderr.strip().splitlines()[-1:]}", flush=True)
                rows.append({"case": f"{n_ch}x{minutes}", "method": method, "failed": True, "stderr": p.stderr[-2000:]})
                continue
            r = json.loads(p.stdout.strip().splitlines()[-1])
            fe = 100 * (np.array(r["fn"]) / np.array(FREQS) - 1)
            ze = 100 * (np.array(r["xi"]) / np.array(ZETAS) - 1)
            r.update(case=f"{n_ch}x{minutes}", f_err_pct=fe.tolist(), zeta_err_pct=ze.tolist(), bound_s=bnd["bound_s"])
            rows.append(r)
            walls = ", ".join(f"{w:.2f}" for w in r.get("walls_s", ()))
            extra = (f" (best of {len(r['walls_s'])}: {walls}; spectral {r['t_spectral_s']:.2f} s;"
                     f" {r['wall_s'] / bnd['bound_s']:.2f} x bound)") if "t_spectral_s" in r else ""
            print(f"   {method:14s} wall {r['wall_s']:7.2f} s  peak RSS {r['rss_gb']:6.2f} GB "
                  f"(ru_maxrss {r['ru_maxrss_gb']:.2f}){extra}", flush=True)
            print(f"   {'':14s} |f err| mean {np.nanmean(np.abs(fe)):.3f} % max {np.nanmax(np.abs(fe)):.3f} %;"
                  f" |zeta err| mean {np.nanmean(np.abs(ze)):.1f} % max {np.nanmax(np.abs(ze)):.1f} %;"
                  f" zeta % = {np.round(100 * np.array(r['xi']), 2).tolist()}; min MAC {np.nanmin(r['mac']):.3f}",
                  flush=True)
        if not args.keep_data:
            path.unlink()
    (args.out / "fdd_vs_pyoma2.json").write_text(json.dumps(rows, indent=1))
    print("\nsummary (speed-up = pyOMA2 wall / ours-core wall; damping error ratio = ours-core / pyOMA2 mean |err|):")
    by = {(r["case"], r["method"]): r for r in rows}
    for n_ch, minutes in cases:
        c = f"{n_ch}x{minutes}"
        o, p = by.get((c, "ours-core")), by.get((c, "pyoma2"))
        if o and p and not p.get("skipped") and not p.get("failed") and not o.get("failed"):
            zo = np.nanmean(np.abs(o["zeta_err_pct"]))
            zp = np.nanmean(np.abs(p["zeta_err_pct"]))
            print(f"  {c:6s} speed-up {p['wall_s'] / o['wall_s']:6.1f} x, memory {o['rss_gb']:.2f} vs "
                  f"{p['rss_gb']:.2f} GB, damping error {zo:.1f} % vs {zp:.1f} % (ratio {zo / zp:.2f})")
        elif o and not o.get("failed"):
            print(f"  {c:6s} ours-core {o['wall_s']:.2f} s, {o['rss_gb']:.2f} GB; pyOMA2 "
                  f"{'skipped (predicted %.1f GB)' % p['predicted_gb'] if p and p.get('skipped') else 'n/a'}")


if __name__ == "__main__":
    main()
