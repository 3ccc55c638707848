"""The one table of file formats: suffix → module, for reading, writing and estimates.

Every format lives in one module of :mod:`ahrskit.io` holding its reader and, where it has
one, its writer. A module is imported only when its format is used (the optional packages
of the field formats are imported only then). Roles and what the module provides:

* ``recording_reader`` — ``read(path, options) -> Recording``;
* ``recording_writer`` — ``RecordingFileWriter(path, device, rate_hz, meta)``;
* ``estimate_writer`` / ``estimate_reader`` — ``write_estimate(path, table)`` /
  ``read_estimate(path) -> table`` (see :mod:`ahrskit.io.estimate_file`).
"""

from __future__ import annotations

import importlib
import importlib.util
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

from ahrskit.io._common import fail

__all__ = ["FORMATS", "FileFormat", "folder_format", "format_module", "readable_suffixes"]

READ = ("recording_reader",)
ALL = ("recording_reader", "recording_writer", "estimate_writer", "estimate_reader")
#: Pseudo-suffix of formats that are a folder.
FOLDER = "/"


@dataclass(frozen=True)
class FileFormat:
    """One readable (and maybe writable) format."""

    name: str
    suffixes: tuple[str, ...]
    module: str
    roles: tuple[str, ...]
    description: str
    extra: str | None = None  # pip extra of ahrskit that brings the package
    requires: str | None = None  # module the format needs

    def available(self) -> bool:
        """Whether the package the format needs is installed."""
        return self.requires is None or importlib.util.find_spec(self.requires) is not None

    def install_hint(self) -> str:
        """The command that installs what the format needs (empty when nothing)."""
        return f".venv/bin/pip install -e '.[{self.extra}]'" if self.extra else ""


FORMATS: tuple[FileFormat, ...] = (
    FileFormat("ahrskit HDF5", (".h5", ".hdf5"), "ahrskit.io.hdf5_format", ALL,
               "ahrskit's recordings and estimates; BROAD trials (told apart by content)"),
    FileFormat("ahrskit CSV", (".csv",), "ahrskit.io.csv_format", ALL,
               "ahrskit's CSV recording (units in the column names) and estimates"),
    FileFormat("delimited text", (".csv", ".tsv", ".txt", ".dat"), "ahrskit.io.csv_format", READ,
               "any CSV/TSV (, ; tab or spaces): columns and units from the header, x-io, "
               "Arduino AccX..MagZ, phyphox single-file exports"),
    FileFormat("EuRoC / ASL", (".csv",), "ahrskit.io.csv_format", READ,
               "imu0/data.csv: #timestamp [ns], w_RS_S_* [rad s^-1], a_RS_S_* [m s^-2]"),
    FileFormat("MATLAB", (".mat",), "ahrskit.io.mat_format",
               ("recording_reader", "estimate_writer", "estimate_reader"),
               "BROAD trials; estimates for MATLAB users (scipy.io.savemat)"),
    FileFormat("phone logger", (".zip", FOLDER), "ahrskit.io.phone", READ,
               "Sensor Logger and phyphox exports: one CSV per sensor, merged onto the "
               "gyroscope's timestamps"),
    FileFormat("PX4 ULog", (".ulg",), "ahrskit.io.ulog", READ,
               "sensor_combined, vehicle_magnetometer/sensor_mag, vehicle_attitude reference",
               extra="ulog", requires="pyulog"),
    FileFormat("ROS bag", (".bag", ".db3", ".mcap", FOLDER), "ahrskit.io.rosbag", READ,
               "ROS 1/ROS 2 bags, MCAP: sensor_msgs/Imu, sensor_msgs/MagneticField",
               extra="ros", requires="rosbags"),
    FileFormat("ArduPilot DataFlash", (".bin",), "ahrskit.io.dataflash", READ,
               "IMU, MAG and ATT messages of a .bin log", extra="ardupilot",
               requires="pymavlink"),
)


def readable_suffixes() -> tuple[str, ...]:
    """Every file suffix :func:`ahrskit.io.load` reads (in registry order)."""
    out: list[str] = []
    for fmt in FORMATS:
        if "recording_reader" in fmt.roles:
            out += [s for s in fmt.suffixes if s != FOLDER and s not in out]
    return tuple(out)


def folder_format(path: Path) -> FileFormat | None:
    """The format of a folder that is one recording (a phone export, a ROS 2 bag), or None."""
    if (path / "metadata.yaml").is_file():
        return next(f for f in FORMATS if f.module == "ahrskit.io.rosbag")
    from ahrskit.io.phone import is_phone_export

    if is_phone_export(path):
        return next(f for f in FORMATS if f.module == "ahrskit.io.phone")
    return None


def find_format(path: str | Path, role: str) -> FileFormat:
    """The first format with the path's suffix (or folder) and ``role``; raise otherwise."""
    path = Path(path)
    if role == "recording_reader" and path.is_dir():
        fmt = folder_format(path)
        if fmt is None:
            raise fail(path, "a folder that is neither a phone logger export (Gyroscope.csv, "
                       "Accelerometer.csv, ...) nor a ROS 2 bag (metadata.yaml)")
        return fmt
    suffix = path.suffix.lower()
    for fmt in FORMATS:
        if suffix in fmt.suffixes and role in fmt.roles:
            return fmt
    options = sorted({s for f in FORMATS if role in f.roles for s in f.suffixes if s != FOLDER})
    what = {"recording_reader": "readable", "estimate_reader": "readable"}.get(role, "writable")
    kind = "estimate" if "estimate" in role else "recording"
    raise fail(path, f"unknown {kind} suffix {suffix!r}; {what}: {', '.join(options)}")


def format_module(path: str | Path, role: str) -> ModuleType:
    """The module of the format for ``path`` and ``role``; a missing extra is named."""
    fmt = find_format(path, role)
    if not fmt.available():
        raise fail(path, f"reading {fmt.name} needs the package {fmt.requires!r}: "
                   f"{fmt.install_hint()}")
    return importlib.import_module(fmt.module)
