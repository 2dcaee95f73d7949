"""`momo view`: motions in 3-D in one self-contained HTML page that works offline (`assets/view/viewer.html`).

The page holds the motions as JSON (joints in metres at 20 fps, millimetre precision, foot contacts) and draws them
with its own small perspective camera on a 2-D canvas: no third-party script, nothing fetched. A transfer output
with its JSON sidecar is shown with its leader and follower (where they are motion files) and its settings; with
its `<out>.attention.npz` (`momo transfer --attention`), the follower's pose each output frame attends most is drawn
faintly under the output, and a strip below plots that follower frame against the output frame.
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass, replace
from importlib import resources
from pathlib import Path

import numpy as np

from momo_tools.errors import InputError, MomoError
from momo_tools.io.atomic import save_text
from momo_tools.io.motion_in import LoadOptions, require_file
from momo_tools.motion.features import CONTACTS, FPS, Joint
from momo_tools.motion.humanml3d import FEET_LEFT, FEET_RIGHT, frame_contacts, recover_with_next_frame
from momo_tools.motion.skeleton import humanml3d_skeleton

log = logging.getLogger(__name__)

ROLE_COLOURS = {"leader": "#1f77b4", "follower": "#ff7f0e", "output": "#2ca02c"}
OTHER_COLOURS = ("#9467bd", "#d62728", "#8c564b", "#e377c2", "#17becf", "#7f7f7f")
SIDE_GAP = 1.2  # metres between neighbouring figures' paths, side by side
SHOWN_SETTINGS = (
    "prompt",
    "guidance",
    "window",
    "direction",
    "root_from",
    "rotations",
    "attention",
    "steering",
    "blend",
    "frames",
)


@dataclass(frozen=True)
class ViewFigure:
    name: str  # the label drawn above the figure
    role: str  # leader, follower, output, or motion
    caption: str
    joints: np.ndarray  # [T, 22, 3] metres, Y up, at 20 fps
    contacts: np.ndarray  # [T, 4] booleans: left ankle, left toe, right ankle, right toe (the features' order)
    attended: np.ndarray | None = None  # an output's: per frame, the follower frame it attends most (-1: another's)


def read_figure(
    path: str | Path,
    name: str | None = None,
    role: str = "motion",
    caption: str | None = None,
    options: LoadOptions | None = None,
) -> ViewFigure:
    """A figure from a features or joints `.npy`, or any file `momo convert` reads (as its features show it)."""
    from momo_tools.io.captions import first_caption
    from momo_tools.pipeline.export import read_export_input

    path = Path(path)
    motion = read_export_input(path, options)
    contacts = motion.contacts > 0.5
    if motion.from_joints:  # no contact labels: measured from the joints by HumanML3D's rule
        contacts = frame_contacts(motion.joints) > 0.5
    return ViewFigure(name or path.stem, role, caption or first_caption(path) or path.stem, motion.joints, contacts)


def features_figure(features: np.ndarray, name: str, role: str, caption: str) -> ViewFigure:
    """A figure from features in memory (e.g. a transfer batch's denoised leader)."""
    contacts = np.concatenate([features[:, CONTACTS], features[-1:, CONTACTS]]) > 0.5
    return ViewFigure(name, role, caption, recover_with_next_frame(features.astype(np.float64)), contacts)


def transfer_figures(output: Path, options: LoadOptions | None = None) -> tuple[list[ViewFigure], dict]:
    """A transfer output's leader and follower (those that are motion files) and the output, with its settings."""
    sidecar = json.loads(output.with_suffix(".json").read_text())
    figures = []
    for role in ("leader", "follower"):
        member = sidecar.get(role) or {}
        source = None if member.get("kind") == "generated" else _member_file(member.get("source", ""), output)
        if source is None:
            log.info("%s: the %s (%s) is not a motion file here; not shown", output, role, member.get("source"))
            continue
        figures.append(read_figure(source, role, role, member.get("prompt"), options))
    figure = read_figure(output, "output", "output", sidecar.get("prompt"))
    figures.append(replace(figure, attended=attended_frames(output)))
    return figures, transfer_settings(sidecar)


def attended_frames(output: Path) -> np.ndarray | None:
    """Per output frame, the frame of its (first) follower it attends most, from `<out>.attention.npz` when that
    file explains this output (-1 where a blend's other follower draws most); None without one."""
    from momo_tools.pipeline.transfer.settings import ATTENTION_SUFFIX
    from momo_tools.transfer.attention_record import read_attention

    record = read_attention(output.with_suffix(ATTENTION_SUFFIX), np.load(output))
    if record is None:
        return None
    most = record.most_attended
    return np.where(most < record.follower_lengths[0], most, -1)


def transfer_settings(sidecar: dict) -> dict:
    """The settings of a transfer sidecar a page shows (its foot lock without the contacts and pace it follows)."""
    settings = {key: sidecar[key] for key in SHOWN_SETTINGS if key in sidecar}
    if "foot_lock" in sidecar:
        settings["foot_lock"] = {k: v for k, v in sidecar["foot_lock"].items() if k not in ("contacts", "pace")}
    return settings


def _member_file(source: str, output: Path) -> Path | None:
    """A member's motion file, as given at transfer time (relative to where it ran) or beside the output."""
    if not source or source.endswith(".h5"):
        return None
    for candidate in (Path(source), output.parent / source, output.parent / Path(source).name):
        if candidate.is_file():
            return candidate
    return None


def figures_of(
    paths: list[Path], captions: list[str] | None = None, options: LoadOptions | None = None
) -> tuple[list[ViewFigure], dict | None]:
    """The figures of the files given, in order; a transfer output (a `.npy` with a sidecar that names a leader)
    brings its leader and follower, and its settings are the page's (the first such output's)."""
    captions = list(captions or [])
    figures: list[ViewFigure] = []
    settings = None
    for i, path in enumerate(paths):
        require_file(path)
        if path.suffix.lower() == ".npy" and _is_transfer_output(path):
            shown, own = transfer_figures(path, options)
            settings = settings or own
            figures += [f for f in shown if f.role == "output" or not _already(figures, f)]
        else:
            figures.append(read_figure(path, caption=captions[i] if i < len(captions) else None, options=options))
    return _unique_names(figures), settings


def _is_transfer_output(path: Path) -> bool:
    sidecar = path.with_suffix(".json")
    if not sidecar.is_file():
        return False
    try:
        return "leader" in json.loads(sidecar.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise InputError(sidecar, f"not a transfer sidecar: {error}") from None


def _already(figures: list[ViewFigure], figure: ViewFigure) -> bool:
    return any(f.role == figure.role and np.array_equal(f.joints, figure.joints) for f in figures)


def _unique_names(figures: list[ViewFigure]) -> list[ViewFigure]:
    seen: dict[str, int] = {}
    named = []
    for figure in figures:
        seen[figure.name] = seen.get(figure.name, 0) + 1
        name = figure.name if seen[figure.name] == 1 else f"{figure.name} {seen[figure.name]}"
        named.append(replace(figure, name=name))
    return named


def travel_axes(figures: list[ViewFigure]) -> tuple[np.ndarray, np.ndarray]:
    """(along, across): unit floor vectors (x, z) of the figures' main direction of travel and the one across it."""
    travel = sum((f.joints[-1, 0, [0, 2]] - f.joints[0, 0, [0, 2]] for f in figures), np.zeros(2))
    along = travel / np.linalg.norm(travel) if np.linalg.norm(travel) > 0.5 else np.array([0.0, 1.0])
    return along, np.array([along[1], -along[0]])


def side_offsets(figures: list[ViewFigure]) -> np.ndarray:
    """[N, 2] floor offsets (x, z) that set the figures side by side across their main direction of travel."""
    _, across = travel_axes(figures)
    roots = [f.joints[:, 0, [0, 2]] for f in figures]
    widths = [np.ptp(r @ across) + 0.6 for r in roots]  # the path's width across, with a body's breadth
    spacing = max(widths) + SIDE_GAP
    centres = [(r @ across).mean() for r in roots]
    return np.array([(i * spacing - centre) * across for i, centre in enumerate(centres)])


def camera_yaw(figures: list[ViewFigure], turn_deg: float = 35.0) -> float:
    """The camera's start: in front of the figures (they come towards it), turned `turn_deg` to one side, so figures
    set side by side are seen side by side."""
    along, across = travel_axes(figures)
    turn = np.deg2rad(turn_deg)
    eye = np.cos(turn) * along - np.sin(turn) * across
    return float(np.arctan2(eye[0], eye[1]))


def page_data(figures: list[ViewFigure], title: str, settings: dict | None = None) -> dict:
    """What the page draws: figures (flat joints and contacts), skeleton chains, layout offsets, camera start."""
    offsets = side_offsets(figures)
    others = iter(OTHER_COLOURS * (1 + len(figures) // len(OTHER_COLOURS)))
    entries = []
    follower = None  # the follower shown last: the one an output after it attends
    for index, (figure, offset) in enumerate(zip(figures, offsets)):
        colour = ROLE_COLOURS.get(figure.role) or next(others)
        follower = index if figure.role == "follower" else follower
        attended = (
            {"attended": figure.attended.tolist(), "attended_of": follower}
            if figure.attended is not None and follower is not None
            else {}
        )
        entries.append(
            {
                "name": figure.name,
                "role": figure.role,
                "caption": figure.caption,
                "frames": len(figure.joints),
                "colour": colour,
                "light": _lighter(colour),
                "joints": np.round(figure.joints, 3).ravel().tolist(),
                "contacts": figure.contacts.astype(int).ravel().tolist(),
                "offset": np.round(offset, 3).tolist(),
            }
            | attended
        )
    spread = float(np.ptp(offsets, axis=0).max()) if len(figures) > 1 else 0.0
    return {
        "title": title,
        "fps": FPS,
        "figures": entries,
        "layout": "side" if len(figures) > 1 else "overlay",
        "chains": [list(chain) for chain in humanml3d_skeleton().kinematic_chains],
        "joints_per_frame": 22,
        "head": int(Joint.HEAD),
        "feet": [int(j) for j in FEET_LEFT + FEET_RIGHT],
        "camera": {
            "yaw": round(camera_yaw(figures), 4),
            "pitch": 0.3,
            "distance": round(max(4.5, 1.4 * spread + 3.5), 3),
        },
        "settings": settings,
    }


def _lighter(colour: str, share: float = 0.45) -> str:
    rgb = [int(colour[i : i + 2], 16) for i in (1, 3, 5)]
    return "#" + "".join(f"{round(c + (255 - c) * share):02x}" for c in rgb)


def write_view(figures: list[ViewFigure], out: str | Path, title: str, settings: dict | None = None) -> None:
    """Write the page: the viewer with the figures' data inside it."""
    if not figures:
        raise MomoError("nothing to show")
    template = resources.files("momo_tools.assets").joinpath("view/viewer.html").read_text()
    data = json.dumps(page_data(figures, title, settings), separators=(",", ":")).replace("</", "<\\/")
    html = template.replace("__TITLE__", _escape(title)).replace("__DATA__", data)
    save_text(out, html)


def _escape(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
