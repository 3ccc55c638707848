"""Simulation: the paper's 3-axis test platform, IMU errors, magnetic field, calibration captures.

Every random routine takes ``rng: numpy.random.Generator``; the same seed gives identical
arrays. Outputs are raw int16 counts like the real chip (:class:`SimCapture`), with the truth
alongside; ``capture.si()`` converts them via :func:`ahrskit.sensors.counts_to_si` and
``capture.to_recording()`` gives an :class:`ahrskit.io.recording.Recording`.
"""

from ahrskit.sim.captures import (
    calibration_captures,
    rotation_capture,
    rotation_trajectory,
    still_capture,
)
from ahrskit.sim.field import BRAZIL_FIELD, MagDisturbance, MagneticField, disturbance_field
from ahrskit.sim.imu import (
    DATASHEET_DENSITIES,
    ImuErrors,
    SimCapture,
    datasheet_errors,
    simulate_imu,
    specific_force,
    white_noise_std,
)
from ahrskit.sim.noise import bias_instability, bias_instability_avar, random_walk
from ahrskit.sim.trajectory import (
    PAPER_ANGLES_DEG,
    Segment,
    Trajectory,
    add_shake,
    body_rates_from_euler,
    paper_scenario,
    platform_script,
    random_motion,
    trajectory_from_euler,
    with_rest,
)

__all__ = [
    "BRAZIL_FIELD",
    "DATASHEET_DENSITIES",
    "PAPER_ANGLES_DEG",
    "ImuErrors",
    "MagDisturbance",
    "MagneticField",
    "Segment",
    "SimCapture",
    "Trajectory",
    "add_shake",
    "bias_instability",
    "bias_instability_avar",
    "body_rates_from_euler",
    "calibration_captures",
    "datasheet_errors",
    "disturbance_field",
    "paper_scenario",
    "platform_script",
    "random_motion",
    "random_walk",
    "rotation_capture",
    "rotation_trajectory",
    "simulate_imu",
    "specific_force",
    "still_capture",
    "trajectory_from_euler",
    "white_noise_std",
    "with_rest",
]
