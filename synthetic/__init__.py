"""Generated data with known truth: SD-card dumps made from the model, for tests, benchmarks and ``sample_data/``.

Not part of the analysis a user runs: it imports :mod:`model`, :mod:`oma`
and :mod:`sensors` to make data, and nothing of the analysis imports it.

- :func:`synthetic.dump.make_synthetic_dump` writes a dump (cards and
  ``campaign.toml``) and returns its :class:`~synthetic.dump.SyntheticDumpTruth`.
"""

from synthetic.dump import (
    TABLE3_DAMPING,
    TRUE_CONTACT_FACTORS,
    SyntheticDumpSettings,
    SyntheticDumpTruth,
    make_synthetic_dump,
    sensor_locations,
)

__all__ = ["TABLE3_DAMPING", "TRUE_CONTACT_FACTORS", "SyntheticDumpSettings", "SyntheticDumpTruth",
           "make_synthetic_dump", "sensor_locations"]
