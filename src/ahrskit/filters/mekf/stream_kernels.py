"""The streaming entry points of ``mekf``: one compiled call per sample."""

from __future__ import annotations

import math

from ahrskit._jit import buffer_at, pool_append, stream_entry
from ahrskit.filters.mekf.layout import B_POOL, B_Q, BUFFER_SIZE, kernel, part
from ahrskit.filters.mekf.step import step
from ahrskit.sample_validity import mag_sample_usable

# --- Streaming: one compiled call per sample, explicit signatures (see base.compiled_entry).

# samples of any stride (a column view of a recording is read correctly); the entry point
# checks the dtype, not the number of dimensions: callers pass shape (3,)
STREAM_SIG_9D = "int64(intp, intp, float64[:], float64[:], float64[:], float64)"
STREAM_SIG_6D = "int64(intp, intp, float64[:], float64[:], float64)"


@kernel
def stream_check(g, a, dt):
    """0 for valid (3,) gyro/acc samples and ``dt``; -2 for a wrong shape; -1 for non-finite
    values or a ``dt`` not in (0, inf)."""
    if g.shape[0] != 3 or a.shape[0] != 3:
        return -2
    if math.isfinite(g[0] + g[1] + g[2] + a[0] + a[1] + a[2] + dt) and dt > 0.0:
        return 0
    return -1


@part
def stream_output(b, pool_address):
    """The quaternion of the step into the output pool; its row (see ``_jit.pool_append``)."""
    return pool_append(b, B_POOL, pool_address, (b[B_Q], b[B_Q + 1], b[B_Q + 2], b[B_Q + 3]))


@stream_entry
def stream_step(address, pool_address, g, a, m, dt):
    """One 9-D sample on the streaming buffer at ``address`` (outputs at ``B_Q``, ``B_D``).

    Returns the row of the output pool written; -1 (nothing done) on non-finite gyr/acc or
    ``dt``, -2 on a wrong shape. A magnetometer sample that
    :func:`~ahrskit.sample_validity.mag_sample_usable` rejects (NaN, zero, saturated) is no
    sample: the step runs without it.
    """
    bad = stream_check(g, a, dt)
    if bad == 0 and m.shape[0] != 3:
        bad = -2
    if bad != 0:
        return bad
    # a runtime (not literal) flag: the same compiled step as the batch loop (a literal
    # True would compile it once more)
    has_mag = mag_sample_usable(m[0], m[1], m[2])
    b = buffer_at(address, BUFFER_SIZE)
    step(b, g[0], g[1], g[2], a[0], a[1], a[2], m[0], m[1], m[2], has_mag, dt)
    return stream_output(b, pool_address)


@stream_entry
def stream_step_6d(address, pool_address, g, a, dt):
    """One 6-D sample on the streaming buffer at ``address``; returns as :func:`stream_step`."""
    bad = stream_check(g, a, dt)
    if bad != 0:
        return bad
    b = buffer_at(address, BUFFER_SIZE)
    has_mag = not dt > 0.0  # False, as a runtime value (see stream_step)
    step(b, g[0], g[1], g[2], a[0], a[1], a[2], 0.0, 0.0, 0.0, has_mag, dt)
    return stream_output(b, pool_address)


