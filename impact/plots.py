"""Plots of a run: sensor trajectories over the vehicle outline, contact forces, a side-view animation.

All in the stationary-vehicle view (procedure section 5), mm and ms at the axes. Files are written atomically.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from pedcert.atomic import atomic_path

__all__ = ["animate_run", "plot_contact_forces", "plot_trajectories"]

#: Stick figure of the side-view animation (sensor pairs).
STICK = (
    ("HC", "C1"),
    ("C1", "C7"),
    ("C7", "T12"),
    ("T12", "AC"),
    ("AC", "KR"),
    ("KR", "MR"),
    ("AC", "KL"),
    ("KL", "ML"),
)


def _figure(**kwargs: Any) -> tuple[Any, Any]:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt.subplots(**kwargs)


def _save(fig: Any, path: str | os.PathLike[str]) -> Path:
    import matplotlib.pyplot as plt

    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=120)
    plt.close(fig)
    return Path(path)


def plot_trajectories(result: Any, path: str | os.PathLike[str]) -> Path:
    """Sensor trajectories (x, z) over the vehicle outline, stationary-vehicle view; head impact marked."""
    fig, ax = _figure(figsize=(9, 5.5))
    outline = result.outline * 1e3
    ax.fill_between(outline[:, 0], outline[:, 1], 0, color="0.85", label=f"GV {result.vehicle}")
    ax.plot(outline[:, 0], outline[:, 1], color="0.3", lw=1.2)
    for name in result.sensors:
        track = result.sensor(name) * 1e3
        ax.plot(track[:, 0], track[:, 2], lw=1.0, label=name)
    if result.head_impact_point is not None:
        x, z = result.head_impact_point
        ax.plot(x * 1e3, z * 1e3, "kx", ms=9, mew=2, label=f"head impact, WAD {result.head_wad * 1e3:.0f} mm")
    ax.axhline(0, color="k", lw=0.8)
    ax.set_aspect("equal")
    ax.set_xlabel("x [mm] (driving direction, vehicle displacement subtracted)")
    ax.set_ylabel("z [mm]")
    hct = "no head impact" if result.hct is None else f"HCT {result.hct * 1e3:.1f} ms"
    ax.set_title(f"{result.vehicle} {result.speed * 3.6:.0f} km/h, {result.posture}: {hct}")
    ax.legend(fontsize=7, ncol=2, loc="upper left")
    fig.tight_layout()
    return _save(fig, path)


def plot_contact_forces(result: Any, path: str | os.PathLike[str]) -> Path:
    """Contact force of each vehicle region, the total and the head force over time; C and H marked."""
    fig, ax = _figure(figsize=(9, 4.5))
    t = result.time * 1e3
    for r, region in enumerate(result.regions):
        if np.any(result.region_force[:, r] > 0):
            ax.plot(t, result.region_force[:, r] * 1e-3, lw=0.9, label=region)
    ax.plot(t, result.total_force * 1e-3, "k", lw=0.6, alpha=0.6, label="total")
    ax.plot(t, result.head_force * 1e-3, "r--", lw=0.9, label="head")
    for value, label in ((result.c_time, "C"), (result.h_time, "H")):
        if value is not None:
            ax.axvline(value * 1e3, color="0.4", ls=":", lw=1)
            ax.text(value * 1e3, ax.get_ylim()[1] * 0.95, f" {label}", va="top")
    ax.set_yscale("symlog", linthresh=1.0)
    ax.set_ylim(bottom=0.0)
    ax.set_xlabel("time [ms]")
    ax.set_ylabel("resultant contact force [kN]")
    ax.set_title(f"{result.vehicle} {result.speed * 3.6:.0f} km/h: contact forces (unfiltered)")
    ax.legend(fontsize=7, ncol=3)
    fig.tight_layout()
    return _save(fig, path)


def animate_run(result: Any, path: str | os.PathLike[str], fps: int = 25, frame_ms: float = 4.0) -> Path:
    """Side-view GIF of the sensors' stick figure over the vehicle outline (stationary-vehicle view)."""
    from matplotlib.animation import FuncAnimation, PillowWriter

    fig, ax = _figure(figsize=(7, 4.5))
    outline = result.outline * 1e3
    ax.fill_between(outline[:, 0], outline[:, 1], 0, color="0.85")
    ax.plot(outline[:, 0], outline[:, 1], color="0.3", lw=1.2)
    ax.axhline(0, color="k", lw=0.8)
    tracks = {name: result.sensor(name) * 1e3 for name in result.sensors}
    xs = np.concatenate([tr[:, 0] for tr in tracks.values()])
    ax.set_xlim(min(xs.min(), outline[:, 0].min() * 0.6) - 100, max(xs.max(), 0) + 300)
    ax.set_ylim(-50, 2300)
    ax.set_aspect("equal")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("z [mm]")
    pairs = [(a, b) for a, b in STICK if a in tracks and b in tracks]
    lines = [ax.plot([], [], "b-", lw=2)[0] for _ in pairs]
    (dots,) = ax.plot([], [], "ko", ms=3)
    label = ax.text(0.02, 0.95, "", transform=ax.transAxes, va="top")
    step = max(1, round(frame_ms * 1e-3 / float(result.time[1] - result.time[0])))
    frames = range(0, len(result.time), step)

    def draw(k: int) -> list[Any]:
        for line, (a, b) in zip(lines, pairs, strict=True):
            line.set_data([tracks[a][k, 0], tracks[b][k, 0]], [tracks[a][k, 2], tracks[b][k, 2]])
        dots.set_data([tr[k, 0] for tr in tracks.values()], [tr[k, 2] for tr in tracks.values()])
        label.set_text(f"t = {result.time[k] * 1e3:.0f} ms")
        return [*lines, dots, label]

    animation = FuncAnimation(fig, draw, frames=frames, blit=False)
    with atomic_path(path) as tmp:
        animation.save(tmp, writer=PillowWriter(fps=fps))
    import matplotlib.pyplot as plt

    plt.close(fig)
    return Path(path)
