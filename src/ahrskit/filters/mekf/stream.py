"""Streaming ``mekf``: the compiled step on one buffer per stream."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ahrskit.filters.base import CompiledStream
from ahrskit.filters.mekf import layout
from ahrskit.filters.mekf.covariance import mirror_covariance
from ahrskit.filters.mekf.layout import S_P, STATE_SIZE
from ahrskit.filters.mekf.params import MekfParams, coefficients, work_buffer
from ahrskit.filters.mekf.step import run
from ahrskit.filters.mekf.stream_kernels import (
    STREAM_SIG_6D,
    STREAM_SIG_9D,
    stream_step,
    stream_step_6d,
)


class MekfStream(CompiledStream):
    """Streaming ``mekf``: one sample per :meth:`update`, the same compiled ``step``.

    State, coefficients, scratch and outputs live in one preallocated buffer
    (:data:`~.layout.BUFFER`); :meth:`update` calls the machine-code entry point of the
    compiled step (no type dispatch; the buffer by its address, the samples and ``dt``).
    The state's covariance is handed out full (the kernels keep its upper triangle).
    """

    STATE, DIAGNOSTICS, B_D, B_Q = layout.STATE, layout.DIAGNOSTICS, layout.B_D, layout.B_Q
    run = staticmethod(run)
    ENTRY_9D, ENTRY_6D = (stream_step, STREAM_SIG_9D), (stream_step_6d, STREAM_SIG_6D)

    def __init__(self, params: MekfParams, dt_s: float) -> None:
        self._coeffs = coefficients(params)
        self._buf = work_buffer(params)

    def state_array(self) -> NDArray[np.float64]:
        """A copy of the state vector, full covariance."""
        s = self._buf[:STATE_SIZE].copy()
        mirror_covariance(s, S_P)
        return s
