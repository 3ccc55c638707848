"""The load report: what a reader read, assumed, ignored and skipped, in one place.

Every :func:`ahrskit.io.load` puts one :class:`LoadReport` in ``Recording.meta["load_report"]``;
``report.to_dict()`` is plain JSON, ``report.summary()`` the lines a command prints.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

__all__ = ["LoadReport", "SkippedRow"]

#: Skipped rows listed by :meth:`LoadReport.summary` (all of them are in ``skipped``).
SUMMARY_ROWS = 5


@dataclass(frozen=True)
class SkippedRow:
    """One row (or sample) left out: its line in the file (1-based; sample index for binary
    formats) and why."""

    line: int
    reason: str


@dataclass
class LoadReport:
    """What one file gave.

    Attributes
    ----------
    source : str
        The file (or folder) read.
    format : str
        The format it was read as (``csv``, ``ahrskit-hdf5``, ``euroc``, ``ulog``, …).
    samples : int
        Samples in the recording.
    read : dict[str, str]
        Quantity (``gyr``, ``acc``, ``mag``, ``time``, ``quat_ref``, …) → where it came from
        and in which unit, e.g. ``"Gyroscope X/Y/Z (deg/s)"``.
    assumed : list of str
        Everything the reader decided without being told (a unit from the magnitudes, a
        frame conversion, the rows merged onto the gyro's timestamps, a text encoding).
    ignored : list of str
        Columns (or topics, messages) not used.
    skipped : list of SkippedRow
        Rows left out, each with its line and reason (broken rows, time out of order).
    mag_zero_rows : int
        Magnetometer rows that are exactly (0, 0, 0) (kept as they are; not a field).
    mag_invalid_rows : int
        Magnetometer rows flagged invalid by the device (``Recording.mag_valid`` False).
    """

    source: str
    format: str
    samples: int = 0
    read: dict[str, str] = field(default_factory=dict)
    assumed: list[str] = field(default_factory=list)
    ignored: list[str] = field(default_factory=list)
    skipped: list[SkippedRow] = field(default_factory=list)
    mag_zero_rows: int = 0
    mag_invalid_rows: int = 0

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form (skipped rows as ``{"line": n, "reason": "..."}``)."""
        return asdict(self)

    def count_magnetometer(self, mag: np.ndarray | None, mag_valid: np.ndarray | None) -> None:
        """Count all-zero and device-flagged magnetometer rows (their values stay as read)."""
        if mag is not None:
            self.mag_zero_rows = int(np.count_nonzero(np.all(mag == 0.0, axis=1)))
        if mag_valid is not None:
            self.mag_invalid_rows = int(np.count_nonzero(~mag_valid))

    def summary(self) -> list[str]:
        """Short human-readable lines: read, assumed, ignored, skipped (first few), mag."""
        out = [f"read {self.samples} samples as {self.format}: "
               + "; ".join(f"{k} from {v}" for k, v in self.read.items())]
        out += [f"assumed: {a}" for a in self.assumed]
        if self.ignored:
            out.append(f"ignored: {', '.join(self.ignored)}")
        if self.skipped:
            out.append(f"skipped {len(self.skipped)} row(s):")
            out += [f"  line {s.line}: {s.reason}" for s in self.skipped[:SUMMARY_ROWS]]
            if len(self.skipped) > SUMMARY_ROWS:
                out.append(f"  ... and {len(self.skipped) - SUMMARY_ROWS} more")
        if self.mag_zero_rows:
            out.append(f"magnetometer: {self.mag_zero_rows} row(s) are (0, 0, 0): not a field")
        if self.mag_invalid_rows:
            out.append(f"magnetometer: {self.mag_invalid_rows} row(s) flagged invalid by the "
                       "device")
        return out
