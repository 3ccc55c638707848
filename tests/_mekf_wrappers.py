"""Test scaffolding: ``mekf``'s buffer kernels on a plain 8×8 covariance.

The filter's kernels work on one buffer (``ahrskit.filters.mekf.layout.BUFFER``); these
wrappers copy a full row-major 8×8 ``p`` (and an error state ``dx``) into a fresh buffer,
run one kernel and copy the results back, so that tests can hold the kernels to dense
textbook formulas. They allocate and are not cached (``cache=False``).
"""

from __future__ import annotations

import numpy as np

from ahrskit._jit import njit
from ahrskit.filters.mekf.covariance import (
    heading_unit_update,
    mirror_covariance,
    propagate_upper,
    unit_update,
)
from ahrskit.filters.mekf.geometry import heading_into, rotation_into, rotvec_mul
from ahrskit.filters.mekf.layout import BUFFER_SIZE, NX, S_P, W_AE, W_COL, W_DX, W_R

wrapper = njit(error_model="numpy", cache=False)


@wrapper
def _load_buffer(p, dx):
    b = np.zeros(BUFFER_SIZE)
    for a in range(NX * NX):
        b[S_P + a] = p[a]
    for a in range(NX):
        b[W_DX + a] = dx[a]
    return b


@wrapper
def _store_buffer(b, p, dx, col):
    mirror_covariance(b, S_P)
    for a in range(NX * NX):
        p[a] = b[S_P + a]
    for a in range(NX):
        dx[a] = b[W_DX + a]
        col[a] = b[W_COL + a]


@wrapper
def propagate_covariance(p, r, ae, qg, qb, qa, dt):
    r"""``P ← F P Fᵀ + Q`` on the full 8×8 ``p`` (``propagate_upper``); ``r`` the rotation
    matrix (9,), ``ae`` the earth-frame specific force (3,); ``qg, qb, qa`` squared
    densities of gyro, bias walk, accelerometer."""
    b = _load_buffer(p, np.zeros(NX))
    for a in range(9):
        b[W_R + a] = r[a]
    for a in range(3):
        b[W_AE + a] = ae[a]
    propagate_upper(b, qg, qb, qa, dt)
    _store_buffer(b, p, np.zeros(NX), np.zeros(NX))


@wrapper
def projected_update(p, dx, col, i, y, rvar, frozen):
    r"""Scalar update (:math:`H = e_i`) whose gain is zero on the states in the bit mask
    ``frozen``; ``col`` receives :math:`Pe_i`. Returns :math:`S`."""
    b = _load_buffer(p, dx)
    s = unit_update(b, i, y, rvar, frozen)
    _store_buffer(b, p, dx, col)
    return s


@wrapper
def heading_update(p, dx, col, h0, h1, y, rvar, frozen):
    r"""Scalar update with :math:`H = (h_0, h_1, 1, 0, …)`, the gain zero on ``frozen``."""
    b = _load_buffer(p, dx)
    s = heading_unit_update(b, h0, h1, y, rvar, frozen)
    _store_buffer(b, p, dx, col)
    return s


@wrapper
def left_rotvec_inplace(q, rx, ry, rz):
    r"""``q ← exp(r) ⊗ q`` for an earth-frame rotation vector ``r`` (rad); renormalises."""
    rotvec_mul(q, 0, rx, ry, rz, True)


@wrapper
def right_rotvec_inplace(q, rx, ry, rz):
    r"""``q ← q ⊗ exp(r)`` for a sensor-frame rotation vector ``r`` (rad); renormalises."""
    rotvec_mul(q, 0, rx, ry, rz, False)


@wrapper
def rotation_matrix(q, r):
    """Rotation matrix (row-major, (9,)) of the unit quaternion ``q`` into ``r``."""
    rotation_into(q, 0, r, 0)


@wrapper
def heading_measurement(r, mx, my, mz, out):
    """``out = (z, |m|, dip, B_h, h_0, h_1)`` of ``geometry.heading_into``."""
    heading_into(r, 0, mx, my, mz, out, 0)


@wrapper
def transition_blocks(r, ae, dt, a_out, g_out):
    r"""The non-identity blocks of :math:`F`: ``a_out = -RΔt`` (9,), ``g_out = GΔt`` (6,).

    ``ae`` is the earth-frame specific force :math:`\tilde a = R a_m` (3,).
    """
    for i in range(9):
        a_out[i] = -r[i] * dt
    g_out[0] = 0.0
    g_out[1] = ae[2] * dt
    g_out[2] = -ae[1] * dt
    g_out[3] = -ae[2] * dt
    g_out[4] = 0.0
    g_out[5] = ae[0] * dt
