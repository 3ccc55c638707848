r"""Rows that a few corrupt samples make: isolated spikes, found against a local median.

A framing slip can shift the fields of a row into other fields: plausible integers, the same
field count, so no parser check sees them, but the row is far from its neighbours. Row
:math:`k` is a **spike** when for some axis its residual against the median of its four
neighbours, :math:`r_k = x_k - \operatorname{med}(x_{k-2}, x_{k-1}, x_{k+1}, x_{k+2})`
(robust to two adjacent corrupt rows), exceeds

.. math:: |r_k| > z \cdot 1.4826\, \operatorname{med}_{51}(|r|)_k

the local median absolute residual over 51 samples (fast motion raises its own threshold),
with :math:`z = 8`. Statistics over a capture (gyro bias, accelerometer offsets, still
detection) leave spike rows out and count them in their report; nothing is replaced or
invented.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import median_filter

__all__ = ["SPIKE_Z", "spike_rows"]

#: Threshold in robust standard deviations of the local residual.
SPIKE_Z = 8.0
_HALF = 2
_SCALE_WIDTH = 51


def spike_rows(*signals: NDArray[np.float64], z: float = SPIKE_Z) -> NDArray[np.bool_]:
    """Rows (N,) that are a spike in any axis of any of ``signals`` (each (N, k))."""
    n = signals[0].shape[0]
    out = np.zeros(n, bool)
    if n < 2 * _HALF + 1:
        return out
    for x in signals:
        resid = np.abs(x - _neighbour_median(x))
        scale = 1.4826 * median_filter(resid, size=(min(_SCALE_WIDTH, n), 1), mode="mirror")
        floor = 1e-9 * (1.0 + float(np.max(np.abs(np.median(x, axis=0)))))
        out |= np.any((resid > z * scale) & (resid > floor), axis=1)
    return out


def _neighbour_median(x: NDArray[np.float64]) -> NDArray[np.float64]:
    """Median of rows k−2, k−1, k+1, k+2 (mirrored at the ends), per axis."""
    padded = np.pad(x, ((_HALF, _HALF), (0, 0)), mode="reflect")
    n = x.shape[0]
    shifts = [padded[_HALF + d : _HALF + d + n] for d in (-2, -1, 1, 2)]
    return np.median(np.stack(shifts), axis=0)
