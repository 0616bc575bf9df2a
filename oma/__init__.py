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
blas       one BLAS thread for a block (threadpoolctl)
masks      runs of True in a boolean mask

oma never imports sensors/: it works on numpy arrays and a sample rate.
"""

from oma.efdd import EfddResult  # the function stays oma.efdd.efdd (the name would shadow the module)
from oma.fdd import Peak, SingularSpectra, manual_peaks, pick_peaks, singular_spectra
from oma.forcing import ForcingLine, compare_speeds
from oma.identify import IdentificationResult, identify_modes
from oma.logdec import LogDecrementResult, log_decrement
from oma.modes import Mode, ModePair, ModeSet, compare_modes, mac, mac_matrix, modal_phase_collinearity, normalise_shape
from oma.spectral import SpectralMatrix, spectral_matrix
from oma.ssi import CorrelationMatrices, SsiEstimate, SsiPoles, correlation_matrices, match_poles, pole_clusters, ssi_cov
from oma.transits import detect_transits

__all__ = [
    "EfddResult", "Peak", "SingularSpectra", "manual_peaks", "pick_peaks", "singular_spectra",
    "ForcingLine", "compare_speeds", "IdentificationResult", "identify_modes", "LogDecrementResult",
    "log_decrement", "Mode", "ModePair", "ModeSet", "compare_modes", "mac", "mac_matrix",
    "modal_phase_collinearity", "normalise_shape", "SpectralMatrix", "spectral_matrix", "detect_transits",
    "CorrelationMatrices", "SsiEstimate", "SsiPoles", "correlation_matrices", "match_poles", "pole_clusters",
    "ssi_cov",
]
