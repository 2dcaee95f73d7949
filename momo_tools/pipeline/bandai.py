"""`momo eval bandai`: a model's figures on held-out Bandai-Namco dataset-1, never used for training or tuning.

- Inversion: clips inverted and re-denoised (guidance 1): mean joint-position error, root-relative and global, cm.
- Generation: prompts of contents seen in training, 4 s each: foot skating ratio, floor penetration and jitter,
  beside the same figures on every real held-out clip.
- Transfer: the held-out pairs (inverted leader and follower, direction copy): leader foot-contact similarity,
  follower rotation and location nearest-neighbour similarity, skating and jitter, beside the paper's baselines:
  nearest neighbour in motion space, its softmax variant, and nearest neighbour in latent space (MoMo with each
  output query taking its best-matching follower value alone).

The report (`report.json`, every figure and setting with the model's and the data's hashes; `report.md`, the tables)
goes into one folder, with the transfer outputs under `outputs/`. A second run reuses the cached inversions and the
outputs whose provenance (model, leader and follower) still matches.
"""

from __future__ import annotations

import hashlib
import json
import logging
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch

from momo_tools import __version__
from momo_tools.diffusion.motions import generate
from momo_tools.errors import InputError
from momo_tools.eval import metrics
from momo_tools.io.atomic import save_npy, save_text
from momo_tools.io.motion_files import MotionFile
from momo_tools.io.motion_in import convert_file
from momo_tools.io.noise_cache import content_hash
from momo_tools.model.motion_model import ASSETS
from momo_tools.motion.features import POSITIONS, ROTATIONS, frames_of
from momo_tools.pipeline.inversion import (
    InversionRequest,
    cached_inversions,
    redenoising_errors_cm,
)
from momo_tools.pipeline.report_figures import pictures_markdown, report_pictures
from momo_tools.pipeline.runtime import Runtime
from momo_tools.pipeline.transfer.jobs import MemberSpec, TransferJob
from momo_tools.pipeline.transfer.run import run_missing
from momo_tools.pipeline.transfer.settings import TransferMethod, TransferSettings
from momo_tools.progress import progress
from momo_tools.train.bandai_captions import captions_for

log = logging.getLogger(__name__)

PAIRS = ASSETS / "eval" / "bandai_heldout_pairs.json"
PROMPTS = (
    "a person walks forward",
    "an elderly person walks forward",
    "an energetic person runs forward",
    "an exhausted person walks forward",
    "a person walks while turning left",
    "a youthful person walks forward",
    "a woman walks forward in a feminine way",
    "a man walks forward in a masculine way",
    "a person walks while turning right",
    "a person runs forward",
    "a tired person runs forward",
    "a person waves both hands",
    "an old person waves the right hand",
    "a person raises both hands up",
    "an energetic person waves the left hand",
    "a person raises the left hand up",
    "a young person raises the right hand up",
    "an elderly person walks while turning left",
    "a person waves the right hand",
    "an exhausted person raises both hands up",
)
TRANSFER_FIGURES = ("leader_contact", "follower_rotation_nn", "follower_location_nn", "skating", "jitter_m_s3")
FIGURE_LABELS = {
    "leader_contact": "leader foot-contact similarity",
    "follower_rotation_nn": "follower rotation NN",
    "follower_location_nn": "follower location NN",
    "skating": "foot skating ratio",
    "jitter_m_s3": "jitter m/s³",
}


@dataclass(frozen=True)
class BandaiSettings:
    inversion_clips: int = 30  # drawn with `seed` from the dataset
    generation_seconds: float = 4.0
    guidance: float = 2.5  # of the generated motions
    seed: int = 0
    limit: int | None = None  # at most this many clips, prompts and pairs (a quick look)


def bandai_motion(path: Path) -> MotionFile:
    """A dataset clip as the model commands read it, captioned from its name (content and style)."""
    features, _ = convert_file(path)
    return MotionFile(path, features, captions_for(path.stem)[0], content_hash(features.tobytes()))


def evaluate_bandai(
    runtime: Runtime, dataset: Path, out: Path, cache_dir: Path | None, settings: BandaiSettings = BandaiSettings()
) -> dict:
    """Every figure of the suite, written to `out/report.json` and `out/report.md`; returns the report."""
    clips = sorted(Path(dataset).glob("*.bvh"))
    if not clips:
        raise InputError(dataset, "holds no .bvh clip (give Bandai-Namco's dataset-1 folder)")
    pairs = json.loads(PAIRS.read_text())["pairs"][: settings.limit]
    missing = sorted({name for pair in pairs for name in pair} - {clip.name for clip in clips})
    if missing:
        raise InputError(dataset, f"lacks {len(missing)} clip(s) of the held-out pairs, e.g. {missing[0]}")
    log.info("reading %d clips of %s", len(clips), dataset)
    motions = {clip.name: bandai_motion(clip) for clip in clips}
    report = {
        "suite": "bandai",
        "toolkit_version": __version__,
        "model": runtime.model_description,
        "dataset": {"path": str(dataset), "clips": len(clips), "hash": _dataset_hash(motions)},
        "settings": asdict(settings),
        "inversion_cm": _inversion(runtime, list(motions.values()), cache_dir, settings),
        "generation": _generation(runtime, list(motions.values()), settings),
    }
    report["transfer"], report["transfer_pairs"] = _transfer(runtime, motions, pairs, out / "outputs", cache_dir)
    out.mkdir(parents=True, exist_ok=True)
    report["pictures"] = _pictures(report["transfer_pairs"], motions, out)
    save_text(out / "report.json", json.dumps(report, indent=2) + "\n")
    save_text(out / "report.md", report_markdown(report))
    return report


def _dataset_hash(motions: dict[str, MotionFile]) -> str:
    digest = hashlib.sha256()
    for name, motion in sorted(motions.items()):
        digest.update(f"{name}:{motion.content_hash}\n".encode())
    return digest.hexdigest()


def _inversion(runtime: Runtime, real: list[MotionFile], cache_dir: Path | None, settings: BandaiSettings) -> dict:
    count = min(settings.inversion_clips, settings.limit or len(real), len(real))
    chosen = [real[i] for i in np.random.default_rng(settings.seed).choice(len(real), count, replace=False)]
    log.info("inversion: %d clips", count)
    records = cached_inversions(runtime, [InversionRequest(m, m.caption) for m in chosen], cache_dir)
    errors = np.array(redenoising_errors_cm(runtime, records, [m.features for m in chosen]))
    return {"clips": count, "root_relative": float(errors[:, 0].mean()), "global": float(errors[:, 1].mean())}


def _generation(runtime: Runtime, real: list[MotionFile], settings: BandaiSettings) -> dict:
    prompts = list(PROMPTS[: settings.limit])
    frames = frames_of(settings.generation_seconds)
    log.info("generation: %d prompts, %d frames", len(prompts), frames)
    noise = torch.randn(
        len(prompts),
        frames,
        runtime.model.denoiser.config.n_features,
        generator=torch.Generator().manual_seed(settings.seed),
    )
    with progress(f"generating {len(prompts)} motion(s)", runtime.model.schedule.step_count) as advance:
        samples = generate(
            runtime.model,
            runtime.encoder,
            prompts,
            noise.to(runtime.device),
            [frames] * len(prompts),
            guidance=settings.guidance,
            dtype=runtime.dtype,
            on_step=lambda t, x, x0: advance(),
        )
    generated = runtime.model.normaliser.denormalise(samples.float()).cpu().numpy()

    def figures(group) -> dict:
        return {
            "motions": len(group),
            "skating": float(np.mean([metrics.foot_skating_ratio(f) for f in group])),
            "penetration_m": float(np.mean([metrics.floor_penetration(f) for f in group])),
            "jitter_m_s3": float(np.mean([metrics.jitter(f) for f in group])),
        }

    return {"generated": figures(list(generated)), "real held-out": figures([m.features for m in real])}


def _transfer(
    runtime: Runtime, motions: dict[str, MotionFile], pairs: list[list[str]], folder: Path, cache_dir: Path | None
) -> tuple[dict, list[dict]]:
    clips = {name: clip_file(folder / "clips", motions[name]) for name in sorted({n for pair in pairs for n in pair})}
    outputs = {
        nearest: [folder / ("latent" if nearest else "") / f"pair{index:02d}.npy" for index in range(len(pairs))]
        for nearest in (False, True)
    }
    # MoMo's and the latent baseline's outputs of a pair share their leader and follower rows in one batch.
    jobs = [
        TransferJob(
            MemberSpec(str(clips[leader])),
            (MemberSpec(str(clips[follower])),),
            (paths[index],),
            nearest_neighbour=nearest,
        )
        for index, (leader, follower) in enumerate(pairs)
        for nearest, paths in outputs.items()
    ]
    settings = TransferSettings(
        TransferMethod(direction="copy", plant=False, smooth=0.0), cache_dir=cache_dir, batch_rows=48
    )
    run_missing(
        runtime,
        [
            (
                job,
                [
                    {"source_hash": motions[Path(spec.source).with_suffix(".bvh").name].content_hash}
                    for spec in (job.leader, job.followers[0])
                ],
            )
            for job in jobs
        ],
        settings,
        f"transfer: {len(pairs)} pairs, each by MoMo and the latent baseline",
    )
    rows = []
    for index, (leader, follower) in enumerate(pairs):
        lead, follow = motions[leader].features, motions[follower].features
        methods = metrics.method_outputs(np.load(outputs[False][index]), np.load(outputs[True][index]), lead, follow)
        for method, result in methods.items():
            values = (
                metrics.leader_contact_similarity(result, lead),
                metrics.follower_similarity(result, lead, follow, ROTATIONS),
                metrics.follower_similarity(result, lead, follow, POSITIONS),
                metrics.foot_skating_ratio(result),
                metrics.jitter(result),
            )
            rows.append(
                {
                    "leader": leader,
                    "follower": follower,
                    "method": method,
                    **{name: float(value) for name, value in zip(TRANSFER_FIGURES, values)},
                }
            )
    summary = {
        method: {
            "pairs": len(pairs),
            **{name: float(np.mean([r[name] for r in rows if r["method"] == method])) for name in TRANSFER_FIGURES},
        }
        for method in metrics.METHODS
    }
    return summary, rows


def _pictures(rows: list[dict], motions: dict[str, MotionFile], out: Path) -> dict:
    """Per-pair distributions of every method, and GIFs of MoMo's best and worst pairs by the mean of leader contact
    and follower rotation similarity."""
    momo = [row | {"index": index} for index, row in enumerate(r for r in rows if r["method"] == "momo")]

    def show(row: dict):
        leader, follower = motions[row["leader"]], motions[row["follower"]]
        return (
            leader.features,
            follower.features,
            out / "outputs" / f"pair{row['index']:02d}.npy",
            [f"leader: {leader.caption}", f"follower: {follower.caption}", "output"],
        )

    return report_pictures(
        out,
        rows,
        "method",
        [(name, FIGURE_LABELS[name]) for name in TRANSFER_FIGURES],
        "Held-out Bandai transfer by method",
        momo,
        lambda row: (row["leader_contact"] + row["follower_rotation_nn"]) / 2,
        "the mean of leader contact and follower rotation similarity (MoMo)",
        show,
    )


def clip_file(folder: Path, motion: MotionFile) -> Path:
    """The clip's features and caption sidecar, as the transfer command reads a motion (written once)."""
    path = folder / f"{motion.path.stem}.npy"
    if not path.is_file() or content_hash(np.load(path).tobytes()) != motion.content_hash:
        save_npy(path, motion.features)
        save_text(path.with_suffix(".txt"), motion.caption + "\n")
    return path


def report_markdown(report: dict) -> str:
    """The report's tables, as a person reads them."""
    model, data = report["model"], report["dataset"]
    inversion, generation, transfer = report["inversion_cm"], report["generation"], report["transfer"]
    lines = [
        f"# momo eval bandai — {Path(model['source']).name}",
        "",
        f"Model `{model['hash'][:12]}` ({model['text_encoder']}), dataset {data['path']} ({data['clips']} clips, "
        f"`{data['hash'][:12]}`), toolkit {report['toolkit_version']}.",
        "",
        "## Inversion (re-denoised noise against the clip, mean joint error)",
        "",
        "| clips | root-relative cm | global cm |",
        "|---:|---:|---:|",
        f"| {inversion['clips']} | {inversion['root_relative']:.2f} | {inversion['global']:.2f} |",
        "",
        "## Generation",
        "",
        "| | motions | skating | penetration m | jitter m/s³ |",
        "|---|---:|---:|---:|---:|",
    ]
    for name, row in generation.items():
        lines.append(
            f"| {name} | {row['motions']} | {row['skating']:.3f} | {row['penetration_m']:.4f} | "
            f"{row['jitter_m_s3']:.1f} |"
        )
    lines += [
        "",
        "## Transfer (held-out pairs, direction copy)",
        "",
        "| method | pairs | leader contact | follower rotation NN | follower location NN | skating | jitter m/s³ |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for method, row in transfer.items():
        lines.append(
            f"| {method} | {row['pairs']} | {row['leader_contact']:.3f} | {row['follower_rotation_nn']:.3f} | "
            f"{row['follower_location_nn']:.3f} | {row['skating']:.3f} | {row['jitter_m_s3']:.1f} |"
        )
    if "pictures" in report:
        lines += pictures_markdown(report["pictures"])
    return "\n".join(lines) + "\n"
