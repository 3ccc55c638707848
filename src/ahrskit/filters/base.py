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
import functools
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from ahrskit._jit import POOL_SIZE, compiled_entry
from ahrskit.filters.layout import Layout, State, state_vector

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

    def get_state(self) -> Any:
        """A copy of the internal state (to restore later with :meth:`set_state`): a named
        ``State`` mapping for the built-in filters, a vector for the peers' wrappers."""
        ...

    def set_state(self, state: Any) -> None:
        """Restore a state returned by :meth:`get_state`."""
        ...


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

    The closure is one Python call per sample. It sends 1-D float64 arrays of native byte order
    (``ndim``/``dtype`` attribute reads; ``dtype is`` first, ``==`` for the equal but distinct
    dtype objects of e.g. ``scipy.io.loadmat``; an entry point would misread any other layout)
    of any stride with a float ``dt`` to the kernel, and everything else (lists, other dtypes,
    ``mag=None`` for a 9-D method, ``dt=None``) to ``fallback`` (the Estimator's converting
    path, which also words the errors). It returns the pool's row: a new (4,) array, never
    written again (a view of a block of ``POOL_SIZE`` quaternions; a full block is replaced by a
    fresh one).
    """
    f64, address, last = _FLOAT64, buf.ctypes.data, POOL_SIZE - 1
    pool = np.empty((POOL_SIZE, 4))
    pool_address = pool.ctypes.data

    def update(gyr, acc, mag=None, dt=dt_default_s):
        nonlocal pool, pool_address
        # one flat test (a mag or dt of None, lists, other dtypes: all to fallback)
        try:
            if (gyr.ndim != 1 or acc.ndim != 1 or mag.ndim != 1 or type(dt) is not float
                    or (gyr.dtype is not f64 and gyr.dtype != f64)
                    or (acc.dtype is not f64 and acc.dtype != f64)
                    or (mag.dtype is not f64 and mag.dtype != f64)):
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
            if (gyr.ndim != 1 or acc.ndim != 1 or type(dt) is not float
                    or (gyr.dtype is not f64 and gyr.dtype != f64)
                    or (acc.dtype is not f64 and acc.dtype != f64)):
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
    """A stream built on compiled entry points and one float64 buffer.

    Subclasses set the class attributes ``STATE`` and ``DIAGNOSTICS`` (their
    :class:`~ahrskit.filters.layout.Layout`), ``B_D`` and ``B_Q`` (offsets of the
    diagnostics and the quaternion in the buffer) and ``run`` (the method's batch kernel,
    ``run(state, coeffs, gyr, acc, mag, has_mag, dt, q_out, d_out)``), and in ``__init__``
    ``_buf`` (the buffer) and ``_coeffs`` (the coefficient vector); ``ENTRY_9D`` and
    ``ENTRY_6D`` are (kernel, signature) of the one-sample kernels with the calling
    convention of :func:`fast_stream_update`, compiled by :func:`compiled_entry` when first
    used (a 9-D stream never compiles the 6-D one). The state is ``_buf[:STATE.size]``.
    """

    STATE: Layout
    DIAGNOSTICS: Layout
    B_D: int
    B_Q: int
    run: Callable[..., None]
    #: The entry points reject non-finite samples themselves.
    checks_finite = True
    ENTRY_9D: tuple[Any, str]
    ENTRY_6D: tuple[Any, str]
    _buf: NDArray[np.float64]
    _coeffs: NDArray[np.float64]

    @functools.cached_property
    def _step9(self) -> Callable[..., int]:
        return compiled_entry(*self.ENTRY_9D)

    @functools.cached_property
    def _step6(self) -> Callable[..., int]:
        return compiled_entry(*self.ENTRY_6D)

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
        return self._buf[self.B_Q:self.B_Q + 4].copy()

    def update_block(self, gyr, acc, mag, dt_s):
        """Samples (N, 3) with periods ``dt_s`` (N,) -> quaternions (N, 4), state carried.

        The batch kernel started from the stream's state: the same bits as N calls of
        :meth:`update` (inputs validated by the caller: C-contiguous, finite).
        """
        state = self.state_array()
        q_out, d_out = run_batch_kernel(type(self).run, state, self._coeffs,
                                        self.DIAGNOSTICS.size, gyr, acc, mag, dt_s)
        self._restore_state(state)
        self._buf[self.B_D:self.B_D + self.DIAGNOSTICS.size] = d_out[-1]
        self._buf[self.B_Q:self.B_Q + 4] = q_out[-1]
        return q_out

    @property
    def diagnostics(self) -> dict[str, Any]:
        """The last sample's diagnostics, named (as one row of ``Estimate.diagnostics``)."""
        return self.DIAGNOSTICS.unpack(self._buf[self.B_D:self.B_D + self.DIAGNOSTICS.size])

    def state_array(self) -> NDArray[np.float64]:
        """A copy of the state vector (layout ``STATE``)."""
        return self._buf[:self.STATE.size].copy()

    def get_state(self) -> State:
        """The state as a named mapping that is also its vector (see :class:`State`)."""
        return State(self.STATE, self.state_array())

    def set_state(self, state: Any) -> None:
        """Restore a state from :meth:`get_state` (or a mapping of every slot, or a vector)."""
        self._restore_state(state_vector(self.STATE, state))

    def _restore_state(self, vector: NDArray[np.float64]) -> None:
        self._buf[:self.STATE.size] = vector

    def __getstate__(self) -> dict[str, Any]:
        """The buffer (state, coefficients, outputs); entry points are looked up again."""
        return {"buf": self._buf.copy(), "coeffs": self._coeffs.copy()}

    def __setstate__(self, saved: dict[str, Any]) -> None:
        self._buf, self._coeffs = saved["buf"], saved["coeffs"]

    def bind_update(self, dt_default_s: float, uses_mag: bool, fallback):
        """The one-call ``update(gyr, acc, mag=None, dt=None)`` of :class:`ahrskit.Estimator`.

        See :func:`fast_stream_update`.
        """
        return fast_stream_update(self._step9 if uses_mag else None,
                                  None if uses_mag else self._step6, self._buf, dt_default_s,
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
    diagnostics : tuple of str
        Names of ``Estimate.diagnostics`` (all in :data:`ahrskit.filters.glossary.GLOSSARY`).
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
    #: ``batch`` takes ``diagnostics=False`` (then returns no diagnostics, using less memory).
    diagnostics_optional: bool = False


#: Stand-in magnetometer array for compiled loops run without one (never read).
NO_MAG = np.zeros((1, 3))


#: Samples per call of a batch kernel when no diagnostics are kept (their rows are reused).
CHUNK = 16384


def run_batch_kernel(run, state, coeffs, diag_size, gyr, acc, mag, dt_s, diagnostics=True):
    """Allocate the outputs and call a compiled batch loop.

    ``run(state, coeffs, gyr, acc, mag, has_mag, dt_s, q_out, d_out)`` is the loop of a
    method's step kernel, which carries ``state`` (updated in place). Returns
    ``(q_out (N, 4), d_out (N, diag_size))``; with ``diagnostics=False`` ``d_out`` is None
    and the loop runs in chunks of :data:`CHUNK` samples that share one diagnostics buffer
    (the state carried from chunk to chunk: the same quaternions, 32 bytes a sample).
    """
    n = gyr.shape[0]
    q_out = np.empty((n, 4))
    has_mag = mag is not None
    m = mag if has_mag else NO_MAG
    if diagnostics:
        d_out = np.empty((n, diag_size))
        run(state, coeffs, gyr, acc, m, has_mag, dt_s, q_out, d_out)
        return q_out, d_out
    scratch = np.empty((min(n, CHUNK), diag_size))
    for i in range(0, n, CHUNK):
        k = min(CHUNK, n - i)
        run(state, coeffs, gyr[i:i + k], acc[i:i + k], m[i:i + k] if has_mag else m, has_mag,
            dt_s[i:i + k], q_out[i:i + k], scratch[:k])
    return q_out, None


def run_method(run, coeffs, state, diag_layout, gyr, acc, mag, dt_s, diagnostics=True):
    """:func:`run_batch_kernel` with the diagnostics named by ``diag_layout`` (views of one
    array; ``{}`` when ``diagnostics`` is False). ``state`` is carried (updated in place)."""
    q_out, d_out = run_batch_kernel(run, state, coeffs, diag_layout.size, gyr, acc, mag, dt_s,
                                    diagnostics)
    return q_out, ({} if d_out is None else diag_layout.unpack(d_out, copy=False))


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
