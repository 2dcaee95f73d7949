"""`momo render`: stick-figure animations of motions side by side (e.g. leader | follower | output), GIF or MP4.

Headless (matplotlib's Agg backend); GIFs are written by Pillow, so no ffmpeg is needed for them; MP4 needs an
ffmpeg, e.g. the one the `imageio-ffmpeg` package ships (`pip install 'momo-tools[video]'`). Each panel's camera
follows its figure along the floor (the floor grid slides past), so a long walk stays as large as a
motion in place; all panels share one scale, set by the largest body, and the frame rate of the motion.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from momo_tools.errors import InputError
from momo_tools.io.atomic import write_atomically
from momo_tools.motion.features import FPS
from momo_tools.motion.skeleton import humanml3d_skeleton

CHAIN_COLOURS = ("#d62728", "#1f77b4", "#2ca02c", "#ff7f0e", "#9467bd")  # right leg, left leg, spine, arms
PANEL_INCHES, DPI = 3.2, 80
AZIMUTH, ELEVATION = np.deg2rad(-35.0), np.deg2rad(18.0)


@dataclass(frozen=True)
class Clip:
    joints: np.ndarray  # [T, 22, 3] metres, Y up
    caption: str


def read_clip(path: str | Path, caption: str | None = None, options=None) -> Clip:
    """Joints of a features `.npy`, a joints `.npy` or any file `momo convert` reads (BVH, AMASS; with its reading
    `options`, a `LoadOptions`), at 20 fps."""
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "no such file")
    if path.suffix.lower() == ".npy" and not (options and options.fps):
        from momo_tools.pipeline.export import read_export_input

        joints = read_export_input(path).joints
    else:
        from momo_tools.io.motion_in import load_motion

        joints = load_motion(path, options).joints
    if caption is None:
        from momo_tools.io.captions import first_caption

        caption = first_caption(path) or path.stem
    return Clip(joints, caption)


def _project(points: np.ndarray) -> np.ndarray:
    """Orthographic view from the front right, slightly above: (x, y, z) -> (u, v)."""
    x, y, z = points[..., 0], points[..., 1], points[..., 2]
    u = x * np.cos(AZIMUTH) + z * np.sin(AZIMUTH)
    depth = -x * np.sin(AZIMUTH) + z * np.cos(AZIMUTH)
    v = y * np.cos(ELEVATION) - depth * np.sin(ELEVATION)
    return np.stack([u, v], axis=-1)


def _grid(joints: np.ndarray, step: float = 0.5) -> list[np.ndarray]:
    """Floor lines (world coordinates) under everywhere the clip goes, with a margin of the view's size."""
    low, high = joints[..., [0, 2]].min(axis=(0, 1)) - 4.0, joints[..., [0, 2]].max(axis=(0, 1)) + 4.0
    lines = []
    for x in np.arange(np.floor(low[0] / step) * step, high[0] + step, step):
        lines.append(np.array([[x, 0, low[1]], [x, 0, high[1]]]))
    for z in np.arange(np.floor(low[1] / step) * step, high[1] + step, step):
        lines.append(np.array([[low[0], 0, z], [high[0], 0, z]]))
    return lines


def _camera(joints: np.ndarray) -> np.ndarray:
    """[T, 2] view centres: the root's floor point, projected, with the body's mid-height."""
    floor = joints[:, 0].copy()
    floor[:, 1] = 0.0
    centre = _project(floor)
    centre[:, 1] += 0.5 * np.median(joints[..., 1].max(axis=1))
    return centre


def render(clips: Sequence[Clip], out: str | Path, fps: float = FPS) -> int:
    """Write the animation; returns the number of frames (the longest clip's; shorter ones hold their last pose)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import animation

    out = Path(out)
    suffix = out.suffix.lower()
    if suffix not in (".gif", ".mp4"):
        raise ValueError(f"{out}: the output is a .gif or .mp4")
    chains = humanml3d_skeleton().kinematic_chains
    frames = max(len(c.joints) for c in clips)
    projected = [_project(c.joints) for c in clips]
    cameras = [_camera(c.joints) for c in clips]
    grids = [[_project(line) for line in _grid(c.joints)] for c in clips]
    half = max(np.abs(p - cam[:, None]).max() for p, cam in zip(projected, cameras)) + 0.15
    figure, axes = plt.subplots(1, len(clips), figsize=(PANEL_INCHES * len(clips), PANEL_INCHES), dpi=DPI, squeeze=False)
    bones, floors = [], []
    for axis, clip, grid in zip(axes[0], clips, grids):
        axis.set_xlim(-half, half)
        axis.set_ylim(-half, half)
        axis.set_aspect("equal")
        axis.axis("off")
        axis.set_title(clip.caption[:48], fontsize=8)
        floors.append([axis.plot([], [], color="#cccccc", linewidth=0.6, zorder=0)[0] for _ in grid])
        bones.append([axis.plot([], [], color=CHAIN_COLOURS[i % len(CHAIN_COLOURS)], linewidth=2.2)[0]
                      for i in range(len(chains))])
    figure.tight_layout()

    def draw(frame: int):
        changed = []
        for lines, floor, points, camera, grid in zip(bones, floors, projected, cameras, grids):
            index = min(frame, len(points) - 1)
            pose, centre = points[index] - camera[index], camera[index]
            for line, chain in zip(lines, chains):
                line.set_data(pose[list(chain), 0], pose[list(chain), 1])
            for line, segment in zip(floor, grid):
                line.set_data(segment[:, 0] - centre[0], segment[:, 1] - centre[1])
            changed += lines + floor
        return changed

    movie = animation.FuncAnimation(figure, draw, frames=frames, interval=1000 / fps, blit=True)
    if suffix == ".gif":
        writer = animation.PillowWriter(fps=fps)
    else:
        try:
            import imageio_ffmpeg
        except ImportError:
            plt.close(figure)
            raise RuntimeError("MP4 needs an ffmpeg: pip install 'momo-tools[video]', or write a .gif") from None
        matplotlib.rcParams["animation.ffmpeg_path"] = imageio_ffmpeg.get_ffmpeg_exe()
        writer = animation.FFMpegWriter(fps=fps)
    try:  # the writers pick the format from the temporary file's suffix
        write_atomically(out, lambda tmp: movie.save(str(tmp), writer=writer), suffix)
    finally:
        plt.close(figure)
    return frames
