"""Operational modal analysis on plain arrays: spectra, FDD, peaks, damping, MAC, forcing lines.

Modules
-------
spectral   streamed Welch cross spectral-density matrix (:func:`spectral_matrix`)
fdd        singular spectra, automatic / manual peak picking
efdd       EFDD damping and frequency of a peak
ssi        covariance-driven SSI: masked streamed correlations, stabilisation, pole matching
identify   :func:`identify_modes`, one call from a record to modes + forcing + transits
logdec     logarithmic decrement of free decays
forcing    speed-explained lines, harmonic statistics, multi-speed comparison
transits   cabin-transit detection
synthetic  exact synthetic records with known truth
modes      Mode, ModeSet, MAC, pairing of two mode sets

oma never imports sensors/: it works on numpy arrays and a sample rate.
"""

from .efdd import EfddResult  # the function stays oma.efdd.efdd (the name would shadow the module)
from .fdd import Peak, SingularSpectra, manual_peaks, pick_peaks, singular_spectra
from .forcing import ForcingLine, compare_speeds
from .identify import IdentificationResult, identify_modes
from .logdec import LogDecrementResult, log_decrement
from .modes import Mode, ModePair, ModeSet, compare_modes, mac, mac_matrix, modal_phase_collinearity, normalise_shape
from .spectral import SpectralMatrix, spectral_matrix
from .ssi import CorrelationMatrices, SsiEstimate, SsiPoles, correlation_matrices, match_poles, pole_clusters, ssi_cov
from .transits import detect_transits

__all__ = [
    "EfddResult", "Peak", "SingularSpectra", "manual_peaks", "pick_peaks", "singular_spectra",
    "ForcingLine", "compare_speeds", "IdentificationResult", "identify_modes", "LogDecrementResult",
    "log_decrement", "Mode", "ModePair", "ModeSet", "compare_modes", "mac", "mac_matrix",
    "modal_phase_collinearity", "normalise_shape", "SpectralMatrix", "spectral_matrix", "detect_transits",
    "CorrelationMatrices", "SsiEstimate", "SsiPoles", "correlation_matrices", "match_poles", "pole_clusters",
    "ssi_cov",
]
