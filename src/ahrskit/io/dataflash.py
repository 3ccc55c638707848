"""ArduPilot DataFlash logs (``.bin``) via ``pymavlink`` (extra ``ardupilot``).

Read: ``IMU`` (instance 0: ``GyrX..Z`` rad/s, ``AccX..Z`` m/s², ``TimeUS``), ``MAG``
(instance 0, ``MagX..Z`` milligauss → µT) and ``ATT`` (``Roll``, ``Pitch``, ``Yaw`` in
degrees, ZYX) as the reference. ArduPilot's body frame is FRD and its earth frame NED;
both are turned into ahrskit's FLU and ENU (:mod:`ahrskit.io.frames`). The magnetometer
and the reference are interpolated onto the gyro's timestamps.
"""

from __future__ import annotations

import contextlib
import io
import re
from pathlib import Path

import numpy as np

from ahrskit import quaternion
from ahrskit.io._common import LoadOptions, fail
from ahrskit.io._merge import merged_recording
from ahrskit.io.frames import FRD_TO_FLU, frd_ned_to_flu_enu
from ahrskit.io.recording import Recording
from ahrskit.io.report import LoadReport, SkippedRow

__all__ = ["read"]

MILLIGAUSS_TO_UT = 0.1
_FIELDS = {
    "IMU": ("TimeUS", "GyrX", "GyrY", "GyrZ", "AccX", "AccY", "AccZ"),
    "MAG": ("TimeUS", "MagX", "MagY", "MagZ"),
    "ATT": ("TimeUS", "Roll", "Pitch", "Yaw"),
}


def _messages(path: Path, report: LoadReport) -> dict[str, np.ndarray]:
    from pymavlink import DFReader

    rows: dict[str, list] = {k: [] for k in _FIELDS}
    notes = io.StringIO()  # pymavlink prints every damaged byte it skips
    with contextlib.redirect_stdout(notes):
        try:
            reader = DFReader.DFReader_binary(str(path))
        except Exception as exc:  # pymavlink raises bare exceptions for damaged files
            why = f"{type(exc).__name__}: {exc}"
            raise fail(path, f"not a readable DataFlash log ({why})") from None
        try:
            while (msg := reader.recv_match(type=list(_FIELDS))) is not None:
                kind = msg.get_type()
                if getattr(msg, "I", 0) != 0:
                    continue  # a second IMU or compass
                rows[kind].append([getattr(msg, f) for f in _FIELDS[kind]])
        finally:
            reader.close()
    bad = re.findall(r"bad header 0x[0-9a-f]+ at (\d+)", notes.getvalue())
    if bad:
        report.skipped.append(SkippedRow(int(bad[0]), f"{len(bad)} damaged byte(s) skipped "
                                         "(line = byte offset of the first)"))
    return {k: np.asarray(v, dtype=np.float64).reshape(-1, len(_FIELDS[k]))
            for k, v in rows.items()}


def read(path: Path, options: LoadOptions) -> Recording:
    """Read IMU, MAG and ATT messages of a DataFlash log."""
    report = LoadReport(str(path), "dataflash")
    rows = _messages(path, report)
    imu = rows["IMU"]
    if imu.shape[0] == 0:
        raise fail(path, "no IMU messages in the log")
    t = imu[:, 0] * 1e-6
    report.read = {"gyr": "IMU GyrX/Y/Z [rad/s]", "acc": "IMU AccX/Y/Z [m/s²]"}
    mag = None
    if rows["MAG"].shape[0]:
        m = rows["MAG"]
        mag = (m[:, 0] * 1e-6, m[:, 1:] @ FRD_TO_FLU.T * MILLIGAUSS_TO_UT)
        report.read["mag"] = "MAG MagX/Y/Z [mG]"
    ref = None
    if rows["ATT"].shape[0]:
        a = rows["ATT"]
        q_ned = quaternion.from_euler(*np.radians(a[:, 1:]).T)
        ref = (a[:, 0] * 1e-6, frd_ned_to_flu_enu(q_ned))
        report.read["quat_ref"] = "ATT Roll/Pitch/Yaw [deg]"
    report.assumed.append("ArduPilot frames FRD/NED turned into ahrskit's FLU/ENU")
    return merged_recording(path, "dataflash", report, t, imu[:, 1:4] @ FRD_TO_FLU.T,
                            (t, imu[:, 4:7] @ FRD_TO_FLU.T), mag, ref)
