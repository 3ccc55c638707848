"""Streaming recording writers (base class), :func:`open_writer` and :func:`save`.

:func:`open_writer` picks the format from the suffix in :mod:`ahrskit.io.registry`:
``.h5``/``.hdf5`` (:mod:`ahrskit.io.hdf5_format`, SWMR, flushed after every append, readable
after a kill) or ``.csv`` (:mod:`ahrskit.io.csv_format`, line-buffered). An existing file is
never replaced unless ``overwrite=True``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ahrskit.io._common import fail

__all__ = ["RecordingWriter", "check_output_path", "open_writer", "save"]

#: Per-sample fields a writer stores, in file order, with their trailing shape.
FIELDS: dict[str, tuple[int, ...]] = {
    "t_s": (),
    "gyr": (3,),
    "acc": (3,),
    "mag": (3,),
    "quat_ref": (4,),
    "movement": (),
    "mag_valid": (),
    "seq": (),
    "status": (),
}
FLOAT_FIELDS = ("t_s", "gyr", "acc", "mag", "quat_ref")
BOOL_FIELDS = ("movement", "mag_valid")
INT_FIELDS = ("seq", "status")
#: Fields that may hold NaN (the reference where it was lost).
NAN_FIELDS = ("quat_ref",)


def check_output_path(path: str | Path, overwrite: bool) -> Path:
    """The output path, checked before any work: its folder exists, no file is replaced."""
    path = Path(path)
    if path.exists() and not overwrite:
        raise fail(path, "exists; refusing to overwrite it (pass --force, or overwrite=True)")
    if not path.parent.is_dir():
        raise fail(path, f"folder {str(path.parent)!r} does not exist; create it first")
    return path


def open_writer(
    path: str | Path,
    *,
    device: dict[str, Any] | None,
    rate_hz: float | None,
    meta: dict[str, Any] | None = None,
    overwrite: bool = False,
) -> RecordingWriter:
    """Open a recording for streaming appends (format from the suffix: .h5/.hdf5 or .csv).

    Parameters
    ----------
    path : str or Path
        Output file.
    device : dict or None
        Device description (``DeviceConfig.to_dict()``, or the ``DeviceConfig`` itself:
        chip name and ranges); read back as ``Recording.meta["device"]``.
    rate_hz : float or None
        Nominal sample rate in Hz (None if only timestamps are meaningful).
    meta : dict, optional
        Any other JSON-serialisable metadata (firmware hello frame, host, ...).
    overwrite : bool
        Replace an existing file (default: refuse, naming ``--force``).
    """
    from ahrskit.io.registry import format_module

    module = format_module(path, "recording_writer")
    path = check_output_path(path, overwrite)
    if device is not None and hasattr(device, "to_dict"):
        device = device.to_dict()  # an ahrskit.sensors.DeviceConfig
    if rate_hz is not None and not (np.isfinite(rate_hz) and rate_hz > 0):
        raise ValueError(f"rate_hz must be positive and finite (Hz); got {rate_hz!r}")
    return module.RecordingFileWriter(path, device, rate_hz, meta or {})


def save(path: str | Path, recording: Any, *, overwrite: bool = False) -> Path:
    """Write a :class:`~ahrskit.io.Recording` so that :func:`ahrskit.io.load` reads it back.

    Everything is kept: ``t_s`` (``k / rate_hz`` when absent), ``gyr``, ``acc``, ``mag``,
    ``quat_ref``, ``movement``, ``mag_valid``, ``rate_hz``, ``meta["device"]``, integer
    ``meta["seq"]``/``meta["status"]`` and the JSON-serialisable rest of ``meta`` (not the
    source's load report). Format from the suffix (``.h5``, ``.hdf5``, ``.csv``).
    """
    meta = dict(recording.meta)
    device = meta.pop("device", None)
    seq, status = meta.pop("seq", None), meta.pop("status", None)
    for key in ("load_report", "source", "format", "units"):
        meta.pop(key, None)
    meta = {k: v for k, v in meta.items() if not isinstance(v, np.ndarray) or v.ndim == 0}
    with open_writer(path, device=device, rate_hz=recording.rate_hz, meta=meta,
                     overwrite=overwrite) as writer:
        writer.append(
            recording.time_s, recording.gyr, recording.acc, recording.mag, seq=seq,
            status=status, quat_ref=recording.quat_ref, movement=recording.movement,
            mag_valid=getattr(recording, "mag_valid", None),
        )
    return Path(path)


class RecordingWriter:
    """Base of the streaming writers: validation of appended blocks, context manager.

    Subclasses implement ``_write(fields)`` (a dict of validated arrays) and ``_close()``.
    The set of fields (with or without ``mag``, ``seq``, ...) is fixed by the first
    :meth:`append`.
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        self.n_samples = 0
        self._fields: tuple[str, ...] | None = None
        self._last_t = -np.inf
        self.closed = False

    def append(
        self,
        t_s: ArrayLike,
        gyr: ArrayLike,
        acc: ArrayLike,
        mag: ArrayLike | None = None,
        seq: ArrayLike | None = None,
        status: ArrayLike | None = None,
        *,
        quat_ref: ArrayLike | None = None,
        movement: ArrayLike | None = None,
        mag_valid: ArrayLike | None = None,
    ) -> None:
        """Append ``n`` samples and flush them to disk.

        Parameters
        ----------
        t_s : array (n,)
            Timestamps in s, strictly increasing (also across appends).
        gyr, acc : array (n, 3)
            Angular rate in rad/s, specific force in m/s² (sensor frame).
        mag : array (n, 3), optional
            Magnetic field in µT, accel/gyro frame.
        seq, status : array (n,) of int, optional
            Frame sequence numbers, per-sample status flags of the device.
        quat_ref : array (n, 4), optional
            Reference orientation ``[w, x, y, z]`` sensor-to-ENU (NaN where unknown).
        movement, mag_valid : array (n,) of bool, optional
            Evaluation mask; magnetometer samples that hold a measurement.
        """
        if self.closed:
            raise ValueError(f"{self.path}: append() on a closed writer")
        given = dict(t_s=t_s, gyr=gyr, acc=acc, mag=mag, quat_ref=quat_ref, movement=movement,
                     mag_valid=mag_valid, seq=seq, status=status)
        fields = self._validate({k: v for k, v in given.items() if v is not None})
        names = tuple(fields)
        if self._fields is None:
            self._fields = names
        elif names != self._fields:
            raise ValueError(
                f"{self.path}: append() got fields {names} but the recording has {self._fields}"
            )
        self._write(fields)
        self.n_samples += int(fields["t_s"].shape[0])
        self._last_t = float(fields["t_s"][-1])

    def _validate(self, given: dict[str, Any]) -> dict[str, NDArray[Any]]:
        t = np.atleast_1d(np.asarray(given["t_s"], dtype=np.float64))
        n = t.shape[0]
        if t.ndim != 1 or n == 0:
            raise ValueError(f"t_s must have shape (n,) with n >= 1; got {t.shape}")
        fields: dict[str, NDArray[Any]] = {}
        for name, tail in FIELDS.items():
            if name not in given:
                continue
            arr = np.asarray(given[name])
            if name in FLOAT_FIELDS:
                arr = arr.astype(np.float64).reshape(-1, *tail) if arr.size else arr
            arr = np.atleast_1d(arr)
            if arr.shape != (n, *tail):
                got = np.shape(given[name])
                raise ValueError(f"{name} must have shape {(n, *tail)}; got {got}")
            if name in INT_FIELDS:
                if not np.issubdtype(arr.dtype, np.integer):
                    raise ValueError(f"{name} must be integers of shape ({n},); got {arr.dtype}")
                arr = arr.astype(np.int64)
            elif name in BOOL_FIELDS:
                arr = arr.astype(bool)
            elif name not in NAN_FIELDS and not np.all(np.isfinite(arr)):
                raise ValueError(f"{name} contains NaN or inf; the recording stores finite samples")
            fields[name] = arr
        dt = np.diff(np.concatenate([[self._last_t], t]))
        if np.any(~(dt > 0)):
            k = int(np.argmax(~(dt > 0)))
            raise ValueError(
                f"t_s must increase strictly (also across appends); sample {k} of this block "
                f"has t_s = {t[k]!r} after {self._last_t if k == 0 else t[k - 1]!r}"
            )
        return fields

    def flush(self) -> None:
        """Push buffered data to disk (append already does it; kept for explicit callers)."""

    def close(self) -> None:
        """Flush and close the file (idempotent)."""
        if not self.closed:
            self._close()
            self.closed = True

    def __enter__(self) -> RecordingWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _write(self, fields: dict[str, NDArray[Any]]) -> None:  # pragma: no cover
        raise NotImplementedError

    def _close(self) -> None:  # pragma: no cover
        raise NotImplementedError
