"""Any delimited text recording → SI arrays: columns, units, time order, the load report.

Units come from the header (``(deg/s)``, ``_g``, ahrskit's ``_rad_s``…), else from the
user's ``columns=`` mapping, else — only where the magnitudes leave no doubt — from the data:

* accelerometer: median norm 0.5–1.5 → g; 4.9–14.7 → m/s²;
* magnetometer (all-zero rows left out): median norm 20–70 → µT, 200–700 → mG, 0.2–0.7 →
  gauss;
* gyro: only beyond 40 (no MEMS gyro reaches 40 rad/s) → °/s; otherwise an error naming the
  fix (``--map gyr_x_dps=gx`` / ``columns={"gyr_x_dps": "gx", ...}``);
* time: a median step of 0.5 ms–0.1 s in s, 0.5–100 in ms, 500–10⁵ in µs, 5·10⁵–10⁸ in ns
  (10 Hz–2 kHz sampling).

Every assumption is written to the load report. Rows whose time does not increase are
skipped: the longest strictly increasing run of samples is kept, the others reported.
"""

from __future__ import annotations

import bisect
import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ahrskit.io._common import LoadOptions, fail
from ahrskit.io.columns import Column, assign_columns
from ahrskit.io.report import LoadReport, SkippedRow
from ahrskit.io.text_table import (
    TextTable,
    cells_of_row,
    decode_text,
    numeric_columns,
    read_text_table,
)
from ahrskit.io.units import CANONICAL_UNITS, SENSORS, known_units, unit_factor

__all__ = ["SensorTable", "parse_table", "read_table_file"]

VECTOR_SENSORS = ("gyr", "acc", "mag")
_ACC_RANGES = ((0.5, 1.5, "g"), (4.9, 14.7, "m_s2"))
_MAG_RANGES = ((20.0, 70.0, "ut"), (200.0, 700.0, "mg"), (0.2, 0.7, "gauss"))
_TIME_STEPS = ((5e-4, 0.1, "s"), (0.5, 100.0, "ms"), (500.0, 1e5, "us"), (5e5, 1e8, "ns"))
#: |ω| no MEMS gyro reaches in rad/s (±2000 °/s is 34.9 rad/s).
GYRO_RAD_S_LIMIT = 40.0


@dataclass
class SensorTable:
    """The numbers of one text table, in SI, with the lines they came from."""

    data: dict[str, NDArray[Any]]  # gyr/acc/mag (N,3), time (N,), quat_ref (N,4), ...
    units: dict[str, str]  # sensor -> unit as read ("deg/s", "counts", ...)
    lines: NDArray[np.int64]
    meta: dict[str, Any]
    report: LoadReport
    counts: set[str] = field(default_factory=set)  # sensors still in raw counts


def _group(path: Path, used: list[Column]) -> dict[str, list[Column]]:
    groups: dict[str, list[Column]] = {}
    for col in used:
        groups.setdefault(col.sensor, []).append(col)
    for sensor in VECTOR_SENSORS:
        if sensor in groups:
            axes = {c.axis for c in groups[sensor]}
            if axes != {"x", "y", "z"}:
                missing = sorted({"x", "y", "z"} - axes)
                raise fail(path, f"{sensor} has no column for axis {', '.join(missing)} "
                           f"(found {', '.join(c.header for c in groups[sensor])})")
            groups[sensor].sort(key=lambda c: c.axis)
            units = {c.unit for c in groups[sensor]}
            if len(units) > 1:
                raise fail(path, f"{sensor} columns mix units {sorted(map(str, units))}")
    if "quat_ref" in groups:
        if {c.axis for c in groups["quat_ref"]} != set("wxyz"):
            raise fail(path, "quat_ref needs all four columns quat_ref_w, _x, _y, _z")
        groups["quat_ref"].sort(key=lambda c: "wxyz".index(c.axis))
    return groups


def _factor(path: Path, sensor: str, col: Column) -> float | None:
    """Factor to SI of the unit written for ``col`` (None: counts)."""
    assert col.unit is not None
    if col.unit in CANONICAL_UNITS.get(sensor, {}):
        return CANONICAL_UNITS[sensor][col.unit]
    try:
        return unit_factor(sensor, col.unit)
    except KeyError:
        raise fail(path, f"column {col.header!r}: unit {col.unit!r} is not a {sensor} unit "
                   f"(known: {known_units(sensor)})") from None


def _median_norm(v: NDArray[np.float64]) -> float:
    norms = np.linalg.norm(v, axis=1)
    norms = norms[norms > 0]
    return float(np.median(norms)) if norms.size else 0.0


def _infer_vector_unit(path: Path, sensor: str, cols: list[Column], v: NDArray) -> str:
    """ahrskit unit name for a unit-less sensor, from its magnitudes; raise when unsure."""
    names = "/".join(c.header for c in cols)
    if sensor == "gyr":
        peak = float(np.max(np.linalg.norm(v, axis=1))) if len(v) else 0.0
        if peak > GYRO_RAD_S_LIMIT:
            return "dps"
        raise fail(
            path,
            f"gyro columns {names} carry no unit and their values (peak {peak:.3g}) fit both "
            f"rad/s and °/s; say which: --map gyr_x_dps={cols[0].header} (or gyr_x_rad_s=...) "
            f"for each axis, or load(path, columns={{'gyr_x_dps': '{cols[0].header}', ...}})",
        )
    median = _median_norm(v)
    for lo, hi, unit in _ACC_RANGES if sensor == "acc" else _MAG_RANGES:
        if lo <= median <= hi:
            return unit
    example = "acc_x_g" if sensor == "acc" else "mag_x_mg"
    raise fail(
        path,
        f"{sensor} columns {names} carry no unit and their median norm {median:.4g} leaves it "
        f"open; say it: --map {example}={cols[0].header} (see docs/formats.md for the units)",
    )


def _time_unit(path: Path, col: Column, t: NDArray[np.float64]) -> tuple[float, str | None]:
    """Factor to s of the time column and the assumption made (None: written in the file)."""
    if col.unit is not None:
        factor = _factor(path, "time", col)
        assert factor is not None
        return factor, None
    steps = np.diff(t)
    step = float(np.median(steps[steps > 0])) if np.any(steps > 0) else 0.0
    for lo, hi, unit in _TIME_STEPS:
        if lo <= step <= hi:
            return CANONICAL_UNITS["time"][unit] or 1.0, (
                f"time column {col.header!r} in {unit} (median step {step:.4g})")
    raise fail(path, f"time column {col.header!r} carries no unit and its median step "
               f"{step:.4g} fits no sampling rate of 10 Hz-2 kHz in s, ms, µs or ns; say it: "
               f"--map t_ms={col.header} (or t_s, t_us, t_ns)")


def increasing_run(t: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Mask of the longest strictly increasing subsequence of ``t`` (patience sorting)."""
    tails: list[float] = []
    tail_index: list[int] = []
    parent = np.full(t.shape[0], -1, dtype=np.int64)
    for i, value in enumerate(t.tolist()):
        k = bisect.bisect_left(tails, value)
        if k < len(tails) and tails[k] == value:
            continue  # a repeat: the earlier sample of that time is kept
        if k == len(tails):
            tails.append(value)
            tail_index.append(i)
        else:
            tails[k] = value
            tail_index[k] = i
        parent[i] = tail_index[k - 1] if k > 0 else -1
    keep = np.zeros(t.shape[0], dtype=bool)
    i = tail_index[-1] if tail_index else -1
    while i >= 0:
        keep[i] = True
        i = int(parent[i])
    return keep


def time_order_skips(t: NDArray[np.float64], lines: NDArray[np.int64]):
    """Keep-mask of the samples in time order and the skipped rows (time repeats/backwards)."""
    if t.size < 2 or np.all(np.diff(t) > 0):
        return np.ones(t.shape[0], dtype=bool), []
    keep = increasing_run(t)
    kept_t = t[keep]
    skipped = []
    for k in np.flatnonzero(~keep):
        j = int(np.searchsorted(kept_t, t[k]))
        repeat = j < kept_t.size and kept_t[j] == t[k]
        why = "repeats" if repeat else "is out of order (goes backwards or jumps)"
        skipped.append(SkippedRow(int(lines[k]), f"time {t[k]!r} {why}"))
    return keep, skipped


def _check_strict(path: Path, options: LoadOptions, skipped: list[SkippedRow]) -> None:
    if options.strict and skipped:
        first = min(skipped, key=lambda s: s.line)
        raise fail(path, f"line {first.line}: {first.reason} (strict: no row may be skipped; "
                   f"{len(skipped)} such row(s))")


def _describe(cols: list[Column], unit: str | None) -> str:
    names = "/".join(c.header for c in cols)
    return f"{names} [{unit}]" if unit and unit not in cols[0].header else names


def parse_table(
    path: Path, table: TextTable, options: LoadOptions, hint: str | None = None,
    fmt: str = "csv", default_units: Mapping[str, str] | None = None,
) -> SensorTable:
    """Numbers of the used columns of ``table`` in SI, with the load report filled in.

    ``hint`` names the sensor of bare ``x, y, z`` columns; ``default_units`` (sensor → unit)
    the units a format documents for columns whose header carries none.
    """
    try:
        used, ignored = assign_columns(table.header, options.columns, hint)
    except ValueError as exc:
        raise fail(path, str(exc)) from None
    groups = _group(path, used)
    clock = _datetime_column(path, table, groups)
    order = [c for s in groups for c in groups[s] if clock is None or s != "time"]
    values, lines, bad = numeric_columns(
        table, [c.index for c in order], [c.sensor == "quat_ref" for c in order])
    report = LoadReport(str(path), fmt, ignored=ignored, assumed=list(table.notes))
    skipped = table.skipped + bad
    if clock is not None:
        values = np.column_stack([values, clock[np.searchsorted(clock_lines(table), lines)]])
        # time moves to the end, as its values (now in s) are the last column
        groups["time"] = [dataclasses.replace(groups.pop("time")[0], unit="s")]
        report.assumed.append(f"time column {groups['time'][0].header!r} holds dates and "
                              "times: seconds since 1970-01-01 (UTC unless the text says)")
    _check_strict(path, options, skipped)
    if values.shape[0] == 0:
        raise fail(path, "no data rows after the header" + (
            f" ({len(skipped)} skipped; first: line {skipped[0].line}: {skipped[0].reason})"
            if skipped else ""))
    data: dict[str, NDArray[Any]] = {}
    units: dict[str, str] = {}
    start = 0
    for sensor, cols in groups.items():
        data[sensor] = values[:, start:start + len(cols)]
        start += len(cols)
    counts = _to_si(path, groups, data, units, report, default_units)
    if "time" in groups:
        data["time"] = _time_to_s(path, groups["time"][0], data["time"][:, 0], units, report)
        keep, disorder = time_order_skips(data["time"], lines)
        _check_strict(path, options, skipped + disorder)
        if disorder:
            data = {k: v[keep] for k, v in data.items()}
            lines = lines[keep]
            skipped += disorder
    for sensor in ("quat_ref", "movement", "seq", "status", "mag_valid"):
        if sensor in groups:
            report.read[sensor] = _describe(groups[sensor], None)
            if sensor != "quat_ref":
                data[sensor] = data[sensor][:, 0]
    report.skipped = sorted(skipped, key=lambda s: s.line)
    return SensorTable(data, units, lines, dict(table.meta), report, counts)


def _to_si(path: Path, groups: dict[str, list[Column]], data: dict[str, NDArray], units: dict,
           report: LoadReport, default_units: Mapping[str, str] | None) -> set[str]:
    """Sensor columns of ``data`` converted to SI in place; returns the sensors in counts."""
    counts: set[str] = set()
    for sensor in [s for s in VECTOR_SENSORS if s in groups]:
        cols = groups[sensor]
        unit = cols[0].unit or (default_units or {}).get(sensor)
        if unit is None:
            unit = _infer_vector_unit(path, sensor, cols, data[sensor])
            report.assumed.append(f"{sensor} in {unit} (no unit in the header; from the "
                                  f"magnitudes, median norm {_median_norm(data[sensor]):.4g})")
        factor = _factor(path, sensor, dataclasses.replace(cols[0], unit=unit))
        if factor is None:
            counts.add(sensor)
        else:
            data[sensor] = data[sensor] * factor
        units[sensor] = unit
        report.read[sensor] = _describe(cols, unit)
    return counts


def _time_to_s(path: Path, col: Column, t: NDArray, units: dict, report: LoadReport) -> NDArray:
    """The time column in s (unit from the header, or inferred and reported)."""
    factor, assumption = _time_unit(path, col, t)
    if assumption:
        report.assumed.append(assumption)
    units["time"] = col.unit or "inferred"
    report.read["time"] = _describe([col], col.unit)
    return t * factor


def clock_lines(table: TextTable) -> NDArray[np.int64]:
    """Line numbers of the rows (ascending), to pick per-row values by line."""
    return np.array([n for n, _ in table.rows], dtype=np.int64)


def _datetime_column(path: Path, table: TextTable, groups: dict[str, list[Column]]):
    """Seconds since the epoch of a time column written as dates (ISO 8601), else None.

    Rows whose date cannot be read are removed from ``table.rows`` and reported.
    """
    if "time" not in groups or not table.rows:
        return None
    col = groups["time"][0].index
    first = cells_of_row(table, table.rows[0][1])[col].strip().strip('"')
    try:
        float(first)
        return None  # numbers: the ordinary path
    except ValueError:
        pass
    try:
        np.datetime64(first.replace(" ", "T"), "ns")
    except ValueError:
        return None
    cells = [cells_of_row(table, text)[col].strip().strip('"') for _, text in table.rows]
    seconds = np.full(len(cells), np.nan)
    for k, cell in enumerate(cells):
        try:
            seconds[k] = np.datetime64(cell.replace(" ", "T"), "ns").astype(np.int64) * 1e-9
        except ValueError:
            table.skipped.append(SkippedRow(table.rows[k][0], f"time {cell[:40]!r} is not a date"))
    keep = np.isfinite(seconds)
    table.rows = [r for r, ok in zip(table.rows, keep, strict=True) if ok]
    return seconds[keep]


def load_text_table(path: Path, raw: bytes | None = None) -> TextTable:
    """Read (unless ``raw`` bytes are given) and split one text file (errors name the file)."""
    if raw is None:
        try:
            raw = path.read_bytes()
        except OSError as exc:
            raise fail(path, f"cannot read: {exc.strerror or exc}") from None
    text, notes = decode_text(path, raw)
    table = read_text_table(path, text)
    table.notes[:0] = notes
    return table


def read_table_file(path: Path, options: LoadOptions, fmt: str = "csv") -> SensorTable:
    """:func:`parse_table` of the file at ``path``."""
    return parse_table(path, load_text_table(path), options, fmt=fmt)


def require_sensors(path: Path, table: SensorTable, sensors: tuple[str, ...]) -> None:
    """Raise naming the fix when one of ``sensors`` has no columns."""
    for sensor in sensors:
        if sensor not in table.data:
            example = {"gyr": "gyr_x_dps=GyroX", "acc": "acc_x_g=AccX"}.get(sensor, sensor)
            raise fail(
                path,
                f"no {sensor} columns found ({SENSORS[sensor]}); columns: "
                f"{', '.join(table.report.ignored) or '-'}; name them with --map {example} "
                f"(one per axis) or columns={{...}}",
            )
