"""What ``ahrskit view FILE`` plays: an estimate (computed from a recording, or read from an
estimate file) with its reference and errors, as the JSON arrays of ``/replay.json``."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ahrskit.view.frames import display_angles_deg

__all__ = ["MAX_REPLAY_SAMPLES", "Replay", "as_replay", "load_replay", "replay_payload"]

#: Samples sent to the page at most (longer files are thinned uniformly).
MAX_REPLAY_SAMPLES = 20000
#: Boolean diagnostics shown as flags on the timeline.
FLAG_NAMES = ("rest", "mag_disturbed", "acc_rejected")


@dataclass
class Replay:
    """An estimate to play: times (s), quaternions (N, 4) sensor-to-ENU, optional reference."""

    t_s: NDArray[np.float64]
    quat: NDArray[np.float64]
    method: str
    name: str
    diagnostics: dict[str, Any]
    quat_ref: NDArray[np.float64] | None = None


def _get(est: Any, key: str, default: Any = None) -> Any:
    if isinstance(est, dict):
        return est.get(key, default)
    return getattr(est, key, default)


def as_replay(est: Any, name: str = "", quat_ref=None, rate_hz: float | None = None) -> Replay:
    """A :class:`Replay` of an :class:`ahrskit.Estimate` or of :func:`ahrskit.io.load_estimate`'s
    result (a dict, or an object with ``quat``, ``t_s``, ``diagnostics``), in ENU."""
    from ahrskit import quaternion

    quat = np.asarray(_get(est, "quat"), dtype=np.float64)
    if quat.ndim != 2 or quat.shape[1] != 4 or quat.shape[0] == 0:
        raise ValueError(f"{name or 'estimate'}: quat must have shape (N, 4), N > 0; "
                         f"got {quat.shape}")
    if str(_get(est, "frame", "ENU") or "ENU").upper() == "NED":
        quat = quaternion.to_frame(quat, "NED")  # ENU<->NED is its own inverse
    t = _get(est, "t_s")
    if t is None:
        t = np.arange(quat.shape[0]) / (rate_hz or 1.0)
    ref = None if quat_ref is None else np.asarray(quat_ref, dtype=np.float64)
    if ref is not None and ref.shape != quat.shape:
        raise ValueError(f"the reference has {ref.shape[0]} samples, the estimate "
                         f"{quat.shape[0]}: give the recording the estimate was made from")
    return Replay(np.asarray(t, dtype=np.float64), quat, str(_get(est, "method", "") or "?"),
                  name, dict(_get(est, "diagnostics", None) or {}), ref)


def _is_estimate_file(path: Path) -> bool:
    suffix = path.suffix.lower()
    if suffix == ".csv":
        with open(path, encoding="utf-8", errors="replace") as fh:
            return fh.readline().startswith("# method:")
    if suffix in (".h5", ".hdf5"):
        import h5py

        with h5py.File(path, "r") as f:
            return "quat" in f and "method" in f.attrs
    return False


def load_replay(path: str | Path, method: str = "mekf", reference: str | Path | None = None,
                *, load_options: dict[str, Any] | None = None, **params: Any) -> Replay:
    """Read FILE: an estimate file as is, or a recording estimated with ``method``.

    ``reference``: a recording whose ``quat_ref`` is the reference of an estimate file (a
    recording's own ``quat_ref`` is used otherwise). ``load_options``: keywords of
    :func:`ahrskit.io.load` for the recording (``columns``, ``strict``).
    """
    from ahrskit.io import load, load_estimate

    path = Path(path)
    if not path.exists():
        raise ValueError(f"{path}: no such file or folder")
    quat_ref = None if reference is None else load(reference).quat_ref
    if path.is_file() and _is_estimate_file(path):
        return as_replay(load_estimate(path), path.stem, quat_ref)
    from ahrskit import estimate

    rec = load(path, **(load_options or {}))
    est = estimate(rec.gyr, rec.acc, rec.mag, rate_hz=rec.rate_hz, t_s=rec.t_s, method=method,
                   **params)
    return as_replay(est, rec.name or path.stem, rec.quat_ref if quat_ref is None else quat_ref)


def _rows(a: NDArray[np.float64], digits: int) -> list:
    """Nested lists with NaN as None (JSON null), rounded to ``digits`` decimals."""
    return [None if not math.isfinite(v) else v for v in np.round(a, digits).ravel().tolist()]


def replay_payload(rep: Replay, max_samples: int = MAX_REPLAY_SAMPLES) -> dict[str, Any]:
    """The page's arrays: every ``stride``-th sample (``index`` is the original number).

    Fields: ``t`` (s), ``q`` and ``q_ref`` (flat [w, x, y, z] rows, ENU), ``angles_deg`` and
    ``angles_ref_deg`` (roll, pitch, yaw, heading rows), ``error_deg`` (total, heading,
    inclination rows, :func:`ahrskit.metrics.broad_error_series`), ``flags`` (0/1 lists).
    """
    n = rep.quat.shape[0]
    stride = max(1, math.ceil(n / max_samples))
    idx = np.arange(0, n, stride)
    out: dict[str, Any] = {
        "name": rep.name, "method": rep.method, "n": n, "stride": stride,
        "index": idx.tolist(), "t": _rows(rep.t_s[idx], 4),
        "q": _rows(rep.quat[idx], 9), "angles_deg": _rows(display_angles_deg(rep.quat[idx]), 3),
        "flags": {k: np.asarray(rep.diagnostics[k])[idx].astype(int).tolist()
                  for k in FLAG_NAMES if k in rep.diagnostics},
    }
    if rep.quat_ref is not None:
        from ahrskit.metrics import broad_error_series

        ref = rep.quat_ref[idx]
        err = broad_error_series(rep.quat[idx], ref)
        out["q_ref"] = _rows(ref, 9)
        out["angles_ref_deg"] = _rows(display_angles_deg(ref), 3)
        out["error_deg"] = _rows(np.degrees(np.stack([err["total"], err["heading"],
                                                      err["inclination"]], axis=1)), 3)
    return out
