"""CSV: ahrskit's own recording and estimate files, and the reader of any delimited text.

ahrskit's recording layout (``docs/formats.md`` has the full specification)::

    # ahrskit-recording v1
    # device: {"name": "MPU9250", "gyro_range_dps": 500}
    # rate_hz: 100.0
    t_s,gyr_x_rad_s,gyr_y_rad_s,gyr_z_rad_s,acc_x_m_s2,acc_y_m_s2,acc_z_m_s2,mag_x_ut,...
    0.00,0.0012,-0.0003,0.0001,0.02,-0.11,9.79,21.3,4.2,-40.1

``# key: value`` lines before the header are metadata (JSON values decoded); ``device`` and
the range keys (``gyro_range_dps``, ``accel_range_g``, ``mag_bits``, ``mag_asa``) describe the
device used to convert columns in ``counts``. Optional columns: ``quat_ref_w..z``,
``movement``, ``mag_valid`` (0/1), ``seq``, ``status``. Any other delimited text is read by
:mod:`ahrskit.io.table` (columns recognised by name, units from the header).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ahrskit.io._common import (
    RECORDING_FORMAT,
    RECORDING_FORMAT_VERSION,
    LoadOptions,
    fail,
    to_json,
)
from ahrskit.io.recording import Recording, mag_valid_from_status
from ahrskit.io.table import SensorTable, read_table_file, require_sensors
from ahrskit.io.units import canonical_sensor_columns
from ahrskit.io.writer import RecordingWriter

__all__ = ["RecordingFileWriter", "read", "read_estimate", "recording_from_table",
           "write_estimate"]

#: Comment keys that complete a ``# device: NAME`` line (see ahrskit.sensors.DeviceConfig).
DEVICE_KEYS = ("gyro_range_dps", "accel_range_g", "mag_bits", "mag_asa")
#: Comment keys with a meaning of their own (all others are kept in ``Recording.meta``).
RESERVED_KEYS = {"rate_hz", "meta", "device", "format", *DEVICE_KEYS}
#: :func:`ahrskit.io.load` passes ``columns=`` (``--map``) to this format's reader.
ACCEPTS_COLUMNS = True
#: Significant digits of the estimate file (time: 15, µs at 10⁹ s).
ESTIMATE_DIGITS = "%.9g"
TIME_DIGITS = "%.15g"


def _device_from_meta(meta: dict[str, Any]) -> dict[str, Any] | None:
    device = meta.get("device")
    if isinstance(device, dict):
        return device
    if device is None:
        return None
    return {"name": str(device), **{k: meta[k] for k in DEVICE_KEYS if k in meta}}


def _counts_to_si(path: Path, device: dict[str, Any] | None, table: SensorTable) -> None:
    data = table.data
    if table.counts != {s for s in ("gyr", "acc", "mag") if s in data}:
        raise fail(path, f"all sensors in counts or none; counts: {sorted(table.counts)}")
    if device is None:
        raise fail(path, "columns in counts need a '# device: NAME' comment line (and ranges)")
    from ahrskit import sensors

    try:
        cfg = sensors.DeviceConfig.from_dict(device)
        si = sensors.counts_to_si(cfg, data["gyr"], data["acc"], data.get("mag"))
    except (ValueError, TypeError, KeyError) as exc:
        raise fail(path, f"cannot convert counts with device {device}: {exc}") from None
    data["gyr"], data["acc"] = si.gyr, si.acc
    if "mag" in data:
        data["mag"] = si.mag  # type: ignore[assignment]  # not None: mag counts given


def _rate(path: Path, meta: dict[str, Any]) -> float | None:
    rate_hz = meta.get("rate_hz")
    if rate_hz is None:
        return None
    if not isinstance(rate_hz, int | float) or not (math.isfinite(rate_hz) and rate_hz > 0):
        raise fail(path, f"'# rate_hz:' must be a positive number; got {rate_hz!r}")
    return float(rate_hz)


def recording_from_table(path: Path, table: SensorTable, name: str | None = None) -> Recording:
    """The :class:`Recording` of a parsed table (counts converted, load report attached)."""
    require_sensors(path, table, ("gyr", "acc"))
    meta = table.meta
    device = _device_from_meta(meta)
    if table.counts:
        _counts_to_si(path, device, table)
    rate_hz = _rate(path, meta)
    data = table.data
    if "time" not in data and rate_hz is None:
        raise fail(path, "missing column t_s (or a '# rate_hz: R' comment line); name the "
                   "time column with --map t_s=COLUMN (or t_ms, t_us, t_ns)")
    rec_meta: dict[str, Any] = {"source": str(path), "format": table.report.format,
                                "device": device, "units": table.units}
    if isinstance(meta.get("meta"), dict):
        rec_meta.update(meta["meta"])
    rec_meta.update({k: v for k, v in meta.items() if k not in RESERVED_KEYS})
    for key in ("seq", "status"):
        if key in data:
            rec_meta[key] = data[key].astype(np.int64)
    mag_valid = None
    if "mag" in data:
        if "mag_valid" in data:
            mag_valid = data["mag_valid"] != 0
        elif "status" in data:
            mag_valid = mag_valid_from_status(rec_meta["status"])
    report = table.report
    report.samples = int(data["gyr"].shape[0])
    report.count_magnetometer(data.get("mag"), mag_valid)
    rec_meta["load_report"] = report
    return Recording(
        gyr=data["gyr"], acc=data["acc"], mag=data.get("mag"), rate_hz=rate_hz,
        t_s=data.get("time"), quat_ref=data.get("quat_ref"),
        movement=None if "movement" not in data else data["movement"] != 0,
        name=name or path.stem, meta=rec_meta, mag_valid=mag_valid,
    )


def read(path: Path, options: LoadOptions) -> Recording:
    """Read any delimited text recording (ahrskit's CSV, x-io, EuRoC, Arduino logs, ...)."""
    table = read_table_file(path, options)
    if table.meta.get("format") == RECORDING_FORMAT:
        table.report.format = "ahrskit-csv"
    elif "time" in table.units and any("rs_s" in v.lower() for v in table.report.read.values()):
        table.report.format = "euroc"
    return recording_from_table(path, table)


class RecordingFileWriter(RecordingWriter):
    """CSV recording (SI columns), line-buffered, flushed on every append."""

    def __init__(self, path: Path, device: dict | None, rate_hz: float | None, meta: dict) -> None:
        super().__init__(path)
        self._fh = open(path, "w", encoding="utf-8", buffering=1, newline="\n")
        lines = [f"# {RECORDING_FORMAT} v{RECORDING_FORMAT_VERSION}"]
        if device is not None:
            lines.append(f"# device: {to_json(device)}")
        if rate_hz is not None:
            lines.append(f"# rate_hz: {float(rate_hz)!r}")
        if meta:
            lines.append(f"# meta: {to_json(meta)}")
        self._fh.write("\n".join(lines) + "\n")
        self._fh.flush()

    @staticmethod
    def _header(fields: dict[str, NDArray[Any]]) -> list[str]:
        names = {"t_s": ["t_s"], "gyr": canonical_sensor_columns("gyr", "rad_s"),
                 "acc": canonical_sensor_columns("acc", "m_s2"),
                 "mag": canonical_sensor_columns("mag", "ut"),
                 "quat_ref": [f"quat_ref_{c}" for c in "wxyz"]}
        return [c for k in fields for c in names.get(k, [k])]

    def _write(self, fields: dict[str, NDArray[Any]]) -> None:
        if self.n_samples == 0:
            self._fh.write(",".join(self._header(fields)) + "\n")
        n = fields["t_s"].shape[0]
        blocks = [fields[k].reshape(n, -1) for k in fields]
        fmt = [("%.17g" if b.dtype.kind == "f" else "%d") for b in blocks
               for _ in range(b.shape[1])]
        table = np.hstack([b.astype(np.float64) for b in blocks])  # ints below 2**53: exact
        np.savetxt(self._fh, table, fmt=fmt, delimiter=",")  # %.17g: exact round trip
        self._fh.flush()

    def flush(self) -> None:
        """Flush the CSV file."""
        if not self.closed:
            self._fh.flush()

    def _close(self) -> None:
        self._fh.close()


def write_estimate(path: Path, table: Any) -> None:
    """Write an :class:`~ahrskit.io.estimate_file.EstimateTable` as CSV (units in the names)."""
    names, blocks = table.columns()
    data = np.hstack([b.reshape(b.shape[0], -1).astype(np.float64) for b in blocks])
    with open(path, "w", encoding="utf-8", newline="\n") as fh:
        for key, value in table.header().items():
            fh.write(f"# {key}: {value}\n")
        fh.write(",".join(names) + "\n")
        fmt = [TIME_DIGITS] + [ESTIMATE_DIGITS] * (data.shape[1] - 1)
        np.savetxt(fh, data, delimiter=",", fmt=fmt)


def read_estimate(path: Path) -> dict[str, Any]:
    """Header comments (``key -> text``) and columns (``name -> array``) of an estimate CSV."""
    from ahrskit.io.table import load_text_table
    from ahrskit.io.text_table import cells_of

    table = load_text_table(path)
    try:
        values = np.array(cells_of(table), dtype=np.float64)
    except ValueError:
        raise fail(path, "not an ahrskit estimate file (non-numeric cells)") from None
    values = values.reshape(len(table.rows), len(table.header))
    header = {k: (v if isinstance(v, str) else to_json(v)) for k, v in table.meta.items()}
    return {"header": header, "columns": {n: values[:, i] for i, n in enumerate(table.header)}}
