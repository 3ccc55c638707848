"""Named slots of a flat float64 vector: a filter's state, coefficients and diagnostics.

A compiled kernel reads its state at constant offsets (after inlining, LLVM sees constant
indices into one array). The offsets are not written by hand: each filter declares its
vectors once as a :class:`Layout` of :class:`Slot` (name, size, unit, meaning), and takes its
module-level integer constants from it (``S_ROLL = STATE["roll"]``; numba folds a global
``int`` into the code, so the name costs nothing). The same declaration turns a vector into a
named mapping (:meth:`Layout.unpack`, for ``get_state()`` and diagnostics) and back
(:meth:`Layout.pack`).

Example
-------
>>> STATE = Layout(Slot("q", 4, "1", "attitude [w, x, y, z]"), Slot("bias", 3, "rad/s", "b"))
>>> STATE["bias"], STATE.size
(4, 7)
>>> STATE.unpack(np.arange(7.0))["bias"]
array([4., 5., 6.])
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["Layout", "Slot", "State", "state_vector"]


@dataclass(frozen=True)
class Slot:
    """One named part of a vector.

    Attributes
    ----------
    name : str
        Key in the named mapping.
    size : int
        Number of floats (1: a scalar, unpacked as a ``float``).
    unit : str
        SI unit (``"1"`` for dimensionless, ``"bool"`` for a 0/1 flag).
    meaning : str
        One line.
    shape : tuple of int, optional
        Shape of the unpacked array (default ``(size,)``), e.g. ``(8, 8)`` for a covariance.
    """

    name: str
    size: int
    unit: str
    meaning: str
    shape: tuple[int, ...] | None = None


class Layout:
    """Consecutive :class:`Slot` s of a float64 vector, with their offsets."""

    def __init__(self, *slots: Slot) -> None:
        self.slots = slots
        self.offsets: dict[str, int] = {}
        o = 0
        for s in slots:
            if s.name in self.offsets:
                raise ValueError(f"slot {s.name!r} declared twice")
            if s.shape is not None and int(np.prod(s.shape)) != s.size:
                raise ValueError(f"slot {s.name!r}: shape {s.shape} is not {s.size} floats")
            self.offsets[s.name] = o
            o += s.size
        self.size = o

    def __getitem__(self, name: str) -> int:
        """Offset of slot ``name``."""
        return self.offsets[name]

    def __contains__(self, name: object) -> bool:
        return name in self.offsets

    def names(self) -> tuple[str, ...]:
        """Slot names in order."""
        return tuple(s.name for s in self.slots)

    def span(self, name: str) -> slice:
        """``slice`` of slot ``name``."""
        o = self.offsets[name]
        return slice(o, o + self.slot(name).size)

    def slot(self, name: str) -> Slot:
        """The :class:`Slot` called ``name``."""
        return self.slots[list(self.offsets).index(name)]

    def unpack(self, vector: ArrayLike, copy: bool = True) -> dict[str, Any]:
        """``{name: float or array}`` of a vector of this layout (flags as bool).

        ``vector`` may be (..., size): a batch of vectors gives arrays per slot (views of it
        unless ``copy``).
        """
        v = np.asarray(vector, dtype=np.float64)
        if v.shape[-1:] != (self.size,):
            raise ValueError(f"expected a vector of {self.size} floats; got shape {v.shape}")
        out: dict[str, Any] = {}
        for s in self.slots:
            o = self.offsets[s.name]
            part = v[..., o:o + s.size]
            if s.unit == "bool":
                part = part != 0.0
            if s.size == 1 and s.shape is None:
                out[s.name] = part[..., 0] if part.ndim > 1 else part[0].item()
            else:
                part = part.reshape(v.shape[:-1] + (s.shape or (s.size,)))
                out[s.name] = part.copy() if copy else part
        return out

    def pack(self, values: Mapping[str, Any], out: NDArray[np.float64] | None = None,
             ) -> NDArray[np.float64]:
        """The vector of a mapping from :meth:`unpack` (every slot needed, no other key)."""
        missing = [n for n in self.offsets if n not in values]
        unknown = [n for n in values if n not in self.offsets]
        if missing or unknown:
            raise ValueError(f"state mapping: missing {missing}, unknown {unknown}; "
                             f"expected the keys {list(self.offsets)}")
        v = np.empty(self.size) if out is None else out
        for s in self.slots:
            o = self.offsets[s.name]
            part = np.asarray(values[s.name], dtype=np.float64).reshape(-1)
            if part.size != s.size:
                raise ValueError(f"state {s.name!r} must have {s.size} values; got {part.size}")
            v[o:o + s.size] = part
        return v

    def table(self) -> str:
        """The layout as a Markdown table (offset, name, size, unit, meaning)."""
        rows = ["| offset | name | size | unit | meaning |", "|---|---|---|---|---|"]
        rows += [f"| {self.offsets[s.name]} | `{s.name}` | {s.size} | {s.unit} | {s.meaning} |"
                 for s in self.slots]
        return "\n".join(rows)


class State(dict):
    """A filter state as a named mapping (``{slot: value}``) that is also its flat vector.

    ``state["gyr_bias"]`` reads a slot; ``np.asarray(state)`` (or :attr:`array`) is the
    vector of the layout, for storage and exact restoring.
    """

    def __init__(self, layout: Layout, vector: NDArray[np.float64]) -> None:
        self.array = np.array(vector, dtype=np.float64)
        super().__init__(layout.unpack(self.array))

    def __array__(self, dtype: Any = None, copy: Any = None) -> NDArray[Any]:
        return self.array.copy() if dtype is None else self.array.astype(dtype)

    def __reduce__(self) -> Any:
        return (_state_from, (dict(self), self.array))


def _state_from(mapping: dict[str, Any], array: NDArray[np.float64]) -> State:
    s = State.__new__(State)
    dict.__init__(s, mapping)
    s.array = array
    return s


def state_vector(layout: Layout, state: Any) -> NDArray[np.float64]:
    """The vector of ``state``: a :class:`State`, a mapping of every slot, or an array of
    ``layout.size`` floats; ``ValueError`` otherwise."""
    if isinstance(state, State):
        v = state.array
    elif isinstance(state, Mapping):
        v = layout.pack(state)
    else:
        v = np.asarray(state, dtype=np.float64)
    if v.shape != (layout.size,):
        raise ValueError(f"state must have shape ({layout.size},) or be a mapping of "
                         f"{list(layout.names())}; got shape {v.shape}")
    return v
