"""Phone logger exports: Sensor Logger and phyphox, one CSV per sensor (a folder or a zip).

Files are recognised by name: ``Gyroscope``, ``Accelerometer`` / ``TotalAcceleration`` /
``Acceleration``, ``Gravity``, ``Magnetometer`` / ``Magnetic field`` (``.csv``, any case).
Sensor Logger writes ``time`` (ns since the epoch), ``seconds_elapsed``, ``z, y, x`` in
rad/s, m/s², µT; phyphox writes ``Time (s)`` and ``Gyroscope x (rad/s)``-style headers.
The accelerometer must include gravity: Sensor Logger's ``TotalAcceleration`` is used when
present, else ``Accelerometer`` + ``Gravity``; an accelerometer without gravity (median norm
below 3 m/s²) alone is refused.

Accelerometer and magnetometer are interpolated linearly onto the gyroscope's timestamps
(gyro samples outside the other sensors' time span are left out and counted). Axes: the
phone's (Android) frame — x to the right, y to the top of the screen, z out of the screen —
is turned into ahrskit's x-forward (the top of the phone), y-left, z-up:
``(x, y, z)_ahrskit = (y, −x, z)_phone``; heading is then where the top of the phone points.
"""

from __future__ import annotations

import re
import zipfile
from pathlib import Path

import numpy as np

from ahrskit.io._common import LoadOptions, fail
from ahrskit.io._merge import interp_vectors, overlap
from ahrskit.io.recording import Recording
from ahrskit.io.report import LoadReport, SkippedRow
from ahrskit.io.table import SensorTable, load_text_table, parse_table

__all__ = ["is_phone_export", "read"]

#: File stem (lower case, letters only) -> role.
_ROLES = {
    "gyroscope": "gyr",
    "totalacceleration": "acc_total",
    "accelerometer": "acc",
    "acceleration": "acc",
    "gravity": "gravity",
    "magnetometer": "mag",
    "magneticfield": "mag",
}
#: Units Sensor Logger documents for its unit-less x, y, z columns.
SENSOR_LOGGER_UNITS = {"gyr": "rad_s", "acc": "m_s2", "mag": "ut"}
#: Phone (x right, y top, z out of screen) -> ahrskit (x forward = top, y left, z up).
PHONE_TO_AHRSKIT = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
#: Below this median norm an accelerometer has had gravity removed (m/s²).
NO_GRAVITY_M_S2 = 3.0


def _role(name: str) -> str | None:
    stem = re.sub(r"[^a-z]", "", Path(name).stem.lower())
    return _ROLES.get(stem)


def _members(path: Path) -> dict[str, tuple[str, bytes | Path]]:
    """Role -> (file name, bytes or path) of the sensor files in a folder or zip."""
    found: dict[str, tuple[str, bytes | Path]] = {}
    if path.is_dir():
        for f in sorted(path.iterdir()):
            role = _role(f.name) if f.suffix.lower() == ".csv" else None
            if role and role not in found:
                found[role] = (f.name, f)
        return found
    try:
        with zipfile.ZipFile(path) as zf:
            for info in zf.infolist():
                role = _role(info.filename) if info.filename.lower().endswith(".csv") else None
                if role and role not in found:
                    found[role] = (Path(info.filename).name, zf.read(info))
    except (zipfile.BadZipFile, OSError) as exc:
        raise fail(path, f"not a readable zip file: {exc}") from None
    return found


def is_phone_export(path: Path) -> bool:
    """Whether the folder holds a gyroscope file and an accelerometer file."""
    if not path.is_dir():
        return False
    roles = {_role(f.name) for f in path.iterdir() if f.suffix.lower() == ".csv"}
    return "gyr" in roles and bool(roles & {"acc", "acc_total"})


def _sensor(path: Path, name: str, source: bytes | Path, sensor: str, options: LoadOptions):
    where = path / name
    raw = source if isinstance(source, bytes) else None
    table = load_text_table(source if isinstance(source, Path) else where, raw)
    parsed = parse_table(where, table, LoadOptions(strict=options.strict), hint=sensor,
                         default_units=SENSOR_LOGGER_UNITS)
    if sensor not in parsed.data or "time" not in parsed.data:
        raise fail(where, f"no time and x, y, z columns of the {sensor} found")
    return parsed


def _accelerometer(path: Path, tables: dict[str, SensorTable], report: LoadReport):
    """Time and samples of the accelerometer with gravity."""
    if "acc_total" in tables:
        acc = tables["acc_total"]
        return acc.data["time"], acc.data["acc"]
    acc = tables["acc"]
    t, a = acc.data["time"], acc.data["acc"]
    if "gravity" in tables:
        g = tables["gravity"]
        report.assumed.append("accelerometer = Accelerometer + Gravity (gravity removed by "
                              "the phone, added back)")
        return t, a + interp_vectors(t, g.data["time"], g.data["acc"])
    median = float(np.median(np.linalg.norm(a, axis=1)))
    if median < NO_GRAVITY_M_S2:
        raise fail(path, f"the accelerometer has had gravity removed (median norm {median:.2f} "
                   "m/s²); export TotalAcceleration (or Gravity) as well")
    return t, a


def read(path: Path, options: LoadOptions) -> Recording:
    """Read a phone export (folder or zip) onto the gyroscope's timestamps."""
    members = _members(path)
    if "gyr" not in members or not ({"acc", "acc_total"} & set(members)):
        raise fail(path, "no Gyroscope and Accelerometer (or TotalAcceleration) CSV found: "
                   "not a phone logger export")
    report = LoadReport(str(path), "phone")
    tables: dict[str, SensorTable] = {}
    for role, (name, source) in members.items():
        sensor = {"acc_total": "acc", "gravity": "acc"}.get(role, role)
        tables[role] = _sensor(path, name, source, sensor, options)
        table = tables[role]
        report.read[role] = f"{name}: {table.report.read.get(sensor, '')}"
        report.assumed += [f"{name}: {a}" for a in table.report.assumed]
        report.skipped += [SkippedRow(s.line, f"{name}: {s.reason}") for s in table.report.skipped]
    t_gyr, gyr = tables["gyr"].data["time"], tables["gyr"].data["gyr"]
    t_acc, acc = _accelerometer(path, tables, report)
    spans = [(t_acc[0], t_acc[-1])]
    if "mag" in tables:
        spans.append((tables["mag"].data["time"][0], tables["mag"].data["time"][-1]))
    names = "accelerometer and magnetometer" if "mag" in tables else "accelerometer"
    inside = overlap(path, t_gyr, spans, report, names)
    t = t_gyr[inside]
    report.assumed.append("axes turned from the phone's (x right, y top, z out of the screen) "
                          "to ahrskit's x = top, y = left, z = out of the screen")
    mag = None
    if "mag" in tables:
        mag_phone = interp_vectors(t, tables["mag"].data["time"], tables["mag"].data["mag"])
        mag = mag_phone @ PHONE_TO_AHRSKIT.T
    report.ignored = [f for f in _other_files(path) if f not in {n for n, _ in members.values()}]
    report.samples = int(t.size)
    report.count_magnetometer(mag, None)
    return Recording(
        gyr=gyr[inside] @ PHONE_TO_AHRSKIT.T,
        acc=interp_vectors(t, t_acc, acc) @ PHONE_TO_AHRSKIT.T,
        mag=mag, t_s=t, name=path.stem,
        meta={"source": str(path), "format": "phone", "device": None, "load_report": report},
    )


def _other_files(path: Path) -> list[str]:
    if path.is_dir():
        return sorted(f.name for f in path.iterdir() if f.is_file())
    with zipfile.ZipFile(path) as zf:
        return sorted(Path(n).name for n in zf.namelist() if not n.endswith("/"))
