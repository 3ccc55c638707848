"""The arguments of one :func:`~.step.step` from the recording's arrays (shared by loops)."""

from __future__ import annotations

from ahrskit.filters.mekf.layout import part


@part
def sample_inputs(gyr, acc, mag, has_mag, dt, i):
    """Sample ``i`` as the step's scalars: gyro (rad/s), acc (m/s²), mag (µT), ``has_mag``, Δt (s).

    ``mag`` may be a (1, 3) dummy when ``has_mag`` is False (its row 0 is read, then ignored).
    Call as ``step(b, *sample_inputs(gyr, acc, mag, has_mag, dt, i))``.
    """
    j = i if has_mag else 0
    return (gyr[i, 0], gyr[i, 1], gyr[i, 2], acc[i, 0], acc[i, 1], acc[i, 2],
            mag[j, 0], mag[j, 1], mag[j, 2], has_mag, dt[i])
