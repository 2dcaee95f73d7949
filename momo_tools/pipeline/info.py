"""`momo info`: what a file is, as a dictionary a script reads and a few lines a person reads.

Motion files say what `momo convert` would make of them (how the rig was matched and its joint map, or why it could
not be, frames, rate, units, up axis,
dropped and resampled frames); features say their rows, duration and whether their contact channels look like
contacts; noise caches give their provenance and whether it matches the model in use; models their architecture,
size, text encoder and content hash; sidecars what made the file beside them.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from momo_tools.errors import InputError
from momo_tools.io.motion_in import (
    AMASS_SUFFIX,
    BVH_SUFFIXES,
    LoadOptions,
    load_motion,
    require_file,
)
from momo_tools.motion.features import CONTACTS, FPS

# A model's contact channels are not 0/1 but lie near them: within CONTACT_NEAR of 0 or 1 for most values.
CONTACT_NEAR, CONTACTS_NEAR_SHARE = 0.25, 0.9


def describe(path: str | Path, options: LoadOptions | None = None, model=None) -> dict:
    """A JSON-able description of `path`; `model` (a loaded MotionModel) is what noise caches are checked against."""
    path = Path(path)
    if path.is_dir():
        if (path / "model.json").is_file():
            return _model(path)
        raise InputError(path, "a folder that is not a momo model folder (no model.json)")
    require_file(path)
    name = path.name.lower()
    if name.endswith(BVH_SUFFIXES):
        return _bvh(path, options)
    if name.endswith(".npy"):
        return _array(path)
    if name.endswith(AMASS_SUFFIX):
        return _amass(path)
    if name.endswith(".h5"):
        return _cache(path, model)
    if name.endswith(".pt"):
        return _model(path)
    if name.endswith(".json"):
        return _sidecar(path)
    raise InputError(path, "not a file momo knows (.bvh, .bvh.gz, .npy, .npz, .h5, .pt, .json or a model folder)")


def _bvh(path: Path, options: LoadOptions | None) -> dict:
    from momo_tools.io.bvh import read_bvh
    from momo_tools.io.motion_in import bvh_joint_map

    bvh = read_bvh(path)
    description = {
        "kind": "bvh",
        "path": str(path),
        "joints": len(bvh.names),
        "frames": bvh.frame_count,
        "fps": bvh.fps,
        "seconds": round((bvh.frame_count - 1) / bvh.fps, 3),
    }
    options = options or LoadOptions()
    try:
        joint_map = bvh_joint_map(bvh, options.joint_map, [])
    except InputError as error:
        return description | {"rig": None, "converts": False, "problem": error.problem}
    description |= {"rig": joint_map.name, "joint_map": {smpl: target for smpl, target in joint_map.joints.items()}}
    try:
        motion = load_motion(path, options)
    except InputError as error:
        description |= {"converts": False, "problem": error.problem}
        return description
    return description | {"converts": True, "convert": motion.notes, "feature_rows": len(motion.joints) - 1}


def _array(path: Path) -> dict:
    from momo_tools.io.motion_files import features_or_joints

    kind, array = features_or_joints(path)
    description = {
        "kind": kind,
        "path": str(path),
        "rows" if kind == "features" else "frames": len(array),
        "seconds_at_20_fps": round((len(array) if kind == "features" else len(array) - 1) / FPS, 3),
        "finite": bool(np.isfinite(array).all()),
    }
    if kind == "features" and description["finite"] and len(array):
        contacts = array[:, CONTACTS]
        binary = bool(np.isin(contacts, (0.0, 1.0)).all())
        near_binary = float((np.minimum(np.abs(contacts), np.abs(contacts - 1)) < CONTACT_NEAR).mean())
        description |= {
            "root_height_m": [round(float(array[:, 3].min()), 3), round(float(array[:, 3].max()), 3)],
            "value_range": [round(float(array.min()), 3), round(float(array.max()), 3)],
            "contacts_binary": binary,
            "contacts": "0 or 1, measured from the joints (momo convert)"
            if binary
            else "predicted by the model (momo generate, transfer): near 0 or 1, and a foot is down where above 0.5"
            if near_binary >= CONTACTS_NEAR_SHARE
            else "not contact labels (neither 0/1 nor near them)",
            "frames_with_a_foot_down": round(float((contacts > 0.5).any(axis=1).mean()), 3),
        }
        description["contacts_plausible"] = (binary or near_binary >= CONTACTS_NEAR_SHARE) and description[
            "frames_with_a_foot_down"
        ] > 0.2
    return description


def _amass(path: Path) -> dict:
    from momo_tools.io.amass import read_amass

    motion = read_amass(path)
    frames = len(motion["poses"])
    return {
        "kind": "amass",
        "path": str(path),
        "body_model": motion["kind"],
        "gender": motion["gender"],
        "frames": frames,
        "fps": motion["fps"],
        "seconds": round((frames - 1) / motion["fps"], 3),
    }


def _cache(path: Path, model) -> dict:
    import h5py

    from momo_tools.io.noise_cache import read_noise_cache

    record = read_noise_cache(path)
    with h5py.File(path, "r") as h5:
        extra = {key: str(h5.attrs[key]) for key in ("created", "toolkit_version") if key in h5.attrs}
    description = {
        "kind": "noise cache",
        "path": str(path),
        "noise": record.kind,
        "prompt": record.prompt,
        "length": record.length,
        "guidance": record.guidance,
        "steps": record.provenance.steps,
        "model_hash": record.provenance.model_hash,
        "normaliser_hash": record.provenance.normaliser_hash,
        "text_encoder": record.provenance.text_encoder,
        "dtype": record.provenance.dtype,
        "numerics": record.provenance.numerics,
        "source_hash": record.source_hash,
        "bent_copies_deg_per_s": [copy.rate_deg_per_s for copy in record.bent_copies],
        "trajectory": record.trajectory is not None,
    } | extra
    if model is not None:
        description["matches_model"] = (
            record.provenance.model_hash == model.content_hash
            and record.provenance.normaliser_hash == model.normaliser.content_hash
            and record.provenance.steps == model.schedule.step_count
        )
        description["model"] = str(model.source)
    return description


def _model(path: Path) -> dict:
    from momo_tools.model.checkpoint import load_model

    model = load_model(path)
    config = model.denoiser.config
    description = {
        "kind": "model",
        "path": str(path),
        "architecture": config.arch,
        "layers": config.layers,
        "width": config.width,
        "heads": config.heads,
        "prediction": config.prediction,
        "parameters": sum(p.numel() for p in model.denoiser.parameters()),
        "diffusion_steps": model.schedule.step_count,
        "schedule": model.schedule.name,
        "text_encoder": {"tokens": model.text_encoder.tokens, "sentence": model.text_encoder.sentence},
        "content_hash": model.content_hash,
        "normaliser_hash": model.normaliser.content_hash,
    }
    folder = path if path.is_dir() else path.parent
    card = next((c for c in (folder / "MODEL_CARD.md", folder.parent / "MODEL_CARD.md") if c.is_file()), None)
    if path.is_dir():
        training = json.loads((path / "model.json").read_text()).get("training")
        if training:
            description["training"] = training
    description["model_card"] = str(card) if card else None
    return description


def _sidecar(path: Path) -> dict:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as error:
        raise InputError(path, f"not valid JSON ({error})") from None
    if isinstance(data, dict) and {"leader", "follower", "window"} <= set(data):
        return {
            "kind": "transfer sidecar",
            "path": str(path),
            "leader": data["leader"],
            "follower": data["follower"],
            "prompt": data.get("prompt"),
            "guidance": data.get("guidance"),
            "direction": data.get("direction"),
            "planted": data.get("planted"),
            "smooth": data.get("smooth"),
            "frames": data.get("frames"),
            "toolkit_version": data.get("toolkit_version"),
            "model_hash": data.get("model", {}).get("hash"),
        }
    if isinstance(data, dict) and "source_sha256" in data:
        return {
            "kind": "convert provenance",
            "path": str(path),
            "source_sha256": data["source_sha256"],
            "options": data.get("options"),
            "toolkit_version": data.get("toolkit_version"),
            "outputs": sorted(data.get("outputs", {})),
        }
    raise InputError(path, "a JSON file that is neither a transfer sidecar nor a convert provenance record")


def as_lines(description: dict) -> list[str]:
    """The description as `key: value` lines under the path, for a person."""
    lines = [f"{description['path']}: {description['kind']}"]
    for key, value in description.items():
        if key in ("path", "kind"):
            continue
        if isinstance(value, list) and value and all(isinstance(v, str) for v in value):
            value = "; ".join(value)
        elif isinstance(value, dict):
            value = ", ".join(f"{k} {v}" for k, v in value.items())
        lines.append(f"  {key.replace('_', ' ')}: {value}")
    return lines
