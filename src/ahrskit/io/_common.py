"""Helpers shared by the readers and writers: error messages that name the file, JSON meta."""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

#: Value of the ``format`` attribute / first comment line of ahrskit's own recordings.
RECORDING_FORMAT = "ahrskit-recording"
#: Version of ahrskit's own recording format (HDF5 and CSV).
RECORDING_FORMAT_VERSION = 1


def fail(path: str | Path, what: str) -> ValueError:
    """A ``ValueError`` whose message starts with the file name."""
    return ValueError(f"{path}: {what}")


def to_json(value: Any) -> str:
    """JSON text of ``value`` (numpy scalars and arrays turned into plain numbers and lists)."""
    return json.dumps(value, default=_plain, sort_keys=True)


def _plain(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    if hasattr(value, "to_dict"):
        return value.to_dict()
    raise TypeError(f"cannot store {type(value).__name__} in a recording's metadata")


def check_finite_rows(path: str | Path, name: str, arr: np.ndarray) -> None:
    """Raise naming the first sample of ``arr`` that is NaN or inf."""
    bad = ~np.isfinite(arr)
    if bad.any():
        row = int(np.argwhere(bad)[0, 0])
        raise fail(path, f"field {name!r} contains NaN or inf (first at sample {row})")


def check_increasing(path: str | Path, t_s: np.ndarray, first_line: int | None = None) -> None:
    """Raise naming the first sample (or CSV line) where time does not increase strictly."""
    if t_s.size > 1:
        dt = np.diff(t_s)
        if np.any(~(dt > 0)):
            k = int(np.argmax(~(dt > 0))) + 1
            where = f"line {first_line + k}" if first_line is not None else f"sample {k}"
            raise fail(
                path,
                f"time is not strictly increasing at {where}: t_s = {t_s[k]!r} "
                f"follows {t_s[k - 1]!r}",
            )


@dataclass(frozen=True)
class LoadOptions:
    """How :func:`ahrskit.io.load` reads a file.

    Attributes
    ----------
    columns : mapping or None
        ahrskit column name (which carries its unit: ``acc_x_g``, ``mag_x_mg``, ``t_ms``) →
        the file's column header, for columns the reader does not recognise by itself.
    strict : bool
        Any skipped row (broken, text, time out of order) is an error naming the first.
    """

    columns: Mapping[str, str] | None = None
    strict: bool = False
