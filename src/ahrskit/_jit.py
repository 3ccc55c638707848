"""The one place that defines how kernels are compiled.

Every compiled kernel in ahrskit is decorated with :func:`njit` from this module: numba's
``njit`` with ``cache=True`` (the second process start loads machine code from
``__pycache__`` instead of compiling) and ``fastmath={"contract"}``: ``a * b + c`` may become
one fused multiply-add (one rounding instead of two: as accurate or better, and shorter
latency), but nothing is re-associated, no NaN/inf assumption is made, and the results are
the same on every run of a machine (on a CPU without FMA the last bits differ).

Set ``AHRSKIT_DISABLE_JIT=1`` to run every kernel as plain Python, for debugging and
coverage.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any, TypeVar

F = TypeVar("F", bound=Callable[..., Any])

#: The only fast-math flag ahrskit allows: contraction of a * b + c into an FMA.
FASTMATH = frozenset({"contract"})

JIT_DISABLED = os.environ.get("AHRSKIT_DISABLE_JIT", "") not in ("", "0")

if JIT_DISABLED:

    def njit(*args: Any, **kwargs: Any) -> Any:
        """Identity decorator (jit switched off by ``AHRSKIT_DISABLE_JIT=1``)."""
        if len(args) == 1 and callable(args[0]) and not kwargs:
            return args[0]
        return lambda f: f

else:
    import numba

    def njit(*args: Any, **kwargs: Any) -> Any:
        """``numba.njit`` with ahrskit's options (``cache=True``, FMA contraction only)."""
        options = {"cache": True, "fastmath": set(FASTMATH), "nogil": True}
        options.update(kwargs)
        if len(args) == 1 and callable(args[0]):
            return numba.njit(**options)(args[0])
        return numba.njit(*args, **options)
