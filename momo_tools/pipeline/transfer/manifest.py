"""Manifests: many transfers as JSON lines, `{leader, follower, out[, prompt, seed, leader_prompt, ...]}` per line.

Member and output paths are relative to the manifest's folder; every line is checked before any work, and a bad one
is named by its number."""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

from momo_tools.errors import InputError, SettingError
from momo_tools.io.motion_in import LoadOptions, parse_trim
from momo_tools.pipeline.transfer.jobs import PROMPT_PREFIX, MemberSpec, TransferJob, with_takes
from momo_tools.pipeline.transfer.steering import Steering
from momo_tools.transfer.mixing_window import BLOCKS


def read_manifest(
    path: Path,
    frames: int,
    seed: int,
    reading: LoadOptions = LoadOptions(),
    steering: Steering = Steering(),
    takes: int = 1,
) -> list[TransferJob]:
    """The jobs of a manifest (JSON lines); member and output paths are relative to the manifest's folder. A job may
    read its leader's or followers' files its own way (`leader_joint_map`, `follower_up`, ... as the command line's
    options), over `reading`, and be steered its own way (`strength`, `variation`, `takes`, `follower_weight`), over
    `steering` and `takes`."""
    jobs = []
    base = path.parent
    try:
        lines = path.read_text().splitlines()
    except (OSError, UnicodeDecodeError) as error:
        raise InputError(path, f"unreadable ({error})") from None

    def resolve(text: str) -> str:
        return text if text.startswith(PROMPT_PREFIX) or Path(text).is_absolute() else str(base / text)

    for number, line in enumerate(lines, 1):
        if not line.strip():
            continue
        where = f"line {number}"
        try:
            entry = json.loads(line)
        except json.JSONDecodeError as error:
            raise InputError(path, f"{where}: not JSON ({error.msg})") from None
        if not isinstance(entry, dict):
            raise InputError(path, f"{where}: a job is a JSON object {{leader, follower, out}}")
        missing = [key for key in ("leader", "follower", "out") if key not in entry]
        if missing:
            raise InputError(path, f"{where}: no {', '.join(missing)}")
        followers = _strings(entry["follower"], path, where, "follower")
        outs = _strings(entry["out"], path, where, "out")
        leader = _strings(entry["leader"], path, where, "leader")
        if len(leader) != 1:
            raise InputError(path, f"{where}: one leader per job")
        if len(outs) != len(followers) and "follower_weight" not in entry:
            raise InputError(path, f"{where}: {len(followers)} follower(s) but {len(outs)} out path(s)")
        for out in outs:
            if not out.endswith(".npy"):
                raise InputError(path, f"{where}: out {out!r} must end in .npy")
        seed_value = entry.get("seed", seed)
        if isinstance(seed_value, bool) or not isinstance(seed_value, int):
            raise InputError(path, f"{where}: seed must be an integer, not {seed_value!r}")
        prompts = {}
        for key in ("prompt", "leader_prompt", "follower_prompt"):
            value = entry.get(key)
            if value is not None and not (isinstance(value, str) and value.strip()):
                raise InputError(path, f"{where}: {key} must be a non-empty string, not {value!r}")
            prompts[key] = value
        roles = {role: _member_reading(entry, role, reading, path, where, resolve) for role in ("leader", "follower")}
        try:
            job_steering = replace(
                steering,
                **{key: entry[key] for key in ("strength", "variation") if key in entry},
                weights=_weights(entry["follower_weight"]) if "follower_weight" in entry else steering.weights,
                parts=parts_of(entry["parts"]) if "parts" in entry else steering.parts,
                mix=mix_of(entry["mix"]) if "mix" in entry else steering.mix,
            )
            job = TransferJob(
                MemberSpec(
                    resolve(leader[0]), seed_value, frames, prompt=prompts["leader_prompt"], reading=roles["leader"]
                ),
                tuple(
                    MemberSpec(
                        resolve(f), seed_value, frames, prompt=prompts["follower_prompt"], reading=roles["follower"]
                    )
                    for f in followers
                ),
                tuple(Path(resolve(o)) for o in outs),
                prompts["prompt"],
                steering=job_steering,
            )
            jobs += with_takes(job, entry.get("takes", takes), seed_value)
        except SettingError as error:
            raise InputError(path, f"{where}: {error.setting} {error.value!r}: {error.problem}") from None
    if not jobs:
        raise InputError(path, "holds no job (one JSON object per line: {leader, follower, out})")
    return jobs


def _member_reading(
    entry: dict, role: str, reading: LoadOptions, path: Path, where: str, resolve: Callable[[str], str]
) -> LoadOptions | None:
    """A manifest job's reading options for one role's files (`leader_up`, ...), or None where it gives none."""
    given = {
        name: entry[f"{role}_{name}"]
        for name in ("joint_map", "up", "scale", "fps", "trim")
        if entry.get(f"{role}_{name}") is not None
    }
    if not given:
        return None
    try:
        if "joint_map" in given:
            if not isinstance(given["joint_map"], str):
                raise SettingError("joint_map", given["joint_map"], "must be a path")
            given["joint_map"] = Path(resolve(given["joint_map"]))
        if "trim" in given:
            given["trim"] = parse_trim(str(given["trim"]))
        for name in ("scale", "fps"):
            if name in given and (isinstance(given[name], bool) or not isinstance(given[name], (int, float))):
                raise SettingError(name, given[name], "must be a positive number")
        return replace(reading, **given)
    except SettingError as error:
        raise InputError(path, f"{where}: {role}_{error.setting} {error.value!r}: {error.problem}") from None


def _strings(value: object, path: Path, where: str, key: str) -> list[str]:
    values = value if isinstance(value, list) else [value]
    if not values or not all(isinstance(v, str) and v.strip() for v in values):
        raise InputError(path, f"{where}: {key} must be a path or prompt:TEXT (or a list of them), not {value!r}")
    return values


def parts_of(value: object) -> tuple:
    """`--parts` or a manifest's `parts`: names (a list, or one string, either maybe comma-separated), checked by
    `Steering`."""
    names = value if isinstance(value, (list, tuple)) else [value]
    if not all(isinstance(name, str) for name in names):
        return tuple(names)  # Steering names the odd one
    return tuple(part.strip() for name in names for part in name.split(",") if part.strip())


def mix_of(value: object) -> tuple:
    """`--mix` or a manifest's `mix`: block names read as `parts_of` reads parts, each once in `BLOCKS` order (an
    unknown or odd one kept for `Steering` to name)."""
    names = parts_of(value)
    if not all(isinstance(name, str) for name in names):
        return names
    return tuple(sorted(set(names), key=lambda name: (BLOCKS.index(name) if name in BLOCKS else len(BLOCKS), name)))


def _weights(value: object) -> tuple:
    """A manifest's `follower_weight`: one number per follower of the blend (checked by `Steering`)."""
    return tuple(value) if isinstance(value, list) else (value,)
