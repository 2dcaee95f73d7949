"""Any supported motion file -> SMPL-22 joints in metres, Y up, at 20 fps, with a report of what was done."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from momo_tools.errors import CodecError, InputError, SettingError
from momo_tools.io.arrays import load_npy
from momo_tools.io.bvh import BvhMotion, bvh_rig, read_bvh, world_positions
from momo_tools.motion.cleanup import leading_glitch_frames
from momo_tools.motion.features import FEATURE_DIM, FPS, Joint
from momo_tools.motion.humanml3d import joints_to_features
from momo_tools.motion.joint_map import JointMap, apply_joint_map, load_joint_map, unresolved_joints
from momo_tools.motion.resample import resample_linear
from momo_tools.motion.rig_match import match_rig
from momo_tools.motion.units import detect_unit

MAX_METRES = 1e5  # farther from the origin than any capture volume: a broken file or a wrong --scale
MIN_ROWS = 2  # feature rows (= 20 fps frames - 1) every command needs: invert and transfer refuse fewer
BVH_SUFFIXES = (".bvh", ".bvh.gz")
JOINTS_SUFFIX = ".npy"
AMASS_SUFFIX = ".npz"


@dataclass(frozen=True)
class LoadOptions:
    """How to read a source file; None means: detect it, or use the file's own value."""

    joint_map: Path | None = None
    scale: float | None = None  # metres per file unit
    up: str | None = None  # y, z, or auto (where the head sits above the pelvis); None: auto for BVH, y for joints
    fps: float | None = None
    trim: tuple[int | None, int | None] | None = None
    body_models: Path | None = None
    trust_pickle: bool = False  # allow .pkl body models (a pickle is code)

    def __post_init__(self) -> None:
        for name in ("scale", "fps"):
            value = getattr(self, name)
            if value is not None and not (np.isfinite(value) and value > 0):
                raise SettingError(name, value, "must be a positive number")
        if self.up not in (None, "y", "z", "auto"):
            raise SettingError("up", self.up, "must be y, z or auto")


@dataclass
class LoadedMotion:
    joints: np.ndarray  # (T, 22, 3) metres, Y up, 20 fps
    notes: list[str] = field(default_factory=list)  # what was detected or done, for the user


def motion_kind(path: Path) -> str:
    name = path.name.lower()
    if name.endswith(BVH_SUFFIXES):
        return "bvh"
    if name.endswith(JOINTS_SUFFIX):
        return "joints"
    if name.endswith(AMASS_SUFFIX):
        return "amass"
    raise InputError(path, "unsupported file type (expected .bvh, .bvh.gz, an AMASS .npz or a joints .npy)")


MEMBER_KINDS = (
    "a noise cache .h5, features .npy (T, 263), a motion file (.bvh, .bvh.gz, AMASS .npz, joints .npy) or prompt:TEXT"
)


def require_file(path: Path) -> None:
    """Refuse a path that is not a regular file, saying whether it is missing."""
    if not path.is_file():
        raise InputError(path, "no such file" if not path.exists() else "not a regular file")


def check_member_file(source: str) -> None:
    """A transfer member that names a file names one that is there, of a kind momo reads (before any model loads)."""
    if source.startswith("prompt:"):
        return
    path = Path(source)
    require_file(path)
    if path.suffix.lower() != ".h5":
        try:
            motion_kind(path)
        except InputError:
            raise InputError(path, f"unsupported member: expected {MEMBER_KINDS}") from None


def parse_trim(text: str) -> tuple[int | None, int | None]:
    """'START:END' in source frames, either side optional, Python slice semantics."""
    start, sep, end = text.partition(":")
    if not sep:
        raise SettingError("trim", text, "takes START:END (source frames)")
    try:
        return (int(start) if start.strip() else None, int(end) if end.strip() else None)
    except ValueError:
        raise SettingError("trim", text, "takes integer frames START:END") from None


def detect_up_axis(joints: np.ndarray) -> str:
    """'y' or 'z': the axis the pelvis-to-head direction mostly follows (median over frames), pointing up."""
    direction = np.median(joints[:, Joint.HEAD] - joints[:, Joint.PELVIS], axis=0)
    axis = int(np.argmax(np.abs(direction)))
    if axis == 0 or direction[axis] <= 0 or abs(direction[axis]) < 0.7 * np.linalg.norm(direction):
        raise ValueError("cannot tell the up axis from the skeleton (the head is not above the pelvis along Y or Z)")
    return "yz"[axis - 1]


def _to_y_up(joints: np.ndarray, up: str) -> np.ndarray:
    if up == "y":
        return joints
    if up == "z":  # a proper rotation (x, y, z) -> (x, z, -y), never a reflection
        return np.stack([joints[..., 0], joints[..., 2], -joints[..., 1]], axis=-1)
    raise SettingError("up", up, "must be y, z or auto")


def _finish(
    path: Path, joints: np.ndarray, fps: float, options: LoadOptions, notes: list[str], drop_glitches: bool = True
) -> LoadedMotion:
    """Shared tail: trim, units, leading glitches (mocap sources only), resampling to 20 fps, checks."""
    source_frames = len(joints)
    up = options.up
    if up == "auto":
        try:
            up = detect_up_axis(joints)
        except ValueError as error:
            raise InputError(path, str(error), needs="up") from None
        notes.append(f"up axis: {up} (detected)")
    joints = _to_y_up(joints, up)
    if options.trim is not None:
        joints = joints[slice(*options.trim)]
        first, last = options.trim
        notes.append(f"kept source frames {first or 0}:{last if last is not None else source_frames}")
        if len(joints) == 0:
            kept = f"{options.trim[0] or ''}:{options.trim[1] if options.trim[1] is not None else ''}"
            raise InputError(path, f"the trim {kept} keeps no frame of {source_frames}")
    if options.scale is not None:
        scale = options.scale
        notes.append(f"scale {scale:g} m per unit (given)")
    else:
        try:
            unit, scale = detect_unit(joints)
        except ValueError as error:
            raise InputError(path, str(error), needs="scale") from None
        notes.append(f"units: {unit} ({scale:g} m per unit, from the leg length)")
    joints = joints * scale
    if drop_glitches and options.trim is None:
        dropped = leading_glitch_frames(joints, fps)
        if dropped:
            joints = joints[dropped:]
            notes.append(f"dropped {dropped} leading frame(s): reference pose or a jump into the clip")
    if len(joints) < 2 or (len(joints) - 1) / fps < MIN_ROWS / FPS - 1e-9:
        raise InputError(
            path,
            f"too short: {len(joints)} frame(s) at {fps:g} fps = {max(len(joints) - 1, 0) / fps:.3f} s; "
            f"a motion needs at least {MIN_ROWS + 1} frames at 20 fps ({MIN_ROWS / FPS:.2f} s)",
        )
    joints = resample_linear(joints, fps, FPS)
    if abs(fps - FPS) > 1e-9:
        notes.append(f"resampled {fps:g} -> 20 fps")
    if not np.all(np.isfinite(joints)) or np.abs(joints).max() > MAX_METRES:
        raise InputError(path, f"the motion holds NaN, inf or positions beyond {MAX_METRES:g} m")
    return LoadedMotion(joints=joints, notes=notes)


def bvh_joint_map(
    bvh: BvhMotion,
    map_file: Path | None,
    notes: list[str],
    positions: np.ndarray | None = None,
    setting: str = "joint_map",
) -> JointMap:
    """The joint map for a BVH file: the user's `map_file` where it fits the rig, else the one `match_rig` finds
    (saying so in `notes`), so one map given for several files never breaks a file it was not written for."""
    given = load_joint_map(map_file) if map_file is not None else None
    missing = unresolved_joints(given, bvh.point_names) if given is not None else []
    if given is not None and not missing:
        return given
    try:
        matched = match_rig(bvh_rig(bvh, positions), bvh.path)
    except InputError as error:
        problem = (
            error.problem
            if given is None
            else (f"joint map {given.name!r} finds no source joint for {', '.join(missing)}, and {error.problem}")
        )
        raise InputError(bvh.path, problem, needs=setting) from None
    if given is not None:
        notes.append(f"joint map {given.name!r} does not fit this rig (no {missing[0]}): matched instead")
    return matched


def load_bvh(path: Path, options: LoadOptions) -> LoadedMotion:
    bvh = read_bvh(path)
    if bvh.frame_count == 0:
        raise InputError(path, "the BVH file holds no frames")
    positions = world_positions(bvh)
    notes: list[str] = []
    joint_map = bvh_joint_map(bvh, options.joint_map, notes, positions)
    joints = apply_joint_map(positions, bvh.point_names, joint_map, path)
    fps = options.fps or bvh.fps
    notes.insert(
        0,
        f"skeleton: {joint_map.name} ({len(bvh.names)} joints), {bvh.frame_count} frames at {fps:g} fps"
        + (" (given)" if options.fps else ""),
    )
    return _finish(path, joints, fps, replace(options, up=options.up or "auto"), notes)


def load_joints_file(path: Path, options: LoadOptions) -> LoadedMotion:
    joints = load_npy(path)
    if joints.ndim != 3 or joints.shape[1:] != (22, 3):
        hint = (
            " (that is a features file, already converted)"
            if joints.ndim == 2 and joints.shape[1] == FEATURE_DIM
            else ""
        )
        raise InputError(path, f"expected joints of shape (T, 22, 3) in SMPL order, got {joints.shape}{hint}")
    if not np.all(np.isfinite(joints)):
        raise InputError(path, "the joints contain NaN or inf")
    fps = options.fps or FPS
    scaled = replace(options, scale=options.scale or 1.0, up=options.up or "y")
    notes = [f"joints: {len(joints)} frames at {fps:g} fps"]
    return _finish(path, joints.astype(np.float64), fps, scaled, notes, drop_glitches=False)


def load_amass_file(path: Path, options: LoadOptions) -> LoadedMotion:
    from momo_tools.io.amass import amass_joints

    joints, file_fps, note = amass_joints(path, options.body_models, options.trust_pickle)
    fps = options.fps or file_fps
    notes = [f"{note} at {fps:g} fps" + (" (given)" if options.fps else "")]
    metres_y_up = replace(options, scale=options.scale or 1.0, up="y")
    return _finish(path, joints, fps, metres_y_up, notes, drop_glitches=False)


def load_motion(path: str | Path, options: LoadOptions | None = None) -> LoadedMotion:
    """Read a BVH, joints .npy or AMASS .npz as SMPL-22 joints (metres, Y up, 20 fps)."""
    path = Path(path)
    options = options or LoadOptions()
    require_file(path)
    kind = motion_kind(path)
    if kind == "bvh":
        return load_bvh(path, options)
    if kind == "joints":
        return load_joints_file(path, options)
    return load_amass_file(path, options)


def motion_name(path: Path) -> str:
    """The file name without its motion suffix (`walk.bvh.gz` -> `walk`)."""
    name = path.name
    for suffix in BVH_SUFFIXES + (AMASS_SUFFIX, JOINTS_SUFFIX):
        if name.lower().endswith(suffix):
            return name[: -len(suffix)]
    return path.stem


def encode_joints(path: Path, joints: np.ndarray) -> np.ndarray:
    """The codec, with its refusals reported against the source file."""
    try:
        return joints_to_features(joints)
    except CodecError as error:
        raise InputError(path, str(error)) from None


def convert_file(path: str | Path, options: LoadOptions | None = None) -> tuple[np.ndarray, list[str]]:
    """Features (T-1, 263) float32 of one motion file, and notes on what was detected or done."""
    motion = load_motion(path, options)
    return encode_joints(Path(path), motion.joints), motion.notes
