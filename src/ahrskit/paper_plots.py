"""Figures of the demo in the style of the paper's Fig. 9 and 10 (matplotlib, saved without
pyplot, so the caller's backend is left alone)."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def plot_axis_tests(run, path: Path, title: str) -> Path:
    """One panel per tested axis: raw sensor angle, EKF estimates and truth (degrees)."""
    from matplotlib.figure import Figure

    tests = list(run.tests.values())
    fig = Figure(figsize=(9, 2.8 * len(tests)))
    axes = fig.subplots(len(tests), 1, squeeze=False)
    for ax, test in zip(axes[:, 0], tests, strict=True):
        raw_name = {"accel": "accelerometer (eq. 4–5)", "mag": "magnetometer (eq. 6–8)"}[
            test.raw_label
        ]
        ax.plot(test.t_s, np.degrees(test.raw), lw=0.6, color="0.6", label=raw_name)
        ax.plot(test.t_s, np.degrees(test.ekf["ekf_table5"]), lw=1.0, color="tab:orange",
                label="EKF, Table 5 gains")
        ax.plot(test.t_s, np.degrees(test.ekf["ekf"]), lw=1.0, color="tab:blue",
                label="EKF, default preset")
        ax.plot(test.t_s, np.degrees(test.truth), lw=1.0, ls="--", color="k", label="truth")
        ax.set_ylabel(f"{test.axis} (deg)")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=7)
    axes[0, 0].set_title(title)
    axes[-1, 0].set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return path
