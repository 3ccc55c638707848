"""The one place that defines how kernels are compiled.

Every compiled kernel in ahrskit is decorated with :func:`njit` from this module: numba's
``njit`` with ``cache=True`` (the second process start loads machine code from
``__pycache__`` instead of compiling) and ``fastmath=False`` (results must not depend on
re-association; and no fused multiply-add either: contraction depends on how the code is
inlined, and the batch and streaming paths of a filter, the same functions arranged
differently, must give the same bits).

Set ``AHRSKIT_DISABLE_JIT=1`` to run every kernel as plain Python, for debugging and
coverage.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any, TypeVar

F = TypeVar("F", bound=Callable[..., Any])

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
        """``numba.njit`` with ahrskit's options (``cache=True``, no fastmath)."""
        options = {"cache": True, "fastmath": False, "nogil": True}
        options.update(kwargs)
        if len(args) == 1 and callable(args[0]):
            return numba.njit(**options)(args[0])
        return numba.njit(*args, **options)
