r"""Plausibility of calibration parameters, checked when fitted and when loaded.

A calibration that no MPU6050/MPU9250 could need is refused with a ``ValueError`` naming the
field: it is a unit slip (data in g fitted as m/s², counts as µT) or a corrupt file, and
applying it would silently distort every sample. Bounds (generous, several times the
datasheet tolerances):

* ``accel_matrix_unitless`` :math:`M_a`: singular values in [0.5, 2] (MEMS scale errors are
  ±3 %);
* ``accel_offset_m_s2`` :math:`|b_a| \le 0.5\,g` (zero-g offset ±80 mg);
* ``gyro_offset_rad_s`` :math:`|b_g| \le 0.7` rad/s = 40 °/s (zero-rate offset ±20 °/s);
* ``hard_iron_ut`` :math:`|h| \le 4912` µT (the AK8963's range: no reading is beyond it);
* ``soft_iron_unitless`` :math:`S`: singular values in [0.2, 5].
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ahrskit.conventions import STANDARD_GRAVITY_M_S2
from ahrskit.sample_validity import AK8963_FULL_SCALE_UT

__all__ = [
    "ACCEL_MATRIX_SINGULAR_VALUES",
    "MAX_ACCEL_OFFSET_M_S2",
    "MAX_GYRO_OFFSET_RAD_S",
    "MAX_HARD_IRON_UT",
    "SOFT_IRON_SINGULAR_VALUES",
    "check_matrix_near_identity",
    "check_offset",
]

ACCEL_MATRIX_SINGULAR_VALUES = (0.5, 2.0)
MAX_ACCEL_OFFSET_M_S2 = 0.5 * STANDARD_GRAVITY_M_S2
MAX_GYRO_OFFSET_RAD_S = 0.7
MAX_HARD_IRON_UT = AK8963_FULL_SCALE_UT
SOFT_IRON_SINGULAR_VALUES = (0.2, 5.0)


def check_matrix_near_identity(
    matrix: NDArray[np.float64], name: str, bounds: tuple[float, float]
) -> None:
    """Raise ``ValueError`` when a singular value of ``matrix`` (3, 3) leaves ``bounds``."""
    sv = np.linalg.svd(matrix, compute_uv=False)
    lo, hi = bounds
    if sv[-1] < lo or sv[0] > hi:
        hint = ""
        if 5.0 < sv[0] < 20.0 and name.startswith("accel"):
            hint = " (a scale of ~9.8: were the data in g? multiply them by 9.80665)"
        raise ValueError(
            f"{name} is far from identity (scales {', '.join(f'{s:.3g}' for s in sv)}, expected "
            f"{lo:g}–{hi:g}): not a calibration of this sensor in SI units{hint}"
        )


def check_offset(offset: NDArray[np.float64], name: str, limit: float, unit: str) -> None:
    """Raise ``ValueError`` when ``|offset|`` exceeds ``limit`` (in ``unit``)."""
    size = float(np.linalg.norm(offset))
    if size > limit:
        raise ValueError(
            f"{name} has magnitude {size:.3g} {unit}, beyond what the chip can have "
            f"({limit:.3g} {unit}): check the unit of the data it was fitted to"
        )
