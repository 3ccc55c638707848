r"""Compiled kernels of ``mekf`` and ``mekf-smoother`` (the maths is in :mod:`.mekf`).

Why one module: numba's on-disk cache (``cache=True``) is invalidated only when the file of
the cached function itself changes, not when a callee in another file does — a stale cache
would run old code against new layouts. So every kernel that the filter and the smoother
share lives here, and every cached function's callees are in this same file (no compiled
import from elsewhere; the elementary functions below are written out here for the same
reason). The exceptions are primitives shared with other modules, none a cached function:
the streaming entry points' ``ahrskit._jit.buffer_at`` and ``pool_append``, the smoother's
``ahrskit._fastmath.fma`` and its 4-lane rows (``ahrskit._simd``, LLVM intrinsics). Editing
them needs a cache clear, as their modules say.

Speed (issue 5): one float64 buffer ``b`` holds the state, the coefficients and the scratch
memory (layout ``B_*``); kernels address it with constant offsets, so after inlining LLVM
sees constant indices into one array (no views, no reference counting, exact alias
analysis). The covariance lives in the state as a row-major 8×8 of which the kernels keep
only the upper triangle (:func:`mirror_covariance` fills the lower one where the full matrix
is handed out). The propagation uses the zero blocks of :math:`F` (≈140 multiply-adds
instead of ≈450); each scalar update is one rank-1 update of the upper triangle (for a
projected gain the Joseph form reduces to the optimal one outside the frozen×frozen block,
which stays unchanged); the quaternion exponentials use a series for the small angles of
one sample (exact to rounding for :math:`|θ| < 0.1` rad).
"""

from __future__ import annotations

import math

import numpy as np

from ahrskit._fastmath import fma
from ahrskit._jit import buffer_at, njit, pool_append
from ahrskit._simd import v4_add, v4_fma, v4_load, v4_of, v4_scale, v4_store, v4_sub

NX = 8  # error-state dimension
#: Nominal state kept per sample: q (4), b (3), v (2).
NS = 9
#: Covariance kept per sample: the upper triangle, packed row by row (36).
NP = NX * (NX + 1) // 2

# Coefficient slots (physical values in the forms the kernel uses; Δt enters per step).
(
    C_QG, C_QB, C_B0, C_QA, C_RV, C_VREF2, C_RM, C_MNORM, C_MDIP,
    C_MREFTAU, C_MNEW, C_MNEWGYR, C_MMINU, C_RGYR, C_RACC, C_RMIN, C_RTAU, C_RREST,
    C_P0T, C_P0H, C_P0V, C_MDISTF, C_MDT, C_MTILT,
) = range(24)
N_COEF = 24

# State slots.
S_Q = 0  # 4: quaternion [w, x, y, z]
S_B = 4  # 3: gyro bias, rad/s
S_V = 7  # 2: horizontal pseudo-velocity, m/s
S_P = 9  # 64: error covariance, row-major 8×8 (θ, b, v); kernels keep the upper triangle
S_INIT = 73  # 1 once initialised
S_LPG = 74  # 3: low-passed gyro (rest detector)
S_LPA = 77  # 3: low-passed acc (rest detector)
S_REST_T = 80  # time within the rest thresholds, s
S_MREF_N = 81  # reference field norm, µT
S_MREF_D = 82  # reference dip, rad
S_MCAND_N = 83  # candidate new field norm, µT
S_MCAND_D = 84  # candidate new field dip, rad
S_MCAND_T = 85  # turning time the candidate has been steady, s
S_MUND_T = 86  # time the field has agreed with the reference, s
STATE_SIZE = 87

# Buffer: state | coefficients | work.
B_C = STATE_SIZE
B_W = B_C + N_COEF
W_R = B_W  # 9: rotation matrix
W_AE = W_R + 9  # 3: earth-frame specific force of this step
W_TURN = W_AE + 3  # 1: |ω - b| of this step, rad/s
W_Z = W_TURN + 1  # 6: heading measurement (z, |m|, dip, B_h, h0, h1)
W_DX = W_Z + 6  # 8: error-state correction of this step
W_COL = W_DX + NX  # 8: covariance column P Hᵀ
W_X = W_COL + NX  # 9: propagation scratch A + M Bᵀ
W_Y = W_X + 9  # 9: propagation scratch B + M D
W_ZC = W_Y + 9  # 6: propagation scratch C + M E
W_DT = W_ZC + 6  # Δt the next five slots were computed for (0: not yet)
W_A_REST = W_DT + 1  # rest detector low-pass gain Δt/(τ + Δt)
W_A_MREF = W_DT + 2  # magnetic reference low-pass gain
W_A_MCAND = W_DT + 3  # candidate field low-pass gain (1 s)
W_RV = W_DT + 4  # velocity measurement variance σ_v²/Δt
W_RB = W_DT + 5  # rest gyro-as-bias measurement variance
B_XP = W_DT + 6  # NS: prior nominal state of this step (q, b, v after propagation)
B_Q = B_XP + NS  # 4: output of this step, quaternion
B_D = B_Q + 4  # DIAG_SIZE: output of this step, diagnostics (B_Q and B_D are contiguous)

# Diagnostic slots of one step.
D_BIAS = 0  # 3
D_SIG = 3  # 3
D_REST = 6
D_ACCREJ = 7
D_MAGDIST = 8
D_VEL = 9  # 2
D_INNM = 11
D_MREF = 12  # 2
DIAG_SIZE = 14
B_POOL = B_D + DIAG_SIZE  # rows of the streaming output pool filled (see _jit.pool_append)
BUFFER_SIZE = B_POOL + 1

#: Gain rows frozen in the heading update: tilt (0, 1) and velocity (6, 7).
FROZEN_BY_MAG = 0b11000011
#: Gain rows frozen in the velocity (tilt) update: heading (2).
FROZEN_BY_VEL = 0b00000100

#: Below this squared angle (rad²) the quaternion exponential uses its series (5 terms:
#: truncation < 10⁻¹⁹ relative, i.e. exact to rounding); beyond it, libm.
_SERIES_MAX_ANGLE2 = 0.01

# float divisions without Python's zero test (all denominators are checked or positive)
kernel = njit(error_model="numpy")
#: The parts of :func:`predict` and :func:`correct`: inlined in numba's IR (LLVM alone left
#: ~12 calls per sample, each passing exploded array structs; inlined, every buffer index
#: is a constant). ``predict`` and ``correct`` themselves are compiled once and called
#: (inlining them into every loop would multiply the compile time).
part = njit(error_model="numpy", inline="always")

# --------------------------------------------------------------------------------------
# Elementary kernels on (array, offset).
# --------------------------------------------------------------------------------------


@kernel
def pidx(i, j):
    """Index of :math:`P_{ij}` in the buffer's upper-triangle storage (constant once inlined)."""
    if i <= j:
        return S_P + 8 * i + j
    return S_P + 8 * j + i


@part
def rotvec_half(a2):
    r""":math:`(\cos(θ/2), \sin(θ/2)/θ)` for :math:`θ^2 =` ``a2`` (series for small θ)."""
    if a2 < _SERIES_MAX_ANGLE2:
        c = 1.0 + a2 * (-1.0 / 8.0 + a2 * (1.0 / 384.0 + a2 * (-1.0 / 46080.0
                                                              + a2 * (1.0 / 10321920.0))))
        s = 0.5 + a2 * (-1.0 / 48.0 + a2 * (1.0 / 3840.0 + a2 * (-1.0 / 645120.0
                                                               + a2 * (1.0 / 185794560.0))))
        return c, s
    angle = math.sqrt(a2)
    return math.cos(0.5 * angle), math.sin(0.5 * angle) / angle


@part
def atan_series(t):
    r""":math:`\arctan t = \sum_k (-1)^k t^{2k+1}/(2k+1)` to :math:`t^{21}` for
    :math:`|t| ≤ 1/8` (truncation < 10⁻²⁰ relative)."""
    return t * atan_ratio(t * t)


@part
def atan_ratio(z):
    r""":math:`\arctan(t)/t` for :math:`z = t^2 ≤ 1/64` (the series of :func:`atan_series`)."""
    return (1.0 - z * (1.0 / 3.0 - z * (1.0 / 5.0 - z * (1.0 / 7.0 - z * (
        1.0 / 9.0 - z * (1.0 / 11.0 - z * (1.0 / 13.0 - z * (1.0 / 15.0 - z * (
            1.0 / 17.0 - z * (1.0 / 19.0 - z * (1.0 / 21.0)))))))))))


@part
def atan2_small(y, x):
    r"""``atan2(y, x)``; for :math:`x > 0, |y| ≤ x/8` (a heading innovation) by
    :func:`atan_series` of :math:`t = y/x`; else libm."""
    if x > 0.0 and abs(y) <= 0.125 * x:
        return atan_series(y / x)
    return math.atan2(y, x)


#: Base points :math:`c` of :func:`atan2_right` (exact), their arctangents, and the ratios
#: :math:`t` beyond which the next base point is taken (tangents of the midpoints in angle,
#: so that :math:`|u| ≤ 0.124`).
_ATAN_C1, _ATAN_C2, _ATAN_C3 = 0.25, 0.5, 0.75
_ATAN_A1, _ATAN_A2, _ATAN_A3 = (0.24497866312686414, 0.4636476090008061, 0.6435011087932844)
_ATAN_T1, _ATAN_T2, _ATAN_T3, _ATAN_T4 = 0.1231, 0.3698, 0.6199, 0.8660
_PI_4 = math.pi / 4.0
_PI_2 = math.pi / 2.0


@part
def atan2_right(y, x):
    r"""``atan2(y, x)`` for :math:`x ≥ 0` (the dip), call-free (a libm call spills every
    live register of the step).

    With :math:`l ≤ h` the smaller and larger of :math:`|y|, x`: :math:`\arctan(l/h) =
    \arctan c + \arctan u`, :math:`u = (l - ch)/(h + cl)` for the base point
    :math:`c ∈ \{0, ¼, ½, ¾, 1\}` nearest in angle (:func:`atan_series` of :math:`|u| ≤ 1/8`),
    then :math:`π/2 -` that if :math:`|y| > x`, with the sign of :math:`y`. Within 2 ulp of
    libm for finite input (tested); ``atan2(±0, 0) = ±0``, NaN in, NaN out.
    """
    ay = abs(y)
    lo, hi = (ay, x) if ay <= x else (x, ay)
    if not hi > 0.0:
        return y if hi == 0.0 else y + x  # (±0, 0) -> ±0; NaN in, NaN out
    c, base = 0.0, 0.0
    if lo > _ATAN_T1 * hi:
        c, base = _ATAN_C1, _ATAN_A1
    if lo > _ATAN_T2 * hi:
        c, base = _ATAN_C2, _ATAN_A2
    if lo > _ATAN_T3 * hi:
        c, base = _ATAN_C3, _ATAN_A3
    if lo > _ATAN_T4 * hi:
        c, base = 1.0, _PI_4
    a = base + atan_series((lo - c * hi) / (hi + c * lo))
    if ay > x:
        a = _PI_2 - a
    return math.copysign(a, y)


@part
def rotvec_mul(a, o, rx, ry, rz, left):
    r"""``a[o:o+4] ← exp(r) ⊗ q`` (``left``) or ``q ⊗ exp(r)``; renormalises."""
    dw, s = rotvec_half(rx * rx + ry * ry + rz * rz)
    dx, dy, dz = s * rx, s * ry, s * rz
    w, x, y, z = a[o], a[o + 1], a[o + 2], a[o + 3]
    if left:
        nw = dw * w - dx * x - dy * y - dz * z
        nx = dw * x + dx * w + dy * z - dz * y
        ny = dw * y - dx * z + dy * w + dz * x
        nz = dw * z + dx * y - dy * x + dz * w
    else:
        nw = w * dw - x * dx - y * dy - z * dz
        nx = w * dx + x * dw + y * dz - z * dy
        ny = w * dy - x * dz + y * dw + z * dx
        nz = w * dz + x * dy - y * dx + z * dw
    n = 1.0 / math.sqrt(nw * nw + nx * nx + ny * ny + nz * nz)
    a[o], a[o + 1], a[o + 2], a[o + 3] = nw * n, nx * n, ny * n, nz * n


@kernel
def left_rotvec_inplace(q, rx, ry, rz):
    r"""``q ← exp(r) ⊗ q`` for an earth-frame rotation vector ``r`` (rad); renormalises."""
    rotvec_mul(q, 0, rx, ry, rz, True)


@kernel
def right_rotvec_inplace(q, rx, ry, rz):
    r"""``q ← q ⊗ exp(r)`` for a sensor-frame rotation vector ``r`` (rad); renormalises."""
    rotvec_mul(q, 0, rx, ry, rz, False)


@part
def rotation_into(a, o, r, ro):
    """Rotation matrix (row-major 9) of the unit quaternion ``a[o:o+4]`` into ``r[ro:ro+9]``."""
    w, x, y, z = a[o], a[o + 1], a[o + 2], a[o + 3]
    r[ro] = 1.0 - 2.0 * (y * y + z * z)
    r[ro + 1] = 2.0 * (x * y - w * z)
    r[ro + 2] = 2.0 * (x * z + w * y)
    r[ro + 3] = 2.0 * (x * y + w * z)
    r[ro + 4] = 1.0 - 2.0 * (x * x + z * z)
    r[ro + 5] = 2.0 * (y * z - w * x)
    r[ro + 6] = 2.0 * (x * z - w * y)
    r[ro + 7] = 2.0 * (y * z + w * x)
    r[ro + 8] = 1.0 - 2.0 * (x * x + y * y)


@part
def earth_specific_force(b, ax, ay, az):
    r""":math:`\tilde a = R a` (m/s²) into ``W_AE``, with :math:`R` at ``W_R``."""
    r = W_R
    b[W_AE] = b[r] * ax + b[r + 1] * ay + b[r + 2] * az
    b[W_AE + 1] = b[r + 3] * ax + b[r + 4] * ay + b[r + 5] * az
    b[W_AE + 2] = b[r + 6] * ax + b[r + 7] * ay + b[r + 8] * az


@kernel
def rotation_matrix(q, r):
    """Rotation matrix (row-major, (9,)) of the unit quaternion ``q`` into ``r``."""
    rotation_into(q, 0, r, 0)


@part
def heading_into(r, ro, mx, my, mz, out, oo):
    """:func:`heading_measurement` with offsets (``r[ro:ro+9]`` → ``out[oo:oo+6]``)."""
    ex = r[ro] * mx + r[ro + 1] * my + r[ro + 2] * mz
    ey = r[ro + 3] * mx + r[ro + 4] * my + r[ro + 5] * mz
    ez = r[ro + 6] * mx + r[ro + 7] * my + r[ro + 8] * mz
    bh2 = ex * ex + ey * ey
    bh = math.sqrt(bh2)
    out[oo] = atan2_small(ex, ey)
    out[oo + 1] = math.sqrt(bh2 + ez * ez)
    out[oo + 2] = atan2_right(-ez, bh)
    out[oo + 3] = bh
    if bh > 0.0:
        f = -ez / bh2
        out[oo + 4] = f * ex
        out[oo + 5] = f * ey
    else:
        out[oo + 4] = 0.0
        out[oo + 5] = 0.0


@kernel
def heading_measurement(r, mx, my, mz, out):
    r"""Heading error ``δθ_z`` (rad) measured by the magnetometer, and the field's geometry.

    Writes ``out = (z, |m|, dip, B_h, h_0, h_1)``: :math:`m_E = Rm`,
    :math:`z = \operatorname{atan2}(m_{E,x}, m_{E,y})` (the horizontal field points
    north), dip :math:`= \operatorname{atan2}(-m_{E,z}, B_h)` (positive downwards), and
    the Jacobian :math:`H = (h_0, h_1, 1)` of :math:`z` with respect to :math:`δθ`:

    .. math:: z ≈ δθ_z - \frac{m_{E,z}}{B_h^2}(m_{E,x} δθ_x + m_{E,y} δθ_y),

    i.e. a tilt error about the north axis leaks into the magnetic heading with
    :math:`\tan(\mathrm{dip})` (2.4 at 67° dip): the filter accounts for it instead of
    treating it as noise.
    """
    heading_into(r, 0, mx, my, mz, out, 0)


@kernel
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


# --------------------------------------------------------------------------------------
# Covariance kernels on the buffer (upper triangle of P at S_P).
# --------------------------------------------------------------------------------------


@kernel
def mirror_covariance(a, o):
    """Copy the upper triangle of the row-major 8×8 at ``a[o:o+64]`` into the lower one."""
    for i in range(1, NX):
        for j in range(i):
            a[o + 8 * i + j] = a[o + 8 * j + i]


@part
def propagate_upper(b, qg, qb, qa, dt):
    r"""``P ← F P Fᵀ + Q`` on the upper triangle, using the blocks of :math:`F`.

    With :math:`M = -RΔt` (rotation matrix at ``W_R``), :math:`G` from the earth-frame
    specific force at ``W_AE`` and the blocks :math:`A, B, C, D, E, V` of :math:`P`
    (θθ, θb, θv, bb, bv, vv):
    :math:`X = A + MB^\top`, :math:`Y = B + MD`, :math:`Z = C + ME`;
    θθ ← :math:`X + YM^\top`, θb ← :math:`Y`, θv ← :math:`XG^\top + Z`,
    bv ← :math:`B^\top G^\top + E`, vv ← :math:`V + GAG^\top + GC + (GC)^\top`, bb ← D.
    """
    r = W_R
    g1, g2 = b[W_AE + 2] * dt, -b[W_AE + 1] * dt  # G row 0: (0, g1, g2)
    g3, g5 = -b[W_AE + 2] * dt, b[W_AE] * dt  # G row 1: (g3, 0, g5)
    for i in range(3):
        mi0, mi1, mi2 = -dt * b[r + 3 * i], -dt * b[r + 3 * i + 1], -dt * b[r + 3 * i + 2]
        for j in range(3):
            b[W_X + 3 * i + j] = (b[pidx(i, j)] + mi0 * b[pidx(j, 3)] + mi1 * b[pidx(j, 4)]
                                  + mi2 * b[pidx(j, 5)])
            b[W_Y + 3 * i + j] = (b[pidx(i, 3 + j)] + mi0 * b[pidx(3, 3 + j)]
                                  + mi1 * b[pidx(4, 3 + j)] + mi2 * b[pidx(5, 3 + j)])
        for j in range(2):
            b[W_ZC + 2 * i + j] = (b[pidx(i, 6 + j)] + mi0 * b[pidx(3, 6 + j)]
                                   + mi1 * b[pidx(4, 6 + j)] + mi2 * b[pidx(5, 6 + j)])
    # vv (reads the old A, C, V): W = G A, vv = V + W Gᵀ + G C + (G C)ᵀ
    w00 = g1 * b[pidx(1, 0)] + g2 * b[pidx(2, 0)]
    w01 = g1 * b[pidx(1, 1)] + g2 * b[pidx(2, 1)]
    w02 = g1 * b[pidx(1, 2)] + g2 * b[pidx(2, 2)]
    w10 = g3 * b[pidx(0, 0)] + g5 * b[pidx(2, 0)]
    w12 = g3 * b[pidx(0, 2)] + g5 * b[pidx(2, 2)]
    gc00 = g1 * b[pidx(1, 6)] + g2 * b[pidx(2, 6)]
    gc01 = g1 * b[pidx(1, 7)] + g2 * b[pidx(2, 7)]
    gc10 = g3 * b[pidx(0, 6)] + g5 * b[pidx(2, 6)]
    gc11 = g3 * b[pidx(0, 7)] + g5 * b[pidx(2, 7)]
    b[pidx(6, 6)] += g1 * w01 + g2 * w02 + 2.0 * gc00
    b[pidx(6, 7)] += g3 * w00 + g5 * w02 + gc01 + gc10
    b[pidx(7, 7)] += g3 * w10 + g5 * w12 + 2.0 * gc11
    # bv (reads the old B, E): Bᵀ Gᵀ + E
    for i in range(3):
        b[pidx(3 + i, 6)] += g1 * b[pidx(1, 3 + i)] + g2 * b[pidx(2, 3 + i)]
        b[pidx(3 + i, 7)] += g3 * b[pidx(0, 3 + i)] + g5 * b[pidx(2, 3 + i)]
    # θv = X Gᵀ + Z, θθ = X + Y Mᵀ, θb = Y
    for i in range(3):
        xi0, xi1, xi2 = b[W_X + 3 * i], b[W_X + 3 * i + 1], b[W_X + 3 * i + 2]
        b[pidx(i, 6)] = g1 * xi1 + g2 * xi2 + b[W_ZC + 2 * i]
        b[pidx(i, 7)] = g3 * xi0 + g5 * xi2 + b[W_ZC + 2 * i + 1]
        yi0, yi1, yi2 = b[W_Y + 3 * i], b[W_Y + 3 * i + 1], b[W_Y + 3 * i + 2]
        for j in range(i, 3):
            b[pidx(i, j)] = b[W_X + 3 * i + j] - dt * (yi0 * b[r + 3 * j] + yi1 * b[r + 3 * j + 1]
                                                        + yi2 * b[r + 3 * j + 2])
        for j in range(3):
            b[pidx(i, 3 + j)] = b[W_Y + 3 * i + j]
    for i in range(3):
        b[pidx(i, i)] += qg * dt
        b[pidx(3 + i, 3 + i)] += qb * dt
    b[pidx(6, 6)] += qa * dt
    b[pidx(7, 7)] += qa * dt


@part
def rank1_row(b, a, ka, frozen):
    r"""Row ``a`` of the upper triangle: :math:`P_{aj} -= k_a c_j` for :math:`j ≥ a`, except
    where both ``a`` and ``j`` are frozen (``a`` a constant at each call: unrolled)."""
    fa = (frozen >> a) & 1
    for j in range(a, NX):
        if not (fa and (frozen >> j) & 1):
            b[S_P + 8 * a + j] -= ka * b[W_COL + j]


@part
def rank1_update(b, s, nu, frozen):
    r"""Scalar update with the column :math:`c = PH^\top` at ``W_COL`` and :math:`S` = ``s``.

    ``dx += K ν`` with :math:`K = Dc/S` (``D`` zeroes the rows in the bit mask ``frozen``);
    the Joseph-form covariance of that gain, :math:`P - Kc^\top - cK^\top + SKK^\top`, is
    :math:`P - cc^\top/S` except on the frozen×frozen block, which stays unchanged. The rows
    are written out (:func:`rank1_row`) so that every index is a constant: LLVM does not
    unroll the triangular double loop by itself.
    """
    inv = 1.0 / s
    for a in range(NX):
        if not (frozen >> a) & 1:
            b[W_DX + a] += b[W_COL + a] * inv * nu
    rank1_row(b, 0, b[W_COL] * inv, frozen)
    rank1_row(b, 1, b[W_COL + 1] * inv, frozen)
    rank1_row(b, 2, b[W_COL + 2] * inv, frozen)
    rank1_row(b, 3, b[W_COL + 3] * inv, frozen)
    rank1_row(b, 4, b[W_COL + 4] * inv, frozen)
    rank1_row(b, 5, b[W_COL + 5] * inv, frozen)
    rank1_row(b, 6, b[W_COL + 6] * inv, frozen)
    rank1_row(b, 7, b[W_COL + 7] * inv, frozen)


@part
def unit_update(b, i, y, rvar, frozen):
    """Scalar update with :math:`H = e_i` (innovation ``y - dx_i``); returns :math:`S`."""
    for a in range(NX):
        b[W_COL + a] = b[pidx(a, i)]
    s = b[pidx(i, i)] + rvar
    rank1_update(b, s, y - b[W_DX + i], frozen)
    return s


@part
def heading_unit_update(b, h0, h1, y, rvar, frozen):
    """Scalar update with :math:`H = (h_0, h_1, 1, 0, …)`; returns :math:`S`."""
    for a in range(NX):
        b[W_COL + a] = h0 * b[pidx(a, 0)] + h1 * b[pidx(a, 1)] + b[pidx(a, 2)]
    s = h0 * b[W_COL] + h1 * b[W_COL + 1] + b[W_COL + 2] + rvar
    nu = y - (h0 * b[W_DX] + h1 * b[W_DX + 1] + b[W_DX + 2])
    rank1_update(b, s, nu, frozen)
    return s


@kernel
def _load_test_buffer(p, dx):
    b = np.zeros(BUFFER_SIZE)
    for a in range(NX * NX):
        b[S_P + a] = p[a]
    for a in range(NX):
        b[W_DX + a] = dx[a]
    return b


@kernel
def _store_test_buffer(b, p, dx, col):
    mirror_covariance(b, S_P)
    for a in range(NX * NX):
        p[a] = b[S_P + a]
    for a in range(NX):
        dx[a] = b[W_DX + a]
        col[a] = b[W_COL + a]


@kernel
def propagate_covariance(p, t, r, ae, qg, qb, qa, dt):
    r"""``P ← F P Fᵀ + Q`` (full row-major 8×8 ``p``) with :func:`propagate_upper`.

    For tests and one-off use (allocates); ``t`` is unused scratch (kept for the
    signature); ``r`` the rotation matrix (9,), ``ae`` the earth-frame specific force (3,);
    ``qg, qb, qa`` squared densities of gyro, bias walk, accelerometer.
    """
    b = _load_test_buffer(p, np.zeros(NX))
    for a in range(9):
        b[W_R + a] = r[a]
    for a in range(3):
        b[W_AE + a] = ae[a]
    propagate_upper(b, qg, qb, qa, dt)
    _store_test_buffer(b, p, np.zeros(NX), t)


@kernel
def scalar_update(p, dx, col, i, y, rvar):
    """Scalar update with :math:`H = e_i` on a full 8×8 ``p``; returns :math:`S`."""
    b = _load_test_buffer(p, dx)
    s = unit_update(b, i, y, rvar, 0)
    _store_test_buffer(b, p, dx, col)
    return s


@kernel
def projected_update(p, dx, col, k, i, y, rvar, frozen):
    r"""Scalar update (:math:`H = e_i`) whose gain is zero on the states in ``frozen``.

    ``frozen`` is a bit mask over the 8 error states (bit ``a`` set: row ``a`` of the gain
    is zeroed); Joseph-form covariance of that gain (see :func:`rank1_update`). On a full
    8×8 ``p`` (for tests; allocates); ``col`` receives :math:`Pe_i`, ``k`` is unused.
    Returns :math:`S`.
    """
    b = _load_test_buffer(p, dx)
    s = unit_update(b, i, y, rvar, frozen)
    _store_test_buffer(b, p, dx, col)
    return s


@kernel
def heading_update(p, dx, col, k, h0, h1, y, rvar, frozen):
    r"""Scalar update with :math:`H = (h_0, h_1, 1, 0, …)` and the gain zero on ``frozen``.

    As :func:`projected_update` with :math:`c = PH^\top`, :math:`S = Hc + r`, innovation
    :math:`y - H\,dx`. Returns :math:`S`.
    """
    b = _load_test_buffer(p, dx)
    s = heading_unit_update(b, h0, h1, y, rvar, frozen)
    _store_test_buffer(b, p, dx, col)
    return s


# --------------------------------------------------------------------------------------
# Step parts on the buffer.
# --------------------------------------------------------------------------------------


@part
def inject(b):
    """Fold the error state into the nominal state and clear it."""
    rotvec_mul(b, S_Q, b[W_DX], b[W_DX + 1], b[W_DX + 2], True)
    for i in range(3):
        b[S_B + i] += b[W_DX + 3 + i]
    b[S_V] += b[W_DX + 6]
    b[S_V + 1] += b[W_DX + 7]
    for i in range(NX):
        b[W_DX + i] = 0.0


@part
def initialise(b, ax, ay, az, mx, my, mz, has_mag):
    """Tilt from the accelerometer (shortest arc a → e_z), heading from the magnetometer."""
    n = math.sqrt(ax * ax + ay * ay + az * az)
    b[S_Q], b[S_Q + 1], b[S_Q + 2], b[S_Q + 3] = 1.0, 0.0, 0.0, 0.0
    if n > 0.0:
        ux, uy, uz = ax / n, ay / n, az / n
        if uz > -1.0 + 1e-9:  # shortest arc u → e_z: [1 + u_z, u_y, -u_x, 0] normalised
            nq = math.sqrt(2.0 * (1.0 + uz))
            b[S_Q], b[S_Q + 1], b[S_Q + 2], b[S_Q + 3] = (1.0 + uz) / nq, uy / nq, -ux / nq, 0.0
        else:  # exactly upside down: 180° about x
            b[S_Q], b[S_Q + 1], b[S_Q + 2], b[S_Q + 3] = 0.0, 1.0, 0.0, 0.0
    for i in range(NX * NX):
        b[S_P + i] = 0.0
    p0h = b[B_C + C_P0T]
    if has_mag:
        rotation_into(b, S_Q, b, W_R)
        heading_into(b, W_R, mx, my, mz, b, W_Z)
        rotvec_mul(b, S_Q, 0.0, 0.0, b[W_Z], True)
        b[S_MREF_N] = b[W_Z + 1]
        b[S_MREF_D] = b[W_Z + 2]
        b[S_MCAND_N] = b[W_Z + 1]
        b[S_MCAND_D] = b[W_Z + 2]
        p0h = b[B_C + C_P0H]
    b[pidx(0, 0)] = b[B_C + C_P0T]
    b[pidx(1, 1)] = b[B_C + C_P0T]
    b[pidx(2, 2)] = p0h
    for i in range(3, 6):
        b[pidx(i, i)] = b[B_C + C_B0]
    b[pidx(6, 6)] = b[B_C + C_P0V]
    b[pidx(7, 7)] = b[B_C + C_P0V]
    b[S_V] = 0.0
    b[S_V + 1] = 0.0
    b[S_LPA], b[S_LPA + 1], b[S_LPA + 2] = ax, ay, az
    b[S_LPG], b[S_LPG + 1], b[S_LPG + 2] = 0.0, 0.0, 0.0
    b[S_REST_T] = 0.0
    b[S_MCAND_T] = 0.0
    b[S_MUND_T] = b[B_C + C_MMINU]
    b[S_INIT] = 1.0


@part
def rest_detect(b, gx, gy, gz, ax, ay, az, dt):
    """Low-pass gyro and acc; return True at rest (thresholds held for rest_min_time_s)."""
    alpha = b[W_A_REST]
    lg0 = b[S_LPG] + alpha * (gx - b[S_LPG])
    lg1 = b[S_LPG + 1] + alpha * (gy - b[S_LPG + 1])
    lg2 = b[S_LPG + 2] + alpha * (gz - b[S_LPG + 2])
    la0 = b[S_LPA] + alpha * (ax - b[S_LPA])
    la1 = b[S_LPA + 1] + alpha * (ay - b[S_LPA + 1])
    la2 = b[S_LPA + 2] + alpha * (az - b[S_LPA + 2])
    b[S_LPG], b[S_LPG + 1], b[S_LPG + 2] = lg0, lg1, lg2
    b[S_LPA], b[S_LPA + 1], b[S_LPA + 2] = la0, la1, la2
    e0, e1, e2 = gx - lg0, gy - lg1, gz - lg2
    dg = e0 * e0 + e1 * e1 + e2 * e2
    ng = lg0 * lg0 + lg1 * lg1 + lg2 * lg2
    e0, e1, e2 = ax - la0, ay - la1, az - la2
    da = e0 * e0 + e1 * e1 + e2 * e2
    th = b[B_C + C_RGYR]
    if dg < th and ng < th and da < b[B_C + C_RACC]:
        b[S_REST_T] += dt
    else:
        b[S_REST_T] = 0.0
    return b[S_REST_T] >= b[B_C + C_RMIN]


@part
def mag_gate(b, norm, dip, turn_rate, dt):
    """Disturbance logic; returns True when the heading update may use this sample."""
    ref_n = b[S_MREF_N]
    if abs(norm - ref_n) < b[B_C + C_MNORM] * ref_n and abs(dip - b[S_MREF_D]) < b[B_C + C_MDIP]:
        b[S_MUND_T] += dt
        alpha = b[W_A_MREF]
        b[S_MREF_N] += alpha * (norm - ref_n)
        b[S_MREF_D] += alpha * (dip - b[S_MREF_D])
        b[S_MCAND_N] = norm
        b[S_MCAND_D] = dip
        b[S_MCAND_T] = 0.0
    else:
        b[S_MUND_T] = 0.0
        cn = b[S_MCAND_N]
        if abs(norm - cn) < b[B_C + C_MNORM] * cn and abs(dip - b[S_MCAND_D]) < b[B_C + C_MDIP]:
            alpha = b[W_A_MCAND]  # candidate follows with a 1 s time constant
            b[S_MCAND_N] += alpha * (norm - cn)
            b[S_MCAND_D] += alpha * (dip - b[S_MCAND_D])
            if turn_rate > b[B_C + C_MNEWGYR]:
                b[S_MCAND_T] += dt
            if b[S_MCAND_T] >= b[B_C + C_MNEW]:
                b[S_MREF_N] = b[S_MCAND_N]
                b[S_MREF_D] = b[S_MCAND_D]
                b[S_MCAND_T] = 0.0
                b[S_MUND_T] = b[B_C + C_MMINU]
        else:
            b[S_MCAND_N] = norm
            b[S_MCAND_D] = dip
            b[S_MCAND_T] = 0.0
    return b[S_MUND_T] >= b[B_C + C_MMINU]


@part
def period_constants(b, dt):
    """The gains and variances that depend on Δt only (recomputed when Δt changes)."""
    if b[W_DT] != dt:
        b[W_DT] = dt
        b[W_A_REST] = dt / (b[B_C + C_RTAU] + dt)
        b[W_A_MREF] = dt / (b[B_C + C_MREFTAU] + dt)
        b[W_A_MCAND] = dt / (1.0 + dt)
        b[W_RV] = b[B_C + C_RV] / dt
        b[W_RB] = b[B_C + C_RREST] / dt


@part
def predict(b, gx, gy, gz, ax, ay, az, mx, my, mz, has_mag, dt):
    """Propagation part of :func:`step` (initialises on the first call).

    Leaves the rotation matrix, the earth-frame specific force and the turn rate in the
    work part of ``b``.
    """
    if b[S_INIT] == 0.0:
        initialise(b, ax, ay, az, mx, my, mz, has_mag)
    period_constants(b, dt)
    wx, wy, wz = gx - b[S_B], gy - b[S_B + 1], gz - b[S_B + 2]
    b[W_TURN] = math.sqrt(wx * wx + wy * wy + wz * wz)
    rotvec_mul(b, S_Q, wx * dt, wy * dt, wz * dt, False)
    rotation_into(b, S_Q, b, W_R)
    earth_specific_force(b, ax, ay, az)
    b[S_V] += b[W_AE] * dt
    b[S_V + 1] += b[W_AE + 1] * dt
    # at rest (as of the previous sample) the angle error grows with the gyro's own noise
    qg = b[B_C + C_RREST] if b[S_REST_T] >= b[B_C + C_RMIN] else b[B_C + C_QG]
    propagate_upper(b, qg, b[B_C + C_QB], b[B_C + C_QA], dt)


@part
def correct(b, gx, gy, gz, ax, ay, az, mx, my, mz, has_mag, dt):
    """Measurement part of :func:`step`: rest/bias, velocity (tilt), heading; writes the
    outputs at ``B_Q``, ``B_D``."""
    # rest: the gyro measures the bias (the velocity is not tightened: a constant
    # acceleration, e.g. in a vehicle, looks like rest to the detector)
    rest = rest_detect(b, gx, gy, gz, ax, ay, az, dt)
    if rest:
        rb = b[W_RB]
        g = (gx, gy, gz)
        for i in range(3):  # one inlined copy of the update (compile time)
            unit_update(b, 3 + i, g[i] - b[S_B + i], rb, 0)
    rv = b[W_RV]
    # tilt: bounded velocity
    v0, v1 = b[S_V], b[S_V + 1]
    speed2 = v0 * v0 + v1 * v1
    acc_rejected = speed2 > b[B_C + C_VREF2]
    if acc_rejected:
        rv *= speed2 / b[B_C + C_VREF2]
    v = (v0, v1)
    for i in range(2):
        unit_update(b, 6 + i, -v[i], rv, FROZEN_BY_VEL)
    # heading
    disturbed = False
    innov = math.nan
    if has_mag:
        z = W_Z
        heading_into(b, W_R, mx, my, mz, b, z)
        dn = b[z + 1] - b[S_MREF_N]
        dd = (b[z + 2] - b[S_MREF_D]) * b[z + 1]
        disturbed = not mag_gate(b, b[z + 1], b[z + 2], b[W_TURN], dt)
        rm = -1.0
        if b[z + 3] > 0.0:
            rm = ((b[B_C + C_RM] + b[B_C + C_MDT] * (dn * dn + dd * dd))
                  / (dt * b[z + 3] * b[z + 3]))
        if disturbed:
            rm *= b[B_C + C_MDISTF] * b[B_C + C_MDISTF]
        if rm > 0.0:
            h0, h1 = b[z + 4], b[z + 5]
            if b[B_C + C_MTILT] == 0.0:
                h0, h1 = 0.0, 0.0
            innov = b[z] - (h0 * b[W_DX] + h1 * b[W_DX + 1] + b[W_DX + 2])
            heading_unit_update(b, h0, h1, b[z], rm, FROZEN_BY_MAG)
    inject(b)
    write_outputs(b, rest, acc_rejected, disturbed, innov, has_mag)


@part
def write_outputs(b, rest, acc_rejected, disturbed, innov, has_mag):
    """Quaternion and diagnostics of this step into ``b[B_Q:B_Q+4]``, ``b[B_D:B_D+DIAG_SIZE]``."""
    for i in range(4):
        b[B_Q + i] = b[S_Q + i]
    for i in range(3):
        b[B_D + D_BIAS + i] = b[S_B + i]
        b[B_D + D_SIG + i] = math.sqrt(max(b[pidx(i, i)], 0.0))
    b[B_D + D_REST] = 1.0 if rest else 0.0
    b[B_D + D_ACCREJ] = 1.0 if acc_rejected else 0.0
    b[B_D + D_MAGDIST] = 1.0 if disturbed else 0.0
    b[B_D + D_VEL] = b[S_V]
    b[B_D + D_VEL + 1] = b[S_V + 1]
    b[B_D + D_INNM] = innov
    b[B_D + D_MREF] = b[S_MREF_N] if has_mag else math.nan
    b[B_D + D_MREF + 1] = b[S_MREF_D] if has_mag else math.nan


@kernel
def step(b, gx, gy, gz, ax, ay, az, mx, my, mz, has_mag, dt):
    """One sample of ``mekf`` on the buffer ``b``: :func:`predict`, then :func:`correct`.

    ``b`` (BUFFER_SIZE,: state | coefficients | work | outputs); gyro rad/s, acc m/s², mag
    µT (ignored unless ``has_mag``), ``dt`` s. Leaves the prior nominal state at ``B_XP``
    and the outputs at ``B_Q``, ``B_D``. The one compiled step of the batch loop, the
    smoother's forward pass and the streaming entry points (all of it inlined here, so no
    array is passed on inside the step: no reference counting).
    """
    predict(b, gx, gy, gz, ax, ay, az, mx, my, mz, has_mag, dt)
    for a in range(NS):
        b[B_XP + a] = b[a]
    correct(b, gx, gy, gz, ax, ay, az, mx, my, mz, has_mag, dt)


@kernel
def copy_outputs(b, q_out, d_out, k):
    """The outputs of the last :func:`step` into row ``k`` of ``q_out`` (N, 4), ``d_out``."""
    for i in range(4):
        q_out[k, i] = b[B_Q + i]
    for i in range(DIAG_SIZE):
        d_out[k, i] = b[B_D + i]


@kernel
def make_buffer(s, c):
    """A buffer holding the state ``s`` (STATE_SIZE,) and coefficients ``c`` (N_COEF,)."""
    b = np.zeros(BUFFER_SIZE)
    for i in range(STATE_SIZE):
        b[i] = s[i]
    for i in range(N_COEF):
        b[B_C + i] = c[i]
    return b


@kernel
def run(s, c, gyr, acc, mag, has_mag, dt, q_out, d_out):
    """Batch loop over :func:`step`; updates the state ``s`` in place (full covariance).

    ``mag`` may be a (1, 3) dummy when ``has_mag`` is False.
    """
    b = make_buffer(s, c)
    for i in range(gyr.shape[0]):
        j = i if has_mag else 0
        step(b, gyr[i, 0], gyr[i, 1], gyr[i, 2], acc[i, 0], acc[i, 1], acc[i, 2],
             mag[j, 0], mag[j, 1], mag[j, 2], has_mag, dt[i])
        copy_outputs(b, q_out, d_out, i)
    mirror_covariance(b, S_P)
    for i in range(STATE_SIZE):
        s[i] = b[i]


# --------------------------------------------------------------------------------------
# Streaming: one compiled call per sample, explicit signatures (see base.compiled_entry).
# --------------------------------------------------------------------------------------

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


@njit(error_model="numpy", _nrt=False)  # no runtime: see base.compiled_entry
def stream_step(address, pool_address, g, a, m, dt):
    """One 9-D sample on the streaming buffer at ``address`` (outputs at ``B_Q``, ``B_D``).

    Returns the row of the output pool written; -1 (nothing done) on non-finite input,
    -2 on a wrong shape.
    """
    bad = stream_check(g, a, dt)
    if bad == 0 and m.shape[0] != 3:
        bad = -2
    if bad == 0 and not math.isfinite(m[0] + m[1] + m[2]):
        bad = -1
    if bad != 0:
        return bad
    # a runtime (not literal) flag: the same compiled step as the batch loop (a literal
    # True would compile it once more)
    has_mag = m.shape[0] == 3
    b = buffer_at(address, BUFFER_SIZE)
    step(b, g[0], g[1], g[2], a[0], a[1], a[2], m[0], m[1], m[2], has_mag, dt)
    return stream_output(b, pool_address)


@njit(error_model="numpy", _nrt=False)  # no runtime: see base.compiled_entry
def stream_step_6d(address, pool_address, g, a, dt):
    """One 6-D sample on the streaming buffer at ``address``; returns as :func:`stream_step`."""
    bad = stream_check(g, a, dt)
    if bad != 0:
        return bad
    b = buffer_at(address, BUFFER_SIZE)
    has_mag = not dt > 0.0  # False, as a runtime value (see stream_step)
    step(b, g[0], g[1], g[2], a[0], a[1], a[2], 0.0, 0.0, 0.0, has_mag, dt)
    return stream_output(b, pool_address)


# --------------------------------------------------------------------------------------
# Smoother (mekf-smoother): forward pass with storage, RTS backward pass.
# --------------------------------------------------------------------------------------



@kernel
def packed(i, j):
    """Index of :math:`P_{ij}` (``i ≤ j``) in the packed upper triangle (row by row)."""
    return i * (2 * NX - 1 - i) // 2 + j


@kernel
def packed_sym(i, j):
    """Index of :math:`P_{ij}` (any order) in the packed upper triangle."""
    return packed(i, j) if i <= j else packed(j, i)


@kernel
def store_sample(b, xp, x, p, k):
    """Prior and posterior nominal states into ``xp[k]``, ``x[k]`` (NS,) and the packed
    covariance into ``p[k]`` (NP,)."""
    for a in range(NS):
        xp[k, a] = b[B_XP + a]
        x[k, a] = b[a]
    for i in range(NX):
        for j in range(i, NX):
            p[k, packed(i, j)] = b[S_P + 8 * i + j]


@kernel
def forward(s, c, gyr, acc, mag, has_mag, dt, xp, xf, pf, q_out, d_out):
    """Forward ``mekf`` keeping the prior nominal states ``xp`` and the posteriors ``xf, pf``.

    ``pf`` (N, NP) holds packed upper triangles; ``q_out`` (N, 4) and ``d_out``
    (N, DIAG_SIZE) receive the filtered outputs. The prior covariances are not stored: the
    backward pass recomputes them from ``pf`` exactly (same kernel, same inputs), which
    halves the memory and its traffic.
    """
    b = make_buffer(s, c)
    for i in range(gyr.shape[0]):
        j = i if has_mag else 0
        step(b, gyr[i, 0], gyr[i, 1], gyr[i, 2], acc[i, 0], acc[i, 1], acc[i, 2],
             mag[j, 0], mag[j, 1], mag[j, 2], has_mag, dt[i])
        copy_outputs(b, q_out, d_out, i)
        store_sample(b, xp, xf, pf, i)


# Backward-pass regions, after the filter's buffer (full row-major 8×8 unless said).
Z_PS = BUFFER_SIZE  # P^s_{k+1}, then P^s_k (its upper triangle is the one read)
Z_L = Z_PS + 64  # LDLᵀ factor of P⁻_{k+1} (see prior_ldl)
Z_G = Z_L + 64  # F P⁺_k, then the gain Cᵀ in its place
Z_D = Z_G + 64  # P^s_{k+1} - P⁻_{k+1}
Z_T = Z_D + 64  # (P^s_{k+1} - P⁻_{k+1}) Cᵀ
Z_XS = Z_T + 64  # NS: smoothed nominal state
Z_DL = Z_XS + NS  # NX: δ_{k+1}
Z_C = Z_DL + NX  # NX: the correction C δ_{k+1}
SMOOTH_BUFFER_SIZE = Z_C + NX


@part
def prior_from_posterior(b, xp, pf, acc, dt, rest, k):
    r"""Recompute :math:`P^-_{k+1} = F P^+_k F^\top + Q` into the upper triangle at ``S_P``.

    From :math:`P^+_k` (the packed ``pf[k]``), as the forward pass did: :math:`R` of the prior
    quaternion ``xp[k+1]``, :math:`\tilde a = R a_{k+1}`, the rest-dependent gyro noise of
    sample ``k``. Leaves :math:`R, \tilde a` in ``b``.
    """
    for a in range(4):
        b[S_Q + a] = xp[k + 1, S_Q + a]
    rotation_into(b, S_Q, b, W_R)
    earth_specific_force(b, acc[k + 1, 0], acc[k + 1, 1], acc[k + 1, 2])
    for i in range(NX):
        for j in range(i, NX):
            b[S_P + 8 * i + j] = pf[k, packed(i, j)]
    qg = b[B_C + C_RREST] if rest else b[B_C + C_QG]
    propagate_upper(b, qg, b[B_C + C_QB], b[B_C + C_QA], dt)


@kernel
def cholesky_inplace(a, n):
    """Lower Cholesky factor of the SPD row-major ``a`` (n×n) in place; False if not SPD.

    The strict upper triangle is zeroed.
    """
    for j in range(n):
        d = a[n * j + j]
        for k in range(j):
            d -= a[n * j + k] * a[n * j + k]
        if not d > 0.0:
            return False
        d = math.sqrt(d)
        a[n * j + j] = d
        inv = 1.0 / d
        for i in range(j + 1, n):
            v = a[n * i + j]
            for k in range(j):
                v -= a[n * i + k] * a[n * j + k]
            a[n * i + j] = v * inv
        for i in range(j):
            a[n * i + j] = 0.0
    return True


@kernel
def cholesky_solve_inplace(l, n, b):
    """Solve ``L Lᵀ x = b`` in place for one right-hand side ``b`` (n,)."""
    for i in range(n):
        v = b[i]
        for k in range(i):
            v -= l[n * i + k] * b[k]
        b[i] = v / l[n * i + i]
    for i in range(n - 1, -1, -1):
        v = b[i]
        for k in range(i + 1, n):
            v -= l[n * k + i] * b[k]
        b[i] = v / l[n * i + i]


@part
def unpack_full(p, k, b, o):
    """The symmetric 8×8 (row-major, at ``b[o:o+64]``) from the packed row ``p[k]``."""
    for i in range(NX):
        for j in range(i, NX):
            v = p[k, packed(i, j)]
            b[o + 8 * i + j] = v
            b[o + 8 * j + i] = v


@part
def prior_ldl(b):
    r""":math:`P^- = L D L^\top` of the prior (upper triangle at ``S_P``, read in place and
    kept) at ``Z_L``: the unit lower :math:`L` below the diagonal, :math:`1/D` on it,
    :math:`L D` above it (transposed); False if not positive definite.

    Left-looking, without square roots: the dependency chain from one column to the next is
    one division and two multiply-adds.
    """
    for j in range(NX):
        d = b[S_P + 9 * j]
        for m in range(j):  # d_j = a_jj - Σ l_jm (l_jm d_m)
            d = fma(-b[Z_L + 8 * j + m], b[Z_L + 8 * m + j], d)
        if not d > 0.0:
            return False
        inv = 1.0 / d
        b[Z_L + 9 * j] = inv
        for i in range(j + 1, NX):
            v = b[S_P + 8 * j + i]  # a_ij from the upper triangle
            for m in range(j):  # v_ij = a_ij - Σ l_im (l_jm d_m)
                v = fma(-b[Z_L + 8 * i + m], b[Z_L + 8 * m + j], v)
            b[Z_L + 8 * j + i] = v  # l_ij d_j
            b[Z_L + 8 * i + j] = v * inv
    return True


@part
def packed_row(pf, k, i):
    """Row ``i`` of the symmetric matrix packed in ``pf[k]`` (see :func:`row8`)."""
    return row8_of(pf[k, packed_sym(i, 0)], pf[k, packed_sym(i, 1)], pf[k, packed_sym(i, 2)],
                   pf[k, packed_sym(i, 3)], pf[k, packed_sym(i, 4)], pf[k, packed_sym(i, 5)],
                   pf[k, packed_sym(i, 6)], pf[k, packed_sym(i, 7)])


@part
def row8_combine(p, s, x, t, y):
    """``p + s x + t y`` for rows ``p, x, y`` (the roundings of the scalar expression)."""
    return (v4_add(v4_add(p[0], v4_scale(x[0], s)), v4_scale(y[0], t)),
            v4_add(v4_add(p[1], v4_scale(x[1], s)), v4_scale(y[1], t)))


@part
def attitude_half(p, r0, r1, r2, m3, m4, m5, dt):
    """One 4-lane half of :math:`P_i - Δt (r_0 P_3 + r_1 P_4 + r_2 P_5)`."""
    return v4_sub(p, v4_scale(v4_add(v4_add(v4_scale(m3, r0), v4_scale(m4, r1)),
                                     v4_scale(m5, r2)), dt))


@part
def attitude_row(b, p, i, m3, m4, m5, dt):
    """Row ``i < 3`` of :math:`F P^+`: :math:`P_i - Δt (R_{i0} P_3 + R_{i1} P_4 + R_{i2} P_5)`
    (the roundings of the scalar expression)."""
    r0, r1, r2 = b[W_R + 3 * i], b[W_R + 3 * i + 1], b[W_R + 3 * i + 2]
    return (attitude_half(p[0], r0, r1, r2, m3[0], m4[0], m5[0], dt),
            attitude_half(p[1], r0, r1, r2, m3[1], m4[1], m5[1], dt))


@part
def transition_times_posterior(b, pf, k, dt):
    r""":math:`F P^+_k` (the packed ``pf[k]``) into ``Z_G``, row by row; :math:`R, \tilde a`
    from ``b``.

    :math:`F = I + E`, :math:`E_{θb} = -RΔt`, :math:`E_{vθ} = GΔt` (see
    :func:`transition_blocks`).
    """
    m0, m1, m2 = packed_row(pf, k, 0), packed_row(pf, k, 1), packed_row(pf, k, 2)
    m3, m4, m5 = packed_row(pf, k, 3), packed_row(pf, k, 4), packed_row(pf, k, 5)
    store_row8(b, Z_G, attitude_row(b, m0, 0, m3, m4, m5, dt))
    store_row8(b, Z_G + 8, attitude_row(b, m1, 1, m3, m4, m5, dt))
    store_row8(b, Z_G + 16, attitude_row(b, m2, 2, m3, m4, m5, dt))
    store_row8(b, Z_G + 24, m3)
    store_row8(b, Z_G + 32, m4)
    store_row8(b, Z_G + 40, m5)
    store_row8(b, Z_G + 48, row8_combine(packed_row(pf, k, 6), b[W_AE + 2] * dt, m1,
                                         -b[W_AE + 1] * dt, m2))
    store_row8(b, Z_G + 56, row8_combine(packed_row(pf, k, 7), -b[W_AE + 2] * dt, m0,
                                         b[W_AE] * dt, m2))


# Rows of eight as pairs of 4-lane vectors (see ahrskit._simd): each operation is two AVX
# instructions, and a row that accumulates over a loop stays in registers.


@part
def row8(b, o):
    """``b[o:o+8]`` as a row (two 4-lane vectors)."""
    return v4_load(b, o), v4_load(b, o + 4)


@part
def row8_of(x0, x1, x2, x3, x4, x5, x6, x7):
    """The row of eight floats."""
    return v4_of(x0, x1, x2, x3), v4_of(x4, x5, x6, x7)


@part
def row8_add(r, lam, b, o):
    """``r + λ b[o:o+8]`` in fused multiply-adds (each entry its own chain)."""
    return v4_fma(lam, v4_load(b, o), r[0]), v4_fma(lam, v4_load(b, o + 4), r[1])


@part
def row8_add_scaled(r, lam, b, o):
    """``r + (b[o:o+8] λ)``: a product, then a sum (two roundings, unlike :func:`row8_add`)."""
    return (v4_add(r[0], v4_scale(v4_load(b, o), lam)),
            v4_add(r[1], v4_scale(v4_load(b, o + 4), lam)))


@part
def row8_sub(r, lam, b, o):
    """``r - λ b[o:o+8]`` (fused multiply-adds)."""
    return row8_add(r, -lam, b, o)


@part
def store_row8(b, o, r):
    """``b[o:o+8] = r``."""
    v4_store(b, o, r[0])
    v4_store(b, o + 4, r[1])


@part
def scaled8(r, s):
    """``s r``."""
    return v4_scale(r[0], s), v4_scale(r[1], s)


@part
def rts_gain(b):
    r""":math:`C^\top = (P^-)^{-1} F P^+ = L^{-\top} D^{-1} L^{-1} F P^+` in place of ``Z_G``.

    Forward then backward substitution with the factor at ``Z_L`` (see
    `prior_ldl`), a row of right-hand sides at a time (eight independent chains,
    in registers); no division.
    """
    for a in range(NX):
        y = row8(b, Z_G + 8 * a)
        for m in range(a):
            y = row8_sub(y, b[Z_L + 8 * a + m], b, Z_G + 8 * m)
        store_row8(b, Z_G + 8 * a, y)
    for a in range(NX - 1, -1, -1):
        y = scaled8(row8(b, Z_G + 8 * a), b[Z_L + 9 * a])
        for m in range(a + 1, NX):
            y = row8_sub(y, b[Z_L + 8 * m + a], b, Z_G + 8 * m)
        store_row8(b, Z_G + 8 * a, y)


@part
def error_of_prior(b, xp, k):
    r""":math:`δ_k = x^s_k \ominus x^-_k` into ``Z_DL``: the earth-frame rotation vector of
    :math:`q^s ⊗ q^{-*}` (``Z_XS``, ``xp[k]``), then bias and velocity differences."""
    w0, x0, y0, z0 = b[Z_XS + S_Q], b[Z_XS + S_Q + 1], b[Z_XS + S_Q + 2], b[Z_XS + S_Q + 3]
    w1, x1, y1, z1 = xp[k, S_Q], -xp[k, S_Q + 1], -xp[k, S_Q + 2], -xp[k, S_Q + 3]
    ew = w0 * w1 - x0 * x1 - y0 * y1 - z0 * z1
    ex = w0 * x1 + x0 * w1 + y0 * z1 - z0 * y1
    ey = w0 * y1 - x0 * z1 + y0 * w1 + z0 * x1
    ez = w0 * z1 + x0 * y1 - y0 * x1 + z0 * w1
    if ew < 0.0:
        ew, ex, ey, ez = -ew, -ex, -ey, -ez
    nv2 = ex * ex + ey * ey + ez * ez
    if 64.0 * nv2 <= ew * ew:  # |v|/w ≤ 1/8: 2 atan(|v|/w)/|v| = 2 atan_ratio(|v|²/w²)/w
        inv = 1.0 / ew
        f = 2.0 * inv * atan_ratio(nv2 * inv * inv)
    else:
        nv = math.sqrt(nv2)
        f = 2.0 * math.atan2(nv, ew) / nv
    b[Z_DL], b[Z_DL + 1], b[Z_DL + 2] = f * ex, f * ey, f * ez
    for a in range(3, NS - 1):
        b[Z_DL + a] = b[Z_XS + a + 1] - xp[k, a + 1]


@part
def apply_correction(b, xf, k):
    r""":math:`x^s_k = x^+_k \oplus C δ_{k+1}` into ``Z_XS`` (:math:`C` the transpose of ``Z_G``;
    :math:`Cδ` at ``Z_C``).

    :math:`(Cδ)_a = \sum_m C^\top_{ma} δ_m`, accumulated over :math:`m` (in order) for all
    :math:`a` at once (a row of :math:`C^\top` at a time).
    """
    c = row8_add_scaled(row8_of(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), b[Z_DL], b, Z_G)
    for m in range(1, NX):
        c = row8_add_scaled(c, b[Z_DL + m], b, Z_G + 8 * m)
    store_row8(b, Z_C, c)
    for a in range(NS):
        b[Z_XS + a] = xf[k, a]
    rotvec_mul(b, Z_XS + S_Q, b[Z_C], b[Z_C + 1], b[Z_C + 2], True)
    for a in range(3):
        b[Z_XS + S_B + a] += b[Z_C + 3 + a]
    b[Z_XS + S_V] += b[Z_C + 6]
    b[Z_XS + S_V + 1] += b[Z_C + 7]


@part
def rts_covariance(b, pf, k):
    r""":math:`P^s_k = P^+_k + C(P^s_{k+1} - P^-_{k+1})C^\top` in place of ``Z_PS`` (full).

    :math:`P^+_k` the packed ``pf[k]``, :math:`P^-_{k+1}` the upper triangle at ``S_P``,
    :math:`C^\top` at ``Z_G``. Both products accumulate a whole row over the inner index (in
    order, in registers, fused multiply-adds); :math:`P^s_k` is computed in full, and only
    its upper triangle is read (here, for :math:`P^s - P^-`): exactly symmetric.
    """
    for i in range(NX):
        for j in range(i, NX):
            v = b[Z_PS + 8 * i + j] - b[S_P + 8 * i + j]
            b[Z_D + 8 * i + j] = v
            b[Z_D + 8 * j + i] = v
    zero = row8_of(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    for a in range(NX):  # T = D Cᵀ
        t = zero
        for m in range(NX):
            t = row8_add(t, b[Z_D + 8 * a + m], b, Z_G + 8 * m)
        store_row8(b, Z_T + 8 * a, t)
    for a in range(4):  # P^s = P⁺ + C T (C = Z_Gᵀ): rows 0-3 whole
        t = packed_row(pf, k, a)
        for m in range(NX):
            t = row8_add(t, b[Z_G + 8 * m + a], b, Z_T + 8 * m)
        store_row8(b, Z_PS + 8 * a, t)
    for a in range(4, NX):  # rows 4-7: the upper triangle lies in columns 4-7
        u = packed_row(pf, k, a)[1]  # columns 4-7
        for m in range(NX):
            u = v4_fma(b[Z_G + 8 * m + a], v4_load(b, Z_T + 8 * m + 4), u)
        v4_store(b, Z_PS + 8 * a + 4, u)


@part
def write_smoothed(b, q_out, d_out, k):
    """Smoothed quaternion, bias, σ and velocity (``Z_XS``, ``Z_PS``) into row ``k``."""
    for a in range(4):
        q_out[k, a] = b[Z_XS + S_Q + a]
    for a in range(3):
        d_out[k, D_BIAS + a] = b[Z_XS + S_B + a]
        d_out[k, D_SIG + a] = math.sqrt(max(b[Z_PS + 9 * a], 0.0))
    d_out[k, D_VEL] = b[Z_XS + S_V]
    d_out[k, D_VEL + 1] = b[Z_XS + S_V + 1]


@part
def smooth_step(b, acc, dt, xp, xf, pf, rest, k):
    r"""One RTS step from :math:`k+1` to :math:`k` on the buffer (``Z_XS``, ``Z_PS``).

    A prior that is not positive definite (degenerate) keeps the filtered estimate.
    """
    prior_from_posterior(b, xp, pf, acc, dt, rest, k)
    positive = prior_ldl(b)
    # independent of the factor: runs while its chain of divisions does
    transition_times_posterior(b, pf, k, dt)
    error_of_prior(b, xp, k + 1)
    if not positive:
        for a in range(NS):
            b[Z_XS + a] = xf[k, a]
        unpack_full(pf, k, b, Z_PS)
        return
    rts_gain(b)
    apply_correction(b, xf, k)
    rts_covariance(b, pf, k)


@kernel
def smooth(c, acc, dt, xp, xf, pf, q_out, d_out):
    """RTS backward pass; writes smoothed ``q_out`` (N, 4) and bias/sigma/velocity in ``d_out``.

    ``c`` the coefficients, ``acc`` (N, 3) and ``dt`` (N,) the forward pass's inputs, ``d_out``
    its diagnostics (the rest flags select the process noise of each recomputed prior). All
    of the step works on one buffer at constant offsets (``Z_*``): no aliasing for LLVM to
    fear, so the rows of the 8×8 products stay in registers.
    """
    n = xf.shape[0]
    b = np.zeros(SMOOTH_BUFFER_SIZE)
    for a in range(N_COEF):
        b[B_C + a] = c[a]
    for a in range(NS):
        b[Z_XS + a] = xf[n - 1, a]
    unpack_full(pf, n - 1, b, Z_PS)
    write_smoothed(b, q_out, d_out, n - 1)
    for k in range(n - 2, -1, -1):
        smooth_step(b, acc, dt[k + 1], xp, xf, pf, d_out[k, D_REST] != 0.0, k)
        write_smoothed(b, q_out, d_out, k)
