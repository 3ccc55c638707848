"""Log-log Allan deviation plot with the fitted noise terms and the confidence band.

Matplotlib through its object API with the Agg canvas (no display, no global state).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ahrskit.calibration.allan import AllanResult
from ahrskit.calibration.noise_model import NoiseModel

__all__ = ["plot_allan"]

_TERM_LABELS = {
    "quantisation": "quantisation (−1)",
    "white": "white noise (−½)",
    "bias_instability": "bias instability (0)",
    "random_walk": "rate random walk (+½)",
}
_UNIT = {"gyro": "rad/s", "accel": "m/s²"}


def plot_allan(result: AllanResult, model: NoiseModel, path: str | Path, title: str = "") -> Path:
    """Write ``path`` (PNG): σ(τ) per axis with its band, the fitted model and its terms."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.0, 5.0))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    taus = result.taus_s
    adev = result.adev.reshape(taus.size, -1)
    lo, hi = result.lo.reshape(adev.shape), result.hi.reshape(adev.shape)
    for c, axis in enumerate("xyz"[: adev.shape[1]]):
        line = ax.loglog(taus, adev[:, c], "o-", ms=3, lw=1, label=f"{axis} axis")[0]
        ax.fill_between(taus, lo[:, c], hi[:, c], color=line.get_color(), alpha=0.15, lw=0)
    fine = np.geomspace(taus[0], taus[-1], 200)
    for term, label in _TERM_LABELS.items():
        if model.figure(term).value > 0:
            ax.loglog(fine, model.term_adev(term, fine), "--", lw=1, label=label)
    ax.loglog(model.taus_s, model.adev_fit, "k-", lw=2, label="fitted model")
    ax.axvline(model.bias_instability_tau_s, color="0.5", lw=0.8, ls=":")
    ax.set_xlabel("τ (s)")
    ax.set_ylabel(f"Allan deviation ({_UNIT[model.sensor]})")
    ax.set_title(title or f"{model.sensor}: Allan deviation, {result.confidence:.0%} band")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    return path
