"""Rigs made from a real clip for the matcher's tests: the same motion on other joint names, with extra bones, fewer
joints, another scale or frame rate, written as BVH.

Every edit keeps the world positions of the joints that stay: a joint added as a leaf never moves, and a joint taken
out of a chain passes its rotation and offset, frame by frame, to its children (which then carry position channels).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from momo_tools.io.bvh import local_transforms, read_bvh
from momo_tools.io.bvh_write import BvhSkeleton, write_bvh


@dataclass(frozen=True)
class EditableRig:
    names: tuple[str, ...]
    parents: tuple[int, ...]
    offsets: np.ndarray  # [J, 3]
    end_sites: dict[int, np.ndarray]
    rotations: np.ndarray  # [F, J, 3, 3] local
    translations: np.ndarray  # [F, J, 3] local (the offset where a joint has no position channels)
    moving: tuple[bool, ...]  # joints with position channels
    fps: float

    def index(self, name: str) -> int:
        return self.names.index(name)


def read_rig(path: Path) -> EditableRig:
    bvh = read_bvh(path)
    rotations, translations = local_transforms(bvh)
    moving = tuple(any(c.endswith("position") for c in channels) for channels in bvh.channels)
    return EditableRig(
        bvh.names,
        tuple(int(p) for p in bvh.parents),
        bvh.offsets.copy(),
        dict(bvh.end_sites),
        rotations,
        translations,
        moving,
        bvh.fps,
    )


def renamed(rig: EditableRig, names: dict[str, str]) -> EditableRig:
    return replace(rig, names=tuple(names.get(n, n) for n in rig.names))


def with_leaf(rig: EditableRig, parent: str, name: str, offset, end=(0.0, 0.05, 0.0)) -> EditableRig:
    """`name` added under `parent` (or under the last joint added, as `parent`), still in every frame."""
    frames = len(rig.rotations)
    joint = len(rig.names)
    offset = np.asarray(offset, float)
    ends = {j: e for j, e in rig.end_sites.items() if j != rig.index(parent)}
    ends[joint] = np.asarray(end, float)
    return replace(
        rig,
        names=rig.names + (name,),
        parents=rig.parents + (rig.index(parent),),
        offsets=np.concatenate([rig.offsets, offset[None]]),
        end_sites=ends,
        rotations=np.concatenate([rig.rotations, np.broadcast_to(np.eye(3), (frames, 1, 3, 3))], 1),
        translations=np.concatenate([rig.translations, np.broadcast_to(offset, (frames, 1, 3))], 1),
        moving=rig.moving + (False,),
    )


def with_joint_between(rig: EditableRig, child: str, name: str, share: float = 0.5) -> EditableRig:
    """`name` put into the chain above `child`, `share` of the way along its bone, never rotating (a twist bone in
    the chain): `child` keeps its place in every frame. `child` must carry no position channels."""
    joint = rig.index(child)
    assert not rig.moving[joint], "a joint with position channels moves along its bone"
    offset = rig.offsets[joint]
    inserted = with_leaf(rig, rig.names[rig.parents[joint]], name, share * offset)
    middle = len(inserted.names) - 1
    parents = list(inserted.parents)
    parents[joint] = middle
    offsets, translations = inserted.offsets.copy(), inserted.translations.copy()
    offsets[joint] = (1 - share) * offset
    translations[:, joint] = offsets[joint]
    ends = {j: e for j, e in inserted.end_sites.items() if j != middle}  # it has a child now
    return replace(inserted, parents=tuple(parents), offsets=offsets, translations=translations, end_sites=ends)


def with_root(rig: EditableRig, name: str) -> EditableRig:
    """A still root joint at the origin above the current root."""
    frames = len(rig.rotations)
    shift = lambda j: j + 1 if j >= 0 else 0  # noqa: E731
    return replace(
        rig,
        names=(name,) + rig.names,
        parents=(-1,) + tuple(shift(p) for p in rig.parents),
        offsets=np.concatenate([np.zeros((1, 3)), rig.offsets]),
        end_sites={j + 1: e for j, e in rig.end_sites.items()},
        rotations=np.concatenate([np.broadcast_to(np.eye(3), (frames, 1, 3, 3)), rig.rotations], 1),
        translations=np.concatenate([np.zeros((frames, 1, 3)), rig.translations], 1),
        moving=(True,) + rig.moving,
    )


def without(rig: EditableRig, name: str) -> EditableRig:
    """`name` taken out: a leaf's parent ends where it was (an end site); a chain joint's children take on its
    motion."""
    joint = rig.index(name)
    parent = rig.parents[joint]
    rotations, translations = rig.rotations.copy(), rig.translations.copy()
    moving, ends = list(rig.moving), dict(rig.end_sites)
    children = [c for c, p in enumerate(rig.parents) if p == joint]
    for child in children:
        translations[:, child] = translations[:, joint] + np.einsum(
            "fab,fb->fa", rotations[:, joint], translations[:, child]
        )
        rotations[:, child] = rotations[:, joint] @ rotations[:, child]
        moving[child] = True
    if not children and not any(p == parent for c, p in enumerate(rig.parents) if c != joint):
        ends[parent] = rig.offsets[joint]
    keep = [j for j in range(len(rig.names)) if j != joint]
    new = {old: new for new, old in enumerate(keep)}
    parents = tuple(new[parent] if p == joint else (new[p] if p >= 0 else -1) for p in (rig.parents[j] for j in keep))
    return EditableRig(
        tuple(rig.names[j] for j in keep),
        parents,
        rig.offsets[keep],
        {new[j]: e for j, e in ends.items() if j in new},
        rotations[:, keep],
        translations[:, keep],
        tuple(moving[j] for j in keep),
        rig.fps,
    )


def reparented(rig: EditableRig, child: str, parent: str) -> EditableRig:
    """`child`, and what hangs from it, moved under `parent`, in its world place in every frame (it then carries
    position channels)."""
    rotations, positions = _world(rig)
    c, p = rig.index(child), rig.index(parent)
    into_parent = np.swapaxes(rotations[:, p], -1, -2)
    local_rotations, translations = rig.rotations.copy(), rig.translations.copy()
    local_rotations[:, c] = into_parent @ rotations[:, c]
    translations[:, c] = np.einsum("fab,fb->fa", into_parent, positions[:, c] - positions[:, p])
    offsets = rig.offsets.copy()
    offsets[c] = translations[0, c]
    parents = list(rig.parents)
    parents[c] = p
    moving = list(rig.moving)
    moving[c] = True
    return replace(
        rig,
        parents=tuple(parents),
        offsets=offsets,
        rotations=local_rotations,
        translations=translations,
        moving=tuple(moving),
    )


def _world(rig: EditableRig) -> tuple[np.ndarray, np.ndarray]:
    """World rotations [F, J, 3, 3] and positions [F, J, 3] of every joint."""
    rotations, positions = np.empty_like(rig.rotations), np.empty_like(rig.translations)
    for joint in _parents_first(rig):
        parent = rig.parents[joint]
        if parent < 0:
            rotations[:, joint], positions[:, joint] = rig.rotations[:, joint], rig.translations[:, joint]
        else:
            rotations[:, joint] = rotations[:, parent] @ rig.rotations[:, joint]
            positions[:, joint] = positions[:, parent] + np.einsum(
                "fab,fb->fa", rotations[:, parent], rig.translations[:, joint]
            )
    return rotations, positions


def scaled(rig: EditableRig, factor: float) -> EditableRig:
    return replace(
        rig,
        offsets=rig.offsets * factor,
        translations=rig.translations * factor,
        end_sites={j: e * factor for j, e in rig.end_sites.items()},
    )


def write_rig(rig: EditableRig, path: Path, orders: tuple[str, ...] | None = None) -> Path:
    """`rig` as a BVH, each joint's rotation channels in `orders` (by joint, default ZYX everywhere)."""
    order = _parents_first(rig)
    new = {old: new for new, old in enumerate(order)}
    skeleton = BvhSkeleton(
        names=tuple(rig.names[j] for j in order),
        parents=np.array([new[rig.parents[j]] if rig.parents[j] >= 0 else -1 for j in order]),
        offsets=rig.offsets[order],
        end_sites={new[j]: e for j, e in rig.end_sites.items()},
        orders=tuple(orders[j] for j in order) if orders else ("ZYX",) * len(order),
        position_channels=tuple(rig.moving[j] for j in order),
    )
    write_bvh(path, skeleton, rig.translations[:, order], rig.rotations[:, order], rig.fps)
    return path


def _parents_first(rig: EditableRig) -> list[int]:
    order: list[int] = []

    def visit(joint: int) -> None:
        order.append(joint)
        for child, parent in enumerate(rig.parents):
            if parent == joint:
                visit(child)

    for root in (j for j, p in enumerate(rig.parents) if p < 0):
        visit(root)
    return order
