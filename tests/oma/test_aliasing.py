"""Decimation cannot alias: a forcing line above the new Nyquist frequency never comes back as a mode.

The case of issue #9: after SSI's decimation 1000 -> 83.33 Hz, the cable's 51.3 Hz wire-pitch line, about
100x the ambient level, folded to 32.04 Hz and was reported as a battery mode with 0.05 % damping.
"""

import numpy as np
import pytest
from scipy import signal

from oma.identify import identify_modes
from oma.spectral import ANTI_ALIAS_STOPBAND_DB, _Decimator, anti_alias_sos
from oma.synthetic import ROLLER_BATTERY_DAMPING, ROLLER_BATTERY_FREQUENCIES_HZ, ROLLER_BATTERY_SHAPES, modal_response

FS = 1000.0
WIRE_HZ = 51.282  # 5 m/s over the wire pitch 0.0975 m


@pytest.mark.parametrize("q", [2, 4, 12, 16, 48])
def test_everything_that_would_fold_into_the_pass_band_is_stopped(q):
    sos = anti_alias_sos(q)
    fs2 = FS / q
    f = np.linspace(fs2 - 0.4 * fs2, FS / 2, 4000)
    _, h = signal.sosfreqz(sos, worN=f, fs=FS)
    assert 20 * np.log10(np.max(np.abs(h))) < -(ANTI_ALIAS_STOPBAND_DB - 1)
    _, hp = signal.sosfreqz(sos, worN=np.linspace(0, 0.4 * fs2, 200), fs=FS)
    assert np.max(np.abs(20 * np.log10(np.abs(hp)))) < 0.06  # pass band ripple


def test_the_wire_line_folds_below_float_noise():
    """Measured: a unit 51.28 Hz sinusoid leaves 3e-7 RMS at 83.33 Hz (-130 dB); the old Chebyshev I left 44 dB."""
    t = np.arange(int(60 * FS)) / FS
    x = np.sin(2 * np.pi * WIRE_HZ * t)[None, :]
    dec = _Decimator(12, 1)
    y, _ = dec(x, np.zeros(x.shape[1], bool))
    tail = y[0, 2000:]  # past the filter's start-up
    assert np.sqrt(np.mean(tail**2)) < 10 ** (-(ANTI_ALIAS_STOPBAND_DB - 6) / 20)


def _with_wire_line(amplitude_over_rms: float = 100.0):
    rec = modal_response(ROLLER_BATTERY_FREQUENCIES_HZ, ROLLER_BATTERY_DAMPING, ROLLER_BATTERY_SHAPES,
                         duration_s=300, noise_ratio=0.05, seed=21)
    rms = float(np.sqrt(np.mean(rec.data**2)))
    shape = np.random.default_rng(3).standard_normal(rec.data.shape[0])
    t = np.arange(rec.data.shape[1]) / FS
    line = (amplitude_over_rms * rms * shape / np.max(np.abs(shape)))[:, None] * np.sin(2 * np.pi * WIRE_HZ * t)
    return rec.data + line


def test_no_ssi_pole_column_where_the_line_folds():
    """With the Chebyshev I filter a 36-order column at 32.05 Hz, 0.01 % damped, stood in the band (measured)."""
    from oma.ssi import correlation_matrices, pole_clusters, ssi_cov

    corr = correlation_matrices(_with_wire_line(), FS, max_lag=66, decimate=12)
    columns = pole_clusters(ssi_cov(corr, block_rows=33), band=(2.0, 38.9))
    assert not [c for c in columns if abs(c.frequency_hz - (FS / 12 - WIRE_HZ)) < 0.5]
    assert len([c for c in columns if c.damping_ratio > 0.01]) >= 7  # the modes stay


def test_a_dominant_wire_line_is_not_a_mode():
    """Eight battery modes plus the wire-pitch line at 100x the ambient RMS: the line is forcing, nothing at 32 Hz."""
    data = _with_wire_line()
    res = identify_modes(data, FS, band=(2.0, 60.0), exclude_transits=False, segment_length=4096,
                         method="ssi-cov", ssi_band=(2.0, 38.9), cable_speed_m_s=5.0, wire_pitch_m=0.0975)
    folded = FS / 12 - WIRE_HZ
    assert not [m for m in res.modes if abs(m.frequency_hz - folded) < 1.0], res.modes.frequencies_hz
    assert not [m for m in res.modes if abs(m.frequency_hz - WIRE_HZ) < 1.0]
    assert any(abs(fl.frequency_hz - WIRE_HZ) < 0.2 for fl in res.forcing)
    assert all(m.damping_ratio > 0.01 for m in res.modes)
    # eight modes, nothing spurious (a 32.8 Hz bump of the floor, "6 %", no SSI pole, was reported before)
    assert len(res.modes) == 8
    assert np.max(np.abs(res.modes.frequencies_hz / np.array(ROLLER_BATTERY_FREQUENCIES_HZ) - 1)) < 0.01
