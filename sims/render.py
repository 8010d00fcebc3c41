"""Top-down pictures of an episode: one RGB frame of a state, and animations of a whole record.

A frame is drawn with Matplotlib's Agg canvas (no display needed): the environment's own layer
(robot: obstacles and goal; driving: the route's lane), the path driven so far, the plan of that
step and the vehicle's footprint circles, in a window of ``view_m`` metres centred on the vehicle.
Animations are GIFs through Matplotlib's Pillow writer, or MP4 where ffmpeg is installed.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import matplotlib

matplotlib.use("Agg")  # frames are drawn off-screen, in workers and on headless machines too

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib import animation  # noqa: E402
from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.patches import Circle  # noqa: E402

from .environment import Environment, EpisodeRecord  # noqa: E402

FRAME_PX = 400  # side of a frame
DPI = 100
ANIMATION_FORMATS = (".gif", ".mp4")


def draw_frame(ax, env: Environment, state: np.ndarray, path: np.ndarray | None = None,
               plan: np.ndarray | None = None, view_m: float = 30.0, time_s: float | None = None) -> None:
    """Draw one top-down view into ``ax`` (world frame, metres)."""
    ax.clear()
    env.draw_top_down(ax)
    if path is not None and len(path) > 1:
        ax.plot(path[:, 0], path[:, 1], color="0.3", lw=1.2, label="driven")
    if plan is not None:
        ax.plot(plan[:, 0], plan[:, 1], color="tab:orange", lw=1.5, marker=".", ms=3, label="plan")
    footprint = env.world.footprint
    heading = np.array([np.cos(state[2]), np.sin(state[2])])
    for offset in footprint.offsets:
        ax.add_patch(Circle(state[:2] + offset * heading, footprint.radius, fill=False, color="tab:blue", lw=1.5))
    ax.arrow(state[0], state[1], *(footprint.radius * heading), color="tab:blue", width=0.05)
    half = view_m / 2
    ax.set_xlim(state[0] - half, state[0] + half)
    ax.set_ylim(state[1] - half, state[1] + half)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    if time_s is not None:
        ax.set_title(f"{env.episode_id}  t = {time_s:.1f} s", fontsize=8)


def render_frame(env: Environment, state: np.ndarray, path: np.ndarray | None = None,
                 plan: np.ndarray | None = None, view_m: float = 30.0, size_px: int = FRAME_PX) -> np.ndarray:
    """One top-down frame as an RGB array ``(size_px, size_px, 3)`` uint8."""
    figure = Figure(figsize=(size_px / DPI, size_px / DPI), dpi=DPI)
    canvas = FigureCanvasAgg(figure)
    draw_frame(figure.add_subplot(), env, np.asarray(state, float), path, plan, view_m)
    figure.tight_layout()
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()


def _writer(path: Path, fps: float) -> animation.AbstractMovieWriter:
    if path.suffix == ".gif":
        return animation.PillowWriter(fps=fps)
    if path.suffix == ".mp4":
        if not animation.FFMpegWriter.isAvailable():
            raise ValueError(f"{path}: MP4 needs ffmpeg on the PATH; write a .gif instead")
        return animation.FFMpegWriter(fps=fps)
    raise ValueError(f"{path}: an animation must end in one of {ANIMATION_FORMATS}")


def write_animation(env: Environment, record: EpisodeRecord, path: str | Path, max_frames: int = 80,
                    view_m: float = 30.0) -> Path:
    """Animate a closed-loop record (every k-th step, at most ``max_frames`` frames, in real time)
    to ``path`` (.gif, or .mp4 with ffmpeg); returns the path."""
    path = Path(path)
    writer = _writer(path, 1.0)  # checks the format before any drawing
    steps = record.steps
    if not steps:
        raise ValueError(f"episode {record.episode_id} has no steps to animate")
    stride = max(1, int(np.ceil(len(steps) / max_frames)))
    writer.fps = 1.0 / (stride * record.sim_dt)
    states = np.array([s.state for s in steps])
    figure = plt.figure(figsize=(FRAME_PX / DPI, FRAME_PX / DPI), dpi=DPI)
    ax = figure.add_subplot()
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        with writer.saving(figure, str(path), DPI):
            for k in range(0, len(steps), stride):
                draw_frame(ax, env, states[k], states[: k + 1], steps[k].plan_states, view_m, steps[k].time_s)
                writer.grab_frame()
    finally:
        plt.close(figure)
    return path


def write_frames(frames: Sequence[np.ndarray], path: str | Path, fps: float = 10.0) -> Path:
    """RGB frames (e.g. what gymnasium's ``RenderCollection`` collected) as a GIF or MP4."""
    path = Path(path)
    writer = _writer(path, fps)
    if not len(frames):
        raise ValueError("write_frames: no frames")
    height, width = np.shape(frames[0])[:2]
    figure = plt.figure(figsize=(width / DPI, height / DPI), dpi=DPI)
    image = figure.add_axes((0, 0, 1, 1)).imshow(frames[0])
    figure.axes[0].set_axis_off()
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        with writer.saving(figure, str(path), DPI):
            for frame in frames:
                image.set_data(frame)
                writer.grab_frame()
    finally:
        plt.close(figure)
    return path
