r"""True motions: the paper's 3-axis test platform, random rotations, shakes and rests.

Every builder works from ZYX Euler angle functions known in closed form with their
derivatives, so the quaternion and the body rates are exact at each sample
(:mod:`ahrskit.sim.euler_motion`: :class:`Trajectory`, :class:`Segment`, the rate map); the
platform schedule is :mod:`ahrskit.sim.platform`, the random motions
:mod:`ahrskit.sim.random_motions`. This module gathers them under the name they always had.
"""

from __future__ import annotations

from ahrskit.sim.euler_motion import (
    Segment,
    Trajectory,
    body_rates_from_euler,
    time_grid,
    trajectory_from_euler,
)
from ahrskit.sim.platform import (
    PAPER_ANGLES_DEG,
    move_duration,
    move_profile,
    paper_scenario,
    platform_script,
)
from ahrskit.sim.random_motions import add_shake, random_motion, with_rest

__all__ = [
    "PAPER_ANGLES_DEG",
    "Segment",
    "Trajectory",
    "add_shake",
    "body_rates_from_euler",
    "move_duration",
    "move_profile",
    "paper_scenario",
    "platform_script",
    "random_motion",
    "time_grid",
    "trajectory_from_euler",
    "with_rest",
]
