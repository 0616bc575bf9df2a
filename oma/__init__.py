"""Operational modal analysis on plain arrays: spectra, FDD, peaks, damping, MAC, forcing lines."""
