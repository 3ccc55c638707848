"""Estimate files (``.csv``, ``.h5``/``.hdf5``, ``.mat``): one layout, every column with its unit.

Columns (CSV; the same arrays in HDF5 and MATLAB): ``t_s``, ``q_w, q_x, q_y, q_z`` (or
``q_x, q_y, q_z, q_w`` with ``quat_order="xyzw"``, as ROS and scipy use), ``roll_deg,
pitch_deg, yaw_deg`` (ZYX Euler angles of the sensor-to-earth quaternion), ``heading_deg``
(compass heading: 0° = north, clockwise; ENU: (90° − yaw) mod 360, NED: yaw mod 360), then
the method's diagnostics named with their unit (``gyr_bias_x_rad_s``, ``sigma_att_x_rad``,
``mag_disturbed``). Values have 9 significant digits (time 15). Header lines / attributes:
``method``, ``frame``, ``params`` (JSON), ``quat_order``, ``diagnostics`` (JSON: name →
columns and type, so that :func:`load_estimate` gives back the same keys for every format).
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ahrskit.io._common import fail, to_json

__all__ = ["EstimateTable", "heading_from_yaw_deg", "load_estimate", "save_estimate"]

EULER_COLUMNS = ("roll_deg", "pitch_deg", "yaw_deg")
QUAT_ORDERS = {"wxyz": (0, 1, 2, 3), "xyzw": (1, 2, 3, 0)}
#: Unit suffix of the known diagnostics (SI, as the methods document them).
DIAG_UNITS = {
    "gyr_bias": "rad_s", "gyr_bias_sigma": "rad_s", "sigma_att": "rad", "acc_roll": "rad",
    "acc_pitch": "rad", "mag_yaw": "rad", "delta": "rad", "innov_mag": "rad",
    "velocity": "m_s",
}
#: Diagnostics whose columns have units of their own.
DIAG_COLUMNS = {"mag_ref": ["mag_ref_norm_ut", "mag_ref_dip_rad"]}


def heading_from_yaw_deg(yaw_deg: ArrayLike, frame: str) -> NDArray[np.float64]:
    """Compass heading in degrees, 0 = north, clockwise, in [0, 360).

    ENU yaw is counter-clockwise from east: heading = (90° − yaw) mod 360; NED yaw is
    clockwise from north: heading = yaw mod 360.
    """
    yaw = np.asarray(yaw_deg, dtype=np.float64)
    heading = (90.0 - yaw) if frame.upper() == "ENU" else yaw
    return np.mod(heading, 360.0)


def _params_dict(params: Any) -> dict[str, Any]:
    if dataclasses.is_dataclass(params) and not isinstance(params, type):
        return dataclasses.asdict(params)
    if isinstance(params, dict):
        return params
    return {}


@dataclass
class EstimateTable:
    """The arrays of one estimate file, format-independent."""

    t_s: NDArray[np.float64]
    quat: NDArray[np.float64]  # (N, 4) w, x, y, z
    euler_deg: NDArray[np.float64]
    heading_deg: NDArray[np.float64]
    method: str
    frame: str
    params: dict[str, Any]
    diagnostics: dict[str, NDArray[Any]] = field(default_factory=dict)
    quat_order: str = "wxyz"

    def unit_of(self, name: str) -> str:
        """Unit suffix of diagnostic ``name`` ("" for flags and unitless signals)."""
        if self.diagnostics[name].dtype == bool:
            return ""
        return DIAG_UNITS.get(name, "")

    def diag_columns(self, name: str) -> list[str]:
        """Column names of diagnostic ``name`` (its unit as the last part)."""
        arr = self.diagnostics[name]
        if name in DIAG_COLUMNS and arr.ndim == 2 and arr.shape[1] == len(DIAG_COLUMNS[name]):
            return list(DIAG_COLUMNS[name])
        unit = f"_{self.unit_of(name)}" if self.unit_of(name) else ""
        if arr.ndim == 1:
            return [f"{name}{unit}"]
        parts = "xyz" if arr.shape[1] == 3 else [str(i) for i in range(arr.shape[1])]
        return [f"{name}_{p}{unit}" for p in parts]

    def quat_ordered(self) -> NDArray[np.float64]:
        """The quaternions in ``quat_order``."""
        return self.quat[:, list(QUAT_ORDERS[self.quat_order])]

    def columns(self) -> tuple[list[str], list[NDArray[Any]]]:
        """Column names and the blocks that fill them, in file order."""
        names = ["t_s", *(f"q_{c}" for c in self.quat_order), *EULER_COLUMNS, "heading_deg"]
        blocks = [self.t_s[:, None], self.quat_ordered(), self.euler_deg, self.heading_deg]
        for name, arr in self.diagnostics.items():
            names += self.diag_columns(name)
            blocks.append(arr)
        return names, blocks

    def header(self) -> dict[str, str]:
        """Text attributes: method, frame, params and diagnostics layout (JSON)."""
        layout = {n: {"columns": self.diag_columns(n), "bool": bool(a.dtype == bool)}
                  for n, a in self.diagnostics.items()}
        return {"method": self.method, "frame": self.frame, "params": to_json(self.params),
                "quat_order": self.quat_order, "diagnostics": to_json(layout)}


def _table(est: Any, t_s: ArrayLike | None, quat_order: str) -> EstimateTable:
    quat = np.asarray(est.quat, dtype=np.float64)
    n = quat.shape[0]
    if t_s is None:
        t_s = getattr(est, "t_s", None)
        if t_s is None:
            raise ValueError("the estimate has no t_s; pass t_s (s) to save_estimate")
    t = np.asarray(t_s, dtype=np.float64)
    if t.shape != (n,):
        raise ValueError(f"t_s must have shape ({n},) like the estimate; got {t.shape}")
    if quat_order not in QUAT_ORDERS:
        raise ValueError(f"quat_order must be 'wxyz' or 'xyzw'; got {quat_order!r}")
    diagnostics = {}
    for name, value in (est.diagnostics or {}).items():
        arr = np.asarray(value)
        if arr.shape[:1] == (n,) and arr.ndim <= 2 and arr.dtype.kind in "biuf":
            diagnostics[name] = arr  # per-sample signals only
    euler_deg = np.degrees(np.asarray(est.euler, dtype=np.float64))
    heading = getattr(est, "heading_deg", None)
    if heading is None:
        heading = heading_from_yaw_deg(euler_deg[:, 2], est.frame)
    return EstimateTable(t, quat, euler_deg, np.asarray(heading, dtype=np.float64), est.method,
                         est.frame, _params_dict(est.params), diagnostics, quat_order)


def save_estimate(
    path: str | Path, est: Any, t_s: ArrayLike | None = None, *, quat_order: str = "wxyz",
    overwrite: bool = False,
) -> Path:
    """Write an :class:`ahrskit.Estimate` to ``path`` (.csv, .h5, .hdf5, .mat).

    Parameters
    ----------
    path : str or Path
        Output file (suffix picks the format); an existing file is kept unless ``overwrite``.
    est : Estimate
        Quaternions (N, 4), method, params, frame, diagnostics of (N,) or (N, k) arrays.
    t_s : array (N,), optional
        Timestamps in s (default ``est.t_s``).
    quat_order : {"wxyz", "xyzw"}
        Order of the quaternion columns in the file (``xyzw`` for ROS/scipy).
    overwrite : bool
        Replace an existing file (default: refuse, naming ``--force``).
    """
    from ahrskit.io.registry import format_module
    from ahrskit.io.writer import check_output_path

    table = _table(est, t_s, quat_order)
    module = format_module(path, "estimate_writer")
    path = check_output_path(path, overwrite)
    module.write_estimate(path, table)
    return path


def _diagnostics_from_columns(path: Path, layout: dict, columns: dict[str, NDArray]) -> dict:
    out = {}
    for name, info in layout.items():
        missing = [c for c in info["columns"] if c not in columns]
        if missing:
            raise fail(path, f"diagnostic {name!r}: missing column(s) {', '.join(missing)}")
        arr = np.column_stack([columns[c] for c in info["columns"]])
        if len(info["columns"]) == 1:
            arr = arr[:, 0]
        out[name] = arr != 0 if info.get("bool") else arr
    return out


def load_estimate(path: str | Path) -> Any:
    """Read a file of :func:`save_estimate` back into an :class:`ahrskit.Estimate`.

    ``params`` is the dict of the parameters used; ``diagnostics`` have the same keys as
    when saved, whatever the format; ``t_s`` is set.
    """
    from ahrskit.api import Estimate
    from ahrskit.io.registry import format_module

    path = Path(path)
    if not path.is_file():
        raise fail(path, "no such file")
    raw = format_module(path, "estimate_reader").read_estimate(path)
    header = raw["header"]
    try:
        layout = json.loads(header.get("diagnostics", "{}"))
        params = json.loads(header.get("params", "{}"))
        order = header.get("quat_order", raw.get("arrays", {}).get("order", "wxyz"))
        if "columns" in raw:
            cols = raw["columns"]
            t_s = cols["t_s"]
            quat = np.column_stack([cols[f"q_{c}"] for c in "wxyz"])
            diagnostics = _diagnostics_from_columns(path, layout, cols)
        else:
            arrays = raw["arrays"]
            t_s = np.asarray(arrays["t_s"], dtype=np.float64).reshape(-1)
            back = np.argsort(QUAT_ORDERS[order])
            quat = np.asarray(arrays["quat"], dtype=np.float64).reshape(-1, 4)[:, back]
            diagnostics = {k: (np.asarray(v) != 0 if layout.get(k, {}).get("bool")
                               else np.asarray(v)) for k, v in raw["diagnostics"].items()}
    except (KeyError, json.JSONDecodeError) as exc:
        raise fail(path, f"not an ahrskit estimate file ({exc})") from None
    return Estimate(quat=quat, method=header.get("method", ""), params=params,
                    frame=header.get("frame", "ENU"), diagnostics=diagnostics, t_s=t_s)
