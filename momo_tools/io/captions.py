"""Caption sidecars: `<name>.txt` beside a motion, one caption per line (HumanML3D's `caption#tokens#start#end`
lines keep only the caption)."""

from __future__ import annotations

from pathlib import Path

from momo_tools.io.motion_in import motion_name


def sidecar_path(motion: Path) -> Path:
    """`walk.bvh.gz` -> `walk.txt` in the same folder."""
    return motion.parent / f"{motion_name(motion)}.txt"


def read_captions(path: Path) -> tuple[str, ...]:
    """Every caption of a caption file, in order; none when the file is absent."""
    if not path.is_file():
        return ()
    lines = (line.split("#", 1)[0].strip() for line in path.read_text().splitlines())
    return tuple(line for line in lines if line)


def first_caption(motion: Path) -> str | None:
    """The first caption of the sidecar beside a motion file, if it has one."""
    captions = read_captions(sidecar_path(motion))
    return captions[0] if captions else None
