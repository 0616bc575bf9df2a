"""Transits found by the cabin period when they barely stand out of the ambient (issue #9).

The level detector needs a transit several times the ambient level; on records where a transit raised
the 2 s window RMS only 1.3-1.7 times it found none, although the manifest says a cabin passes every
20.4 s, and the roller-passage comb leaked into the spectra.
"""

import numpy as np
import pytest

from oma.synthetic import ROLLER_BATTERY_DAMPING, ROLLER_BATTERY_FREQUENCIES_HZ, ROLLER_BATTERY_SHAPES, modal_response
from oma.transits import detect_transits, find_transits, window_levels

FS = 1000.0
PERIOD_S = 20.4
CROSSING_S = 2.34
#: onsets: every 20.4 s with a 0.25 s timing jitter (the cabins of a detachable line)
STARTS = [3.0 + PERIOD_S * k + np.random.default_rng(k).normal(scale=0.25) for k in range(14)]


def _record(gain: float, seed: int = 8):
    transits = [(s, CROSSING_S, gain) for s in STARTS] if gain else []
    return modal_response(ROLLER_BATTERY_FREQUENCIES_HZ, ROLLER_BATTERY_DAMPING, ROLLER_BATTERY_SHAPES,
                          duration_s=300, noise_ratio=0.05, seed=seed, transits=transits)


def test_weak_transits_are_found_by_the_period():
    rec = _record(1.6)
    levels = window_levels(rec.data, FS, 2.0)
    ratio = np.max(levels / np.median(levels, axis=1)[:, None], axis=0)
    # the 2 s windows holding an onset: measured 1.41-2.28 times the ambient (median 1.54)
    assert np.median(ratio[[int((s + 1) // 2) for s in STARTS]]) < 1.7
    assert detect_transits(rec.data, FS, window_s=0.5, margin_s=0.5, post_margin_s=2.0) == []
    res = find_transits(rec.data, FS, period_s=PERIOD_S, crossing_s=CROSSING_S)
    assert res.found >= len(STARTS) - 1  # measured: all 14 (the 15th slot of the train is empty)
    assert res.expected == 15
    assert res.period_s == pytest.approx(PERIOD_S, rel=0.005)
    for s in STARTS:
        # measured: every onset within 0.11 s
        assert min(abs(e / FS - s) for e in res.entries) < 0.3
        # and each crossing is inside an interval left out
        assert any(a <= s * FS and (s + CROSSING_S) * FS <= b for a, b in res.intervals)


def test_no_train_where_there_are_no_transits():
    res = find_transits(_record(0.0).data, FS, period_s=PERIOD_S, crossing_s=CROSSING_S)
    assert res.entries == () and res.intervals == ()
    assert res.train_snr < 2.0  # measured 1.1, against 12.7 with the weak transits
    assert "no train" in res.note


def test_a_cable_slower_than_the_manifest_says():
    """The manifest's speed 2 % off: the train's period is found within the search range."""
    res = find_transits(_record(1.6).data, FS, period_s=PERIOD_S * 1.02, crossing_s=CROSSING_S)
    assert res.found >= len(STARTS) - 1
    assert res.period_s == pytest.approx(PERIOD_S, rel=0.005)


def test_without_a_period_only_the_level_detector_runs():
    rec = _record(30.0)
    res = find_transits(rec.data, FS)
    assert res.expected == 0 and res.entries == ()
    assert len(res.intervals) == len(STARTS) == res.level_events


def test_column_nanmedian_gives_numpys_numbers():
    """The period search's median over the periods: np.nanmedian's values exactly (both its paths: < and >= 600
    rows), NaN where a column has no value."""
    import warnings

    from oma.transits import column_nanmedian

    rng = np.random.default_rng(1)
    for n, m, p_nan in ((5, 7, 0.0), (50, 30, 0.3), (51, 30, 0.05), (700, 12, 0.2), (4, 9, 0.9)):
        x = np.round(rng.standard_normal((n, m)) * 3, 1)  # ties too
        x[rng.random((n, m)) < p_nan] = np.nan
        x[:, 0] = np.nan
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            want = np.nanmedian(x, axis=0)
        np.testing.assert_array_equal(column_nanmedian(x), want)


@pytest.mark.parametrize("period_factor", [1.0, 1.02])
def test_the_staged_period_search_finds_the_same_train(monkeypatch, period_factor):
    """Records longer than PERIOD_SEARCH_S are searched in stages (the whole range on a first part, then
    around the best on parts four times longer): on 300 s staged from 60 s (60, 240, 300 s), the same train
    as the search at once, the manifest's speed right or 2 % off."""
    import oma.transits as tr

    rec = _record(1.6)
    whole = find_transits(rec.data, FS, period_s=PERIOD_S * period_factor, crossing_s=CROSSING_S)
    monkeypatch.setattr(tr, "PERIOD_SEARCH_S", 60.0)
    staged = find_transits(rec.data, FS, period_s=PERIOD_S * period_factor, crossing_s=CROSSING_S)
    assert staged.found == whole.found >= len(STARTS) - 1
    assert staged.period_s == pytest.approx(whole.period_s, rel=1e-3)
    assert len(staged.entries) == len(whole.entries)
    assert max(abs(a - b) for a, b in zip(staged.entries, whole.entries)) <= 100  # samples: one window


def test_the_second_train_search_reads_the_record_once_less(monkeypatch):
    """find_cabin_transits computes the band-passed levels of the period search once for both trains: the
    same search as without the sharing, one pass over the record fewer."""
    import oma.transits as tr

    fs, n = 200.0, 200 * 240
    rng = np.random.default_rng(3)
    x = rng.normal(0, 0.01, (3, n))
    for t0 in np.arange(5.0, 235.0, 12.0):  # a train every 12 s, 1.5 s crossings
        a = int(t0 * fs)
        x[:, a:a + 300] += rng.normal(0, 0.2, (3, 300))
    calls = []
    real = tr.window_levels
    monkeypatch.setattr(tr, "window_levels", lambda *a, **k: calls.append(a[2]) or real(*a, **k))
    shared = tr.find_cabin_transits(x, fs, period_s=12.0, crossing_s=1.5, band_hz=(2.0, 40.0))
    n_shared = len(calls)
    calls.clear()
    monkeypatch.setattr(tr, "_shared_window_levels", lambda x, fs, w, b: tr.window_levels(x, fs, w, b))
    alone = tr.find_cabin_transits(x, fs, period_s=12.0, crossing_s=1.5, band_hz=(2.0, 40.0))
    assert shared == alone and shared.found >= 15
    assert n_shared == len(calls) - 1


def _period_scan_one_by_one(Z, window_s, P_lo, P_hi, T_use, period_s):
    """The period scan as it was written before its candidates were batched: one period at a time."""
    from oma.transits import column_nanmedian

    best = (-np.inf, float(period_s), 0.0)
    n_use = min(Z.size, int(round(T_use / window_s)))
    step = window_s / (2.0 * max(T_use / period_s, 1.0))
    for P in np.arange(P_lo, P_hi + step, step):
        nj = int(T_use // P)
        if nj < 2:
            continue
        phases = np.arange(0.0, P, window_s)
        idx = np.round((phases[None, :] + P * np.arange(nj)[:, None]) / window_s).astype(int)
        vals = np.where(idx < n_use, Z[np.minimum(idx, n_use - 1)], np.nan)
        F = column_nanmedian(vals)
        if not np.isfinite(F).any():
            continue
        b = int(np.nanargmax(F))
        if F[b] > best[0]:
            best = (float(F[b]), float(P), float(phases[b]))
    return best


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_batched_period_scan_gives_the_one_by_one_numbers(seed):
    """Every candidate's medians the same to the bit, so the same (value, period, phase), ties included."""
    import warnings

    from oma.transits import _period_scan

    rng = np.random.default_rng(seed)
    n = int(rng.integers(1500, 4000))
    Z = rng.standard_normal(n)
    Z[rng.random(n) < 0.05] = np.nan  # windows with missing data
    Z[rng.integers(0, n, 20)] = 3.0  # equal values: ties between phases and periods
    cases = [(0.1, 19.0, 21.5, n * 0.1, 20.4), (0.1, 19.0, 21.5, 0.5 * n * 0.1, 20.4),
             (0.2, 8.0, 30.0, n * 0.2, 12.0), (0.1, 60.0, 80.0, 150.0, 70.0),  # a train of 2 or fewer
             (0.1, 19.0, 21.5, 2.0 * n * 0.1, 20.4)]  # longer than the record: missing ends
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        for case in cases:
            assert _period_scan(Z, *case) == _period_scan_one_by_one(Z, *case), case
        assert _period_scan(np.full(n, np.nan), *cases[0]) == (-np.inf, 20.4, 0.0)
