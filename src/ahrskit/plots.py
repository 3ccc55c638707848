"""Figures of estimates and evaluation results, written to files.

Figures are :class:`matplotlib.figure.Figure` objects saved directly (no pyplot), so the
caller's backend and open windows are left alone.

* :func:`plot_estimate` — roll, pitch, yaw, compass heading over time of one estimate, with
  the method's gyro bias and flags;
* :func:`plot_error_series` — total / heading / inclination error over time, one line per
  method, for one trial;
* :func:`plot_group_bars` — RMSE bars per method (three metrics) for one group of trials.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

__all__ = ["METRICS", "plot_error_series", "plot_estimate", "plot_group_bars"]

#: (key, label) of the three BROAD errors.
METRICS = (
    ("total_deg", "total"),
    ("heading_deg", "heading"),
    ("inclination_deg", "inclination"),
)


def _figure(rows: int, *, figsize, sharex: bool = True):
    """A pyplot-free figure and its axes (saving needs no backend choice)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, constrained_layout=True)
    axes = fig.subplots(rows, 1, sharex=sharex, squeeze=False)[:, 0]
    return fig, axes


def plot_estimate(path: str | Path, est, title: str = "") -> Path:
    """Save roll, pitch, yaw and compass heading (degrees) over time of an estimate.

    Parameters
    ----------
    path : str or Path
        Output image (``.png``, ``.svg``, ... by suffix).
    est : Estimate
        With ``t_s`` (s); its ``gyr_bias`` (rad/s, drawn in °/s) and flags ``rest``,
        ``acc_rejected``, ``mag_disturbed`` are drawn when the method reports them.
    title : str
        Figure title (e.g. the file name).
    """
    t = np.arange(len(est), dtype=float) if est.t_s is None else np.asarray(est.t_s)
    diag = {est.method: est.diagnostics} if est.diagnostics else {}
    rows = 3 + (2 if diag else 0)
    fig, axes = _figure(rows, figsize=(9, 2.1 * rows))
    euler = est.euler_deg
    for k, name in enumerate(("roll", "pitch")):
        axes[0].plot(t, euler[:, k], lw=0.8, label=name)
    axes[0].set_ylabel("roll, pitch (°)")
    axes[0].legend(loc="upper right", fontsize="small")
    axes[1].plot(t, euler[:, 2], lw=0.8)
    axes[1].set_ylabel(f"yaw {est.frame} (°)")
    axes[2].plot(t, est.heading_deg, ".", ms=1.0)
    axes[2].set_ylim(0, 360)
    axes[2].set_yticks([0, 90, 180, 270, 360])
    north = "true" if est.declination_rad else "magnetic"
    axes[2].set_ylabel(f"heading (°, {north})")
    for ax in axes[:3]:
        ax.grid(True, alpha=0.3)
    if diag:
        _plot_diagnostics(axes[3], axes[4], t, diag)
    axes[0].set_title(f"{title} — {est.method}" if title else est.method)
    axes[-1].set_xlabel("time (s)")
    path = Path(path)
    fig.savefig(path, dpi=110)
    return path


def plot_error_series(
    path: str | Path,
    t_s: NDArray[np.float64],
    series: Mapping[str, Mapping[str, NDArray[np.float64]]],
    title: str,
    diagnostics: Mapping[str, Mapping[str, NDArray]] | None = None,
) -> Path:
    """Save the error-over-time figure of one trial.

    Parameters
    ----------
    path : str or Path
        Output image (``.png``, ``.svg``, ... by suffix).
    t_s : array (N,)
        Time in s.
    series : mapping method -> {"total"|"heading"|"inclination": array (N,) in degrees}
        NaN outside the evaluated samples.
    title : str
        Figure title (the trial name).
    diagnostics : mapping method -> {name: array}, optional
        ``gyr_bias`` (N, 3) rad/s and the flags ``rest``, ``acc_rejected``, ``mag_disturbed``
        (N,) bool of the methods that report them: drawn in two extra panels.
    """
    diag = {m: d for m, d in (diagnostics or {}).items() if d}
    rows = 3 + (2 if diag else 0)
    fig, axes = _figure(rows, figsize=(9, 2.3 * rows))
    if diag:
        _plot_diagnostics(axes[3], axes[4], t_s, diag)
    for ax, (_, label) in zip(axes[:3], METRICS, strict=True):
        for method, errs in series.items():
            ax.plot(t_s, errs[label], lw=0.8, label=method)
        ax.set_ylabel(f"{label} error (°)")
        ax.grid(True, alpha=0.3)
    axes[0].set_title(title)
    axes[0].legend(loc="upper right", fontsize="small")
    axes[-1].set_xlabel("time (s)")
    path = Path(path)
    fig.savefig(path, dpi=110)
    return path


FLAGS = ("rest", "acc_rejected", "mag_disturbed")


def _plot_diagnostics(ax_bias, ax_flags, t_s, diag) -> None:
    """Gyro-bias estimates (°/s) and the flags as stacked 0/1 traces, per method."""
    ticks: list[float] = []
    names: list[str] = []
    for method, d in diag.items():
        if "gyr_bias" in d:
            bias = np.degrees(np.asarray(d["gyr_bias"]))
            for axis, name in enumerate("xyz"):
                ax_bias.plot(t_s, bias[:, axis], lw=0.8, label=f"{method} {name}")
        for flag in FLAGS:
            if flag in d:
                level = len(ticks)
                ax_flags.fill_between(t_s, level, level + 0.8 * np.asarray(d[flag], float),
                                      step="mid", alpha=0.6)
                ticks.append(level + 0.4)
                names.append(f"{method}: {flag}")
    ax_bias.set_ylabel("gyro bias (°/s)")
    ax_bias.grid(True, alpha=0.3)
    if ax_bias.lines:
        ax_bias.legend(loc="upper right", fontsize="x-small", ncol=3)
    ax_flags.set_yticks(ticks, names, fontsize="x-small")
    ax_flags.set_ylabel("flags")


def plot_group_bars(path: str | Path, means: Mapping[str, Mapping[str, float]], title: str) -> Path:
    """Save a bar chart of per-method RMSE (three metrics) for one group.

    Parameters
    ----------
    path : str or Path
        Output image.
    means : mapping method -> {"total_deg", "heading_deg", "inclination_deg"}
        Mean RMSE in degrees.
    title : str
        Figure title (the group name).
    """
    methods = list(means)
    x = np.arange(len(methods))
    width = 0.27
    fig, (ax,) = _figure(1, figsize=(max(5.0, 1.2 * len(methods) + 2), 4))
    for i, (key, label) in enumerate(METRICS):
        ax.bar(x + (i - 1) * width, [means[m][key] for m in methods], width, label=label)
    ax.set_xticks(x, methods, rotation=30, ha="right")
    ax.set_ylabel("RMSE (°)")
    ax.set_title(title)
    ax.legend()
    ax.grid(True, axis="y", alpha=0.3)
    path = Path(path)
    fig.savefig(path, dpi=110)
    return path
