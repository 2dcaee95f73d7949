"""Writing BVH files: a hierarchy of offsets and channels, then one line of channel values per frame."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from momo_tools.io.atomic import write_atomically
from momo_tools.io.bvh import ROTATION_CHANNELS, BvhMotion

AXES = {"X": "Xrotation", "Y": "Yrotation", "Z": "Zrotation"}


@dataclass(frozen=True)
class BvhSkeleton:
    names: tuple[str, ...]
    parents: np.ndarray  # parent index, -1 for the root; parents come before their children
    offsets: np.ndarray  # [J, 3] in the parent's frame
    end_sites: dict[int, np.ndarray]  # leaf joint -> End Site offset
    orders: tuple[str, ...]  # per joint, e.g. "ZYX": the channel order, R = R_Z R_Y R_X
    position_channels: tuple[bool, ...] = ()  # joints that also carry X/Y/Z position channels (default: the root)


def skeleton_of(bvh: BvhMotion) -> BvhSkeleton:
    """A read BVH's hierarchy as the writer takes it: its names, offsets and end sites, each joint's rotation order
    (ZYX where it has no rotation channels) and which joints carry position channels."""
    return BvhSkeleton(
        names=bvh.names,
        parents=bvh.parents,
        offsets=bvh.offsets,
        end_sites=bvh.end_sites,
        orders=tuple("".join(c[0] for c in channels if c in ROTATION_CHANNELS) or "ZYX" for channels in bvh.channels),
        position_channels=tuple(any(c.endswith("position") for c in channels) for channels in bvh.channels),
    )


def euler_channels(local: np.ndarray, order: str) -> np.ndarray:
    """Rotation matrices [F, 3, 3] -> angles [F, 3] in degrees for channels in `order` (intrinsic), unwrapped."""
    angles = Rotation.from_matrix(local).as_euler(order.upper(), degrees=False)
    return np.degrees(np.unwrap(angles, axis=0))


def write_bvh(
    path: str | Path, skeleton: BvhSkeleton, translations: np.ndarray, local: np.ndarray, fps: float, decimals: int = 6
) -> None:
    """`translations` [F, J, 3] fill the position channels (the root's world position; another joint's position in
    its parent's frame, which replaces its offset); `local` [F, J, 3, 3] are parent-relative rotations."""
    count = len(skeleton.names)
    with_position = skeleton.position_channels or tuple(p < 0 for p in skeleton.parents)
    children: dict[int, list[int]] = {j: [] for j in range(count)}
    for joint, parent in enumerate(skeleton.parents):
        if parent >= 0:
            children[int(parent)].append(joint)
    lines = ["HIERARCHY"]
    number = f"{{:.{decimals}f}}"

    def vector(v: np.ndarray) -> str:
        return " ".join(number.format(float(x)) for x in v)

    def emit(joint: int, depth: int) -> None:
        pad = "\t" * depth
        kind = "ROOT" if skeleton.parents[joint] < 0 else "JOINT"
        lines.append(f"{pad}{kind} {skeleton.names[joint]}")
        lines.append(f"{pad}{{")
        lines.append(f"{pad}\tOFFSET {vector(skeleton.offsets[joint])}")
        channels = [AXES[a] for a in skeleton.orders[joint]]
        if with_position[joint]:
            channels = ["Xposition", "Yposition", "Zposition"] + channels
        lines.append(f"{pad}\tCHANNELS {len(channels)} {' '.join(channels)}")
        for child in children[joint]:
            emit(child, depth + 1)
        if not children[joint]:
            site = skeleton.end_sites.get(joint, np.zeros(3))
            lines.extend([f"{pad}\tEnd Site", f"{pad}\t{{", f"{pad}\t\tOFFSET {vector(site)}", f"{pad}\t}}"])
        lines.append(f"{pad}}}")

    order: list[int] = []

    def visit(joint: int) -> None:
        order.append(joint)
        for child in children[joint]:
            visit(child)

    for root in (j for j in range(count) if skeleton.parents[j] < 0):
        emit(root, 0)
        visit(root)
    columns = []
    for joint in order:
        if with_position[joint]:
            columns.append(translations[:, joint])
        columns.append(euler_channels(local[:, joint], skeleton.orders[joint]))
    values = np.concatenate(columns, axis=1)
    lines += ["MOTION", f"Frames: {len(values)}", f"Frame Time: {1.0 / fps:.8f}"]
    body = "\n".join(" ".join(number.format(x) for x in row) for row in values.tolist())

    def write(tmp: Path) -> None:
        tmp.write_text("\n".join(lines) + "\n" + body + "\n")

    write_atomically(path, write)
