"""ROS 1 bags, ROS 2 bags (sqlite3 or MCAP storage) via ``rosbags`` (extra ``ros``).

Read: the first ``sensor_msgs/Imu`` topic (``angular_velocity`` rad/s, ``linear_acceleration``
m/s², ``orientation`` as the reference unless its covariance[0] is −1, REP 145), and the
first ``sensor_msgs/MagneticField`` topic (tesla → µT). Times are the messages' header
stamps. ROS's frames (REP 103: body x-forward, y-left, z-up; earth ENU) are ahrskit's, so
only units change. A ``.db3``/``.mcap`` file is read through the bag folder that holds it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ahrskit.io._common import LoadOptions, fail
from ahrskit.io._merge import merged_recording
from ahrskit.io.recording import Recording
from ahrskit.io.report import LoadReport

__all__ = ["read"]

IMU = "sensor_msgs/msg/Imu"
MAG = "sensor_msgs/msg/MagneticField"
TESLA_TO_UT = 1e6


def _bag_paths(path: Path) -> list[Path]:
    if path.suffix.lower() in (".db3", ".mcap") and (path.parent / "metadata.yaml").is_file():
        return [path.parent]
    return [path]


def _stamp(msg: Any) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def _collect(reader: Any, connections: list[Any], kind: str) -> dict[str, list]:
    out: dict[str, list] = {"t": [], "v": [], "q": []}
    for conn, _, raw in reader.messages(connections=connections):
        msg = reader.deserialize(raw, conn.msgtype)
        out["t"].append(_stamp(msg))
        if kind == "imu":
            w, a, o = msg.angular_velocity, msg.linear_acceleration, msg.orientation
            out["v"].append((w.x, w.y, w.z, a.x, a.y, a.z))
            valid = msg.orientation_covariance[0] != -1 and (o.w, o.x, o.y, o.z) != (0, 0, 0, 0)
            out["q"].append((o.w, o.x, o.y, o.z) if valid else (np.nan,) * 4)
        else:
            m = msg.magnetic_field
            out["v"].append((m.x, m.y, m.z))
    return out


def read(path: Path, options: LoadOptions) -> Recording:
    """Read IMU (and magnetometer) messages of a bag into a :class:`Recording`."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    try:
        reader = AnyReader(_bag_paths(path), default_typestore=get_typestore(Stores.ROS2_HUMBLE))
        reader.open()
    except Exception as exc:  # rosbags raises its own error classes for damaged bags
        raise fail(path, f"not a readable ROS bag ({type(exc).__name__}: {exc})") from None
    report = LoadReport(str(path), "rosbag")
    try:
        by_type: dict[str, list] = {}
        for conn in sorted(reader.connections, key=lambda c: c.topic):
            by_type.setdefault(conn.msgtype, []).append(conn)
        if IMU not in by_type:
            raise fail(path, f"no sensor_msgs/Imu topic; topics: "
                       f"{', '.join(sorted({c.topic for c in reader.connections}))}")
        imu_conn = by_type[IMU][0]
        mag_conn = by_type.get(MAG, [None])[0]
        used = {imu_conn.topic} | ({mag_conn.topic} if mag_conn else set())
        report.ignored = sorted({c.topic for c in reader.connections} - used)
        imu = _collect(reader, [imu_conn], "imu")
        mag = _collect(reader, [mag_conn], "mag") if mag_conn else None
    finally:
        reader.close()
    t = np.asarray(imu["t"])
    v = np.asarray(imu["v"], dtype=np.float64)
    q = np.asarray(imu["q"], dtype=np.float64)
    report.read = {"gyr": f"{imu_conn.topic} angular_velocity [rad/s]",
                   "acc": f"{imu_conn.topic} linear_acceleration [m/s²]"}
    order = np.argsort(t, kind="stable")
    t, v, q = t[order], v[order], q[order]
    ref = None
    if np.isfinite(q).all():
        ref = (t, q)
        report.read["quat_ref"] = f"{imu_conn.topic} orientation (REP 103: FLU to ENU)"
    mag_stream = None
    if mag is not None:
        t_m = np.asarray(mag["t"])
        mag_stream = (t_m[np.argsort(t_m)], np.asarray(mag["v"])[np.argsort(t_m)] * TESLA_TO_UT)
        report.read["mag"] = f"{mag_conn.topic} magnetic_field [T]"
    return merged_recording(path, "rosbag", report, t, v[:, :3], (t, v[:, 3:]), mag_stream, ref)
