"""Fault reports, warnings and the error hierarchy of dump reading."""

from __future__ import annotations

from collections import Counter
from dataclasses import asdict, dataclass
from typing import Iterable, Optional

FAULT_KINDS: tuple[str, ...] = (
    "truncated",
    "unwritten",
    "bad_crc",
    "gap",
    "saturation",
    "bad_header",
    "sensor_id_mismatch",
    "beacon_mismatch",
    "file_sequence",
)


@dataclass(frozen=True)
class Fault:
    """One deviation from the card format, located precisely.

    Attributes
    ----------
    sensor : int
        Sensor id the card's data are kept under: its folder's, or its headers' for cards copied into one
        another's folders (:func:`sensors.dump.swapped_cards`).
    file : str
        Path of the file relative to the dump, POSIX style (e.g. ``"S03/LOG00001.BIN"``);
        for a missing file, the name it should have had.
    offset : int or None
        Byte offset in ``file`` where the fault starts (None if not applicable).
    kind : str
        One of :data:`FAULT_KINDS`.
    first_sample, last_sample : int or None
        Inclusive range of the sample indices concerned (the card's own sample
        index); None where not known or not applicable.
    message : str
        Human-readable description.
    """

    sensor: int
    file: str
    offset: Optional[int]
    kind: str
    first_sample: Optional[int]
    last_sample: Optional[int]
    message: str

    def __post_init__(self) -> None:
        if self.kind not in FAULT_KINDS:
            raise ValueError(f"unknown fault kind {self.kind!r}; expected one of {FAULT_KINDS}")
        if self.offset is not None and self.offset < 0:
            raise ValueError(f"negative byte offset {self.offset}")
        if (self.first_sample is None) != (self.last_sample is None):
            raise ValueError("first_sample and last_sample must both be set or both be None")
        if self.first_sample is not None and self.last_sample is not None and self.last_sample < self.first_sample:
            raise ValueError(f"empty sample range {self.first_sample}..{self.last_sample}")

    def to_dict(self) -> dict:
        """Plain dict (JSON-serialisable), keys as the attributes."""
        return asdict(self)

    def __str__(self) -> str:
        where = f"{self.file}" + (f" @ byte {self.offset}" if self.offset is not None else "")
        rng = f", samples {self.first_sample}..{self.last_sample}" if self.first_sample is not None else ""
        return f"[{self.kind}] S{self.sensor:02d} {where}{rng}: {self.message}"


def summarize_faults(faults: Iterable[Fault], limit: int = 10) -> str:
    """One-paragraph summary: counts per kind, then the first ``limit`` faults."""
    faults = list(faults)
    counts = Counter(f.kind for f in faults)
    head = ", ".join(f"{k}: {counts[k]}" for k in FAULT_KINDS if counts[k])
    lines = [f"{len(faults)} fault(s) ({head})"]
    lines += [f"  {f}" for f in faults[:limit]]
    if len(faults) > limit:
        lines.append(f"  ... and {len(faults) - limit} more (see Dump.faults)")
    return "\n".join(lines)


class DumpWarning(UserWarning):
    """A dump was read, but with faults (the summary is the message)."""


class DumpError(Exception):
    """A dump (or one of its parts) cannot be read at all."""


class CardFormatError(DumpError):
    """No usable data: the message names the file and the reason."""


class ManifestError(DumpError):
    """``campaign.toml`` is missing or invalid.

    Attributes
    ----------
    path : str
        The manifest file.
    key : str or None
        Dotted key, e.g. ``"sensor[3].axis_normal"``.
    line : int or None
        1-based line of the key in the file, where it could be found.
    """

    def __init__(self, path: str, key: Optional[str], line: Optional[int], reason: str):
        self.path = str(path)
        self.key = key
        self.line = line
        self.reason = reason
        where = self.path + (f":{line}" if line else "")
        keytxt = f" key {key!r}:" if key else ""
        super().__init__(f"{where}:{keytxt} {reason}")
