"""Every command's outputs on the examples, reduced to one digest per file: the record that a refactoring changed no
output (`tests/test_outputs_unchanged.py` compares against `tests/data/output_digests.json`).

A digest is the SHA-256 of the file's bytes, with two exceptions that carry no result: the session's folder and the
checkout's (a sidecar names the bundled model's folder) in a text file are written as `<work>` and `<repo>`, and an HDF5
noise cache is digested by its datasets and attributes without its `created` time (HDF5's own headers hold times too).

    python -m tests.output_digests            # print the digests of this checkout
    python -m tests.output_digests --write    # record them (only when an output is meant to change; say why)
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import sys
import tempfile
from pathlib import Path

import h5py
import numpy as np

REPO = Path(__file__).resolve().parents[1]
RECORD = REPO / "tests" / "data" / "output_digests.json"
FAST = ["--sampling-steps", "10"]  # the model's first 10 of 100 DDIM steps: every code path, a tenth of the time

# (name, arguments, files it writes): run in a folder holding a copy of examples/, with its own noise cache.
COMMANDS: list[tuple[str, list[str], list[str]]] = [
    ("convert", ["convert", "examples/cmu/walk.bvh", "-o", "walk.npy"], ["walk.npy", "walk.json"]),
    ("export", ["export", "walk.npy", "-o", "walk.bvh"], ["walk.bvh"]),
    (
        "export onto a skeleton",
        ["export", "walk.npy", "-o", "walk_giant_rig.bvh", "--skeleton", "examples/bandai/walk_giant.bvh.gz"],
        ["walk_giant_rig.bvh"],
    ),
    ("render", ["render", "walk.npy", "-o", "walk.gif"], ["walk.gif"]),
    ("view", ["view", "walk.npy", "-o", "walk.html"], ["walk.html"]),
    ("info", ["info", "examples/cmu/run.bvh"], []),
    (
        "convert a folder",
        ["convert", "examples/cmu", "-o", "data", "--mirror"],
        [
            "data/new_joint_vecs/walk.npy",
            "data/new_joint_vecs/Mjump.npy",
            "data/new_joints/run.npy",
            "data/texts/walk.txt",
        ],
    ),
    (
        "train",
        [
            "train",
            "data",
            "-o",
            "run",
            "--steps",
            "2",
            "--float32",
            "--batch",
            "2",
            "--seed",
            "0",
            "--max-frames",
            "40",
        ],
        ["run/model/weights.pt", "run/model/model.json", "run/settings.json"],
    ),
    (
        "invert",
        ["invert", "examples/cmu/walk.bvh", "examples/cmu/run.bvh", "-o", "inv", "--rotations", *FAST],
        ["inv/walk.h5", "inv/run.h5"],
    ),
    (
        "generate",
        [
            "generate",
            "--prompt",
            "an elderly person walks forward",
            "--length",
            "2",
            "--seed",
            "3",
            "-o",
            "old.npy",
            "--noise-out",
            "old.h5",
            *FAST,
        ],
        ["old.npy", "old.h5"],
    ),
    (
        "transfer, the main job",
        [
            "transfer",
            "--leader",
            "examples/cmu/walk.bvh",
            "--follower",
            "examples/bandai/walk_giant.bvh.gz",
            "-o",
            "out.npy",
            "--bvh",
            "--gif",
            "--html",
            *FAST,
        ],
        ["out.npy", "out.json", "out.bvh", "out.gif", "out.html"],
    ),
    (
        "transfer from caches and a prompt",
        [
            "transfer",
            "--leader",
            "inv/walk.h5",
            "--follower",
            "prompt:a person walks like a zombie",
            "--follower",
            "inv/run.h5",
            "--rotations",
            "--followers-per-prompt",
            "2",
            "--length",
            "3",
            "-o",
            "outs",
            *FAST,
        ],
        ["outs/00_prompt.npy", "outs/00_prompt.json", "outs/01_run.npy", "outs/01_run.json"],
    ),
    (
        "transfer, the paper's settings",
        [
            "transfer",
            "--leader",
            "examples/cmu/run.bvh",
            "--follower",
            "examples/cmu/walk.bvh",
            "-o",
            "paper.npy",
            "--direction",
            "copy",
            "--no-plant",
            "--smooth",
            "0",
            "--bvh",
            "--lock-by",
            "own",
            *FAST,
        ],
        ["paper.npy", "paper.json", "paper.bvh"],
    ),
    (
        "transfer, steered: a strength and two takes",
        [
            "transfer",
            "--leader",
            "examples/cmu/walk.bvh",
            "--follower",
            "examples/bandai/walk_giant.bvh.gz",
            "-o",
            "steered.npy",
            "--strength",
            "0.5",
            "--takes",
            "2",
            *FAST,
        ],
        ["steered_take1.npy", "steered_take1.json", "steered_take2.npy", "steered_take2.json"],
    ),
    (
        "transfer, a blend",
        [
            "transfer",
            "--leader",
            "examples/cmu/walk.bvh",
            "--follower",
            "examples/bandai/walk_giant.bvh.gz",
            "--follower-weight",
            "0.7",
            "--follower",
            "examples/cmu/run.bvh",
            "--follower-weight",
            "0.3",
            "-o",
            "blend.npy",
            *FAST,
        ],
        ["blend.npy", "blend.json"],
    ),
    (
        "transfer, a manifest",
        ["transfer", "--manifest", "jobs.jsonl", "--batch", "4", *FAST],
        ["m/a.npy", "m/a.json", "m/b.npy", "m/b.json"],
    ),
]

MANIFEST = [
    {"leader": "examples/cmu/walk.bvh", "follower": "examples/cmu/run.bvh", "out": "m/a.npy"},
    {
        "leader": "examples/cmu/walk.bvh",
        "follower": "inv/run.h5",
        "out": "m/b.npy",
        "prompt": "a person runs",
        "leader_trim": "0:60",
    },
]


def digest(path: Path, work: Path) -> str:
    if path.suffix == ".h5":
        return _h5_digest(path)
    data = path.read_bytes()
    if path.suffix in (".json", ".html", ".bvh"):
        data = data.replace(str(work).encode(), b"<work>").replace(str(REPO).encode(), b"<repo>")
    return hashlib.sha256(data).hexdigest()


def _h5_digest(path: Path) -> str:
    sha = hashlib.sha256()
    with h5py.File(path) as h5:

        def visit(name: str, item) -> None:
            sha.update(name.encode())
            for key in sorted(item.attrs):
                if key != "created":
                    sha.update(f"{key}={item.attrs[key]!r}".encode())
            if isinstance(item, h5py.Dataset):
                sha.update(np.ascontiguousarray(item[()]).tobytes())

        visit("/", h5)
        h5.visititems(visit)
    return sha.hexdigest()


def run_commands(work: Path) -> dict[str, dict[str, str]]:
    """Each command's exit status, stdout and written files as digests, run in `work` (emptied first)."""
    from typer.testing import CliRunner

    from momo_tools.cli.main import app

    shutil.copytree(REPO / "examples", work / "examples")
    (work / "jobs.jsonl").write_text("".join(json.dumps(job) + "\n" for job in MANIFEST))
    results: dict[str, dict[str, str]] = {}
    here = Path.cwd()
    os.chdir(work)
    try:
        for name, arguments, files in COMMANDS:
            result = CliRunner().invoke(
                app,
                [*arguments, "--cache", str(work / "cache")] if arguments[0] in ("invert", "transfer") else arguments,
            )
            stdout = result.stdout.replace(str(work), "<work>").replace(str(REPO), "<repo>")
            results[name] = {"exit": str(result.exit_code), "stdout": hashlib.sha256(stdout.encode()).hexdigest()}
            results[name] |= {
                file: digest(work / file, work) if (work / file).is_file() else "missing" for file in files
            }
    finally:
        os.chdir(here)
    return results


def main() -> None:
    with tempfile.TemporaryDirectory() as folder:
        results = run_commands(Path(folder))
    text = json.dumps(results, indent=1) + "\n"
    if "--write" in sys.argv:
        RECORD.write_text(text)
        print(f"wrote {RECORD}")
    else:
        print(text, end="")


if __name__ == "__main__":
    main()
