"""classify_peak: the four rules that set a picked peak apart as forcing, and when none applies."""

from types import SimpleNamespace

import numpy as np
import pytest

from oma.identify import PeakEvidence, classify_peak


def _ev(sk=0.0, line=None, kept=False, manual=False, f=10.0, df=0.06):
    return PeakEvidence(f, df, sk, line, harmonic_threshold=-0.5, transits_kept=kept, manual=manual)


ROLLER = (4.80, "roller_spacing", 1.0)
WIRE = (51.3, "wire_pitch", 1.0)


@pytest.mark.parametrize("ev, efdd, source, words", [
    (_ev(sk=-0.3, line=WIRE), None, "wire_pitch", "x V/L = 51.3000 Hz"),                    # 2: speed line, sinusoidal
    (_ev(sk=np.nan, line=WIRE), None, "wire_pitch", "spectral kurtosis nan"),               # 2: statistics unknown
    (_ev(sk=-0.8), None, "harmonic", "< -0.50 (sinusoidal)"),                               # 3: kurtosis
    (_ev(), SimpleNamespace(ok=True, damping_ratio=1e-4), "harmonic", "EFDD damping 0.010 % below 0.030 %"),  # 4
    (_ev(sk=0.0, line=ROLLER), SimpleNamespace(ok=True, damping_ratio=1e-4), "roller_spacing", "narrower"),  # 4
    (_ev(sk=-0.4), SimpleNamespace(ok=False, damping_ratio=np.nan), "harmonic", "no SDOF decay"),          # 5
])
def test_each_rule_makes_a_forcing_line(ev, efdd, source, words):
    v = classify_peak(ev, efdd)
    assert v.forcing and v.source == source and words in v.reason
    line = v.forcing_line(ev)
    assert line.frequency_hz == ev.frequency_hz and line.source == source and line.evidence == v.reason


@pytest.mark.parametrize("ev, efdd", [
    (_ev(sk=0.1, line=WIRE), None),                                  # on a speed line but random statistics
    (_ev(sk=0.1, line=ROLLER, kept=False), None),                    # the comb is left out with the transits
    # with the transits kept a mode may sit under the comb: the comb is listed apart (identify_modes)
    (_ev(sk=0.1, line=ROLLER, kept=True), None),
    (_ev(sk=-0.4), None),                                            # above the harmonic threshold
    (_ev(), SimpleNamespace(ok=True, damping_ratio=0.03)),           # a damped resonance
    (_ev(sk=-0.2), SimpleNamespace(ok=False, damping_ratio=np.nan)),  # no decay, but random: noise, not forcing
    (_ev(sk=-0.9, line=WIRE, manual=True), SimpleNamespace(ok=True, damping_ratio=1e-5)),  # asked for
])
def test_otherwise_a_mode(ev, efdd):
    v = classify_peak(ev, efdd)
    assert v.verdict == "mode" and not v.forcing and v.reason == ""
