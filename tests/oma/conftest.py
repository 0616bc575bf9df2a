"""Shared synthetic records for the oma tests (known truth, 1 kHz, sensor noise, forcing lines)."""

import numpy as np
import pytest

from oma.identify import identify_modes
from oma.synthetic import modal_response

FS = 1000.0
#: Truth of the standard record: a 2 %-close pair at 10.0 / 10.2 Hz with distinct shapes.
FREQS = [1.5, 3.2, 7.5, 10.0, 10.2, 14.0]
ZETAS = [0.010, 0.020, 0.015, 0.012, 0.015, 0.010]
HARMONICS_HZ = [5.0, 12.0]


def standard_shapes(n_ch: int = 8, seed: int = 11) -> np.ndarray:
    rng = np.random.default_rng(seed)
    phi = rng.standard_normal((len(FREQS), n_ch))
    # The close pair gets orthogonal shapes ("distinct shapes").
    q, _ = np.linalg.qr(rng.standard_normal((n_ch, 2)))
    phi[3], phi[4] = q[:, 0] * 2, q[:, 1] * 2
    return phi


@pytest.fixture(scope="session")
def standard_record():
    """20 minutes, 8 channels, 6 modes, 2 harmonic lines, 5 % sensor noise."""
    return modal_response(
        FREQS, ZETAS, standard_shapes(), sample_rate_hz=FS, duration_s=1200.0, seed=5,
        harmonics=[(HARMONICS_HZ[0], 0.3), (HARMONICS_HZ[1], 0.25)], noise_ratio=0.05,
    )


@pytest.fixture(scope="session")
def standard_result(standard_record):
    return identify_modes(standard_record.data, FS, channel_names=standard_record.channel_names, method="efdd",
                          min_mpc=0.8)
