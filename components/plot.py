"""trajectory.png of a run: the world, the path coloured by ObstacleMonitor's state, what the URG saw, and
where the robot stopped and why."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .world import World

COLORS = {
    "": "grey",
    "INITIAL": "grey",
    "NO_OBSTACLE": "tab:green",
    "RUNNING": "tab:blue",
    "WARNING": "gold",
    "STOP": "tab:red",
    "WAITING": "tab:orange",
    "AVOID": "tab:purple",
}


def plot_run(
    world: World,
    rows: Sequence[tuple[float, float, float, float, float, float, str]],
    seen: Sequence[np.ndarray],
    stops: Sequence[tuple[float, float, float, str]],
    path: Path,
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import EllipseCollection

    pts_all = [world.segments[:, :2], world.segments[:, 2:], np.asarray(world.waypoints)]
    pts_all += [np.array([r[1:3] for r in rows])] if rows else []
    ext = np.vstack([p for p in pts_all if len(p)])
    span = np.ptp(ext, axis=0) + 1.0
    width = 12.0
    fig, ax = plt.subplots(figsize=(width, max(3.5, min(9.0, width * span[1] / span[0] + 1.5))), dpi=100)
    if seen:
        pts = np.vstack(seen)
        ax.scatter(pts[:, 0], pts[:, 1], s=2, c="darkgrey", label="seen by the URG", zorder=1)
    for x1, y1, x2, y2 in world.segments:
        ax.plot([x1, x2], [y1, y2], "k-", lw=2, zorder=2)
    posts = world.static_circles
    if len(posts):  # one collection, not a patch per post: a forest of 10,000 draws in well under a second
        d = 2 * posts[:, 2]
        ax.add_collection(
            EllipseCollection(
                d,
                d,
                np.zeros(len(posts)),
                units="xy",
                offsets=posts[:, :2],
                offset_transform=ax.transData,
                facecolors="none",
                edgecolors="k",
                linewidths=2 if len(posts) < 500 else 0.5,
            )
        )
    for m in world.movers:
        p = np.asarray(m.path)
        ax.plot(p[:, 0], p[:, 1], "m--", lw=1, zorder=2)
        ax.add_patch(plt.Circle(tuple(p[-1]), m.radius, color="m", fill=False, ls="--"))
    wp = np.asarray(world.waypoints)
    ax.plot(wp[:, 0], wp[:, 1], "x", color="tab:cyan", ms=8, label="waypoints")
    ax.plot(*wp[-1], "*", color="tab:green", ms=12, label="goal")
    if rows:
        r = np.array([row[1:3] for row in rows])
        states = [row[6] for row in rows]
        for name, color in COLORS.items():
            mask = np.array([s == name for s in states])
            if mask.any():
                ax.scatter(r[mask, 0], r[mask, 1], s=4, c=color, label=name or "(no state)", zorder=3)
        for t, x, y, why in stops:
            ax.plot(x, y, "o", mfc="none", mec="tab:red", ms=10, zorder=4)
            ax.annotate(
                f"STOP t={t:.1f}s: {why}",
                (x, y),
                textcoords="offset points",
                xytext=(5, 10),
                fontsize=8,
                color="tab:red",
            )
        ax.add_patch(plt.Circle((r[-1, 0], r[-1, 1]), world.robot.radius, color="tab:blue", alpha=0.3))
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("rtcpy run: path coloured by ObstacleMonitor state")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, markerscale=1.5)
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
