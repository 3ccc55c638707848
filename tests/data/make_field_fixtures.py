"""Write the small field-format fixtures of ``tests/test_formats_field.py`` (run from the root).

    .venv/bin/python tests/data/make_field_fixtures.py

One made-up motion (2 s at 100 Hz: slow roll/pitch sway, yaw turning) is written in each
format's own frame and units, laid out as the real tools lay them out:

* ``field/euroc/mav0/imu0/data.csv`` — EuRoC/ASL: ``#timestamp [ns]``, rad/s, m/s²;
* ``field/phyphox.zip`` — phyphox CSV export, one file per sensor, phone axes;
* ``field/sensorlogger/`` — Sensor Logger: ``time`` (ns since epoch), ``z, y, x``, phone axes,
  the magnetometer at 50 Hz and the accelerometer 3 ms after the gyro;
* ``field/ros2_bag/`` (sqlite3), ``field/ros2_mcap/`` (MCAP), ``field/ros1.bag`` — ROS bags
  (rosbags): sensor_msgs/Imu with orientation, sensor_msgs/MagneticField in tesla (FLU/ENU);
* ``field/px4.ulg`` — a minimal ULog written from the documented file format:
  sensor_combined, vehicle_magnetometer (gauss), vehicle_attitude (FRD/NED);
* ``field/ardupilot.bin`` — a minimal DataFlash log from the documented FMT layout: IMU,
  MAG (milligauss), ATT (centidegrees) (FRD/NED);
* ``field/truth.npz`` — the motion in ahrskit's frame (FLU/ENU) and units, to compare with.
"""

from __future__ import annotations

import shutil
import struct
import zipfile
from pathlib import Path

import numpy as np

from ahrskit import quaternion as Q
from ahrskit.io.frames import FRD_TO_FLU, flu_enu_to_frd_ned
from ahrskit.io.phone import PHONE_TO_AHRSKIT

OUT = Path(__file__).resolve().parent / "field"
N, RATE = 200, 100.0
N_ROS = 100  # samples in the ROS bags
FIELD_ENU_UT = np.array([0.0, 20.0, -44.0])
GRAVITY = 9.80665
EPOCH_NS = 1_700_000_000_000_000_000


def motion():
    """t (s), q (FLU→ENU), gyr (rad/s), acc (m/s²), mag (µT) in ahrskit's frame."""
    t = np.arange(N + 1) / RATE
    q = Q.from_euler(0.2 * np.sin(np.pi * t), 0.1 * np.cos(np.pi * t), 0.5 + 0.4 * t)
    dq = Q.multiply(Q.conjugate(q[:-1]), q[1:])
    gyr = 2.0 * dq[:, 1:] * np.sign(dq[:, :1]) * RATE
    q, t = q[:-1], t[:-1]
    acc = Q.rotate(Q.conjugate(q), np.tile([0.0, 0.0, GRAVITY], (N, 1)))
    mag = Q.rotate(Q.conjugate(q), np.tile(FIELD_ENU_UT, (N, 1)))
    return t, q, gyr, acc, mag


def _csv(path: Path, header: list[str], columns: list[np.ndarray], fmt: str = "%.9g") -> None:
    rows = np.column_stack(columns)
    lines = [",".join(header)] + [",".join(fmt % v for v in row) for row in rows]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def euroc(t, gyr, acc) -> None:
    folder = OUT / "euroc" / "mav0" / "imu0"
    folder.mkdir(parents=True)
    header = ["#timestamp [ns]", *(f"w_RS_S_{a} [rad s^-1]" for a in "xyz"),
              *(f"a_RS_S_{a} [m s^-2]" for a in "xyz")]
    stamps = [str(EPOCH_NS + round(s * 1e9)) for s in t]
    lines = [",".join(header)] + [
        ",".join([stamps[i], *(f"{v:.17g}" for v in (*gyr[i], *acc[i]))]) for i in range(N)
    ]
    (folder / "data.csv").write_text("\r\n".join(lines) + "\r\n")  # EuRoC ends lines CRLF


def phyphox(t, gyr, acc, mag) -> None:
    to_phone = PHONE_TO_AHRSKIT.T
    files = {
        "Gyroscope.csv": ("Gyroscope {} (rad/s)", "Absolute (rad/s)", gyr @ to_phone.T),
        "Accelerometer.csv": ("Acceleration {} (m/s^2)", "Absolute acceleration (m/s^2)",
                              acc @ to_phone.T),
        "Magnetometer.csv": ("Magnetic field {} (µT)", "Absolute field (µT)", mag @ to_phone.T),
    }
    with zipfile.ZipFile(OUT / "phyphox.zip", "w", zipfile.ZIP_DEFLATED) as zf:
        for name, (pattern, absolute, v) in files.items():
            header = ['"Time (s)"', *(f'"{pattern.format(a)}"' for a in "xyz"), f'"{absolute}"']
            rows = np.column_stack([t, v, np.linalg.norm(v, axis=1)])
            text = "\n".join([",".join(header)] + [",".join(f"{x:.9E}" for x in r) for r in rows])
            zf.writestr(name, text + "\n")
        zf.writestr("meta/device.csv", '"property","value"\n"deviceModel","Pixel 7"\n')


def sensorlogger(t, q, gyr, acc, mag) -> None:
    folder = OUT / "sensorlogger"
    folder.mkdir()
    to_phone = PHONE_TO_AHRSKIT.T

    def write(name, tt, v):
        ns = (EPOCH_NS + np.round(tt * 1e9)).astype(np.int64)
        rows = [f"{ns[i]},{tt[i]:.9g},{v[i, 2]:.9g},{v[i, 1]:.9g},{v[i, 0]:.9g}"
                for i in range(len(tt))]
        (folder / name).write_text("time,seconds_elapsed,z,y,x\n" + "\n".join(rows) + "\n")

    write("Gyroscope.csv", t, gyr @ to_phone.T)
    t_acc = t + 0.003
    acc_late = np.column_stack([np.interp(t_acc, t, acc[:, k]) for k in range(3)])
    write("TotalAcceleration.csv", t_acc, acc_late @ to_phone.T)
    write("Magnetometer.csv", t[::2], mag[::2] @ to_phone.T)
    (folder / "Metadata.csv").write_text("version,device name,platform\n3,Pixel 7,android\n")
    (folder / "Orientation.csv").write_text(
        "time,seconds_elapsed,qz,qy,qx,qw,roll,pitch,yaw\n"
        + "\n".join(f"{EPOCH_NS + int(s * 1e9)},{s},0,0,0,1,0,0,0" for s in t[:5]) + "\n")


def _ros_messages(store, t, q, gyr, acc, mag, ros1: bool):
    """(topic, msgtype, ns, message) of sensor_msgs/Imu and MagneticField, FLU/ENU."""
    T = store.types
    imu_t, mag_t = "sensor_msgs/msg/Imu", "sensor_msgs/msg/MagneticField"
    v3, cov = T["geometry_msgs/msg/Vector3"], np.zeros(9)
    for i in range(len(t)):
        ns = EPOCH_NS + round(t[i] * 1e9)
        stamp = T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
        extra = {"seq": i} if ros1 else {}
        header = T["std_msgs/msg/Header"](stamp=stamp, frame_id="imu_link", **extra)
        orientation = T["geometry_msgs/msg/Quaternion"](x=q[i, 1], y=q[i, 2], z=q[i, 3],
                                                       w=q[i, 0])
        imu = T[imu_t](
            header=header, orientation=orientation, orientation_covariance=cov,
            angular_velocity=v3(x=gyr[i, 0], y=gyr[i, 1], z=gyr[i, 2]),
            angular_velocity_covariance=cov,
            linear_acceleration=v3(x=acc[i, 0], y=acc[i, 1], z=acc[i, 2]),
            linear_acceleration_covariance=cov)
        yield "/imu/data", imu_t, ns, imu
        field = T[mag_t](header=header, magnetic_field=v3(*(mag[i] * 1e-6)),
                         magnetic_field_covariance=cov)
        yield "/imu/mag", mag_t, ns, field


def ros2_bag(t, q, gyr, acc, mag, name: str, storage: str) -> None:
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer(OUT / name, version=9, storage_plugin=plugin) as writer:
        conns: dict[str, object] = {}
        for topic, msgtype, ns, msg in _ros_messages(store, t, q, gyr, acc, mag, ros1=False):
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=store)
            writer.write(conns[topic], ns, store.serialize_cdr(msg, msgtype))


def ros1_bag(t, q, gyr, acc, mag) -> None:
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC)
    with Writer(OUT / "ros1.bag") as writer:
        conns: dict[str, object] = {}
        for topic, msgtype, ns, msg in _ros_messages(store, t, q, gyr, acc, mag, ros1=True):
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=store)
            writer.write(conns[topic], ns, store.serialize_ros1(msg, msgtype))


def _ulog_msg(kind: str, payload: bytes) -> bytes:
    return struct.pack("<HB", len(payload), ord(kind)) + payload


def px4_ulog(t, q, gyr, acc, mag) -> None:
    """ULog (docs.px4.io "ULog File Format"): header, flag bits, F, A and D messages."""
    q_frd = flu_enu_to_frd_ned(q)
    gyr_frd, acc_frd = gyr @ FRD_TO_FLU.T, acc @ FRD_TO_FLU.T
    mag_frd_ga = mag @ FRD_TO_FLU.T / 100.0
    us = (1_000_000 + np.round(t * 1e6)).astype(np.uint64)
    out = bytearray(b"ULog\x01\x12\x35" + bytes([1]) + struct.pack("<Q", 0))
    out += _ulog_msg("B", bytes(16) + struct.pack("<3Q", 0, 0, 0))
    formats = {
        "sensor_combined": "uint64_t timestamp;float[3] gyro_rad;float[3] accelerometer_m_s2;",
        "vehicle_magnetometer": "uint64_t timestamp;float[3] magnetometer_ga;",
        "vehicle_attitude": "uint64_t timestamp;float[4] q;",
    }
    for name, fields in formats.items():
        out += _ulog_msg("F", f"{name}:{fields}".encode())
    for msg_id, name in enumerate(formats):
        out += _ulog_msg("A", struct.pack("<BH", 0, msg_id) + name.encode())
    for i in range(N):
        out += _ulog_msg("D", struct.pack("<HQ6f", 0, us[i], *gyr_frd[i], *acc_frd[i]))
        if i % 2 == 0:
            out += _ulog_msg("D", struct.pack("<HQ3f", 1, us[i], *mag_frd_ga[i]))
        out += _ulog_msg("D", struct.pack("<HQ4f", 2, us[i], *q_frd[i]))
    (OUT / "px4.ulg").write_bytes(bytes(out))


def _df_fmt(type_id: int, name: str, fmt: str, columns: str) -> bytes:
    sizes = {"Q": 8, "B": 1, "f": 4, "h": 2, "c": 2, "C": 2, "n": 4, "N": 16, "Z": 64}
    length = 3 + sum(sizes[c] for c in fmt)
    body = struct.pack("<BB4s16s64s", type_id, length, name.encode(), fmt.encode(),
                       columns.encode())
    return b"\xa3\x95\x80" + body


def ardupilot_bin(t, q, gyr, acc, mag) -> None:
    """DataFlash (ArduPilot "DataFlash log" docs): FMT messages, then IMU, MAG, ATT."""
    q_frd = flu_enu_to_frd_ned(q)
    euler = np.degrees(Q.to_euler(q_frd))
    gyr_frd, acc_frd = gyr @ FRD_TO_FLU.T, acc @ FRD_TO_FLU.T
    mag_mg = np.round(mag @ FRD_TO_FLU.T * 10.0).astype(int)
    us = (5_000_000 + np.round(t * 1e6)).astype(np.uint64)
    out = bytearray(_df_fmt(0x80, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns"))
    out += _df_fmt(1, "IMU", "QBffffff", "TimeUS,I,GyrX,GyrY,GyrZ,AccX,AccY,AccZ")
    out += _df_fmt(2, "MAG", "QBhhh", "TimeUS,I,MagX,MagY,MagZ")
    out += _df_fmt(3, "ATT", "QccccCCCC", "TimeUS,DesRoll,Roll,DesPitch,Pitch,DesYaw,Yaw,"
                   "ErrRP,ErrYaw")
    for i in range(N):
        out += b"\xa3\x95\x01" + struct.pack("<QB6f", us[i], 0, *gyr_frd[i], *acc_frd[i])
        if i % 2 == 0:
            out += b"\xa3\x95\x02" + struct.pack("<QB3h", us[i], 0, *mag_mg[i])
            roll, pitch, yaw = (round(v * 100) for v in euler[i])
            out += b"\xa3\x95\x03" + struct.pack("<Q4h4H", us[i], roll, roll, pitch, pitch,
                                                 yaw % 36000, yaw % 36000, 0, 0)
    (OUT / "ardupilot.bin").write_bytes(bytes(out))


def main() -> None:
    if OUT.exists():
        shutil.rmtree(OUT)
    OUT.mkdir()
    t, q, gyr, acc, mag = motion()
    np.savez_compressed(OUT / "truth.npz", t=t, q=q, gyr=gyr, acc=acc, mag=mag)
    euroc(t, gyr, acc)
    phyphox(t, gyr, acc, mag)
    sensorlogger(t, q, gyr, acc, mag)
    first = slice(0, N_ROS)  # a message costs ~300 bytes in a bag: keep them small
    ros = (t[first], q[first], gyr[first], acc[first], mag[first])
    ros2_bag(*ros, "ros2_bag", "sqlite3")
    ros2_bag(*ros, "ros2_mcap", "mcap")
    ros1_bag(*ros)
    px4_ulog(t, q, gyr, acc, mag)
    ardupilot_bin(t, q, gyr, acc, mag)
    total = sum(f.stat().st_size for f in OUT.rglob("*") if f.is_file())
    print(f"wrote {OUT} ({total / 1024:.0f} kB)")


if __name__ == "__main__":
    main()
