"""Benchmark of model/: eigenanalysis and transit simulation times.

Run: ``python benchmarks/model.py`` (from the repo root, venv active).
Targets (issue #4): eigenanalysis < 50 ms, one transit at 1 kHz output < 2 s.
"""

from __future__ import annotations

import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

# this file is called model.py: keep its folder off the path so ``import model`` finds the package
_here = Path(__file__).resolve().parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != _here]


def _best(fn, repeat: int) -> tuple[float, float]:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times), statistics.median(times)


def main() -> int:
    from model import ModelParameters, compute_modes
    from model.ambient import simulate_ambient
    from model.transit import paper_comparison, simulate_transits

    compute_modes()  # imports, caches
    rng = np.random.default_rng(0)
    # a fresh parameter set each time: full build (mesh, beam basis, M, K, C, eigh)
    eig_best, eig_med = _best(lambda: compute_modes(ModelParameters(K_contact=0.1 + 0.01 * rng.random(),
                                                                    beam_tip_mass=0.6 + rng.random())), 20)
    fs = 1000.0 * 0.01157  # 1 kHz with t_c = 0.01157 s
    tr_best, tr_med = _best(lambda: simulate_transits(sample_rate=fs, tail=0.0), 3)
    r = simulate_transits(sample_rate=fs, tail=100.0)
    ten_best, _ = _best(lambda: simulate_transits(n_cabins=10, sample_rate=fs, tail=100.0), 1)
    locs = [(f"S{i:02d}", (f"P{i}", f"A{(i + 1) // 2}"), 0.5) for i in range(1, 7)]
    amb_best, _ = _best(lambda: simulate_ambient(None, locs, n_samples=600_000, sample_rate=fs), 1)
    out = {
        "eigenanalysis_ms": {"best": 1e3 * eig_best, "median": 1e3 * eig_med, "target": 50},
        "one_transit_1kHz_s": {"best": tr_best, "median": tr_med, "target": 2.0,
                               "samples": int(round(r.transits[0][1] * fs))},
        "ten_cabins_1kHz_s": ten_best,
        "ambient_600k_samples_6_sensors_s": amb_best,
        "paper_comparison": {k: {"ours": v[0], "paper": v[1]} for k, v in paper_comparison(r).items()},
    }
    print(json.dumps(out, indent=2))
    ok = eig_best * 1e3 < 50 and tr_best < 2.0
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
