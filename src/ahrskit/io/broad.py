"""BROAD trials (Laidig et al. 2021, Data 6(7):72, CC BY 4.0): readers and group means.

A trial holds ``imu_gyr`` (N, 3) rad/s, ``imu_acc`` (N, 3) m/s², ``imu_mag`` (N, 3) µT,
``opt_quat`` (N, 4) sensor-to-ENU reference (NaN where the optical reference was lost),
``opt_pos`` (N, 3) m, ``movement`` (N,) bool and ``sampling_rate`` (Hz), either in HDF5
(``sampling_rate`` an attribute) or in a MATLAB ``.mat`` file (``movement`` (N, 1) uint8,
``sampling_rate`` (1, 1)). Both readers return identical arrays for the same trial.

``trials.json`` (next to the trials) names the groups of every trial; :func:`group_means`
averages per-trial errors over those groups as the benchmark does.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ahrskit.io._common import check_finite_rows, fail
from ahrskit.io.recording import Recording
from ahrskit.io.report import LoadReport

__all__ = [
    "BROAD_FIELDS",
    "group_means",
    "load_trial_groups",
    "read_broad_hdf5",
    "read_broad_mat",
    "recording_from_fields",
]

#: Field name -> trailing shape of the per-sample array.
BROAD_FIELDS: dict[str, tuple[int, ...]] = {
    "imu_gyr": (3,),
    "imu_acc": (3,),
    "imu_mag": (3,),
    "opt_quat": (4,),
    "opt_pos": (3,),
    "movement": (),
}
#: Fields that must be finite everywhere (the optical ones may hold NaN).
FINITE_FIELDS = ("imu_gyr", "imu_acc", "imu_mag")


def recording_from_fields(path: Path, fields: Mapping[str, Any], rate_hz: Any) -> Recording:
    """Check BROAD ``fields`` (arrays) and the rate, and build the :class:`Recording`."""
    arrays: dict[str, np.ndarray] = {}
    for name, tail in BROAD_FIELDS.items():
        if name not in fields:
            raise fail(
                path, f"missing field {name!r} (a BROAD trial has {', '.join(BROAD_FIELDS)})"
            )
        arr = np.asarray(fields[name])
        if arr.dtype.kind not in "biuf":
            raise fail(path, f"field {name!r} holds {arr.dtype} values, not numbers")
        if tail == () and arr.ndim == 2 and arr.shape[1] == 1:
            arr = arr[:, 0]
        if arr.ndim != 1 + len(tail) or arr.shape[1:] != tail:
            raise fail(path, f"field {name!r} has shape {arr.shape}; expected (N, {tail})")
        arrays[name] = arr
    lengths = {k: v.shape[0] for k, v in arrays.items()}
    if len(set(lengths.values())) != 1:
        raise fail(path, f"fields differ in length {lengths}: truncated file?")
    if lengths["imu_gyr"] == 0:
        raise fail(path, "the trial holds no samples")
    for name in FINITE_FIELDS:
        check_finite_rows(path, name, arrays[name])
    rate = np.asarray(rate_hz, dtype=np.float64).reshape(-1)
    if rate.shape != (1,) or not (np.isfinite(rate[0]) and rate[0] > 0):
        raise fail(path, f"sampling_rate must be one positive number (Hz); got {rate_hz!r}")
    movement = arrays["movement"]
    if movement.dtype != bool:
        if not np.all(np.isin(movement, (0, 1))):
            raise fail(path, "field 'movement' must hold only 0/1 or booleans")
        movement = movement.astype(bool)
    report = LoadReport(str(path), "broad", samples=lengths["imu_gyr"],
                        read={k: k for k in BROAD_FIELDS if k != "opt_pos"})
    report.count_magnetometer(arrays["imu_mag"], None)
    return Recording(
        gyr=arrays["imu_gyr"],
        acc=arrays["imu_acc"],
        mag=arrays["imu_mag"],
        rate_hz=float(rate[0]),
        quat_ref=arrays["opt_quat"],
        movement=movement,
        name=path.stem,
        meta={
            "source": str(path),
            "format": "broad",
            "opt_pos": np.asarray(arrays["opt_pos"], dtype=np.float64),
            "load_report": report,
        },
    )


def read_broad_hdf5(path: str | Path, h5: Any) -> Recording:
    """Read a BROAD trial from an open ``h5py.File``."""
    path = Path(path)
    if "sampling_rate" not in h5.attrs:
        raise fail(path, "missing attribute 'sampling_rate' (Hz)")
    from ahrskit.io.hdf5_format import read_dataset

    fields = {name: read_dataset(path, h5, name) for name in BROAD_FIELDS if name in h5}
    return recording_from_fields(path, fields, h5.attrs["sampling_rate"])


def read_broad_mat(path: str | Path) -> Recording:
    """Read a BROAD trial from a MATLAB ``.mat`` file (scipy.io.loadmat)."""
    import scipy.io

    path = Path(path)
    try:
        mat = scipy.io.loadmat(path)
    except Exception as exc:  # scipy raises many kinds for a damaged or empty file
        raise fail(path, f"not a readable MATLAB file ({type(exc).__name__}: {exc})") from None
    if "sampling_rate" not in mat:
        raise fail(path, "missing field 'sampling_rate' (Hz)")
    return recording_from_fields(path, mat, mat["sampling_rate"])


def load_trial_groups(path: str | Path) -> dict[str, list[str]]:
    """Trial name -> list of group names, from BROAD's ``trials.json``."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        trials = data["trials"]
        return {name: list(info["groups"]) for name, info in trials.items()}
    except (OSError, json.JSONDecodeError, KeyError, TypeError) as exc:
        raise fail(path, f"not a BROAD trials.json (trials -> groups): {exc}") from None


def find_trials_json(paths: list[Path]) -> Path | None:
    """The ``trials.json`` next to the first given trial or folder that has one."""
    for p in paths:
        folder = p if p.is_dir() else p.parent
        candidate = folder / "trials.json"
        if candidate.is_file():
            return candidate
    return None


def group_means(
    per_trial: Mapping[str, Mapping[str, float]], groups: Mapping[str, list[str]]
) -> dict[str, dict[str, float]]:
    """Mean of each metric over the trials of each group.

    Parameters
    ----------
    per_trial : mapping trial -> {metric: value}
        E.g. ``{"02_...": {"total_deg": 1.2, "heading_deg": 0.8, "inclination_deg": 0.5}}``.
    groups : mapping trial -> list of group names
        From :func:`load_trial_groups`. Trials not listed belong to no group.

    Returns
    -------
    dict group -> {metric: mean}
        Groups in the order of first appearance; only groups with at least one given trial.
    """
    members: dict[str, list[str]] = {}
    for trial in per_trial:
        for group in groups.get(trial, []):
            members.setdefault(group, []).append(trial)
    out: dict[str, dict[str, float]] = {}
    for group, trials in members.items():
        metrics = per_trial[trials[0]].keys()
        out[group] = {m: float(np.mean([per_trial[t][m] for t in trials])) for m in metrics}
    return out
