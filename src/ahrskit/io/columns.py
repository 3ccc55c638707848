"""Which header column holds which quantity: recognition by name, or the user's mapping.

A header cell is split into a name and a unit (:func:`ahrskit.io.units.split_unit`); the
name, lower-cased with punctuation and spaces removed, is matched against the usual
spellings: ``Gyroscope X``, ``gyro_x``, ``GyrX``, ``gx``, ``w_RS_S_x`` (EuRoC) for the gyro,
``Accelerometer X``, ``AccX``, ``ax``, ``a_RS_S_x`` for the accelerometer, ``Magnetometer X``,
``Magnetic field x``, ``MagX``, ``mx`` for the magnetometer, ``t``, ``time``, ``timestamp``,
``millis``, ``micros`` for time. ahrskit's own names (``gyr_x_rad_s``, ``t_ms``, …) are read
as they are. Explicit ``columns={"acc_x_g": "AccX", ...}`` (ahrskit name → header) win over
recognition; every column used by neither is listed as ignored.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass

from ahrskit.io.units import parse_canonical, split_unit

__all__ = ["Column", "assign_columns"]

_PREFIXES = {
    "gyr": "gyroscope|gyroscopes|gyros|gyro|gyr|gy|g|angularvelocity|angularrate|rotationrate"
    "|angvel|omega|w|wrss|rate",
    "acc": "accelerometer|acceleration|accel|acc|a|arss",
    "mag": "magnetometer|magneticfield|magnetic|magn|mag|m|b",
}
_SENSOR_NAME = {
    sensor: re.compile(rf"^(?:imu|raw|sensor)?(?:{alts})(?P<axis>[xyz])$")
    for sensor, alts in _PREFIXES.items()
}
#: Compact names of a time column, most preferred first; with the unit they imply.
_TIME_NAMES: dict[str, str | None] = {
    "t": None,
    "time": None,
    "timestamp": None,
    "times": None,
    "timestampns": "ns",
    "secondselapsed": "s",
    "elapsed": None,
    "millis": "ms",
    "micros": "us",
}


@dataclass(frozen=True)
class Column:
    """One used column: its index and header, the quantity and axis, the unit text or None."""

    index: int
    header: str
    sensor: str  # gyr, acc, mag, time, quat_ref, movement, seq, status, mag_valid
    axis: str  # x/y/z (w for quat_ref), "" otherwise
    unit: str | None  # as written ("deg/s"), ahrskit's ("dps"), or None (not written)


def _compact(name: str) -> str:
    return re.sub(r"[^0-9a-z]", "", name.lower())


def recognise(header: str, hint: str | None = None) -> tuple[str, str, str | None] | None:
    """``(sensor, axis, unit)`` of one header cell, or None when it is not recognised.

    ``hint`` (``gyr``, ``acc``, ``mag``) names the sensor of bare ``x``/``y``/``z`` columns
    (a phone logger's file per sensor).
    """
    canonical = parse_canonical(header.strip())
    if canonical is not None:
        return canonical
    name, unit = split_unit(header)
    compact = _compact(name)
    if compact in _TIME_NAMES:
        return "time", "", unit or _TIME_NAMES[compact]
    if hint is not None and compact in ("x", "y", "z"):
        return hint, compact, unit
    for sensor, pattern in _SENSOR_NAME.items():
        match = pattern.match(compact)
        if match:
            return sensor, match.group("axis"), unit
    return None


def _find_header(headers: list[str], wanted: str) -> int | None:
    for i, h in enumerate(headers):
        if h.strip() == wanted.strip():
            return i
    for i, h in enumerate(headers):
        if _compact(h) == _compact(wanted):
            return i
    return None


def _explicit(
    headers: list[str], columns: Mapping[str, str]
) -> tuple[dict[tuple[str, str], Column], list[str]]:
    """The user's mapping, checked: every key an ahrskit name, every value a header."""
    chosen: dict[tuple[str, str], Column] = {}
    problems: list[str] = []
    for key, header in columns.items():
        parsed = parse_canonical(key)
        if parsed is None:
            problems.append(
                f"{key!r} is not an ahrskit column name (e.g. gyr_x_dps, acc_x_g, mag_x_mg, "
                "t_s, t_ms, quat_ref_w, movement)"
            )
            continue
        index = _find_header(headers, str(header))
        if index is None:
            problems.append(f"{key}={header!r}: no such column; columns: {', '.join(headers)}")
            continue
        sensor, axis, unit = parsed
        chosen[(sensor, axis)] = Column(index, headers[index], sensor, axis, unit)
    return chosen, problems


def assign_columns(
    headers: list[str], columns: Mapping[str, str] | None = None, hint: str | None = None
) -> tuple[list[Column], list[str]]:
    """The used columns (explicit mapping first, then recognised names) and the ignored ones.

    Raises ``ValueError`` for a mapping key that is not an ahrskit name or whose value is not
    a header. Of two columns for the same quantity the first is used and the second ignored.
    """
    chosen, problems = _explicit(headers, columns or {})
    if problems:
        raise ValueError("; ".join(problems))
    taken = {c.index for c in chosen.values()}
    mapped_sensors = {s for s, _ in chosen}
    for i, header in enumerate(headers):
        if i in taken:
            continue
        found = recognise(header, hint)
        if found is None:
            continue
        sensor, axis, unit = found
        if sensor in mapped_sensors or (sensor, axis) in chosen:
            continue  # the user mapped this sensor; a look-alike column stays unused
        chosen[(sensor, axis)] = Column(i, header, sensor, axis, unit)
        taken.add(i)
    used = sorted(chosen.values(), key=lambda c: c.index)
    ignored = [h for i, h in enumerate(headers) if i not in taken and h.strip()]
    return used, ignored
