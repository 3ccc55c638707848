"""Units written in column headers, and ahrskit's own column names that carry their unit.

A header names its unit in brackets (``Gyroscope X (deg/s)``, ``w_RS_S_x [rad s^-1]``) or as
trailing ``_``-separated tokens (``gyr_x_rad_s``, ``AccX_g``, ``t_ms``). :func:`unit_factor`
turns such a unit into the factor to SI: rad/s, m/s², µT, s. ``None`` stands for raw chip
counts (converted with the device's ranges by :func:`ahrskit.sensors.counts_to_si`).
"""

from __future__ import annotations

import re

from ahrskit.conventions import DEG, STANDARD_GRAVITY_M_S2

__all__ = [
    "CANONICAL_UNITS",
    "SENSORS",
    "canonical_sensor_columns",
    "normalise_unit",
    "parse_canonical",
    "split_unit",
    "unit_factor",
]

#: The sensors of a recording, with the SI unit they are stored in.
SENSORS = {"gyr": "rad/s", "acc": "m/s²", "mag": "µT", "time": "s"}
AXES = ("x", "y", "z")

#: Unit spelled in ahrskit's column names -> factor to SI (None: raw counts).
CANONICAL_UNITS: dict[str, dict[str, float | None]] = {
    "gyr": {"rad_s": 1.0, "dps": DEG, "counts": None},
    "acc": {"m_s2": 1.0, "g": STANDARD_GRAVITY_M_S2, "counts": None},
    "mag": {"ut": 1.0, "gauss": 100.0, "mg": 0.1, "nt": 1e-3, "counts": None},
    "time": {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9},
}

#: Normalised unit text (see :func:`normalise_unit`) -> factor to SI, per sensor.
_UNIT_ALIASES: dict[str, dict[str, float | None]] = {
    "gyr": {
        **dict.fromkeys(("rad/s", "rads-1", "rad_s", "rad.s-1", "radps", "rad"), 1.0),
        **dict.fromkeys(("deg/s", "degs-1", "deg_s", "dps", "degps", "degree/s", "deg"), DEG),
        **dict.fromkeys(("counts", "lsb", "raw"), None),
    },
    "acc": {
        **dict.fromkeys(("m/s2", "ms-2", "m_s2", "m/s/s", "mps2", "ms2", "m.s-2"), 1.0),
        "g": STANDARD_GRAVITY_M_S2,
        "mg": STANDARD_GRAVITY_M_S2 * 1e-3,
        **dict.fromkeys(("counts", "lsb", "raw"), None),
    },
    "mag": {
        **dict.fromkeys(("ut", "microtesla", "utesla"), 1.0),
        **dict.fromkeys(("nt", "nanotesla"), 1e-3),
        **dict.fromkeys(("t", "tesla"), 1e6),
        **dict.fromkeys(("gauss", "ga", "gs"), 100.0),
        **dict.fromkeys(("mg", "mgauss", "milligauss", "mga"), 0.1),
        **dict.fromkeys(("counts", "lsb", "raw"), None),
    },
    "time": {
        **dict.fromkeys(("s", "sec", "secs", "second", "seconds"), 1.0),
        **dict.fromkeys(("ms", "msec", "millis", "milliseconds"), 1e-3),
        **dict.fromkeys(("us", "usec", "micros", "microseconds"), 1e-6),
        **dict.fromkeys(("ns", "nsec", "nanos", "nanoseconds"), 1e-9),
    },
}
#: Units that may be written as trailing tokens of a name (``AccX_g``, ``gyr_x_rad_s``).
_TOKEN_UNITS = sorted(
    {u for table in _UNIT_ALIASES.values() for u in table if "/" not in u and "." not in u},
    key=len,
    reverse=True,
)
_BRACKETED = re.compile(r"^(?P<name>.*?)\s*[\(\[\{](?P<unit>[^\)\]\}]*)[\)\]\}]\s*$")


def normalise_unit(text: str) -> str:
    """Unit text lower-cased without spaces; ``µ``→``u``, ``°``→``deg``, ``²``→``2``, no ``^``."""
    t = text.strip().lower()
    for old, new in (("µ", "u"), ("μ", "u"), ("°", "deg"), ("²", "2"), ("⁻¹", "-1"), ("⁻²", "-2")):
        t = t.replace(old, new)
    t = t.replace("^", "").replace("**", "").replace(" ", "")
    t = re.sub(r"degrees?", "deg", t)
    t = re.sub(r"/sec$", "/s", t)
    return t


def split_unit(header: str) -> tuple[str, str | None]:
    """Name and unit text of one header cell (unit None where none is written).

    ``"Gyroscope X (deg/s)"`` → ``("Gyroscope X", "deg/s")``; ``"AccX_g"`` → ``("AccX", "g")``;
    ``"gyr_x_rad_s"`` → ``("gyr_x", "rad_s")``; ``"ax"`` → ``("ax", None)``.
    """
    text = header.strip().strip('"').strip("'").lstrip("#").strip()
    match = _BRACKETED.match(text)
    if match and match.group("name"):
        return match.group("name").strip(), match.group("unit").strip()
    tokens = text.split("_")
    for k in (3, 2, 1):
        if len(tokens) > k:
            tail = "_".join(tokens[-k:]).lower()
            if tail in _TOKEN_UNITS:
                return "_".join(tokens[:-k]), tail
    return text, None


def unit_factor(sensor: str, unit: str) -> float | None:
    """Factor from ``unit`` to SI for ``sensor`` (``gyr``, ``acc``, ``mag``, ``time``).

    Returns None for raw counts; raises ``KeyError`` for a unit it does not know.
    """
    table = _UNIT_ALIASES[sensor]
    norm = normalise_unit(unit)
    if norm in table:
        return table[norm]
    raise KeyError(norm)


def known_units(sensor: str) -> str:
    """Comma-separated list of the units accepted for ``sensor`` (for messages)."""
    return ", ".join(sorted({u for u in _UNIT_ALIASES[sensor] if "/" in u or len(u) <= 5}))


def canonical_sensor_columns(sensor: str, unit: str) -> list[str]:
    """ahrskit's names of one sensor's columns, e.g. ``gyr_x_rad_s, gyr_y_rad_s, gyr_z_rad_s``."""
    return [f"{sensor}_{axis}_{unit}" for axis in AXES]


def parse_canonical(name: str) -> tuple[str, str, str] | None:
    """``(sensor, axis, unit)`` of one of ahrskit's column names, or None.

    Sensor columns are ``{gyr,acc,mag}_{x,y,z}_{unit}``, time is ``t_{s,ms,us,ns}``
    (axis ``""``), the reference ``quat_ref_{w,x,y,z}`` (sensor ``quat_ref``, unit ``1``),
    and ``movement``, ``seq``, ``status``, ``mag_valid`` (unit ``1``).
    """
    if name in ("movement", "seq", "status", "mag_valid"):
        return name, "", "1"
    parts = name.split("_")
    if len(parts) == 2 and parts[0] == "t" and parts[1] in CANONICAL_UNITS["time"]:
        return "time", "", parts[1]
    if len(parts) == 3 and parts[:2] == ["quat", "ref"] and parts[2] in "wxyz":
        return "quat_ref", parts[2], "1"
    if len(parts) >= 3 and parts[0] in ("gyr", "acc", "mag") and parts[1] in AXES:
        unit = "_".join(parts[2:])
        if unit in CANONICAL_UNITS[parts[0]]:
            return parts[0], parts[1], unit
    return None
