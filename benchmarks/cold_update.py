"""Compile cost of the first ``Estimator.update`` with an empty numba cache (CPU seconds).

CPU time, unlike wall time, hardly depends on the machine's load. Compare two trees::

    git archive HEAD~1 | tar -x -C /tmp/prev
    NUMBA_CACHE_DIR=$(mktemp -d) PYTHONPATH=/tmp/prev/src .venv/bin/python benchmarks/cold_update.py
    NUMBA_CACHE_DIR=$(mktemp -d) .venv/bin/python benchmarks/cold_update.py

(``NUMBA_CACHE_DIR`` empty: nothing is loaded from a cache.)
"""

from __future__ import annotations

import resource
import sys
import time

import numpy as np

import ahrskit


def main(method: str = "paper-ekf") -> int:
    t0 = time.perf_counter()
    est = ahrskit.Estimator(method, rate_hz=100.0)
    est.update(np.zeros(3), np.array([0.0, 0.0, 9.8]), np.array([20.0, 0.0, -40.0]))
    u = resource.getrusage(resource.RUSAGE_SELF)
    print(f"{ahrskit.__file__}: {method} first update {time.perf_counter() - t0:.1f} s wall, "
          f"process CPU {u.ru_utime + u.ru_stime:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:]))
