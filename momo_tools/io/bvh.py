"""BVH files in: the hierarchy parsed by bvhio, the motion channels read and animated vectorised in numpy.

bvhio hangs on a file that declares more frames than it holds (and on a hierarchy cut short), so the text is checked
first and bvhio only ever sees a complete header. `.bvh.gz` is read transparently.
"""

from __future__ import annotations

import itertools
import os
import re
import tempfile
import warnings
import zlib
from collections import Counter
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from momo_tools.errors import InputError
from momo_tools.motion.rig_match import Rig

END_SITE_SUFFIX = "/end"
ROTATION_CHANNELS = ("Xrotation", "Yrotation", "Zrotation")
_POSITION_CHANNELS = ("Xposition", "Yposition", "Zposition")
# Bounds that no real capture reaches, so a damaged or hostile file is refused before it costs memory or time.
_FRAMES_LINES = re.compile(r"\s*Frames:\s*(\S+)\s*\n\s*Frame\s+Time:\s*(\S+)[ \t]*\r?\n?")
_NON_BLANK_LINE = re.compile(r"[^\r\n]*\S[^\r\n]*")  # a frame line: the lines that are not blank
MAX_TEXT_BYTES = 512 << 20  # decompressed text (an hour at 120 fps with 100 channels is about 350 MB)
MAX_JOINTS = 2000
MAX_DEPTH = 200  # nesting of the hierarchy (bvhio walks it recursively)
MIN_FRAME_TIME, MAX_FRAME_TIME = 1e-4, 10.0  # 10,000 fps to 0.1 fps
MAX_DURATION_S = 4 * 3600.0
MAX_VALUE = 1e8  # of any offset or channel value (degrees, or units of at most a few km)
_FK_CHUNK = 500_000  # frames x joints per forward-kinematics pass


@dataclass(frozen=True)
class BvhMotion:
    """A BVH file as arrays. Joints are in file order (parents first); end sites are named `<joint>/end`."""

    path: Path
    names: tuple[str, ...]
    parents: np.ndarray  # (J,), -1 for the root
    offsets: np.ndarray  # (J, 3) rest offsets in file units
    channels: tuple[tuple[str, ...], ...]
    end_sites: dict[int, np.ndarray]  # joint index -> end-site offset
    frame_time: float
    values: np.ndarray  # (F, total channels), degrees and file units

    @property
    def frame_count(self) -> int:
        return len(self.values)

    @property
    def fps(self) -> float:
        """Frames per second; a rate within 0.02 % of a whole number is that number (`Frame Time: 0.0083333`)."""
        fps = 1.0 / self.frame_time
        return float(round(fps)) if abs(fps - round(fps)) < 2e-4 * fps else fps

    @property
    def point_names(self) -> tuple[str, ...]:
        """Joints followed by end sites: the points `world_positions` returns."""
        return self.names + tuple(self.names[j] + END_SITE_SUFFIX for j in self.end_sites)


RIG_FRAMES = 200  # frames of a motion that the rig matcher looks at (evenly spaced)


def bvh_rig(bvh: BvhMotion, positions: np.ndarray | None = None) -> Rig:
    """The skeleton of a BVH file for `match_rig`: its points (`point_names`), their parents and rest offsets, and
    their world positions over up to RIG_FRAMES frames (`positions`: every frame's `world_positions`, when already
    computed)."""
    if positions is None:
        step = max(1, bvh.frame_count // RIG_FRAMES)
        positions = world_positions(replace(bvh, values=bvh.values[::step]))
    else:
        positions = positions[:: max(1, len(positions) // RIG_FRAMES)]
    ends = list(bvh.end_sites)
    parents = np.concatenate([bvh.parents, np.array(ends, dtype=bvh.parents.dtype)])
    offsets = np.concatenate([bvh.offsets.reshape(-1, 3)] + [bvh.end_sites[j].reshape(1, 3) for j in ends])
    return Rig(bvh.point_names, parents, offsets, positions)


def rest_positions(bvh: BvhMotion) -> np.ndarray:
    """World positions of every joint and end site in the rest pose: zero rotations, and position channels (which
    replace offsets) holding the offsets."""
    values, column = np.zeros((1, bvh.values.shape[1])), 0
    for joint, channels in enumerate(bvh.channels):
        for channel in channels:
            if channel.endswith("position"):
                values[0, column] = bvh.offsets[joint]["XYZ".index(channel[0])]
            column += 1
    return world_positions(replace(bvh, values=values))[0]


def _read_text(path: Path) -> str:
    try:
        with open(path, "rb") as handle:
            raw = handle.read(MAX_TEXT_BYTES + 1)
    except OSError as error:
        raise InputError(path, f"cannot read: {error.strerror or error}") from None
    if raw[:2] == b"\x1f\x8b":
        raw = _gunzip(path, raw)
    if len(raw) > MAX_TEXT_BYTES:
        raise InputError(path, f"larger than {MAX_TEXT_BYTES >> 20} MiB of BVH text")
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        return raw.decode("latin-1")


def _gunzip(path: Path, raw: bytes) -> bytes:
    """Decompress gzip data (every member), refusing output beyond MAX_TEXT_BYTES rather than allocating for it."""
    out, data = [], raw
    total = 0
    while data:
        stream = zlib.decompressobj(16 + zlib.MAX_WBITS)
        try:
            while data:
                chunk = stream.decompress(data, 1 << 20)
                total += len(chunk)
                if total > MAX_TEXT_BYTES:
                    raise InputError(path, f"decompresses to more than {MAX_TEXT_BYTES >> 20} MiB")
                out.append(chunk)
                data = stream.unconsumed_tail
                if stream.eof:
                    break
        except zlib.error as error:
            raise InputError(path, f"corrupt gzip data ({error})") from None
        if not stream.eof:
            raise InputError(path, "corrupt gzip data (cut short)")
        data = stream.unused_data.lstrip(b"\0")
    return b"".join(out)


def _nesting_depth(hierarchy: str) -> int:
    depth = deepest = 0
    for brace in re.findall(r"[{}]", hierarchy):
        depth += 1 if brace == "{" else -1
        deepest = max(deepest, depth)
    return deepest


def _split_header(path: Path, text: str) -> tuple[str, int, float, int]:
    """Check the overall structure and return (hierarchy text, frame count, frame time, where the frame lines start
    in `text`): an offset rather than a copy of the motion text, which may be hundreds of MB."""
    if not text.lstrip().startswith("HIERARCHY"):
        raise InputError(path, "not a BVH file (it does not start with HIERARCHY)")
    match = re.search(r"^\s*MOTION\s*$", text, flags=re.MULTILINE)
    if match is None:
        raise InputError(path, "truncated or malformed BVH: no MOTION section after the hierarchy")
    hierarchy = text[: match.start()]
    opened, closed = hierarchy.count("{"), hierarchy.count("}")
    if opened != closed or opened == 0:
        raise InputError(path, f"malformed BVH hierarchy: {opened} '{{' but {closed} '}}'")
    joints = len(re.findall(r"^\s*(?:ROOT|JOINT)\b", hierarchy, flags=re.MULTILINE))
    if joints > MAX_JOINTS:
        raise InputError(path, f"{joints} joints: more than the {MAX_JOINTS} any rig here is expected to have")
    depth = _nesting_depth(hierarchy)
    if depth > MAX_DEPTH:
        raise InputError(path, f"the hierarchy nests {depth} levels deep (at most {MAX_DEPTH})")
    frames = _FRAMES_LINES.match(text, match.end())
    if frames is None:
        raise InputError(path, "malformed BVH: MOTION must be followed by 'Frames: N' and 'Frame Time: T'")
    try:
        frame_count, frame_time = int(frames.group(1)), float(frames.group(2))
    except ValueError:
        raise InputError(path, f"malformed BVH: bad frame count or frame time {frames.group(0).split()}") from None
    if frame_count < 0:
        raise InputError(path, f"malformed BVH: frame count {frame_count}")
    if not (MIN_FRAME_TIME <= frame_time <= MAX_FRAME_TIME):
        raise InputError(
            path,
            f"Frame Time {frame_time:g} s: expected {MIN_FRAME_TIME:g} to {MAX_FRAME_TIME:g} s "
            "(10,000 to 0.1 frames per second)",
        )
    if (frame_count - 1) * frame_time > MAX_DURATION_S:
        raise InputError(path, f"{frame_count} frames of {frame_time:g} s: longer than {MAX_DURATION_S / 3600:g} hours")
    return hierarchy, frame_count, frame_time, frames.end()


def _parse_hierarchy(path: Path, hierarchy: str):
    """Run bvhio on the checked header alone (it never reaches the motion lines, so it cannot hang on them). bvhio
    reads a path: the header goes to an in-memory file where the system has them (no disk needed), else a temporary
    file."""
    import bvhio

    _check_end_sites(path, hierarchy)
    header = hierarchy + "MOTION\nFrames: 0\nFrame Time: 1\n"
    try:
        with _header_file(header) as name:
            return bvhio.readAsBvh(name, loadKeyFrames=False).Root
    except (SyntaxError, ValueError, IndexError) as error:
        line = error.args[1][3].strip() if len(error.args) > 1 and len(error.args[1]) > 3 else ""
        raise InputError(path, f"malformed BVH hierarchy: {error.args[0]} (at '{line}')") from None
    except OSError as error:
        raise InputError(path, f"cannot read: no room for a copy of its header ({error.strerror or error})") from None


def _check_end_sites(path: Path, hierarchy: str) -> None:
    """An End Site holds one OFFSET and ends its joint: a joint after it inside the same joint, or anything but an
    OFFSET inside it, means a `}` went missing (and another was added further on), which would read the joints that
    follow into the wrong parent with the braces still balanced."""
    tokens = [(match.group(), match.start()) for match in re.finditer(r"\S+", hierarchy)]
    words = [token for token, _ in tokens]
    for index, word in enumerate(words[:-1]):
        if word != "End" or words[index + 1] != "Site":
            continue
        body = words[index + 2 : index + 9]
        if len(body) < 7 or body[0] != "{" or body[1].upper() != "OFFSET" or body[5] != "}" or body[6] != "}":
            line = hierarchy.count("\n", 0, tokens[index][1]) + 1
            raise InputError(
                path,
                f"malformed BVH hierarchy: the End Site at line {line} is not an OFFSET that ends "
                "its joint (a missing '}'?)",
            )


@contextmanager
def _header_file(text: str) -> Iterator[str]:
    if hasattr(os, "memfd_create") and Path("/proc/self/fd").is_dir():
        descriptor = os.memfd_create("momo-bvh-header")
        try:
            os.write(descriptor, text.encode("utf-8"))
            yield f"/proc/self/fd/{descriptor}"
        finally:
            os.close(descriptor)
        return
    with tempfile.TemporaryDirectory(prefix="momo-bvh-") as folder:
        name = Path(folder) / "header.bvh"
        name.write_text(text)
        yield str(name)


def read_bvh(path: str | Path) -> BvhMotion:
    """Read a `.bvh` or `.bvh.gz` file; any problem raises `InputError` naming the file."""
    path = Path(path)
    text = _read_text(path)
    hierarchy, frame_count, frame_time, motion_start = _split_header(path, text)
    root = _parse_hierarchy(path, hierarchy)

    names, parents, offsets, channels, end_sites = [], [], [], [], {}
    stack = [(root, -1)]
    while stack:
        joint, parent = stack.pop()
        index = len(names)
        names.append(joint.Name)
        parents.append(parent)
        offsets.append(tuple(joint.Offset))
        channels.append(tuple(joint.Channels))
        if not joint.Children:
            end_sites[index] = np.array(tuple(joint.EndSite), dtype=np.float64)
        stack.extend((child, index) for child in reversed(joint.Children))
    points = np.concatenate(
        [np.array(offsets, dtype=np.float64).reshape(-1, 3)] + [offset.reshape(1, 3) for offset in end_sites.values()]
    )
    if not (np.isfinite(points).all() and np.abs(points).max(initial=0) <= MAX_VALUE):
        raise InputError(path, f"an OFFSET is not a finite number below {MAX_VALUE:g}")
    duplicates = sorted(name for name, count in Counter(names).items() if count > 1)
    if duplicates:
        raise InputError(path, f"joint names are not unique: {', '.join(duplicates[:5])}")

    values = _motion_values(path, text, motion_start, frame_count, sum(len(c) for c in channels))
    del text  # before the rest of the reading: the text may be as large as the values
    if not (np.all(np.isfinite(values)) and np.abs(values).max(initial=0) <= MAX_VALUE):
        raise InputError(path, f"BVH motion data contain NaN, inf or values beyond {MAX_VALUE:g}")
    return BvhMotion(
        path=path,
        names=tuple(names),
        parents=np.array(parents),
        offsets=np.array(offsets, dtype=np.float64),
        channels=tuple(channels),
        end_sites=end_sites,
        frame_time=frame_time,
        values=values,
    )


def _motion_values(path: Path, text: str, start: int, frame_count: int, width: int) -> np.ndarray:
    """The first `frame_count` frame lines as an array (F, width); every one must hold exactly `width` numbers, so a
    row that lost a value (or a joint whose channels changed) is refused instead of shifting every later channel.
    Read from `start` in blocks of lines parsed by numpy, so memory stays the text and the values (no list of every
    line, no Python float per value)."""
    lines = (match.group() for match in _NON_BLANK_LINE.finditer(text, start))
    values = np.empty((frame_count, width))
    block = 4096
    for first in range(0, frame_count, block):
        rows = list(itertools.islice(lines, min(block, frame_count - first)))
        if len(rows) < min(block, frame_count - first):
            raise InputError(
                path, f"truncated BVH: the header declares {frame_count} frames but the file holds {first + len(rows)}"
            )
        for number, line in enumerate(rows, first + 1):
            count = len(line.split())
            if count != width:
                raise InputError(
                    path, f"frame {number} holds {count} values, but the hierarchy declares {width} channels"
                )
        with warnings.catch_warnings():
            warnings.simplefilter("error", DeprecationWarning)  # numpy warns, then stops, at a token it cannot read
            try:
                numbers = np.fromstring(" ".join(rows), sep=" ") if width else np.empty(0)
            except (ValueError, DeprecationWarning):
                numbers = np.empty(0)
        if numbers.size != len(rows) * width:
            bad = next((token for line in rows for token in line.split() if not _is_number(token)), "?")
            raise InputError(path, f"malformed BVH motion data: {bad[:20]!r} is not a number")
        values[first : first + len(rows)] = numbers.reshape(len(rows), width)
    return values


def _is_number(token: str) -> bool:
    try:
        float(token)
    except ValueError:
        return False
    return True


def local_transforms(bvh: BvhMotion) -> tuple[np.ndarray, np.ndarray]:
    """Per-frame local rotations (F, J, 3, 3) and translations (F, J, 3) from the channels.

    Euler channels compose in the order listed (intrinsic): `Zrotation Xrotation Yrotation` is Rz @ Rx @ Ry.
    Position channels replace the joint's offset (the usual BVH meaning, also for non-root joints).
    """
    frames, joints = bvh.frame_count, len(bvh.names)
    rotations = np.broadcast_to(np.eye(3), (frames, joints, 3, 3)).copy()
    translations = np.broadcast_to(bvh.offsets, (frames, joints, 3)).copy()
    column = 0
    for j, joint_channels in enumerate(bvh.channels):
        order, angles = "", []
        for channel in joint_channels:
            if channel in ROTATION_CHANNELS:
                order += channel[0]
                angles.append(bvh.values[:, column])
            elif channel in _POSITION_CHANNELS:
                translations[:, j, _POSITION_CHANNELS.index(channel)] = bvh.values[:, column]
            else:
                raise InputError(bvh.path, f"unknown channel {channel!r} on joint {bvh.names[j]}")
            column += 1
        if order and frames:
            rotations[:, j] = _compose(order, angles)
    return rotations, translations


def _compose(order: str, angles: list[np.ndarray]) -> np.ndarray:
    """Intrinsic rotations in channel order; an order scipy cannot take in one call (an axis repeated next to
    itself, more than three channels) is composed one channel at a time."""
    if len(order) <= 3 and all(a != b for a, b in zip(order, order[1:])):
        return Rotation.from_euler(order.upper(), np.stack(angles, axis=-1), degrees=True).as_matrix()
    matrix = np.broadcast_to(np.eye(3), (len(angles[0]), 3, 3))
    for axis, angle in zip(order, angles):
        matrix = matrix @ Rotation.from_euler(axis.upper(), angle[:, None], degrees=True).as_matrix()
    return matrix


def world_positions(bvh: BvhMotion) -> np.ndarray:
    """World positions (F, P, 3) of every joint and then every end site (see `point_names`), in file units.

    Long clips are animated in chunks of frames, so the per-joint rotation matrices never all sit in memory."""
    chunk = max(1, _FK_CHUNK // max(1, len(bvh.names)))
    if bvh.frame_count <= chunk:
        return _world_positions(bvh)
    parts = [
        _world_positions(replace(bvh, values=bvh.values[start : start + chunk]))
        for start in range(0, bvh.frame_count, chunk)
    ]
    return np.concatenate(parts)


def _world_positions(bvh: BvhMotion) -> np.ndarray:
    local_rotations, local_translations = local_transforms(bvh)
    frames, joints = bvh.frame_count, len(bvh.names)
    world_rotations = np.empty_like(local_rotations)
    positions = np.empty((frames, joints, 3))
    for j, parent in enumerate(bvh.parents):
        if parent < 0:
            world_rotations[:, j] = local_rotations[:, j]
            positions[:, j] = local_translations[:, j]
        else:
            world_rotations[:, j] = world_rotations[:, parent] @ local_rotations[:, j]
            positions[:, j] = positions[:, parent] + np.einsum(
                "fab,fb->fa", world_rotations[:, parent], local_translations[:, j]
            )
    ends = [positions[:, j] + world_rotations[:, j] @ offset for j, offset in bvh.end_sites.items()]
    return np.concatenate([positions, np.stack(ends, axis=1)], axis=1) if ends else positions
