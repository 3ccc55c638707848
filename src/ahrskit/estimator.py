"""One sample at a time: :class:`Estimator`, the streaming twin of :func:`ahrskit.estimate`.

Same methods, parameters, conventions and kernels as the batch call (batch == streaming is
tested); the samples reach the stream through :mod:`ahrskit.fusion_inputs` as there."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ahrskit.conventions import Conventions
from ahrskit.filters import get_method, make_params
from ahrskit.filters.base import non_finite_message
from ahrskit.fusion_inputs import fusable_mag, prepare_samples
from ahrskit.validation import check_rate

__all__ = ["Estimator"]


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
