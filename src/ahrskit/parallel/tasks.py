"""What one task of a batch is: a recording (in memory or by path) and a method to run on it.

Workers receive a recording *by path* where it came from a file: a :class:`FileRef`
holds the path and a CRC-32 of the arrays as loaded, the worker loads the file itself (and
keeps the last few in memory) and runs only if the arrays it read are the ones the caller
holds; otherwise it returns :data:`STALE` and the caller runs that item itself. A recording
changed in place after loading is therefore never replaced by the file's contents.
"""

from __future__ import annotations

import functools
import os
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ahrskit.api import Estimate, estimate
from ahrskit.io.recording import Recording

#: Returned by a worker whose file no longer holds the caller's arrays.
STALE = "ahrskit.parallel.STALE"

#: Diagnostics that ``evaluate --plot`` draws under the errors (when a method has them).
PLOTTED_DIAGNOSTICS = ("gyr_bias", "rest", "acc_rejected", "mag_disturbed")

#: Bytes per sample of a BROAD HDF5 trial (to size a task from its file before loading it).
FILE_BYTES_PER_SAMPLE = 75


@dataclass(frozen=True)
class FileRef:
    """A recording sent by path: the file and the CRC-32 of its arrays (None: trust it)."""

    path: str
    crc: int | None = None
    samples: int = 0


def fingerprint(rec: Recording) -> int:
    """CRC-32 over the sample arrays, the timing and the shapes of ``rec``."""
    crc = zlib.crc32(repr((len(rec), rec.rate_hz, rec.mag is None, rec.t_s is None)).encode())
    for arr in (rec.gyr, rec.acc, rec.mag, rec.t_s):
        if arr is not None:
            crc = zlib.crc32(np.ascontiguousarray(arr).data, crc)
    return crc


def source_file(rec: Recording) -> str | None:
    """The file ``rec`` was loaded from (``meta["source"]``), if it still exists."""
    src = rec.meta.get("source") if isinstance(rec.meta, dict) else None
    return str(Path(src).resolve()) if isinstance(src, str) and os.path.isfile(src) else None


def as_item(item: Any, by_path: bool) -> Recording | FileRef:
    """What is sent for ``item``: a path as a :class:`FileRef`; a loaded recording by path
    (with its fingerprint) when ``by_path`` and it came from a file; else the recording."""
    if isinstance(item, FileRef):
        return item
    if isinstance(item, str | os.PathLike):
        path = Path(item)
        size = path.stat().st_size if path.is_file() else 0
        return FileRef(str(path), None, size // FILE_BYTES_PER_SAMPLE)
    if by_path and (src := source_file(item)) is not None:
        return FileRef(src, fingerprint(item), len(item))
    return item


def item_samples(item: Recording | FileRef) -> int:
    """Samples of an item (from the file size for a path not loaded yet)."""
    return item.samples if isinstance(item, FileRef) else len(item)


def item_name(item: Any, index: int) -> str:
    """How a failure names the item: its file, else its ``name``, else its index."""
    if isinstance(item, FileRef):
        return item.path
    if isinstance(item, str | os.PathLike):
        return str(item)
    if isinstance(item, Recording):
        return source_file(item) or item.name or f"recordings[{index}]"
    return f"recordings[{index}]"


@functools.lru_cache(maxsize=16)
def load_cached(path: str, columns: tuple[tuple[str, str], ...] = (),
                strict: bool = False) -> Recording:
    """``ahrskit.io.load(path, columns=dict(columns), strict=strict)``, keeping the last 16
    files (a worker reuses its trials)."""
    from ahrskit.io import load

    return load(path, columns=dict(columns) or None, strict=strict)


def resolve(item: Recording | FileRef) -> Recording | str:
    """The recording of ``item``, or :data:`STALE` if its file changed."""
    if not isinstance(item, FileRef):
        return item
    from ahrskit.io import load

    if item.crc is None:  # a path given by the caller: its errors are the item's
        return load(item.path)
    try:  # a recording the caller holds: run it here unless this is the same data
        rec = load(item.path)
    except ValueError:
        return STALE
    return rec if fingerprint(rec) == item.crc else STALE


def run_estimate(rec: Recording, method: str, kwargs: dict[str, Any]) -> Estimate:
    """``ahrskit.estimate`` on a recording."""
    return estimate(rec.gyr, rec.acc, rec.mag, **rec.timing(), method=method,
                    mag_valid=rec.mag_valid, **kwargs)


def estimate_task(item: Recording | FileRef, method: str, kwargs: dict[str, Any]) -> Any:
    """One task of :func:`ahrskit.estimate_many` (a module-level function: workers import
    it from the package and never need the caller's ``__main__``)."""
    rec = resolve(item)
    return rec if isinstance(rec, str) else run_estimate(rec, method, kwargs)  # str: STALE


def split_method(name: str) -> tuple[str, str | None]:
    """``"paper-ekf:paper"`` -> ``("paper-ekf", "paper")``; a plain name has no preset."""
    method, sep, preset = name.partition(":")
    if sep and not (method and preset):
        raise ValueError(f"method {name!r}: expected METHOD or METHOD:PRESET")
    return method, (preset if sep else None)


def evaluate_task(
    path: str | Path, method: str, params: dict[str, Any], want_series: bool = False,
    load_options: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """BROAD errors of ``method`` (``NAME`` or ``NAME:PRESET``) with ``params`` on a trial
    (read with ``load_options``: ``columns``, ``strict`` of :func:`ahrskit.io.load`).

    Returns ``{"total_deg", "heading_deg", "inclination_deg"}`` (RMSE over the movement
    samples, NaN reference ignored) and, with ``want_series``, ``"series"``: per-sample
    errors in degrees and ``"t_s"``.
    """
    from ahrskit.metrics import broad_error_series, broad_errors

    opts = load_options or {}
    rec = load_cached(str(path), tuple(sorted((opts.get("columns") or {}).items())),
                      bool(opts.get("strict", False)))
    if rec.quat_ref is None:
        raise ValueError(f"{path}: no reference orientation (quat_ref); cannot evaluate")
    name, preset = split_method(method)
    est = run_estimate(rec, name, {**params, "preset": preset} if preset else params)
    out: dict[str, Any] = broad_errors(est.quat, rec.quat_ref, rec.movement)
    if want_series:
        series = broad_error_series(est.quat, rec.quat_ref)
        mask = np.ones(len(rec), bool) if rec.movement is None else rec.movement
        out["series"] = {k: np.where(mask, np.degrees(v), np.nan) for k, v in series.items()}
        out["t_s"] = rec.time_s
        out["diagnostics"] = {k: est.diagnostics[k] for k in PLOTTED_DIAGNOSTICS
                              if k in est.diagnostics}
    return out
