"""The public entry points: :func:`estimate` for recordings, :class:`Estimator` for streams.

One module although it passes 400 lines: ``estimate``, ``Estimator`` and ``Estimate`` share
the boundary helpers (sample checks, conventions, calibration) and their keywords must stay
in step; the kernels and the stream contract they call live in :mod:`ahrskit.filters`."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ahrskit import quaternion, validation
from ahrskit.conventions import Conventions
from ahrskit.filters import get_method, make_params
from ahrskit.filters.base import non_finite_message
from ahrskit.fusion_inputs import (
    apply_calibration,
    fusable_mag,
    fused_mag_rows,
    prepare_samples,
    unpack_recording,
    with_gyro_range,
)
from ahrskit.sample_validity import gyro_clipped
from ahrskit.validation import (
    check_rate,
    sample_periods,
    timestamps_s,
)

__all__ = ["Estimate", "Estimator", "estimate"]


@dataclass(frozen=True)
class Estimate(quaternion.EulerViews):
    """Result of :func:`estimate`.

    Attributes
    ----------
    quat : ndarray (N, 4)
        Orientation ``[w, x, y, z]``, body-to-earth, in ``frame`` (body and earth frames
        paired as in :mod:`ahrskit.conventions`).
    method : str
        The method name.
    params : dataclass
        The parameters used (preset plus overrides).
    frame : str
        ``"ENU"`` (default) or ``"NED"``.
    diagnostics : dict[str, ndarray]
        Per-sample internal signals of the method (documented per method), e.g.
        ``"gyr_bias"`` (N, 3) rad/s, ``"rest"`` (N,) bool.
    t_s : ndarray (N,) or None
        Sample times in s (from ``t_s``, or ``k / rate_hz``); None where unknown.
    declination_rad : float
        Declination applied, rad, east positive (0: headings against magnetic north).
    mag_skipped : ndarray (N,) bool or None
        Magnetometer samples not fused (invalid: zero, NaN, saturated, stuck, or flagged by
        the device; see :mod:`ahrskit.sample_validity`); None when no magnetometer was
        fused. ``mag_skipped_count`` counts them.
    gyro_clipped : ndarray (N,) bool or None
        Gyro samples at the configured full scale (the true rate may have been larger; see
        :func:`ahrskit.sample_validity.gyro_clipped`); None when the range is unknown.
        ``gyro_clipped_count`` counts them.
    """

    quat: NDArray[np.float64]
    method: str
    params: Any
    frame: str = "ENU"
    diagnostics: dict[str, NDArray[Any]] = field(default_factory=dict)
    t_s: NDArray[np.float64] | None = None
    declination_rad: float = 0.0
    mag_skipped: NDArray[np.bool_] | None = None
    gyro_clipped: NDArray[np.bool_] | None = None

    @property
    def mag_skipped_count(self) -> int:
        """How many magnetometer samples were not fused (0 without a magnetometer)."""
        return 0 if self.mag_skipped is None else int(np.count_nonzero(self.mag_skipped))

    @property
    def gyro_clipped_count(self) -> int:
        """How many gyro samples were at the full scale (0 when the range is unknown)."""
        return 0 if self.gyro_clipped is None else int(np.count_nonzero(self.gyro_clipped))

    def __len__(self) -> int:
        return int(self.quat.shape[0])

    @property
    def heading_deg(self) -> NDArray[np.float64]:
        """Compass heading (N,) in degrees: 0 = north, clockwise, [0, 360).

        Magnetic unless a declination was given (true heading = magnetic + declination).
        Without a magnetometer (6-D methods) it is relative to the start and drifts.
        """
        return quaternion.heading_deg(self.quat, self.frame)

    @property
    def rotation(self):  # -> scipy.spatial.transform.Rotation
        """The orientations as one SciPy ``Rotation`` (body-to-earth, N rotations)."""
        return quaternion.to_scipy(self.quat)

    def to_dataframe(self):  # -> pandas.DataFrame
        """A pandas ``DataFrame``: ``t_s``, ``q_w..q_z``, ``roll_deg, pitch_deg, yaw_deg,
        heading_deg`` and one column per diagnostic component (``gyr_bias_x`` ...)."""
        try:
            import pandas as pd
        except ImportError:
            raise ImportError(
                "Estimate.to_dataframe needs pandas: .venv/bin/pip install pandas"
            ) from None
        return pd.DataFrame(self.columns())

    def columns(self) -> dict[str, NDArray[Any]]:
        """The estimate as named 1-D columns (the layout of :meth:`to_dataframe`)."""
        n = len(self)
        cols: dict[str, NDArray[Any]] = {}
        cols["t_s"] = np.full(n, np.nan) if self.t_s is None else np.asarray(self.t_s)
        for k, name in enumerate(("q_w", "q_x", "q_y", "q_z")):
            cols[name] = self.quat[:, k]
        euler = self.euler_deg
        for k, name in enumerate(("roll_deg", "pitch_deg", "yaw_deg")):
            cols[name] = euler[:, k]
        cols["heading_deg"] = self.heading_deg
        for name, value in self.diagnostics.items():
            arr = np.asarray(value)
            if arr.ndim == 1 and arr.shape[0] == n:
                cols[name] = arr
            elif arr.ndim == 2 and arr.shape[0] == n:
                suffixes = "xyz" if arr.shape[1] == 3 else [str(i) for i in range(arr.shape[1])]
                for k, suffix in enumerate(suffixes):
                    cols[f"{name}_{suffix}"] = arr[:, k]
        return cols


def estimate(
    gyr: ArrayLike,
    acc: ArrayLike | None = None,
    mag: ArrayLike | None = None,
    *,
    rate_hz: float | None = None,
    t_s: ArrayLike | None = None,
    method: str = "mekf",
    preset: str | None = None,
    frame: str = "ENU",
    declination_rad: float = 0.0,
    sensor_axes: str | ArrayLike | None = None,
    calibration: Any = None,
    check_units: bool = True,
    diagnostics: bool = True,
    mag_valid: ArrayLike | None = None,
    gyro_range_rad_s: float | None = None,
    **params: Any,
) -> Estimate:
    """Estimate orientation for a whole recording.

    Parameters
    ----------
    gyr : array (N, 3) or Recording
        Angular rate, rad/s, sensor frame; or a :class:`ahrskit.io.Recording` (its gyr,
        acc, mag and timing are used).
    acc : array (N, 3)
        Specific force, m/s², sensor frame (+g on z when flat).
    mag : array (N, 3), optional
        Magnetic field, µT, sensor frame (accel/gyro axes). Without it (MPU6050) yaw is
        integrated from the gyro alone and drifts. Rows that cannot be a field (zero, NaN,
        saturated, stuck: :func:`ahrskit.sample_validity.mag_validity`) are not fused:
        those samples get no heading update (``Estimate.mag_skipped``).
    rate_hz : float, optional
        Sample rate in Hz. Give this or ``t_s``.
    t_s : array (N,), optional
        Sample timestamps in s, strictly increasing (datetime64 is converted).
    method : str
        Estimator name; see :func:`ahrskit.filters.method_names` (default ``"mekf"``;
        ``"mekf-smoother"`` is the most accurate for recorded data).
    preset : str, optional
        Named parameter set of the method (``"default"`` when omitted).
    frame : {"ENU", "NED"}
        Earth frame of the output, paired with its body frame (NED: x forward, y right,
        z down; see :mod:`ahrskit.conventions`).
    declination_rad : float
        Magnetic declination, rad, east positive: turns the output to true north.
    sensor_axes : str or array (3, 3), optional
        Body axes in sensor axes, e.g. ``"x,-y,-z"`` (see
        :func:`ahrskit.conventions.sensor_axes_matrix`); applied after ``calibration``.
    calibration : ImuCalibration or path, optional
        Applied to the samples before fusion (see :mod:`ahrskit.calibration`).
    check_units : bool
        Reject data that are plainly in °/s, g or gauss (default True).
    diagnostics : bool
        Keep the per-sample diagnostics (default True); False returns none and needs less
        memory (the built-in forward filters: 40 bytes a sample beside the input).
    mag_valid : array (N,) bool, optional
        False marks magnetometer samples the device flagged (``MAG_OVERFLOW``): not fused.
        A Recording's own ``mag_valid`` is used when this is not given.
    gyro_range_rad_s : float, optional
        The gyro's configured full scale, rad/s (a Recording's device range when not
        given): samples at it are flagged (``Estimate.gyro_clipped``), and the methods
        with a parameter ``gyr_range_rad_s`` (paper-ekf) trust the gyro less there.
    **params
        Overrides of the preset's parameters; unknown names raise ``ValueError``.
    """
    gyr, acc, mag, rate_hz, t_s, mag_valid, gyro_range_rad_s = unpack_recording(
        gyr, acc, mag, rate_hz, t_s, mag_valid, gyro_range_rad_s)
    spec = get_method(method)
    conv = Conventions.make(frame, declination_rad, sensor_axes)
    gyr, acc, mag, skipped = prepare_samples(gyr, acc, mag, mag_valid)
    clipped = None if gyro_range_rad_s is None else gyro_clipped(gyr, gyro_range_rad_s)
    n = gyr.shape[0]
    dt = sample_periods(n, rate_hz, t_s)
    if check_units:
        validation.check_units(gyr, acc, fused_mag_rows(mag, skipped), dt_s=dt)
    if calibration is not None:
        gyr, acc, mag = apply_calibration(calibration, gyr, acc, mag, skipped)
    gyr, acc, mag = conv.inputs(gyr, acc, mag)
    p = make_params(spec, preset, **with_gyro_range(spec, params, gyro_range_rad_s))
    options = {} if diagnostics or not spec.diagnostics_optional else {"diagnostics": False}
    quat, diag = spec.batch(gyr, acc, mag if spec.uses_mag else None, dt, p, **options)
    times = (
        timestamps_s(t_s, n)
        if t_s is not None
        else np.arange(n, dtype=np.float64) / float(rate_hz)
    )
    return Estimate(
        quat=conv.output(quat),
        method=method,
        params=p,
        frame=conv.frame.value,
        diagnostics=diag if diagnostics else {},
        t_s=times,
        declination_rad=conv.declination_rad,
        mag_skipped=skipped if spec.uses_mag else None,
        gyro_clipped=clipped,
    )


_NDARRAY = np.ndarray
_FLOAT64 = np.dtype(np.float64)
_SHAPE3 = (3,)


def _is_f64(dtype: np.dtype) -> bool:
    """Native float64 (``is`` first: the common case; ``==`` for equal dtype objects)."""
    return dtype is _FLOAT64 or dtype == _FLOAT64


def _check_finite_sample(gyr: Any, acc: Any, dt: float) -> None:
    """``ValueError`` (worded as by the compiled steps) for gyr/acc with NaN/inf (a
    magnetometer sample with NaN is no sample: not fused, no error)."""
    if not math.isfinite(gyr[0] + gyr[1] + gyr[2] + acc[0] + acc[1] + acc[2]):
        raise ValueError(non_finite_message(gyr, acc, None, dt))


def _one_sample(x: ArrayLike, name: str) -> NDArray[np.float64]:
    """``x`` as a float64 array of shape (3,), or ``ValueError``."""
    try:
        arr = np.ascontiguousarray(x, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be 3 numbers; got {x!r}") from None
    if arr.shape != _SHAPE3:
        raise ValueError(
            f"update() takes one sample: gyr, acc (and mag) of shape (3,); {name} has {arr.shape}"
        )
    return arr


def _positive_dt(dt: Any) -> float:
    try:
        step = float(dt)
    except (TypeError, ValueError):
        raise ValueError(f"dt must be a number in s; got {dt!r}") from None
    if not 0.0 < step < math.inf:
        raise ValueError(f"dt must be positive and finite (s); got {dt!r}")
    return step


class Estimator:
    """Streaming estimator: one sample per :meth:`update`, same kernels as :func:`estimate`.

    Parameters
    ----------
    method : str
        Estimator name (offline methods such as smoothers cannot stream).
    rate_hz : float
        Nominal sample rate in Hz (used when ``update`` gets no ``dt``).
    preset, frame, declination_rad, sensor_axes, **params
        As in :func:`estimate`.

    Notes
    -----
    Every method takes the same inputs and rejects the same way: a gyro or accelerometer
    sample that is not three finite numbers, or a ``dt`` not in (0, inf) s, raises
    ``ValueError`` and leaves the state unchanged; a magnetometer sample that cannot be a
    field is skipped (that sample has no heading update). :meth:`update_block` runs a
    chunk through the batch kernel from the current state (the same bits as a loop of
    :meth:`update`), so a recording of any length can be processed in blocks of bounded
    memory. An estimator can be copied
    (``copy.deepcopy``) and pickled: the copy continues exactly where the original was.

    Examples
    --------
    >>> est = Estimator("mekf", rate_hz=100.0)
    >>> q = est.update([0.0, 0.0, 0.0], [0.0, 0.0, 9.81])
    >>> sorted(est.diagnostics)
    ['acc_pitch', 'acc_roll', 'mag_yaw', 'sigma_att']
    """

    def __init__(
        self,
        method: str = "mekf",
        *,
        rate_hz: float,
        preset: str | None = None,
        frame: str = "ENU",
        declination_rad: float = 0.0,
        sensor_axes: str | ArrayLike | None = None,
        **params: Any,
    ) -> None:
        self.spec = get_method(method)
        if self.spec.stream is None:
            raise ValueError(f"method {method!r} is offline only; use ahrskit.estimate()")
        self.method = method
        self.rate_hz = check_rate(rate_hz)
        self.conventions = Conventions.make(frame, declination_rad, sensor_axes)
        self.frame = self.conventions.frame
        self.params = make_params(self.spec, preset, **params)
        self._start(self.spec.stream(self.params, 1.0 / self.rate_hz))

    def _start(self, stream: Any) -> None:
        """Attach ``stream`` and bind the per-sample path."""
        self._dt = 1.0 / self.rate_hz
        self._stream = stream
        self._stream_update = stream.update
        self._plain = self.conventions.identity_output and self.conventions.axes is None
        self._uses_mag = self.spec.uses_mag
        self._checks_finite = bool(getattr(stream, "checks_finite", False))
        bind = getattr(stream, "bind_update", None)
        if bind is not None and self._plain:
            # the stream's one-call fast path shadows the method below (same signature and
            # behaviour; inputs it does not take go back to Estimator.update). It is bound to
            # this stream's buffer: copies and unpickled estimators bind their own.
            self.update = bind(  # type: ignore[method-assign]  # on purpose (see above)
                self._dt, self._uses_mag, self._update_any)

    def __getstate__(self) -> dict[str, Any]:
        """Method, rate, frame, parameters and the stream (not the bound fast path)."""
        return {"spec_name": self.spec.name, "method": self.method, "rate_hz": self.rate_hz,
                "conventions": self.conventions, "params": self.params,
                "stream": _stream_snapshot(self._stream)}

    def __setstate__(self, saved: dict[str, Any]) -> None:
        self.spec = get_method(saved["spec_name"])
        self.method, self.rate_hz = saved["method"], saved["rate_hz"]
        self.conventions, self.params = saved["conventions"], saved["params"]
        self.frame = self.conventions.frame
        self._start(_stream_restored(self.spec, self.params, 1.0 / self.rate_hz,
                                     saved["stream"]))

    def _update_any(self, gyr, acc, mag, dt):
        return Estimator.update(self, gyr, acc, mag, dt)

    def update(
        self,
        gyr: ArrayLike,
        acc: ArrayLike,
        mag: ArrayLike | None = None,
        dt: float | None = None,
    ) -> NDArray[np.float64]:
        """Take one sample (rad/s, m/s², µT; ``dt`` in s) and return the quaternion (4,).

        float64 arrays of shape (3,) go straight to the compiled step (a few type tests);
        anything else (lists, other dtypes) is converted first. NaN/inf in ``gyr`` or
        ``acc`` raise ``ValueError`` (for the compiled methods tested in their step, at no
        cost); a ``mag`` that cannot be a field (NaN, all zero, saturated: see
        :mod:`ahrskit.sample_validity`) is not fused, as ``mag=None`` (no error). The
        result is a new array, never written again (for the compiled methods a row of a
        block of 64 that the stream fills in order).
        """
        if not (type(gyr) is _NDARRAY and type(acc) is _NDARRAY and gyr.shape == _SHAPE3
                and acc.shape == _SHAPE3 and _is_f64(gyr.dtype) and _is_f64(acc.dtype)):
            gyr, acc = _one_sample(gyr, "gyr"), _one_sample(acc, "acc")
        if mag is not None:
            if not self._uses_mag:
                mag = None
            else:
                if not (type(mag) is _NDARRAY and mag.shape == _SHAPE3 and _is_f64(mag.dtype)):
                    mag = _one_sample(mag, "mag")
                mag = fusable_mag(mag)
        dt = self._dt if dt is None else _positive_dt(dt)
        if not self._checks_finite:
            _check_finite_sample(gyr, acc, dt)
        if self._plain:
            return self._stream_update(gyr, acc, mag, dt)
        gyr, acc, mag = self.conventions.inputs(gyr, acc, mag)
        return self.conventions.output(self._stream_update(gyr, acc, mag, dt))

    def update_block(
        self,
        gyr: ArrayLike,
        acc: ArrayLike,
        mag: ArrayLike | None = None,
        dt: ArrayLike | None = None,
    ) -> NDArray[np.float64]:
        """Take a block of samples (N, 3) and return the quaternions (N, 4); state carried.

        Parameters
        ----------
        gyr, acc, mag : array (N, 3)
            rad/s, m/s², µT (``mag`` optional, ignored by 6-D methods).
        dt : float or array (N,), optional
            Sample periods in s (default: ``1 / rate_hz``).

        The compiled methods run their batch kernel from the current state: the result and
        the state after it are those of N calls of :meth:`update`, at batch speed. Invalid
        input raises ``ValueError`` before any sample is fused; magnetometer rows that cannot
        be a field are not fused (as in :func:`estimate`).
        """
        gyr, acc, mag, _ = prepare_samples(gyr, acc, mag)
        if not self._uses_mag:
            mag = None
        if not self._plain:
            gyr, acc, mag = self.conventions.inputs(gyr, acc, mag)
        n = gyr.shape[0]  # type: ignore[union-attr]  # arrays: Conventions.inputs is untyped
        if dt is None:
            periods = np.full(n, self._dt)
        else:
            periods = np.ascontiguousarray(np.broadcast_to(np.asarray(dt, dtype=np.float64),
                                                           (n,)))
            if not np.all((periods > 0.0) & np.isfinite(periods)):
                raise ValueError("dt must be positive and finite (s) for every sample")
        block = getattr(self._stream, "update_block", None)
        if block is not None:
            q = block(gyr, acc, mag, periods)
        else:
            q = np.array([self._stream_update(gyr[i], acc[i],  # type: ignore[index]
                                              None if mag is None else mag[i],  # type: ignore[index]
                                              float(periods[i])) for i in range(n)])
        return q if self._plain else self.conventions.output(q)

    @property
    def diagnostics(self) -> dict[str, Any]:
        """The last sample's diagnostics, named as in ``Estimate.diagnostics`` (units in
        :data:`ahrskit.filters.glossary.GLOSSARY`); empty if the method has none."""
        diag = getattr(self._stream, "diagnostics", None)
        return dict(diag) if diag is not None else {}

    def get_state(self) -> Any:
        """A copy of the filter state: a named mapping (``state["gyr_bias"]``) that is also
        its flat vector (``np.asarray(state)``) for the built-in methods; the peers' own
        form for the peers. Restore with :meth:`set_state`."""
        return self._stream.get_state()

    def set_state(self, state: Any) -> None:
        """Restore a state from :meth:`get_state` (a mapping of every slot, or the vector)."""
        if isinstance(state, Mapping):
            self._stream.set_state(state)
        else:
            self._stream.set_state(np.asarray(state, dtype=np.float64))

    def replace_params(self, **params: Any) -> Estimator:
        """A new estimator with some parameters changed (state starts fresh)."""
        own = dataclasses.asdict(self.params)
        own.pop("declination_rad", None)  # a boundary keyword (paper-ekf's own is routed there)
        return Estimator(
            self.method,
            rate_hz=self.rate_hz,
            frame=self.frame.value,
            declination_rad=params.pop("declination_rad", self.conventions.declination_rad),
            sensor_axes=self.conventions.axes,
            **{**own, **params},
        )


def _stream_snapshot(stream: Any) -> Any:
    """What restores ``stream``: the stream itself (pickled with the Estimator), or, for a
    stream wrapping a library object that cannot be pickled (``copy_by_state``), its state.
    """
    if not getattr(stream, "restorable", True):
        raise TypeError(f"{type(stream).__name__} cannot be copied or pickled: its library "
                        "does not expose all of its state")
    if getattr(stream, "copy_by_state", False):
        return ("state", stream.get_state())
    return ("pickled", stream)


def _stream_restored(spec: Any, params: Any, dt_s: float, snapshot: Any) -> Any:
    kind, value = snapshot
    if kind == "pickled":
        return value
    stream = spec.stream(params, dt_s)
    stream.set_state(value)
    return stream
