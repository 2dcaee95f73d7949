"""Find the 22 SMPL joints on any humanoid rig, from its hierarchy first and its names where they help.

The hierarchy says most of it, whatever the joints are called:
- The body's five longest chains end at the two feet, the two hands and the head: the shortest branches (fingers,
  eyes, twist bones, a heel) are cut from their ends until five ends are left, so a hand ends its arm once its
  fingers are gone. The two feet are the pair that branches off apart from the other three; of those, the hands are
  the pair that meets deepest (or, where all three meet at one joint, the two that reach farthest). Two legs, or
  two arms, of unequal length are refused (an eye taken for a missing arm).
- The pelvis is where all five meet, the upper spine (SMPL's spine3) where the hands meet; the spine joints between
  them spread over spine1..3 by their place in the chain, and the neck is the first joint on the way to the head.
- Along a leg the knee is the joint between the two longest consecutive bones (thigh and shin), the hip the joint
  above it, the ankle the one below, and the toe the next point (a toe joint, or the ankle's end site); along an
  arm likewise the elbow, shoulder and wrist, with a collar when there is a joint above the shoulder.
- Joints of zero length (CMU's `LHipJoint`, `LowerBack`) coincide with their parent and are passed over.

Names then do what the hierarchy cannot: they tell left from right (checked against the character's own left,
from its facing direction: toes ahead of ankles, knees bending forward), name the knee or elbow of a chain with
extra segments, the head among its neighbours, and the bones that are no part of the body (twist and roll bones,
IK targets, props, end markers). A rig whose names say nothing is matched by structure alone, its sides from the
motion; what cannot be told is refused in one line.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass
from itertools import combinations

import numpy as np

from momo_tools.errors import InputError
from momo_tools.motion.joint_map import SIDES_SURE, JointMap, facing, median_cosine, side_agreement
from momo_tools.motion.joint_names import (
    ELBOW_WORDS,
    HEAD_WORDS,
    KNEE_WORDS,
    LEFT,
    PELVIS_WORDS,
    RIGHT,
    JointName,
    parse_name,
)
from momo_tools.motion.skeleton import SMPL_JOINTS

END_SUFFIX = "/end"
_ZERO = 1e-3  # a bone shorter than this share of the rig's reach has no length (a helper joint)
_SYMMETRY = 0.25  # two legs, or two arms, differ by less than this share of the longer
_ONE_POINT = 0.05  # collars closer than this share of the torso are one point on the spine, not collars


@dataclass(frozen=True)
class Rig:
    """A skeleton's points (joints, then end sites named `<joint>/end`), their parents and rest offsets, and their
    world positions over some frames of its motion (the side check needs the character in motion: rest poses of
    real rigs need not stand upright)."""

    names: tuple[str, ...]
    parents: np.ndarray  # (P,), -1 for the root
    offsets: np.ndarray  # (P, 3) rest offsets from the parent
    positions: np.ndarray  # (F, P, 3)


@dataclass(frozen=True)
class _Tree:
    """The rig's points as a tree: bone lengths, distance from the root along the bones, rest positions (all
    rotations zero) and parsed names."""

    rig: Rig
    length: np.ndarray
    depth: np.ndarray
    rest: np.ndarray
    parsed: tuple[JointName, ...]
    zero: float

    def ancestors(self, point: int) -> list[int]:
        chain = []
        while point >= 0:
            chain.append(point)
            point = int(self.rig.parents[point])
        return chain  # the point itself first, the root last

    def lca(self, points) -> int:
        points = list(points)
        common = self.ancestors(points[0])
        for point in points[1:]:
            above = set(self.ancestors(point))
            common = [p for p in common if p in above]
        return common[0]

    def path(self, top: int, bottom: int) -> list[int]:
        """The points from below `top` down to `bottom` (inclusive), skipping bones of zero length."""
        chain = self.ancestors(bottom)
        chain = chain[: chain.index(top)][::-1]
        return [p for p in chain if self.length[p] > self.zero]

    def is_end_site(self, point: int) -> bool:
        return self.rig.names[point].endswith(END_SUFFIX)


def _tree(rig: Rig) -> _Tree:
    length = np.linalg.norm(rig.offsets, axis=-1)
    depth, rest = np.zeros(len(rig.names)), np.zeros((len(rig.names), 3))
    for point, parent in enumerate(rig.parents):  # parents come first
        if parent >= 0:
            depth[point] = depth[parent] + length[point]
            rest[point] = rest[parent] + rig.offsets[point]
    parsed = tuple(parse_name(name.removesuffix(END_SUFFIX)) for name in rig.names)
    return _Tree(rig, length, depth, rest, parsed, _ZERO * max(float(depth.max()), 1e-12))


def _body_points(tree: _Tree) -> np.ndarray:
    """Which points belong to the body: not a twist, IK, prop or marker bone whose whole subtree is such bones (a
    twist bone in the middle of a neck, CC's `NeckTwist01`, carries the head and stays), nor what hangs below one,
    nor an end site of zero length."""
    parents = tree.rig.parents
    own = [tree.is_end_site(p) or name.not_body or name.is_marker for p, name in enumerate(tree.parsed)]
    all_extra = list(own)
    for point in range(len(parents) - 1, 0, -1):  # children come after their parents
        parent = parents[point]
        all_extra[parent] = all_extra[parent] and all_extra[point]
    body = np.ones(len(parents), dtype=bool)
    for point, parent in enumerate(parents):
        dropped = (all_extra[point] and not tree.is_end_site(point)) or (
            tree.is_end_site(point) and tree.length[point] <= tree.zero
        )
        body[point] = not dropped and (parent < 0 or body[parent])
    return body


def _five_ends(tree: _Tree, body: np.ndarray) -> tuple[list[int], set[int]]:
    """The ends of the body's five longest chains, and the joints where shorter chains hung: the shortest branch
    (from a chain end up to the joint where it meets another) is cut until five ends are left, so fingers go before
    the hand they hang from, which then ends its arm."""
    parents = tree.rig.parents
    alive = body.copy()
    children = np.zeros(len(parents), dtype=int)
    for point, parent in enumerate(parents):
        if parent >= 0 and alive[point]:
            children[parent] += 1
    leaves = [p for p in range(len(parents)) if alive[p] and children[p] == 0]
    attached: set[int] = set()

    def branch(leaf: int) -> tuple[float, list[int]]:
        """A chain end's branch: its length and points, up to (not including) the joint where it meets another."""
        points = [leaf]
        while parents[points[-1]] >= 0 and children[parents[points[-1]]] == 1:
            points.append(int(parents[points[-1]]))
        top = parents[points[-1]]
        return (tree.depth[leaf] - tree.depth[top] if top >= 0 else np.inf), points

    # Cutting a branch only lengthens its siblings' (they then meet the rest higher up), so a length on the heap is
    # a lower bound: the end popped is cut when its length is still that, and pushed back with its new one if not.
    heap = [(branch(leaf)[0], leaf) for leaf in leaves]
    heapq.heapify(heap)
    left = len(leaves)
    while left > 5 and heap:
        length, leaf = heapq.heappop(heap)
        now, points = branch(leaf)
        if now != length:
            heapq.heappush(heap, (now, leaf))
            continue
        if not np.isfinite(now):
            break
        alive[points] = False
        top = int(parents[points[-1]])
        children[top] -= 1
        attached.add(top)
        left -= 1
    return sorted(p for p in leaves if alive[p]), attached


def _limbs(tree: _Tree, ends: list[int], source) -> tuple[list[int], list[int], int]:
    """(feet, hands, head) among the five chain ends (see the module note)."""
    if len(ends) < 5:
        raise InputError(
            source,
            f"cannot find two legs, two arms and a head in the skeleton: its bones end in {len(ends)} place(s)",
            needs="joint_map",
        )
    for legs in combinations(ends, 2):
        rest = [e for e in ends if e not in legs]
        top = tree.lca(rest)
        if any(top in tree.ancestors(e) for e in legs):
            continue
        pairs = sorted(combinations(rest, 2), key=lambda pair: -tree.depth[tree.lca(pair)])
        deepest = [tree.depth[tree.lca(pair)] for pair in pairs]
        if deepest[0] > deepest[1]:
            hands = list(pairs[0])
        else:  # all three meet at one joint: the head reaches least far
            hands = sorted(rest, key=lambda e: -tree.depth[e])[:2]
        head = next(e for e in rest if e not in hands)
        return list(legs), hands, head
    raise InputError(
        source,
        "cannot tell the legs from the arms: no two chain ends branch off apart from the other "
        "three (legs, then a spine that carries the arms and the head)",
        needs="joint_map",
    )


def _pelvis(tree: _Tree, meeting: int) -> int:
    """The pelvis: where the five chains meet, or the joint above named pelvis or hips when the legs hang from the
    first spine joint (3ds Max Biped's thighs hang from `Bip01 Spine`, below it `Bip01 Pelvis`)."""
    pelvis = meeting
    while tree.rig.parents[pelvis] >= 0:
        above = tree.parsed[int(tree.rig.parents[pelvis])]
        if above.side is not None or not above.says(PELVIS_WORDS):
            break
        pelvis = int(tree.rig.parents[pelvis])
    return pelvis


def _limb_chain(tree: _Tree, top: int, end: int) -> list[int]:
    """The points of a limb from below `top` to its end, without twist, roll or other extra bones."""
    return [p for p in tree.path(top, end) if not tree.parsed[p].not_body]


def _middle_joint(tree: _Tree, chain: list[int], words, bare: tuple[str, ...] | None, source, limb: str) -> int:
    """The index in `chain` of the knee or elbow: the one joint named so, else the joint between the two longest
    consecutive bones (thigh and shin, upper arm and forearm)."""
    if len(chain) < 3:
        raise InputError(
            source,
            f"cannot find the joints of a {limb}: its chain has {len(chain)} point(s) of length",
            needs="joint_map",
        )
    named = [
        k for k, p in enumerate(chain[:-1]) if 0 < k and (tree.parsed[p].says(words) or tree.parsed[p].words == bare)
    ]
    if len(named) == 1:
        return named[0]
    bones = [np.linalg.norm(tree.rest[chain[k]] - tree.rest[chain[k - 1]]) for k in range(1, len(chain))]
    return 1 + int(np.argmax([bones[k - 1] + bones[k] for k in range(1, len(bones))]))


def _head(tree: _Tree, top: int, end: int, attached: set[int]) -> int:
    """The head joint on the way from `top` to the head's chain end: the last joint named head, else the last
    joint where shorter chains hung (eyes, a jaw), else the end's own joint (or the one a face joint hangs from)."""
    chain = tree.path(top, end)
    named = [
        p for p in chain if tree.parsed[p].says(HEAD_WORDS) and not tree.parsed[p].is_marker and not tree.is_end_site(p)
    ]
    if named:
        return named[-1]
    branching = [p for p in chain if p in attached]
    if branching:
        return branching[-1]
    head = end
    while head != top and (tree.is_end_site(head) or tree.parsed[head].is_face or tree.parsed[head].is_marker):
        head = int(tree.rig.parents[head])
    return head


def _spine(tree: _Tree, pelvis: int, upper: int, one_point_collars: bool) -> tuple[dict, set[str]]:
    """spine1..3 from the spine joints between the pelvis and where the arms branch (twist bones passed over, see
    the module note); collars that are one point on the spine put spine3 there when the spine has only one joint of
    its own."""
    names = tree.rig.names
    joints = [names[p] for p in tree.path(pelvis, upper) if not tree.parsed[p].not_body] if upper != pelvis else []
    if one_point_collars and len(joints) <= 1:
        return {"spine1": joints[0] if joints else None, "spine2": None, "spine3": None}, {"spine3"}
    n = len(joints)
    if n == 0:
        return {"spine1": None, "spine2": None, "spine3": None}, set()
    if n == 1:
        return {"spine1": None, "spine2": None, "spine3": joints[0]}, set()
    if n == 2:
        return {"spine1": joints[0], "spine2": list(joints), "spine3": joints[1]}, set()
    middle = joints[n // 2] if n % 2 else [joints[n // 2 - 1], joints[n // 2]]
    return {"spine1": joints[0], "spine2": middle, "spine3": joints[-1]}, set()


def _found(joint: int | None) -> int:
    """A limb joint that every matched limb has (only a foot or a collar may be missing)."""
    assert joint is not None
    return joint


def _leg(tree: _Tree, pelvis: int, foot: int, source) -> dict[str, int | None]:
    chain = _limb_chain(tree, pelvis, foot)
    knee = _middle_joint(tree, chain, KNEE_WORDS, ("leg",), source, "leg")
    return {
        "hip": chain[knee - 1],
        "knee": chain[knee],
        "ankle": chain[knee + 1],
        "foot": chain[knee + 2] if knee + 2 < len(chain) else None,
    }


def _arm(tree: _Tree, upper: int, hand: int, source) -> dict[str, int | None]:
    chain = _limb_chain(tree, upper, hand)
    elbow = _middle_joint(tree, chain, ELBOW_WORDS, None, source, "arm")
    return {
        "collar": chain[elbow - 2] if elbow >= 2 else None,
        "shoulder": chain[elbow - 1],
        "elbow": chain[elbow],
        "wrist": chain[elbow + 1],
    }


def _side_of(tree: _Tree, limb: dict[str, int | None]) -> str | None:
    sides = {tree.parsed[p].side for p in limb.values() if p is not None} - {None}
    return sides.pop() if len(sides) == 1 else None


def _facing_agreement(tree: _Tree, pelvis: int, upper: int, legs: list[dict]) -> float:
    """How far the first leg's hip lies to the character's left, over the motion (`side_agreement`)."""
    at = tree.rig.positions
    smpl = np.zeros((len(at), len(SMPL_JOINTS), 3))
    for side, leg in zip(("left", "right"), legs):
        for part, point in leg.items():
            if point is not None:
                smpl[:, SMPL_JOINTS.index(f"{side}_{part}")] = at[:, point]
    forward = facing(smpl, toes=all(leg["foot"] is not None for leg in legs))
    hips = at[:, legs[0]["hip"]] - at[:, legs[1]["hip"]]
    return side_agreement(hips, at[:, upper] - at[:, pelvis], forward)


def _put_left_first(tree: _Tree, limbs: list[dict], geometry: float, what: str, source) -> bool:
    """Order a pair of limbs left first (in place): by their names where both say a side (refused where the motion
    clearly says the other), else by `geometry` (the cosine between the first's offset from the second and the
    character's left). True where the names decided."""
    named = [_side_of(tree, limb) for limb in limbs]
    sure = abs(geometry) >= SIDES_SURE
    if sorted(map(str, named)) == [LEFT, RIGHT]:
        if sure and (geometry > 0) != (named[0] == LEFT):
            raise InputError(
                source,
                f"the joint names put the left {what} on the character's right (left and right "
                "swapped, or a mirrored rig): refused rather than converted mirrored",
                needs="joint_map",
            )
        if named[0] != LEFT:
            limbs.reverse()
        return True
    if not sure:
        raise InputError(
            source,
            f"cannot tell the left {what} from the right: the names do not say and the motion "
            "does not show which way the character faces",
            needs="joint_map",
        )
    if geometry < 0:
        limbs.reverse()
    return False


def _order_sides(tree: _Tree, pelvis: int, upper: int, legs: list[dict], arms: list[dict], source) -> str:
    """Put the left leg and arm first (in place); says how the sides were told."""
    at = tree.rig.positions
    geometry = _facing_agreement(tree, pelvis, upper, legs)
    by_names = _put_left_first(tree, legs, geometry, "leg", source)
    hips = at[:, legs[0]["hip"]] - at[:, legs[1]["hip"]]
    _put_left_first(
        tree, arms, median_cosine(at[:, arms[0]["shoulder"]] - at[:, arms[1]["shoulder"]], hips), "arm", source
    )
    if not by_names:
        return "by hierarchy alone (sides from the motion: toes ahead, knees forward)"
    return "by names and hierarchy" + (" (sides checked against the motion)" if abs(geometry) >= SIDES_SURE else "")


def match_rig(rig: Rig, source) -> JointMap:
    """The joint map of a humanoid rig (see the module note); `source` names the file in errors."""
    tree = _tree(rig)
    body = _body_points(tree)
    ends, attached = _five_ends(tree, body)
    feet, hands, head_end = _limbs(tree, ends, source)
    pelvis = _pelvis(tree, tree.lca(ends))
    upper = tree.lca(hands)
    for limbs, top, what in ((feet, pelvis, "legs"), (hands, upper, "arms")):
        lengths = [tree.depth[end] - tree.depth[top] for end in limbs]
        if min(lengths) < (1 - _SYMMETRY) * max(lengths):
            raise InputError(
                source,
                f"cannot find two {what} of one length in the skeleton (its likeliest pair "
                f"measures {min(lengths):.3g} and {max(lengths):.3g} file units)",
                needs="joint_map",
            )
    legs = [_leg(tree, pelvis, foot, source) for foot in feet]
    arms = [_arm(tree, upper, hand, source) for hand in hands]
    how = _order_sides(tree, pelvis, upper, legs, arms, source)

    names = rig.names
    head = _head(tree, upper, head_end, attached)
    neck_chain = tree.path(upper, head)
    neck = neck_chain[0] if len(neck_chain) > 1 else None
    collars = [arm["collar"] for arm in arms]
    one_point = None not in collars and bool(
        np.linalg.norm(tree.rest[collars[0]] - tree.rest[collars[1]])
        < _ONE_POINT * max(float(np.linalg.norm(tree.rest[head] - tree.rest[pelvis])), 1e-12)
    )
    joints, derived = _spine(tree, pelvis, upper, one_point)
    if one_point and "spine3" not in derived:
        collars = [None, None]  # a spine of its own: the collars between it and the shoulders
    joints |= {"pelvis": names[pelvis], "neck": names[neck] if neck is not None else None, "head": names[head]}
    for side, leg, arm, collar in zip(("left", "right"), legs, arms, collars):
        joints |= {
            f"{side}_hip": names[_found(leg["hip"])],
            f"{side}_knee": names[_found(leg["knee"])],
            f"{side}_ankle": names[_found(leg["ankle"])],
            f"{side}_foot": names[leg["foot"]] if leg["foot"] is not None else None,
            f"{side}_collar": names[collar] if collar is not None else None,
            f"{side}_shoulder": names[_found(arm["shoulder"])],
            f"{side}_elbow": names[_found(arm["elbow"])],
            f"{side}_wrist": names[_found(arm["wrist"])],
        }
    derived |= {smpl for smpl in ("left_foot", "right_foot", "neck") if joints[smpl] is None}
    return JointMap(f"matched {how}", {smpl: joints[smpl] for smpl in SMPL_JOINTS}, frozenset(derived))
