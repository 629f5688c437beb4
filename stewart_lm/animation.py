"""A 3D animation (GIF) of the platform through a recorded manoeuvre: rails, carriages, arms, moving platform."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .kinematics import leg_points


def frames_from_recording(rec: dict, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """(times, poses) of the true pose resampled at ``fps``."""
    true = rec["poses"]["true"]
    t = np.arange(true[0, 0], true[-1, 0], 1.0 / fps)
    poses = np.column_stack([np.interp(t, true[:, 0], true[:, c]) for c in range(1, 7)])
    return t, poses


def animate(plat, times: np.ndarray, poses: np.ndarray, path: str | Path, exaggerate: float = 5.0,
            fps: float = 20.0) -> Path:
    """Write a GIF; motion about home is scaled by ``exaggerate`` so that millimetres are visible."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.animation import FuncAnimation, PillowWriter

    g = plat.geometry
    home = plat.home
    shown = home + exaggerate * (poses - home)
    fig = plt.figure(figsize=(6, 5.5))
    ax = fig.add_subplot(projection="3d")
    for ends in g.rail_ends():  # rails over the stroke
        ax.plot(*ends.T, color="0.6", lw=2)
    arms = [ax.plot([], [], [], color="C0", lw=1.5)[0] for _ in range(6)]
    carriages = ax.plot([], [], [], "s", color="C3", ms=6)[0]
    top = ax.plot([], [], [], color="C2", lw=2.5)[0]
    title = ax.set_title("")
    ax.set_xlim(-0.8, 0.8)
    ax.set_ylim(-0.8, 0.8)
    ax.set_zlim(0.0, 0.7)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")

    def draw(i):
        _, cars, joints = leg_points(g, shown[i])
        for j in range(6):
            arms[j].set_data_3d(*np.array([cars[j], joints[j]]).T)
        carriages.set_data_3d(*cars.T)
        ring = np.vstack([joints, joints[:1]])
        top.set_data_3d(*ring.T)
        title.set_text(f"t = {times[i] - times[0]:5.2f} s   (motion x{exaggerate:g})")
        return [*arms, carriages, top, title]

    anim = FuncAnimation(fig, draw, frames=len(times), blit=False)
    path = Path(path)
    anim.save(path, writer=PillowWriter(fps=fps))
    plt.close(fig)
    return path
