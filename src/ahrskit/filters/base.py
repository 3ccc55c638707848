"""What every estimator in ahrskit provides, and the registry that names them.

An estimator ("method") keeps three things apart, as vqf does:

* **parameters** — a frozen dataclass of the user's tuning, in physical units and
  independent of the sample rate; presets are instances of it;
* **coefficients** — derived once from parameters and the sample period;
* **state** — a float64 array that changes every sample.

The batch path and the streaming path call the same compiled step kernel, so the two
cannot diverge. A method registers a :class:`MethodSpec`; :func:`ahrskit.estimate` and
:class:`ahrskit.Estimator` look it up by name.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from ahrskit._jit import POOL_SIZE

__all__ = [
    "CompiledStream",
    "MethodSpec",
    "Stream",
    "compiled_entry",
    "fast_stream_update",
    "get_method",
    "make_params",
    "method_names",
    "register",
    "register_lazy",
]


class Stream(Protocol):
    """A running estimator, one sample at a time."""

    def update(
        self,
        gyr: NDArray[np.float64],
        acc: NDArray[np.float64],
        mag: NDArray[np.float64] | None,
        dt_s: float,
    ) -> NDArray[np.float64]:
        """Take one sample (rad/s, m/s², µT or None, period in s); return the quaternion (4,)."""
        ...

    def get_state(self) -> NDArray[np.float64]:
        """A copy of the internal state (to restore later with :meth:`set_state`)."""
        ...

    def set_state(self, state: NDArray[np.float64]) -> None:
        """Restore a state returned by :meth:`get_state`."""
        ...


def compiled_entry(kernel: Any, signature: str) -> Callable[..., Any]:
    """The machine-code entry point of ``kernel`` compiled for one explicit ``signature``.

    Calling a numba dispatcher costs a type resolution of every argument; the entry point
    skips it (~half the call overhead for a few array arguments). Only for callers that
    guarantee the argument types (float64 arrays of the declared dimensions: the entry
    point does not check dtypes). Compiled here, on first use (loaded from numba's cache
    after the first process), so that a program that never streams never compiles the
    streaming kernels. With ``AHRSKIT_DISABLE_JIT=1`` it is the Python function.

    The streaming kernels are compiled without numba's runtime (``_nrt=False``): unboxing an
    array argument then allocates no reference-counted MemInfo, ~0.1 µs a call less for
    three samples. They allocate nothing and reach their buffer by address
    (:func:`ahrskit._jit.buffer_at`), so they do not need it.
    """
    compile_ = getattr(kernel, "compile", None)
    if compile_ is None:
        return kernel
    return compile_(signature)


def non_finite_message(gyr: Any, acc: Any, mag: Any, dt_s: float) -> str:
    """The ``ValueError`` text for a streamed sample with NaN/inf (or a bad ``dt_s``)."""
    for name, value in (("gyr", gyr), ("acc", acc), ("mag", mag)):
        if value is not None and not np.all(np.isfinite(value)):
            return f"{name} contains NaN or inf: {value!r}"
    return f"dt must be positive and finite (s); got {dt_s!r}"


_FLOAT64 = np.dtype(np.float64)


def fast_stream_update(step9: Any, step6: Any, buf: NDArray[np.float64],
                       dt_default_s: float, uses_mag: bool,
                       fallback: Callable[..., NDArray[np.float64]]) -> Callable[..., Any]:
    """The per-sample ``update(gyr, acc, mag=None, dt=None)`` of a compiled stream.

    ``step9(address, pool_address, gyr, acc, mag, dt_s)`` and ``step6(address, pool_address,
    gyr, acc, dt_s)`` are entry points from :func:`compiled_entry` that run one sample on the
    stream's buffer ``buf`` (passed by its address, see :func:`ahrskit._jit.buffer_at`: the
    closure holds ``buf``), append the quaternion to the output pool (see
    :func:`ahrskit._jit.pool_append`) and return its row, or -1 (NaN/inf, or ``dt`` not in
    (0, inf): state unchanged) or -2 (an input not of length 3).

    The closure is one Python call per sample. It sends 1-D float64 arrays (``ndim``/``dtype``
    attribute reads; an entry point would misread any other layout) with a float ``dt`` to
    the kernel, and everything else (lists, other dtypes, ``mag=None`` for a 9-D method,
    ``dt=None``) to ``fallback`` (the Estimator's converting path, which also words the
    errors). It returns the pool's row: a new (4,) array, never written again (a view of a
    block of ``POOL_SIZE`` quaternions; a full block is replaced by a fresh one).
    """
    f64, address, last = _FLOAT64, buf.ctypes.data, POOL_SIZE - 1
    pool = np.empty((POOL_SIZE, 4))
    pool_address = pool.ctypes.data

    def update(gyr, acc, mag=None, dt=dt_default_s):
        nonlocal pool, pool_address
        # one flat test (a mag or dt of None, lists, other dtypes: all to fallback)
        try:
            if (gyr.ndim != 1 or acc.ndim != 1 or mag.ndim != 1 or gyr.dtype is not f64
                    or acc.dtype is not f64 or mag.dtype is not f64 or type(dt) is not float):
                return fallback(gyr, acc, mag, dt)
        except AttributeError:
            return fallback(gyr, acc, mag, dt)
        row = step9(address, pool_address, gyr, acc, mag, dt)
        if row < 0:
            if row == -2:
                return fallback(gyr, acc, mag, dt)
            raise ValueError(non_finite_message(gyr, acc, mag, dt))
        quat = pool[row]
        if row == last:
            pool = np.empty((POOL_SIZE, 4))
            pool_address = pool.ctypes.data
        return quat

    def update_6d(gyr, acc, mag=None, dt=dt_default_s):
        nonlocal pool, pool_address
        try:
            if (gyr.ndim != 1 or acc.ndim != 1 or gyr.dtype is not f64 or acc.dtype is not f64
                    or type(dt) is not float):
                return fallback(gyr, acc, None, dt)
        except AttributeError:
            return fallback(gyr, acc, None, dt)
        row = step6(address, pool_address, gyr, acc, dt)
        if row < 0:
            if row == -2:
                return fallback(gyr, acc, None, dt)
            raise ValueError(non_finite_message(gyr, acc, None, dt))
        quat = pool[row]
        if row == last:
            pool = np.empty((POOL_SIZE, 4))
            pool_address = pool.ctypes.data
        return quat

    return update if uses_mag else update_6d


class CompiledStream:
    """:meth:`update` and :meth:`bind_update` of a stream built on compiled entry points.

    Subclasses set ``_buf`` (the float64 buffer the kernels work on), ``_q`` (its quaternion,
    a view of ``_buf``) and ``_step9``, ``_step6`` (:func:`compiled_entry` of kernels with
    the calling convention of :func:`fast_stream_update`).
    """

    _buf: NDArray[np.float64]
    _q: NDArray[np.float64]
    _step9: Callable[..., int]
    _step6: Callable[..., int]

    def update(self, gyr, acc, mag, dt_s):
        """One sample (rad/s, m/s², µT or None, s) -> quaternion (4,), a new array.

        Inputs must be 1-D float64 arrays (the entry points check neither dtype nor ndim;
        :class:`ahrskit.Estimator` ensures both); other lengths and non-finite values raise
        ``ValueError`` and leave the state unchanged.
        """
        address = self._buf.ctypes.data
        if mag is None:
            status = self._step6(address, 0, gyr, acc, dt_s)
        else:
            status = self._step9(address, 0, gyr, acc, mag, dt_s)
        if status == -2:
            raise ValueError("update() takes one sample: gyr, acc (and mag) of shape (3,)")
        if status < 0:
            raise ValueError(non_finite_message(gyr, acc, mag, dt_s))
        return self._q.copy()

    def bind_update(self, dt_default_s: float, uses_mag: bool, fallback):
        """The one-call ``update(gyr, acc, mag=None, dt=None)`` of :class:`ahrskit.Estimator`.

        See :func:`fast_stream_update`.
        """
        return fast_stream_update(self._step9, self._step6, self._buf, dt_default_s,
                                  uses_mag, fallback)


#: batch(gyr (N,3), acc (N,3), mag (N,3) or None, dt_s (N,), params) -> (quat (N,4), diagnostics)
BatchFn = Callable[..., tuple[NDArray[np.float64], dict[str, NDArray[Any]]]]
#: stream(params, dt_s nominal) -> Stream
StreamFn = Callable[[Any, float], Stream]


@dataclass(frozen=True)
class MethodSpec:
    """An estimator as the API sees it.

    Attributes
    ----------
    name : str
        The name users pass as ``method=``.
    summary : str
        One line for listings.
    params_type : type
        Frozen dataclass of the parameters.
    presets : Mapping[str, Any]
        Named parameter sets; ``"default"`` must exist.
    batch : BatchFn
        Runs a whole recording.
    stream : StreamFn or None
        Builds a streaming estimator; None for offline-only methods.
    uses_mag : bool
        Whether the magnetometer is fused when given.
    offline : bool
        True when the method looks at future samples (smoothers).
    """

    name: str
    summary: str
    params_type: type
    presets: Mapping[str, Any]
    batch: BatchFn
    stream: StreamFn | None = None
    uses_mag: bool = True
    offline: bool = False
    diagnostics: tuple[str, ...] = field(default_factory=tuple)


#: Stand-in magnetometer array for compiled loops run without one (never read).
NO_MAG = np.zeros((1, 3))


def run_batch_kernel(run, state, coeffs, diag_size, gyr, acc, mag, dt_s):
    """Allocate the outputs and call a compiled batch loop.

    ``run(state, coeffs, gyr, acc, mag, has_mag, dt_s, q_out, d_out)`` is the loop of a
    method's step kernel; returns ``(q_out (N, 4), d_out (N, diag_size))``.
    """
    n = gyr.shape[0]
    q_out = np.empty((n, 4))
    d_out = np.empty((n, diag_size))
    has_mag = mag is not None
    run(state, coeffs, gyr, acc, mag if has_mag else NO_MAG, has_mag, dt_s, q_out, d_out)
    return q_out, d_out


_REGISTRY: dict[str, MethodSpec] = {}
_LAZY: dict[str, str] = {}


def register(spec: MethodSpec) -> MethodSpec:
    """Add ``spec`` to the registry (idempotent for the same name)."""
    if "default" not in spec.presets:
        raise ValueError(f"method {spec.name!r} has no 'default' preset")
    _REGISTRY[spec.name] = spec
    return spec


def register_lazy(name: str, module: str) -> None:
    """Declare that importing ``module`` registers method ``name`` (peers: optional deps)."""
    _LAZY[name] = module


def method_names() -> list[str]:
    """All method names, built-in and lazily registered."""
    return sorted(set(_REGISTRY) | set(_LAZY))


def get_method(name: str) -> MethodSpec:
    """The :class:`MethodSpec` called ``name``, or ``ValueError`` listing the known ones."""
    if name not in _REGISTRY and name in _LAZY:
        import importlib

        importlib.import_module(_LAZY[name])
    try:
        return _REGISTRY[name]
    except KeyError:
        known = ", ".join(method_names())
        raise ValueError(f"unknown method {name!r}; known methods: {known}") from None


def make_params(spec: MethodSpec, preset: str | None = None, **overrides: Any) -> Any:
    """Parameters of ``spec``: ``preset`` (default ``"default"``) with ``overrides`` applied.

    Unknown preset or parameter names raise ``ValueError`` (never silently ignored).
    """
    name = preset or "default"
    if name not in spec.presets:
        raise ValueError(
            f"method {spec.name!r} has no preset {name!r}; presets: {', '.join(spec.presets)}"
        )
    base = spec.presets[name]
    valid = {f.name for f in dataclasses.fields(base)}
    unknown = sorted(set(overrides) - valid)
    if unknown:
        raise ValueError(
            f"unknown parameter(s) {', '.join(unknown)} for method {spec.name!r}; "
            f"valid: {', '.join(sorted(valid))}"
        )
    params = dataclasses.replace(base, **overrides)
    check = getattr(params, "validate", None)
    if check is not None:
        check()
    return params
