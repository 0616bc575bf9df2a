"""Reading IMU logger SD-card dumps: decoding, fault reports, clock alignment and orientation.

Main entry points: :func:`read_dump` -> :class:`Dump` (``.channels()`` for the
analysis: lazy :class:`LazyArray` views on long records, decoded block by block),
:func:`load_manifest`, the writer :func:`write_card` / :func:`write_dump`, and
:func:`sensors.ingest.ingest_dump` (Parquet + report).  Memory does not grow with the
record length: see ``sensors/README.md``.
"""

from sensors.alignment import Alignment, DriftEstimate, estimate_drift, estimate_drift_spectral
from sensors.dump import ChannelInfo, Dump, MultiChannel, read_dump
from sensors.faults import FAULT_KINDS, CardFormatError, DumpError, DumpWarning, Fault, ManifestError
from sensors.lazy import LazyArray
from sensors.manifest import (
    Acquisition,
    Campaign,
    Scales,
    SensorPlacement,
    load_manifest,
    manifest_text,
    paper_layout,
    parse_manifest,
    write_manifest,
)
from sensors.orientation import Orientation, estimate_orientation, nominal_rotation
from sensors.reader import Recording, read_card
from sensors.writer import CardLayout, CardSpec, write_card, write_card_counts, write_dump

__all__ = [
    "Acquisition", "Alignment", "Campaign", "CardFormatError", "CardLayout", "CardSpec", "ChannelInfo", "DriftEstimate",
    "Dump", "DumpError", "DumpWarning", "FAULT_KINDS", "Fault", "LazyArray", "ManifestError", "MultiChannel", "Orientation",
    "Recording", "Scales", "SensorPlacement", "estimate_drift", "estimate_drift_spectral", "estimate_orientation", "load_manifest",
    "manifest_text", "nominal_rotation", "paper_layout", "parse_manifest", "read_card", "read_dump", "write_card",
    "write_card_counts", "write_dump", "write_manifest",
]
