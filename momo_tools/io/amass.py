"""AMASS / SMPL `.npz` motions -> SMPL-22 joints, through smplx (the optional extra `smpl`) and a body model.

Body models cannot be shipped (their licences forbid it): the user points `--body-models DIR` at a folder holding
either AMASS's layout (`[smplh/]{neutral,male,female}/model.npz`) or smplx's own names
(`[smplh/]SMPLH_MALE.pkl`, `smpl/SMPL_NEUTRAL.pkl`, `smplx/SMPLX_FEMALE.npz`, ...).
"""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np

from momo_tools.errors import InputError
from momo_tools.io.arrays import load_npz

# The published axis change: (x, y, z)_AMASS -> (-x, z, y). HumanML3D applies a y/z swap (a reflection) and later
# negates x; together they make this proper rotation (det +1), never a mirror.
AMASS_TO_Y_UP = np.array([[-1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]])
_MODEL_SOURCES = {
    "smpl": "https://smpl.is.tue.mpg.de",
    "smplh": "https://mano.is.tue.mpg.de (extended SMPL+H) or AMASS's body-model download",
    "smplx": "https://smpl-x.is.tue.mpg.de",
}


MAX_FPS = 10000.0


def _field(data, path: Path, *names: str):
    for name in names:
        if name in data:
            return data[name]
    raise InputError(path, f"not an AMASS motion: no {' or '.join(names)} array")


def _numbers(value, path: Path, name: str) -> np.ndarray:
    if value.dtype.kind not in "biuf":
        raise InputError(path, f"{name} holds {value.dtype} values, not numbers")
    return np.asarray(value, dtype=np.float64)


def _text(value) -> str:
    value = np.asarray(value).item() if np.ndim(value) == 0 else value
    return value.decode() if isinstance(value, bytes) else str(value)


def read_amass(path: Path) -> dict:
    """The arrays of an AMASS file: poses (T, D), trans (T, 3), betas, gender, fps, model type."""
    data = load_npz(path)
    poses = _numbers(_field(data, path, "poses"), path, "poses")
    trans = _numbers(_field(data, path, "trans"), path, "trans")
    rate = _numbers(_field(data, path, "mocap_framerate", "mocap_frame_rate"), path, "the frame rate")
    if rate.size != 1:
        raise InputError(path, f"the frame rate is an array of shape {rate.shape}, not one number")
    fps = float(rate.reshape(()))  # both spellings exist
    if not (np.isfinite(fps) and 1.0 <= fps <= MAX_FPS):
        raise InputError(path, f"frame rate {fps:g}: expected 1 to {MAX_FPS:g} frames per second")
    if poses.ndim != 2 or trans.shape != (len(poses), 3):
        raise InputError(path, f"poses {poses.shape} and trans {trans.shape} do not describe the same frames")
    if not (np.isfinite(poses).all() and np.isfinite(trans).all()):
        raise InputError(path, "poses or trans hold NaN or inf")
    surface = _text(data["surface_model_type"]).lower() if "surface_model_type" in data else ""
    kinds = {72: "smpl", 156: "smplh", 165: "smplx"}
    kind = "smplx" if surface.startswith("smplx") else kinds.get(poses.shape[1])
    if kind is None:
        raise InputError(path, f"poses of width {poses.shape[1]}: expected 72 (SMPL), 156 (SMPL-H) or 165 (SMPL-X)")
    gender = _text(data["gender"]).lower() if "gender" in data else "neutral"
    if gender not in ("neutral", "male", "female"):
        raise InputError(path, f"gender {gender[:40]!r}: expected neutral, male or female")
    betas = _numbers(data["betas"], path, "betas").reshape(-1) if "betas" in data else np.zeros(10)
    if not np.isfinite(betas).all():
        raise InputError(path, "betas hold NaN or inf")
    return {"poses": poses, "trans": trans, "fps": fps, "kind": kind, "gender": gender, "betas": betas}


def find_body_model(folder: Path | None, kind: str, gender: str, source: Path) -> Path:
    """The body-model file for this model type and gender, in AMASS's or smplx's layout."""
    need = f"the {kind.upper()} {gender} body model"
    if folder is None:
        raise InputError(source, f"needs {need} (from {_MODEL_SOURCES[kind]})", needs="body_models")
    stem = f"{kind.upper()}_{gender.upper()}"
    candidates = []
    for base in (folder / kind, folder):
        candidates += [base / gender / "model.npz", base / f"{stem}.npz", base / f"{stem}.pkl"]
    for candidate in candidates:
        if candidate.is_file():
            return candidate
    raise InputError(
        source,
        f"needs {need}, not found in {folder}: expected {candidates[0]} or {candidates[2]} "
        f"(from {_MODEL_SOURCES[kind]})",
    )


def _load_model_data(path: Path, trust_pickle: bool) -> dict:
    """A body model's arrays. A `.pkl`, and an `.npz` with pickled (object) entries, run code when loaded: only with
    `trust_pickle`, the user's explicit word that the file is trusted."""
    if path.suffix == ".pkl":
        if not trust_pickle:
            raise InputError(
                path,
                "is a pickle, which runs code when loaded (the .npz body models of AMASS's download are not)",
                needs="trust_pickle",
            )
        with open(path, "rb") as handle:
            return dict(pickle.load(handle, encoding="latin1"))
    if trust_pickle:
        with np.load(path, allow_pickle=True) as data:
            return {key: data[key] for key in data.files}
    try:
        return load_npz(path)
    except InputError as error:
        if "object data" not in str(error):
            raise
        raise InputError(
            path,
            "holds pickled (object) entries, which run code when loaded (re-saved with plain "
            "arrays it would not: np.savez(out, **{k: np.asarray(v.todense() if hasattr(v, "
            "'todense') else v) for k, v in data.items()}))",
            needs="trust_pickle",
        ) from None


def body_joints(motion: dict, model_path: Path, trust_pickle: bool = False) -> np.ndarray:
    """The first 22 joints (T, 22, 3) of the posed body in AMASS coordinates (Z up), translation included."""
    import smplx
    import torch
    from smplx.utils import Struct

    data = _load_model_data(model_path, trust_pickle)
    for side in ("l", "r"):  # SMPL-H files without the MANO PCA basis: unused here (full hand poses), but required
        data.setdefault(f"hands_components{side}", np.eye(45))
        data.setdefault(f"hands_mean{side}", np.zeros(45))
    num_betas = min(len(motion["betas"]), np.asarray(data["shapedirs"]).shape[-1])
    frames = len(motion["poses"])
    common = dict(data_struct=Struct(**data), batch_size=frames, num_betas=num_betas, gender=motion["gender"])
    poses = torch.as_tensor(motion["poses"], dtype=torch.float64)
    kind = motion["kind"]
    if kind == "smpl":
        model = smplx.SMPL(model_path=str(model_path), dtype=torch.float64, **common)
        pose_args = {"body_pose": poses[:, 3:72]}
    elif kind == "smplh":
        model = smplx.SMPLH(
            model_path=str(model_path), use_pca=False, flat_hand_mean=True, dtype=torch.float64, **common
        )
        pose_args = {
            "body_pose": poses[:, 3:66],
            "left_hand_pose": poses[:, 66:111],
            "right_hand_pose": poses[:, 111:156],
        }
    else:
        model = smplx.SMPLX(
            model_path=str(model_path), use_pca=False, flat_hand_mean=True, dtype=torch.float64, **common
        )
        pose_args = {
            "body_pose": poses[:, 3:66],
            "jaw_pose": poses[:, 66:69],
            "leye_pose": poses[:, 69:72],
            "reye_pose": poses[:, 72:75],
            "left_hand_pose": poses[:, 75:120],
            "right_hand_pose": poses[:, 120:165],
        }
    betas = torch.as_tensor(motion["betas"][:num_betas], dtype=torch.float64).expand(frames, -1)
    with torch.no_grad():
        output = model(
            betas=betas,
            global_orient=poses[:, :3],
            transl=torch.as_tensor(motion["trans"], dtype=torch.float64),
            **pose_args,
        )
    return output.joints[:, :22].numpy()


def amass_joints(path: Path, body_models: Path | None, trust_pickle: bool = False) -> tuple[np.ndarray, float, str]:
    """SMPL-22 joints (T, 22, 3) of an AMASS file in metres and HumanML3D's axes, its frame rate, and a note."""
    try:
        import smplx  # noqa: F401
    except ImportError:
        raise InputError(path, "AMASS/SMPL input needs the optional extra: pip install 'momo-tools[smpl]'") from None
    motion = read_amass(path)
    if len(motion["poses"]) == 0:
        raise InputError(path, "the motion holds no frames")
    model_path = find_body_model(body_models, motion["kind"], motion["gender"], path)
    joints = body_joints(motion, model_path, trust_pickle) @ AMASS_TO_Y_UP.T
    note = f"{motion['kind'].upper()} {motion['gender']} ({model_path.name}), {len(joints)} frames"
    return joints, motion["fps"], note
