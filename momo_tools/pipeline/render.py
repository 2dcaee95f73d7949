"""`momo render`: stick-figure animations of motions side by side (e.g. leader | follower | output), GIF or MP4.

Headless (matplotlib's Agg backend); GIFs are written by Pillow, so no ffmpeg is needed for them; MP4 needs an
ffmpeg, e.g. the one the `imageio-ffmpeg` package ships (`pip install 'momo-tools[video]'`). Each panel (400 pixels
square) frames its clip's whole path, drawn on the floor; all panels share one scale (the largest clip's), planted
feet are marked, and a clip that has ended stays greyed at its last frame while the longest plays on.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from momo_tools.errors import MomoError
from momo_tools.io.atomic import write_atomically
from momo_tools.motion.features import FPS
from momo_tools.motion.humanml3d import FEET_LEFT, FEET_RIGHT, frame_contacts
from momo_tools.motion.skeleton import humanml3d_skeleton

CHAIN_COLOURS = ("#d62728", "#1f77b4", "#2ca02c", "#ff7f0e", "#9467bd")  # right leg, left leg, spine, arms
ENDED_COLOUR, CONTACT_COLOUR, PATH_COLOUR = "#b5b5b5", "#f2b705", "#9ab8d8"
PANEL_INCHES, DPI = 5.0, 80  # 400 pixels a panel
AZIMUTH, ELEVATION = np.deg2rad(-35.0), np.deg2rad(18.0)


@dataclass(frozen=True)
class Clip:
    joints: np.ndarray  # [T, 22, 3] metres, Y up
    caption: str

    @property
    def contacts(self) -> np.ndarray:
        """[T, 4] planted feet (left ankle, left toe, right ankle, right toe) by HumanML3D's velocity rule."""
        return frame_contacts(self.joints) > 0.5


def read_clip(path: str | Path, caption: str | None = None, options=None) -> Clip:
    """Joints of a features `.npy`, a joints `.npy` or any file `momo convert` reads (BVH, AMASS; with its reading
    `options`, a `LoadOptions`), at 20 fps."""
    path = Path(path)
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


def _grid(joints: np.ndarray, step: float = 0.5, margin: float = 1.0) -> list[np.ndarray]:
    """Floor lines (world coordinates) under everywhere the clip goes, with a margin."""
    low, high = joints[..., [0, 2]].min(axis=(0, 1)) - margin, joints[..., [0, 2]].max(axis=(0, 1)) + margin
    lines = []
    for x in np.arange(np.floor(low[0] / step) * step, high[0] + step, step):
        lines.append(np.array([[x, 0, low[1]], [x, 0, high[1]]]))
    for z in np.arange(np.floor(low[1] / step) * step, high[1] + step, step):
        lines.append(np.array([[low[0], 0, z], [high[0], 0, z]]))
    return lines


def _floor_path(joints: np.ndarray) -> np.ndarray:
    """[T, 3] the root's track on the floor."""
    path = joints[:, 0].copy()
    path[:, 1] = 0.0
    return path


def render(clips: Sequence[Clip], out: str | Path, fps: float = FPS) -> int:
    """Write the animation; returns the number of frames (the longest clip's; shorter ones hold their last pose,
    greyed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    suffix = out.suffix.lower()
    if suffix not in (".gif", ".mp4"):
        raise MomoError(f"{out}: the output is a .gif or .mp4")
    if suffix == ".mp4":
        try:
            import imageio_ffmpeg
        except ImportError:
            raise MomoError("MP4 needs an ffmpeg: pip install 'momo-tools[video]', or write a .gif") from None
    chains = humanml3d_skeleton().kinematic_chains
    feet = list(FEET_LEFT + FEET_RIGHT)
    frames = max(len(c.joints) for c in clips)
    projected = [_project(c.joints) for c in clips]
    # Each panel frames its clip's whole path (every joint of every frame); one scale for all panels.
    centres = [(p.min(axis=(0, 1)) + p.max(axis=(0, 1))) / 2 for p in projected]
    half = max(float((p.max(axis=(0, 1)) - p.min(axis=(0, 1))).max()) / 2 for p in projected) + 0.15
    figure, axes = plt.subplots(
        1, len(clips), figsize=(PANEL_INCHES * len(clips), PANEL_INCHES), dpi=DPI, squeeze=False
    )
    figure.subplots_adjust(left=0.01, right=0.99, bottom=0.01, top=0.93, wspace=0.02)
    bones, planted = [], []
    for axis, clip, points, centre in zip(axes[0], clips, projected, centres):
        axis.set_xlim(centre[0] - half, centre[0] + half)
        axis.set_ylim(centre[1] - half, centre[1] + half)
        axis.set_aspect("equal")
        axis.axis("off")
        axis.set_title(clip.caption[:60], fontsize=9)
        for line in _grid(clip.joints):
            floor = _project(line)
            axis.plot(floor[:, 0], floor[:, 1], color="#e2e2e2", linewidth=0.6, zorder=0)
        track = _project(_floor_path(clip.joints))
        axis.plot(track[:, 0], track[:, 1], color=PATH_COLOUR, linewidth=1.2, zorder=1)
        planted.append(axis.scatter([], [], s=28, color=CONTACT_COLOUR, zorder=2, animated=True))
        bones.append(
            [
                axis.plot([], [], color=CHAIN_COLOURS[i % len(CHAIN_COLOURS)], linewidth=2.2, zorder=3, animated=True)[
                    0
                ]
                for i in range(len(chains))
            ]
        )
    contacts = [clip.contacts for clip in clips]

    def draw(panel: int, frame: int) -> list:
        """Panel `panel`'s figure at `frame`: its artists, set."""
        lines, marks, points, planted_feet = bones[panel], planted[panel], projected[panel], contacts[panel]
        index = min(frame, len(points) - 1)
        ended = frame >= len(points)
        for i, (line, chain) in enumerate(zip(lines, chains)):
            line.set_data(points[index, list(chain), 0], points[index, list(chain), 1])
            line.set_color(ENDED_COLOUR if ended else CHAIN_COLOURS[i % len(CHAIN_COLOURS)])
        down = [] if ended else [foot for foot, on in zip(feet, planted_feet[index]) if on]
        marks.set_offsets(points[index, down] if down else np.empty((0, 2)))
        return lines + [marks]

    def pictures():
        """[H, W, 4] uint8 RGBA per frame: the still floor, paths and captions drawn once, the figures over them
        (the canvas copied whole: slicing RGB out of it here took a fifth of a GIF's time). A panel whose clip has
        ended (its greyed last pose drawn) is left as it is: its pixels cannot change."""
        canvas = figure.canvas
        canvas.draw()  # everything but the animated artists
        backgrounds = [canvas.copy_from_bbox(axis.bbox) for axis in axes[0]]
        for frame in range(frames):
            for panel, background in enumerate(backgrounds):
                if frame > len(projected[panel]):
                    continue
                canvas.restore_region(background)
                for artist in draw(panel, frame):
                    artist.axes.draw_artist(artist)
            yield np.array(canvas.buffer_rgba())

    try:  # the temporary file keeps the output's suffix
        if suffix == ".gif":
            write_atomically(out, lambda tmp: _write_gif(pictures(), tmp, fps), suffix)
        else:
            write_atomically(out, lambda tmp: _write_mp4(pictures(), tmp, fps, imageio_ffmpeg), suffix)
    finally:
        plt.close(figure)
    return frames


def _write_gif(pictures, path: Path, fps: float) -> None:
    from PIL import Image

    # One palette for every frame, by median cut over the first, middle and last frames (the floor, the paths, every
    # bone colour, the greyed figures of ended clips): Pillow quantizing each frame on its own takes most of a GIF's
    # time. Undithered, so that lines stay crisp.
    frames = [Image.fromarray(picture, "RGBA").convert("RGB") for picture in pictures]
    sheet = Image.fromarray(np.concatenate([np.asarray(frames[i]) for i in (0, len(frames) // 2, -1)]))
    palette = sheet.quantize(colors=255, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    images = [frame.quantize(palette=palette, dither=Image.Dither.NONE) for frame in frames]
    images[0].save(path, save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0)


def _write_mp4(pictures, path: Path, fps: float, imageio_ffmpeg) -> None:
    rgb = (np.ascontiguousarray(picture[..., :3]) for picture in pictures)
    first = next(rgb)
    writer = imageio_ffmpeg.write_frames(
        str(path), (first.shape[1], first.shape[0]), fps=fps, macro_block_size=1, quality=7
    )
    writer.send(None)  # start ffmpeg
    try:
        writer.send(first)
        for picture in rgb:
            writer.send(picture)
    finally:
        writer.close()
