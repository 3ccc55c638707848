"""The local process pool: started when a batch pays for it, reused by later batches, shut
down at exit.

Start method: ``fork`` on Linux when this process runs no other Python thread (the workers
inherit the imported modules and every kernel already compiled here, so a pool starts in
milliseconds, and nothing of ``__main__`` is re-imported: it works from a notebook, from
``python -c`` and from ``python - <<EOF``); otherwise ``spawn``, which re-imports the main
module, so it is not used when that module cannot be re-imported (``<stdin>``): the batch
then runs in this process. Workers only ever run functions of this package.
"""

from __future__ import annotations

import atexit
import multiprocessing
import os
import sys
import threading
import warnings
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from typing import Any

__all__ = ["LocalPool", "available_cpus", "shared_pool", "shutdown_pool", "start_method"]


def available_cpus() -> int:
    """Cores this process may use (``os.process_cpu_count``, affinity, or ``os.cpu_count``)."""
    count = getattr(os, "process_cpu_count", None)
    if count is not None:
        return max(1, count() or 1)
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return max(1, os.cpu_count() or 1)


def main_is_reimportable() -> bool:
    """True unless ``__main__`` names a file that does not exist (``python - <<EOF``)."""
    main = sys.modules.get("__main__")
    if getattr(main, "__spec__", None) is not None:
        return True
    path = getattr(main, "__file__", None)
    return path is None or os.path.isfile(path)


def start_method() -> str | None:
    """``"fork"``, ``"spawn"``, or None when no worker can be started from here."""
    if (
        sys.platform == "linux"
        and "fork" in multiprocessing.get_all_start_methods()
        and threading.active_count() == 1
    ):
        return "fork"
    return "spawn" if main_is_reimportable() else None


def _pid() -> int:
    return os.getpid()


@dataclass
class LocalPool:
    """A :class:`ProcessPoolExecutor` and what its workers have compiled.

    ``warm`` holds the methods every worker can run without loading kernels: those this
    process had compiled when the workers were forked, and those each worker has run.
    """

    workers: int
    method: str
    executor: ProcessPoolExecutor
    warm: set[str] = field(default_factory=set)
    ran: dict[str, set[int]] = field(default_factory=dict)

    @classmethod
    def start(cls, workers: int, method: str, warm_here: set[str]) -> LocalPool:
        """Start ``workers`` processes with ``method`` (they all exist when this returns)."""
        ctx = multiprocessing.get_context(method)
        executor = ProcessPoolExecutor(max_workers=workers, mp_context=ctx)
        with warnings.catch_warnings():
            # a fork with no other Python thread: C libraries' threads (BLAS) are fork-safe
            warnings.filterwarnings("ignore", "This process .* is multi-threaded",
                                    DeprecationWarning)
            executor.submit(_pid).result()
        return cls(workers, method, executor, set(warm_here) if method == "fork" else set())

    def note_ran(self, method: str, pid: int) -> None:
        """A worker ``pid`` has run ``method`` (its kernels are loaded there now)."""
        pids = self.ran.setdefault(method, set())
        pids.add(pid)
        if len(pids) >= self.workers:
            self.warm.add(method)

    def shutdown(self) -> None:
        """Stop the workers (cancelling queued work)."""
        self.executor.shutdown(wait=True, cancel_futures=True)


_POOL: LocalPool | None = None
_LOCK = threading.Lock()


def shared_pool(workers: int, methods: set[str], warm_here: set[str]) -> LocalPool | None:
    """The pool of ``workers`` processes (started, or restarted when a forked pool lacks
    one of ``methods`` that this process has compiled since); None when none can start."""
    global _POOL
    with _LOCK:
        pool = _POOL
        if pool is not None and not _usable(pool, workers):
            pool.shutdown()
            pool = _POOL = None
        if pool is not None and pool.method == "fork" and (methods & warm_here) - pool.warm:
            pool.shutdown()  # a new fork inherits the kernels (cheaper than loading them)
            pool = _POOL = None
        if pool is None:
            how = start_method()
            if how is None:
                return None
            pool = _POOL = LocalPool.start(workers, how, warm_here)
        return pool


def current_pool() -> LocalPool | None:
    """The running pool, if any."""
    return _POOL


def _usable(pool: LocalPool, workers: int) -> bool:
    broken = getattr(pool.executor, "_broken", False)
    return pool.workers == workers and not broken


def shutdown_pool(*_: Any) -> None:
    """Stop the shared pool (also done at exit)."""
    global _POOL
    with _LOCK:
        if _POOL is not None:
            _POOL.shutdown()
            _POOL = None


atexit.register(shutdown_pool)
