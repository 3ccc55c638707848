"""Draw docs/conventions.png: earth and body frames of ENU and NED for a flat board.

The body axes are those ahrskit itself computes: the quaternion of a flat, face-up board
whose x axis points north (ENU yaw 90°), expressed in each frame with
``ahrskit.quaternion.to_frame``, applied to the body unit vectors.

    .venv/bin/python docs/make_conventions_figure.py
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from ahrskit import quaternion as Q

OUT = Path(__file__).resolve().parent / "conventions.png"
FRAMES = {
    "ENU": (("east", "north", "up"), ("x forward", "y left", "z up")),
    "NED": (("north", "east", "down"), ("x forward", "y right", "z down")),
}


def _display(frame: str, v):
    """Frame coordinates to the drawing's (east, north, up), so that both panels share a view."""
    v = np.asarray(v, dtype=float)
    return v if frame == "ENU" else np.stack([v[..., 1], v[..., 0], -v[..., 2]], axis=-1)


def _panel(ax, frame: str, q_enu) -> None:
    earth_names, body_names = FRAMES[frame]
    q = Q.to_frame(q_enu, frame)
    for k, name in enumerate(earth_names):
        axis = _display(frame, np.eye(3)[k] * 1.3)
        ax.quiver(0, 0, 0, *axis, color="0.6", arrow_length_ratio=0.08, lw=1)
        ax.text(*(axis * 1.08), f"{'xyz'[k]}: {name}", color="0.35", fontsize=8)
    corners = np.array([[0.6, 0.35, 0], [0.6, -0.35, 0], [-0.6, -0.35, 0], [-0.6, 0.35, 0]])
    board = _display(frame, Q.rotate(q, corners))  # the outline, body to earth
    ax.add_collection3d(_poly(board))
    for k, (name, colour) in enumerate(zip(body_names, ("C3", "C2", "C0"), strict=True)):
        axis = _display(frame, Q.rotate(q, np.eye(3)[k]) * 0.9)
        ax.quiver(0, 0, 0, *axis, color=colour, arrow_length_ratio=0.15, lw=2)
        ax.text(*(axis * 1.15), name, color=colour, fontsize=9, weight="bold")
    roll, pitch, yaw = np.round(np.degrees(Q.to_euler(q))) + 0.0  # no "-0"
    heading = float(Q.heading_deg(q, frame))
    ax.set_title(f"{frame}: roll {roll:.0f}°, pitch {pitch:.0f}°, yaw {yaw:.0f}°\n"
                 f"compass heading {heading:.0f}°", fontsize=10)
    for setter in (ax.set_xlim, ax.set_ylim, ax.set_zlim):
        setter(-1.1, 1.1)
    ax.view_init(elev=28, azim=-125)
    ax.set_axis_off()


def _poly(points):
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    return Poly3DCollection([points], facecolor="0.85", edgecolor="0.3", alpha=0.6)


def main() -> None:
    """Write the figure."""
    q_enu = Q.from_euler(0.0, 0.0, np.pi / 2)  # flat, face up, x to north
    fig = Figure(figsize=(9, 4.0), constrained_layout=True)
    for i, frame in enumerate(FRAMES):
        _panel(fig.add_subplot(1, 2, i + 1, projection="3d"), frame, q_enu)
    fig.suptitle("A flat, face-up board with x to north, in ahrskit's two frames", fontsize=11)
    fig.savefig(OUT, dpi=100)
    print(OUT)


if __name__ == "__main__":
    main()
