"""ahrskit: attitude and heading from low-cost IMUs (MPU6050, MPU9250).

Conventions (see :mod:`ahrskit.conventions`): SI units inside (rad/s, m/s², µT, s, Hz);
quaternions Hamilton ``[w, x, y, z]`` sensor-to-earth; earth frame ENU by default, NED by
option; Euler angles ZYX returned as (roll, pitch, yaw) in rad.
"""

from ahrskit.api import Estimate, Estimator, estimate
from ahrskit.filters import method_names
from ahrskit.parallel import estimate_many

#: The version, in this one place (pyproject.toml reads it: ``[tool.setuptools.dynamic]``).
__version__ = "0.1.0"

__all__ = ["Estimate", "Estimator", "__version__", "estimate", "estimate_many", "method_names"]
