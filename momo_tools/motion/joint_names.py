"""What a rig's joint names say, in any of the naming conventions animators meet.

A name is split into words: a namespace (`mixamorig:`, `Armature|`) and rig prefixes (`DEF-`, `Bip01`, `J_Bip_`,
`CC_Base_`, `Skeleton_`) dropped, camel case and separators split, the side taken from its markers (`Left`, `_l`,
`.L`, `L_`, a leading `l` glued to a body part as in `lFemur`). The words are then looked up in a small vocabulary:
only what the matcher (`rig_match.py`) cannot learn from the hierarchy is asked of the names: a joint's side, the
knee and the elbow where a chain has extra segments, the head among its neighbours, and which joints are not part of
the body (twist and roll bones, inverse-kinematics targets, props, markers at a chain's end).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

LEFT, RIGHT = "left", "right"
_SIDE_WORDS = {"l": LEFT, "left": LEFT, "lf": LEFT, "lft": LEFT, "r": RIGHT, "right": RIGHT, "rt": RIGHT, "rgt": RIGHT}
_CENTRE_WORDS = {"c", "center", "centre"}
# Words that name a rig or its tool rather than a body part.
_PREFIX_WORDS = {
    "def",
    "org",
    "mch",
    "bip",
    "bip01",
    "bip001",
    "biped",
    "j",
    "jnt",
    "skeleton",
    "skel",
    "cc",
    "base",
    "mixamorig",
    "valvebiped",
    "bone",
    "bn",
    "b",
    "sk",
    "rig",
    "armature",
    "char",
    "character",
}
# A body part glued to a side letter: `lFemur`, `rhand`, `lhipjoint`.
_GLUED_PARTS = (
    "hip",
    "femur",
    "thigh",
    "upleg",
    "leg",
    "knee",
    "tibia",
    "shin",
    "calf",
    "foot",
    "ankle",
    "toe",
    "ball",
    "clavicle",
    "collar",
    "shoulder",
    "shldr",
    "humerus",
    "arm",
    "elbow",
    "radius",
    "forearm",
    "wrist",
    "hand",
    "finger",
    "thumb",
    "index",
    "middle",
    "ring",
    "pinky",
    "eye",
    "buttock",
    "heel",
)
# A vertebra: Xsens MVN's L5, L3, T12, T8, C7 (and S1): spine joints, not a side.
_VERTEBRA = re.compile(r"^[lLtTcCsS]\d{1,2}$")

KNEE_WORDS = (("knee",), ("shin",), ("calf",), ("tibia",), ("crus",), ("lower", "leg"), ("low", "leg"), ("lo", "leg"))
ELBOW_WORDS = (("elbow",), ("fore", "arm"), ("lower", "arm"), ("low", "arm"), ("lo", "arm"), ("radius",), ("ulna",))
HEAD_WORDS = (("head",), ("skull",))
PELVIS_WORDS = (("pelvis",), ("hips",), ("hip",))
# Bones that are no part of the body's chains: what rides on a bone (twist, roll, helpers), what drives it (IK
# targets, poles, controls) and what it carries (props, cameras, sockets).
_NOT_BODY_WORDS = {
    "twist",
    "roll",
    "share",
    "helper",
    "corrective",
    "fix",
    "ik",
    "pole",
    "target",
    "ctrl",
    "control",
    "prop",
    "weapon",
    "gun",
    "camera",
    "cam",
    "attach",
    "socket",
    "locator",
    "dummy",
    "null",
    "offset",
    "jiggle",
    "breast",
    "hair",
    "tail",
    "cloth",
    "skirt",
    "cape",
}
# Joints of the face, which hang from the head.
_FACE_WORDS = {
    "jaw",
    "eye",
    "eyes",
    "tongue",
    "teeth",
    "brow",
    "lid",
    "lip",
    "cheek",
    "nose",
    "ear",
    "chin",
    "mouth",
    "face",
    "facial",
}
# Joints that only mark where a chain ends (Mixamo's `HeadTop_End`, `LeftToe_End`; `Nub`, `Tip`).
_MARKER_WORDS = {"end", "nub", "tip", "top", "site", "endsite"}


@dataclass(frozen=True)
class JointName:
    """The words of one joint name: its side (`left`, `right` or None) and its other words, lower case."""

    side: str | None
    words: tuple[str, ...]
    vertebra: bool = False

    def says(self, alternatives: tuple[tuple[str, ...], ...]) -> bool:
        """Whether the name holds every word of one of the alternatives, apart or written as one (`forearm`)."""
        return any(set(words) <= set(self.words) or "".join(words) in self.words for words in alternatives)

    @property
    def is_marker(self) -> bool:
        """Only marks where a chain ends (`HeadTop_End`), so it stands for an end site."""
        return bool(set(self.words) & _MARKER_WORDS)

    @property
    def is_face(self) -> bool:
        return bool(set(self.words) & _FACE_WORDS)

    @property
    def not_body(self) -> bool:
        """A twist or roll bone, an IK target, a prop: no joint of the body's chains."""
        return any(
            word in _NOT_BODY_WORDS
            or any(word.startswith(w) for w in ("twist", "roll"))
            or word.endswith(("twist", "roll"))
            for word in self.words
        )


def _split_words(text: str) -> list[str]:
    text = re.sub(r"([a-z0-9])([A-Z])", r"\1 \2", text)  # camelCase -> camel Case
    text = re.sub(r"([A-Z]+)([A-Z][a-z])", r"\1 \2", text)  # CCBase -> CC Base
    text = re.sub(r"([A-Za-z])(\d)", r"\1 \2", text)  # Spine1 -> Spine 1
    text = re.sub(r"(\d)([A-Za-z])", r"\1 \2", text)
    return [w for w in re.split(r"[\s_\-.|:]+", text) if w]


def _unglue(word: str) -> list[str]:
    """`lfemur` -> [`l`, `femur`]; a word that only starts with l or r (`leg`, `lowerback`, `root`) stays whole."""
    if len(word) > 2 and word[0] in "lr" and word[1:].startswith(_GLUED_PARTS):
        return [word[0], word[1:]]
    return [word]


def parse_name(name: str) -> JointName:
    """The side and words of a joint name (see the module note)."""
    base = re.split(r"[:|]", name.strip())[-1]
    raw = _split_words(base)
    if (
        len(raw) == 1
        and _VERTEBRA.match(base.strip())
        or (len(raw) == 2 and raw[1].isdigit() and _VERTEBRA.match(raw[0] + raw[1]) and len(raw[0]) == 1)
    ):
        return JointName(None, ("vertebra", base.strip().lower()), vertebra=True)
    words: list[str] = []
    for word in raw:
        words += _unglue(word.lower())
    side: str | None = None
    kept: list[str] = []
    for number, word in enumerate(words):
        if word.isdigit() and number and words[number - 1] in _PREFIX_WORDS:
            continue  # Bip01's number
        if word in _SIDE_WORDS and side is None:
            side = _SIDE_WORDS[word]
        elif word in _CENTRE_WORDS or word in _PREFIX_WORDS:
            continue
        elif word.startswith("left") and len(word) > 4:
            side, kept = side or LEFT, kept + [word[4:]]
        elif word.startswith("right") and len(word) > 5:
            side, kept = side or RIGHT, kept + [word[5:]]
        else:
            kept.append(word)
    return JointName(side, tuple(kept))
