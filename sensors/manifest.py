"""``campaign.toml`` (docs/campaign-manifest.md): strict reading and writing.

Every error is a :class:`~sensors.faults.ManifestError` naming the key (dotted,
e.g. ``sensor[2].axis_normal``, 0-based index in file order) and, where it can
be found by scanning the text, the 1-based line (``tomllib`` gives no lines).
"""

from __future__ import annotations

import dataclasses
import math
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Optional, Sequence

from sensors.faults import ManifestError

MANIFEST_VERSION = 1
KINDS = ("operational", "free-oscillation")
DIRECTIONS = ("uphill", "downhill")
BODIES = ("battery", "tower", "cabin")
AXES = ("+x", "-x", "+y", "-y", "+z", "-z")
POINTS: dict[str, tuple[str, ...]] = {
    "battery": tuple(f"P{i}" for i in range(1, 9)) + ("A1", "A2", "A3", "A4", "B1", "B2", "C"),
    "tower": ("TOWER",),
    "cabin": ("T", "HANGER_TOP", "HANGER_BOTTOM", "G"),
}
MAX_SENSOR_ID = 14


@dataclass(frozen=True)
class Acquisition:
    """``[acquisition]``: what was measured."""

    name: str
    kind: str
    direction: str
    cable_speed_m_s: Optional[float] = None
    cabin_spacing_m: Optional[float] = None

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"kind must be one of {KINDS}, got {self.kind!r}")
        if self.direction not in DIRECTIONS:
            raise ValueError(f"direction must be one of {DIRECTIONS}, got {self.direction!r}")


@dataclass(frozen=True)
class Scales:
    """``[scales]``: the model's units, L_b in m and t_c in s."""

    length_m: float
    time_s: float

    def __post_init__(self) -> None:
        if not (self.length_m > 0 and self.time_s > 0):
            raise ValueError("scales must be positive")


@dataclass(frozen=True)
class SensorPlacement:
    """One ``[[sensor]]`` entry.

    ``fraction`` is 0.0 for a single point (the logger sits at it).
    ``axis_normal``/``axis_along`` are among ``+x -x +y -y +z -z``.
    """

    id: int
    body: str
    at: tuple[str, ...]
    fraction: float = 0.0
    axis_normal: str = "+x"
    axis_along: str = "+y"

    def __post_init__(self) -> None:
        if not 1 <= self.id <= MAX_SENSOR_ID:
            raise ValueError(f"sensor id must be in 1..{MAX_SENSOR_ID}, got {self.id}")
        if self.body not in BODIES:
            raise ValueError(f"body must be one of {BODIES}, got {self.body!r}")
        if not 1 <= len(self.at) <= 2 or any(p not in POINTS[self.body] for p in self.at):
            raise ValueError(f"at must be 1 or 2 of {POINTS[self.body]}, got {self.at!r}")
        if not 0.0 <= self.fraction <= 1.0:
            raise ValueError(f"fraction must be in [0, 1], got {self.fraction}")
        if self.axis_normal not in AXES or self.axis_along not in AXES:
            raise ValueError(f"axes must be among {AXES}")
        if self.axis_normal[1] == self.axis_along[1]:
            raise ValueError(f"axis_normal {self.axis_normal} and axis_along {self.axis_along} use the same sensor axis")

    @property
    def name(self) -> str:
        """``"S01"`` etc."""
        return f"S{self.id:02d}"


@dataclass(frozen=True)
class Campaign:
    """A parsed, validated ``campaign.toml``."""

    version: int
    acquisition: Acquisition
    scales: Scales
    sensors: tuple[SensorPlacement, ...]
    path: Optional[str] = None

    def __post_init__(self) -> None:
        ids = [s.id for s in self.sensors]
        if len(set(ids)) != len(ids):
            raise ValueError(f"duplicated sensor ids in {ids}")

    def sensor(self, sensor_id: int) -> SensorPlacement:
        """The placement of ``sensor_id`` (KeyError if absent)."""
        for s in self.sensors:
            if s.id == sensor_id:
                return s
        raise KeyError(sensor_id)

    @property
    def sensor_ids(self) -> tuple[int, ...]:
        return tuple(s.id for s in self.sensors)

    def with_places(self, places: Mapping[int, int]) -> "Campaign":
        """This campaign with the loggers of ``places`` (sensor id -> the sensor id whose manifest place it has)
        put at those places (body, ``at``, ``fraction``), e.g. two loggers labelled the wrong way round as
        ``oma diagnose`` found them: ``{3: 6, 6: 3}``; their axes stay theirs."""
        unknown = sorted((set(places) | set(places.values())) - set(self.sensor_ids))
        if unknown:
            raise KeyError(f"{self.path or 'campaign.toml'}: no sensor {unknown} to take the place of")
        if sorted(places) != sorted(places.values()):
            raise ValueError(f"places must move the loggers among themselves (a permutation), got {dict(places)}")
        place = {s: self.sensor(t) for s, t in places.items()}
        return dataclasses.replace(self, sensors=tuple(
            dataclasses.replace(p, body=place[p.id].body, at=place[p.id].at, fraction=place[p.id].fraction)
            if p.id in place else p for p in self.sensors))

    def with_axes(self, axes: Mapping[int, tuple[str, str]]) -> "Campaign":
        """This campaign with the mounting of the loggers in ``axes`` (sensor id -> (axis_normal, axis_along))
        replaced, e.g. as ``oma diagnose`` found them from gravity; the others as they are."""
        unknown = sorted(set(axes) - set(self.sensor_ids))
        if unknown:
            raise KeyError(f"{self.path or 'campaign.toml'}: no sensor {unknown} to correct the axes of")
        return dataclasses.replace(self, sensors=tuple(
            dataclasses.replace(p, axis_normal=axes[p.id][0], axis_along=axes[p.id][1]) if p.id in axes else p
            for p in self.sensors))


# ---------------------------------------------------------------- line finding

_TABLE_RE = re.compile(r"^\s*\[\[?\s*([A-Za-z0-9_.\-\"' ]+?)\s*\]\]?\s*(#.*)?$")


def find_key_line(text: str, key: str) -> Optional[int]:
    """1-based line of a dotted key such as ``acquisition.kind`` or ``sensor[2].id``.

    Scans the text: finds the table header (the n-th ``[[sensor]]`` for an
    indexed key), then the ``key =`` line inside that table; falls back to the
    first ``key =`` anywhere, or the table header itself. None if not found.
    """
    lines = text.splitlines()
    parts = key.split(".")
    m = re.fullmatch(r"(\w+)\[(\d+)\]", parts[0])
    table, index = (m.group(1), int(m.group(2))) if m else (parts[0] if len(parts) > 1 else None, None)
    leaf = parts[-1] if (len(parts) > 1 or m is None) else None
    start, stop = 0, len(lines)
    if table is not None:
        header_re = re.compile(rf"^\s*\[\[\s*{re.escape(table)}\s*\]\]" if index is not None else rf"^\s*\[\s*{re.escape(table)}\s*\]")
        hits = [i for i, ln in enumerate(lines) if header_re.match(ln)]
        want = index if index is not None else 0
        if len(hits) > want:
            start = hits[want]
            stop = next((i for i in range(start + 1, len(lines)) if _TABLE_RE.match(lines[i])), len(lines))
            if leaf is None:
                return start + 1
        else:
            start = 0
    else:
        stop = next((i for i, ln in enumerate(lines) if _TABLE_RE.match(ln)), len(lines))
    if leaf is None:
        return None
    key_re = re.compile(rf"^\s*[\"']?{re.escape(leaf)}[\"']?\s*=")
    for i in range(start, stop):
        if key_re.match(lines[i]):
            return i + 1
    for i, ln in enumerate(lines):
        if key_re.match(ln):
            return i + 1
    return start + 1 if table is not None and start else None


# ---------------------------------------------------------------- validation


class _Checker:
    def __init__(self, path: str, text: str):
        self.path, self.text = path, text

    def fail(self, key: Optional[str], reason: str) -> ManifestError:
        line = find_key_line(self.text, key) if key else None
        return ManifestError(self.path, key, line, reason)

    def table(self, data: Any, key: str) -> dict:
        if not isinstance(data, dict):
            raise self.fail(key, f"must be a table, got {type(data).__name__}")
        return data

    def unknown(self, data: dict, allowed: Sequence[str], prefix: str) -> None:
        for k in data:
            if k not in allowed:
                raise self.fail(f"{prefix}{k}", f"unknown key (allowed: {', '.join(allowed)})")

    def required(self, data: dict, k: str, prefix: str) -> Any:
        if k not in data:
            key = prefix.rstrip(".") or k
            raise self.fail(key if prefix else k, f"missing required key {prefix}{k!r}".replace("'", "'"))
        return data[k]

    def string(self, v: Any, key: str, choices: Optional[Sequence[str]] = None) -> str:
        if not isinstance(v, str):
            raise self.fail(key, f"must be a string, got {type(v).__name__} {v!r}")
        if choices is not None and v not in choices:
            raise self.fail(key, f"must be one of {', '.join(choices)}, got {v!r}")
        return v

    def number(self, v: Any, key: str, *, positive: bool = False, lo: float | None = None, hi: float | None = None) -> float:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise self.fail(key, f"must be a number, got {type(v).__name__} {v!r}")
        x = float(v)
        if not math.isfinite(x):
            raise self.fail(key, f"must be finite, got {v!r}")
        if positive and x <= 0:
            raise self.fail(key, f"must be > 0, got {v!r}")
        if (lo is not None and x < lo) or (hi is not None and x > hi):
            raise self.fail(key, f"must be in [{lo}, {hi}], got {v!r}")
        return x

    def integer(self, v: Any, key: str, lo: int, hi: int) -> int:
        if isinstance(v, bool) or not isinstance(v, int):
            raise self.fail(key, f"must be an integer, got {type(v).__name__} {v!r}")
        if not lo <= v <= hi:
            raise self.fail(key, f"must be in {lo}..{hi}, got {v}")
        return v


def parse_manifest(text: str, path: str = "campaign.toml") -> Campaign:
    """Parse and validate manifest text; see :func:`load_manifest`.

    A leading UTF-8 byte-order mark (as Windows editors write) is dropped: tomllib refuses it.
    """
    text = text.removeprefix("\ufeff")
    c = _Checker(str(path), text)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        m = re.search(r"line (\d+)", str(exc))
        line = getattr(exc, "lineno", None) or (int(m.group(1)) if m else None)
        raise ManifestError(str(path), None, line, f"not valid TOML: {exc}") from None
    c.unknown(data, ("version", "acquisition", "scales", "sensor"), "")
    version = c.integer(c.required(data, "version", ""), "version", MANIFEST_VERSION, MANIFEST_VERSION)

    acq = c.table(c.required(data, "acquisition", ""), "acquisition")
    c.unknown(acq, ("name", "kind", "direction", "cable_speed_m_s", "cabin_spacing_m"), "acquisition.")
    for k in ("name", "kind", "direction"):
        if k not in acq:
            raise c.fail("acquisition", f"missing required key 'acquisition.{k}'")
    acquisition = Acquisition(
        name=c.string(acq["name"], "acquisition.name"),
        kind=c.string(acq["kind"], "acquisition.kind", KINDS),
        direction=c.string(acq["direction"], "acquisition.direction", DIRECTIONS),
        cable_speed_m_s=c.number(acq["cable_speed_m_s"], "acquisition.cable_speed_m_s", positive=True)
        if "cable_speed_m_s" in acq
        else None,
        cabin_spacing_m=c.number(acq["cabin_spacing_m"], "acquisition.cabin_spacing_m", positive=True)
        if "cabin_spacing_m" in acq
        else None,
    )

    sc = c.table(c.required(data, "scales", ""), "scales")
    c.unknown(sc, ("length_m", "time_s"), "scales.")
    for k in ("length_m", "time_s"):
        if k not in sc:
            raise c.fail("scales", f"missing required key 'scales.{k}'")
    scales = Scales(
        length_m=c.number(sc["length_m"], "scales.length_m", positive=True),
        time_s=c.number(sc["time_s"], "scales.time_s", positive=True),
    )

    raw_sensors = data.get("sensor", [])
    if not isinstance(raw_sensors, list) or not raw_sensors:
        raise c.fail("sensor", "need at least one [[sensor]] table")
    sensors: list[SensorPlacement] = []
    seen: dict[int, int] = {}
    for i, s in enumerate(raw_sensors):
        p = f"sensor[{i}]."
        s = c.table(s, f"sensor[{i}]")
        c.unknown(s, ("id", "body", "at", "fraction", "axis_normal", "axis_along"), p)
        for k in ("id", "body", "at", "axis_normal", "axis_along"):
            if k not in s:
                raise c.fail(f"sensor[{i}]", f"missing required key '{k}' in [[sensor]] number {i + 1}")
        sid = c.integer(s["id"], p + "id", 1, MAX_SENSOR_ID)
        if sid in seen:
            raise c.fail(p + "id", f"sensor id {sid} already used by sensor[{seen[sid]}]")
        seen[sid] = i
        body = c.string(s["body"], p + "body", BODIES)
        at = s["at"]
        if isinstance(at, str):
            at = [at]
        if not isinstance(at, list) or not 1 <= len(at) <= 2:
            raise c.fail(p + "at", f"must be a list of one or two point names, got {at!r}")
        at_t = tuple(c.string(a, p + "at", POINTS[body]) for a in at)
        if len(at_t) == 2:
            if "fraction" not in s:
                raise c.fail(p + "at", "two points given but no 'fraction'")
            if at_t[0] == at_t[1]:
                raise c.fail(p + "at", f"the two points are the same: {at_t[0]}")
            fraction = c.number(s["fraction"], p + "fraction", lo=0.0, hi=1.0)
        else:
            fraction = c.number(s.get("fraction", 0.0), p + "fraction", lo=0.0, hi=0.0) if "fraction" in s else 0.0
        an = c.string(s["axis_normal"], p + "axis_normal", AXES)
        al = c.string(s["axis_along"], p + "axis_along", AXES)
        if an[1] == al[1]:
            raise c.fail(p + "axis_along", f"uses the same sensor axis as axis_normal ({an} / {al})")
        sensors.append(SensorPlacement(sid, body, at_t, fraction, an, al))
    return Campaign(version, acquisition, scales, tuple(sensors), str(path))


def load_manifest(path: str | Path) -> Campaign:
    """Read and strictly validate a ``campaign.toml``.

    Parameters
    ----------
    path : path of the manifest file.

    Returns
    -------
    Campaign

    Raises
    ------
    ManifestError
        If the file is missing or unreadable, not TOML, or any key is unknown,
        missing, of the wrong type or out of range; the message names the key
        and the line.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ManifestError(str(path), None, None, "campaign.toml not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ManifestError(str(path), None, None, f"cannot read: {exc}") from None
    return parse_manifest(text, str(path))


def _toml_value(v: Any) -> str:
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return repr(v)


def manifest_text(
    placements: Sequence[SensorPlacement],
    *,
    name: str = "generated",
    kind: str = "operational",
    direction: str = "uphill",
    cable_speed_m_s: Optional[float] = None,
    cabin_spacing_m: Optional[float] = None,
    length_m: float = 4.13,
    time_s: float = 0.01157,
) -> str:
    """TOML text of a campaign manifest for a placement list (round-trips through :func:`parse_manifest`)."""
    acq = Acquisition(name, kind, direction, cable_speed_m_s, cabin_spacing_m)
    Scales(length_m, time_s)
    out = [f"version = {MANIFEST_VERSION}", "", "[acquisition]"]
    out += [f"name = {_toml_value(acq.name)}", f"kind = {_toml_value(kind)}", f"direction = {_toml_value(direction)}"]
    if cable_speed_m_s is not None:
        out.append(f"cable_speed_m_s = {float(cable_speed_m_s)!r}")
    if cabin_spacing_m is not None:
        out.append(f"cabin_spacing_m = {float(cabin_spacing_m)!r}")
    out += ["", "[scales]", f"length_m = {float(length_m)!r}", f"time_s = {float(time_s)!r}"]
    for p in placements:
        out += ["", "[[sensor]]", f"id = {p.id}", f"body = {_toml_value(p.body)}", f"at = {_toml_value(list(p.at))}"]
        if len(p.at) == 2:
            out.append(f"fraction = {float(p.fraction)!r}")
        out += [f"axis_normal = {_toml_value(p.axis_normal)}", f"axis_along = {_toml_value(p.axis_along)}"]
    return "\n".join(out) + "\n"


def write_manifest(path: str | Path, placements: Sequence[SensorPlacement], **kwargs: Any) -> Path:
    """Write :func:`manifest_text` to ``path``; returns the path."""
    path = Path(path)
    path.write_text(manifest_text(placements, **kwargs), encoding="utf-8")
    return path


def paper_layout() -> tuple[SensorPlacement, ...]:
    """The paper's 14-sensor layout (as in shared/spec/campaign.example.toml)."""
    out = []
    for i in range(1, 7):
        out.append(SensorPlacement(i, "battery", (f"P{i}", f"A{(i + 1) // 2}"), 0.5, "+x", "+y"))
    for i, pt in zip(range(7, 11), ("A1", "A2", "B1", "C")):
        out.append(SensorPlacement(i, "battery", (pt,), 0.0, "+z", "+x"))
    out.append(SensorPlacement(11, "tower", ("TOWER",), 0.0, "+z", "+x"))
    out.append(SensorPlacement(12, "cabin", ("HANGER_TOP",), 0.0, "+x", "+y"))
    out.append(SensorPlacement(13, "cabin", ("HANGER_BOTTOM",), 0.0, "+x", "+y"))
    out.append(SensorPlacement(14, "cabin", ("G",), 0.0, "+y", "+x"))
    return tuple(out)
