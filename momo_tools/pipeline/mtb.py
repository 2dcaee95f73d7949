"""`momo eval mtb`: the MoMo Transfer Benchmark (842 leader -> follower pairs of HumanML3D's test set).

Each pair's motions are cropped as the published evaluation loader crops them (a multiple of 4 frames, one unit
shorter with probability 1/3, a random start; the first caption), then transferred: `inversion` mode inverts both
and transfers at guidance 1, `gen` mode generates both from their captions and transfers at the given guidance.
The figures, for MoMo and for the paper's baselines (nearest neighbour in motion space: each leader frame replaced by
the follower frame nearest in root-relative positions; its softmax variant; nearest neighbour in latent space: MoMo
with each output query taking its best-matching follower value alone):

- leader foot-contact similarity, follower rotation and location similarity, leader trajectory distance, against
  the dataset motions (inversion) or the generated members (gen), over the output's valid frames;
- with the T2M evaluator: FID against the benchmark's motions, matching score and R-precision top 1-3 of the follower
  caption against the transfer among 31 test motions (batches of 32), and diversity.

The report holds every pair's figures beside the means, a plot of their distributions by method (`pairs.png`) and
leader | follower | output GIFs of MoMo's best and worst three pairs (`gifs/`).

The transfers run through the transfer pipeline (`run_transfer_jobs`, as `momo transfer --manifest` runs them):
batched, inversions cached, each output written with its provenance and not redone while that matches.

The corrected evaluation takes each id as the motion of that name, scores every pair with each caption's own length
and compares FID with the distinct benchmark motions. `published_quirks` reproduces what the published code does
instead: ids resolved to the first item of its length-sorted listing whose name contains them (a sub-clip or the
mirrored copy may come first), only the first 512 pairs (its default sample limit), every caption length 22, the
similarities over all 196 frames, padding included, and FID against every listed item containing a benchmark id.
"""

from __future__ import annotations

import json
import logging
import random
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch

from momo_tools import __version__
from momo_tools.errors import InputError, MomoError, SettingError
from momo_tools.eval import metrics, t2m_metrics
from momo_tools.eval.t2m_evaluator import (
    MAX_MOTION_FRAMES,
    MAX_TEXT_TOKENS,
    caption_inputs,
    draw_item,
    load_evaluator,
    motion_input,
)
from momo_tools.io.arrays import load_npy
from momo_tools.io.atomic import save_text
from momo_tools.io.humanml3d_folder import (
    Caption,
    Item,
    containing,
    read_item,
    read_published_items,
    read_split,
)
from momo_tools.io.motion_files import MotionFile
from momo_tools.io.noise_cache import content_hash
from momo_tools.io.word_vectors import load_word_vectors
from momo_tools.model.motion_model import ASSETS
from momo_tools.motion.features import POSITIONS, ROTATIONS
from momo_tools.pipeline.bandai import clip_file
from momo_tools.pipeline.report_figures import pictures_markdown, report_pictures
from momo_tools.pipeline.runtime import Runtime
from momo_tools.pipeline.transfer.jobs import MEMBER_SUFFIXES, PROMPT_PREFIX, MemberSpec, TransferJob
from momo_tools.pipeline.transfer.run import run_missing
from momo_tools.pipeline.transfer.settings import OutputFiles, TransferMethod, TransferSettings
from momo_tools.transfer.mixing_window import MixingWindow

log = logging.getLogger(__name__)

MTB_PAIRS = ASSETS / "eval" / "mtb.json"
PUBLISHED_SAMPLE_LIMIT = 512
FIGURES = ("leader_contact", "follower_rotation", "follower_location", "leader_trajectory_m")


@dataclass(frozen=True)
class MtbSettings:
    mode: str = "inversion"  # or "gen"
    guidance: float = 2.5  # of generated members (gen mode)
    seed: int = 10  # the published default
    limit: int | None = None  # at most this many pairs
    batch: int = t2m_metrics.R_PRECISION_BATCH  # R-precision batch
    published_quirks: bool = False
    pairs_per_pass: int = 8  # pairs denoised together (4 rows each at most: 2 members, 2 outputs)

    def __post_init__(self) -> None:
        if self.mode not in ("inversion", "gen"):
            raise MomoError(f"mode must be inversion or gen, not {self.mode!r}")


@dataclass(frozen=True)
class Crop:
    """A benchmark motion as the loader draws it: the item, its first caption, a crop."""

    item: Item
    start: int
    length: int

    @property
    def features(self) -> np.ndarray:
        return self.item.features[self.start : self.start + self.length]

    @property
    def caption(self) -> Caption:
        return self.item.captions[0]


def evaluate_mtb(
    runtime: Runtime,
    humanml3d: Path,
    out: Path,
    cache_dir: Path | None,
    settings: MtbSettings,
    window: MixingWindow | None = None,
    evaluator: Path | None = None,
    glove: Path | None = None,
    pairs_file: Path = MTB_PAIRS,
) -> dict:
    """The benchmark's figures, written to `out/report.json` and `out/report.md`; returns the report. The transfer
    outputs go to `out/outputs/` (and `out/latent/` for the latent baseline), each with its sidecar; a second run
    keeps those whose provenance still matches."""
    if (evaluator is None) != (glove is None):
        raise MomoError("the T2M metrics need both the evaluator and the word vectors")
    pairs = _read_pairs(pairs_file)
    listing = _listing(humanml3d, pairs, settings.published_quirks)
    usable = [pair for pair in pairs if all(listing.resolve.get(name) for name in pair)]
    if not usable:
        raise InputError(humanml3d, "holds none of the benchmark's pairs (new_joint_vecs/<id>.npy, texts/<id>.txt)")
    limit = PUBLISHED_SAMPLE_LIMIT if settings.published_quirks else None
    usable = usable[: min(x for x in (limit, settings.limit, len(usable)) if x is not None)]
    numpy_rng, python_rng = np.random.RandomState(settings.seed), random.Random(settings.seed)
    crops = [tuple(_crop(listing.resolve[name], numpy_rng, python_rng) for name in pair) for pair in usable]
    if evaluator is not None and len(usable) < settings.batch:
        raise SettingError(
            "batch",
            settings.batch,
            f"R-precision needs at least one batch; {len(usable)} pairs are scored (a smaller --batch, or more pairs)",
        )
    log.info("%d of %d pairs (%s mode)", len(usable), len(pairs), settings.mode)
    t2m = _T2M(evaluator, glove, settings) if evaluator is not None else None  # read before hours of transfers
    window = window or MixingWindow.of_model(runtime.model)
    momo, latent, references = _transfers(runtime, _jobs(crops, settings, out), crops, settings, window, cache_dir, out)
    per_pair = [metrics.method_outputs(m, n, lead, follow) for m, n, (lead, follow) in zip(momo, latent, references)]
    outputs = {method: [pair[method] for pair in per_pair] for method in metrics.METHODS}
    padding = runtime.model.normaliser.mean if settings.published_quirks else None
    report = {
        "suite": "mtb",
        "toolkit_version": __version__,
        "model": runtime.model_description,
        "data": {
            "humanml3d": str(humanml3d),
            "pairs_file": str(pairs_file),
            "pairs": len(pairs),
            "scored": len(usable),
            "test_motions": len(listing.test),
            "resolved_otherwise": sorted(
                {name for pair in usable for name in pair if listing.resolve[name].name != name}
            ),
        },
        "settings": asdict(settings) | {"window": {"layers": sorted(window.layers), "steps": sorted(window.timesteps)}},
        "evaluation": "published (512 pairs, ids resolved by substring, caption length 22, padding in the "
        "similarities, FID against every listed motion containing a benchmark id)"
        if settings.published_quirks
        else "corrected (every pair, ids as named, true caption lengths, "
        "valid frames, FID against the distinct benchmark motions)",
    }
    rows = _pair_rows(outputs, references, padding, crops)
    report["methods"] = {
        method: {
            "pairs": len(crops),
            **{name: float(np.mean([r[name] for r in rows if r["method"] == method])) for name in FIGURES},
        }
        for method in outputs
    }
    if t2m is not None:
        reference = _fid_reference(listing, pairs, crops, settings, numpy_rng, python_rng)
        report["data"]["fid_reference_motions"] = len(reference)
        truth = t2m.motions(reference)
        negatives = t2m.motions([_crop(item, numpy_rng, python_rng) for item in listing.test])
        negatives = negatives[np.random.RandomState(settings.seed).permutation(len(negatives))]
        captions = [follower.caption for _, follower in crops]
        for method, motions in outputs.items():
            report["methods"][method] |= t2m.figures(motions, captions, truth, negatives)
        report["methods"]["ground truth"] = t2m.figures([f.features for _, f in crops], captions, truth, negatives)
    out.mkdir(parents=True, exist_ok=True)
    report["pictures"] = _pictures(rows, crops, references, out)
    report["pairs_figures"] = rows
    save_text(out / "report.json", json.dumps(report, indent=2) + "\n")
    save_text(out / "report.md", report_markdown(report))
    return report


@dataclass(frozen=True)
class _Listing:
    """The test set as an evaluation sees it: the items R-precision draws its negatives from, and each benchmark id's
    item."""

    test: list[Item]
    resolve: dict[str, Item | None]


def _listing(humanml3d: Path, pairs: Sequence[tuple[str, str]], published: bool) -> _Listing:
    """Corrected: each id is its own whole motion (whether or not the split lists it). Published: the loader's
    length-sorted list of the split with its sub-clips, each id resolved to the first item whose name contains it."""
    split = read_split(humanml3d, "test")
    ids = sorted({name for pair in pairs for name in pair})
    if published:
        listed = read_published_items(humanml3d, split)
        return _Listing(listed, {name: containing(listed, name) for name in ids})
    items = {
        name: read_item(humanml3d, name)
        for name in sorted(set(split) | set(ids))
        if (humanml3d / "new_joint_vecs" / f"{name}.npy").is_file()
    }
    return _Listing([items[n] for n in split if items.get(n)], {name: items.get(name) for name in ids})


def _fid_reference(
    listing: _Listing,
    pairs: Sequence[tuple[str, str]],
    crops: Sequence[tuple[Crop, Crop]],
    settings: MtbSettings,
    numpy_rng: np.random.RandomState,
    python_rng: random.Random,
) -> list[Crop]:
    """The real motions FID compares with. Corrected: each distinct benchmark motion once, as first cropped (a
    follower serves 15 pairs, and would otherwise weigh 15 times). Published: every listed item whose name contains
    a benchmark id (sub-clips and mirrored copies included), each cropped at random, in whole batches (the loader
    drops the last partial one)."""
    if not settings.published_quirks:
        first: dict[str, Crop] = {}
        for pair in crops:
            for crop in pair:
                first.setdefault(crop.item.name, crop)
        return list(first.values())
    ids = {name for pair in pairs for name in pair}
    matching = [item for item in listing.test if any(name in item.name for name in ids)]
    order = np.random.RandomState(settings.seed).permutation(len(matching))
    kept = order[: len(order) - len(order) % settings.batch] if len(order) >= settings.batch else order
    return [_crop(matching[i], numpy_rng, python_rng) for i in kept]


def _read_pairs(path: Path) -> list[tuple[str, str]]:
    try:
        pairs = json.loads(Path(path).read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise InputError(path, f"unreadable ({error})") from None
    if not isinstance(pairs, list) or not all(
        isinstance(p, list) and len(p) == 2 and all(isinstance(i, str) for i in p) for p in pairs
    ):
        raise InputError(path, "not a JSON list of [leader_id, follower_id] pairs")
    return [tuple(pair) for pair in pairs]


def _crop(item: Item, numpy_rng: np.random.RandomState, python_rng: random.Random) -> Crop:
    _, start, length = draw_item([c.text for c in item.captions], len(item.features), numpy_rng, python_rng)
    return Crop(item, start, length)


def _jobs(crops: Sequence[tuple[Crop, Crop]], settings: MtbSettings, out: Path) -> list[tuple[MemberSpec, MemberSpec]]:
    """Each pair's leader and follower as the transfer pipeline reads them: in inversion mode the crops written as
    clips (features with their caption, under `out/clips/`), in gen mode their captions with a seed per pair and
    role."""
    members = []
    for index, pair in enumerate(crops):
        if settings.mode == "gen":
            members.append(
                tuple(
                    MemberSpec(
                        f"{PROMPT_PREFIX}{crop.caption.text}", seed=_gen_seed(settings, index, role), length=crop.length
                    )
                    for role, crop in enumerate(pair)
                )
            )
            continue
        members.append(tuple(MemberSpec(str(clip_file(out / "clips", _clip(crop)))) for crop in pair))
    return members


def _gen_seed(settings: MtbSettings, index: int, role: int) -> int:
    return settings.seed * 100_003 + 2 * index + role


def _clip(crop: Crop) -> MotionFile:
    name = f"{crop.item.name}_{crop.start}_{crop.length}"
    return MotionFile(Path(f"{name}.npy"), crop.features, crop.caption.text, content_hash(crop.features.tobytes()))


def _transfers(
    runtime: Runtime,
    members: Sequence[tuple[MemberSpec, MemberSpec]],
    crops: Sequence[tuple[Crop, Crop]],
    settings: MtbSettings,
    window: MixingWindow,
    cache_dir: Path | None,
    out: Path,
) -> tuple[list[np.ndarray], list[np.ndarray], list[tuple[np.ndarray, np.ndarray]]]:
    """Each pair's outputs (features over the leader's length) by MoMo (`out/outputs/`) and by the latent baseline
    (`out/latent/`), through the transfer pipeline with both of a pair's outputs in one batch, and what the figures
    compare them with: the dataset's crops (inversion) or the leader and follower as generated (gen). Outputs whose
    sidecar shows this model, mode, window and members are read back, not redone."""
    gen = settings.mode == "gen"
    paths = {
        nearest: [out / ("latent" if nearest else "outputs") / f"pair{index:03d}.npy" for index in range(len(crops))]
        for nearest in (False, True)
    }
    jobs = [
        (TransferJob(leader, (follower,), (paths[nearest][index],), nearest_neighbour=nearest), crops[index])
        for index, (leader, follower) in enumerate(members)
        for nearest in (False, True)
    ]
    transfer = TransferSettings(
        TransferMethod(guidance=settings.guidance, window=window, direction="none", plant=False, smooth=0.0),
        OutputFiles(members=gen),
        cache_dir=cache_dir,
        batch_rows=4 * settings.pairs_per_pass,
    )
    run_missing(
        runtime,
        [(job, _descriptions(job, pair)) for job, pair in jobs],
        transfer,
        f"transfer: {len(crops)} pairs, each by MoMo and the latent baseline",
    )
    momo, latent = ([load_npy(path) for path in paths[nearest]] for nearest in (False, True))
    if not gen:
        return momo, latent, [(lead.features, follow.features) for lead, follow in crops]
    return (
        momo,
        latent,
        [tuple(load_npy(path.with_suffix(suffix)) for suffix in MEMBER_SUFFIXES) for path in paths[False]],
    )


def _descriptions(job: TransferJob, pair: tuple[Crop, Crop]) -> list[dict]:
    """What the sidecar of this pair's output must say of its leader and follower: the crop's caption, and its
    content (inverted) or its seed and length (generated)."""
    return [
        {"prompt": crop.caption.text}
        | (
            {"kind": "generated", "seed": spec.seed, "copy": 0, "frames": crop.length}
            if spec.is_prompt
            else {"kind": "inverted", "source_hash": content_hash(crop.features.tobytes())}
        )
        for crop, spec in zip(pair, (job.leader, job.followers[0]))
    ]


def _pair_rows(
    outputs: dict[str, Sequence[np.ndarray]],
    references: Sequence[tuple[np.ndarray, np.ndarray]],
    padding: np.ndarray | None,
    crops: Sequence[tuple[Crop, Crop]],
) -> list[dict]:
    """Every pair's figures by every method: the similarities over the references' valid frames, or with them
    padded to 196 frames of `padding` (what the published code compares with: its padding is zero in normalised
    space, the mean once unnormalised)."""
    rows = []
    for method, motions in outputs.items():
        for index, (out, (leader, follower)) in enumerate(zip(motions, references)):
            lead, follow = (leader, follower) if padding is None else (_padded(m, padding) for m in (leader, follower))
            values = (
                metrics.leader_contact_similarity(out, leader),
                metrics.follower_similarity(out, lead, follow, ROTATIONS),
                metrics.follower_similarity(out, lead, follow, POSITIONS),
                metrics.leader_trajectory_distance(out, leader),
            )
            rows.append(
                {
                    "pair": index,
                    "leader": crops[index][0].item.name,
                    "follower": crops[index][1].item.name,
                    "method": method,
                    **{name: float(value) for name, value in zip(FIGURES, values)},
                }
            )
    return rows


def _pictures(
    rows: list[dict], crops: Sequence[tuple[Crop, Crop]], references: Sequence[tuple[np.ndarray, np.ndarray]], out: Path
) -> dict:
    """Per-pair distributions of every method, and GIFs of MoMo's best and worst pairs by the mean of leader
    contact and follower rotation similarity."""

    def show(row: dict):
        leader, follower = crops[row["pair"]]
        return (
            *references[row["pair"]],
            out / "outputs" / f"pair{row['pair']:03d}.npy",
            [f"leader: {leader.caption.text}", f"follower: {follower.caption.text}", "output"],
        )

    labels = {
        "leader_contact": "leader foot-contact similarity",
        "follower_rotation": "follower rotation similarity",
        "follower_location": "follower location similarity",
        "leader_trajectory_m": "leader trajectory m",
    }
    return report_pictures(
        out,
        rows,
        "method",
        list(labels.items()),
        "MoMo Transfer Benchmark by method",
        [row for row in rows if row["method"] == "momo"],
        lambda row: (row["leader_contact"] + row["follower_rotation"]) / 2,
        "the mean of leader contact and follower rotation similarity (MoMo)",
        show,
    )


def _padded(motion: np.ndarray, padding: np.ndarray) -> np.ndarray:
    padded = np.repeat(padding[None].astype(motion.dtype), MAX_MOTION_FRAMES, axis=0)
    padded[: len(motion)] = motion
    return padded


class _T2M:
    """The T2M evaluator with its statistics and word vectors."""

    def __init__(self, folder: Path, glove: Path, settings: MtbSettings) -> None:
        self.evaluator = load_evaluator(folder)
        self.mean, self.std = (load_npy(_statistic(folder, name)) for name in ("mean", "std"))
        self.vectors = load_word_vectors(glove)
        self.settings = settings

    def motions(self, items: Sequence[Crop | np.ndarray]) -> np.ndarray:
        features = [item.features if isinstance(item, Crop) else item for item in items]
        lengths = [len(f) - len(f) % 4 for f in features]
        batch = np.stack([motion_input(f[:n], self.mean, self.std) for f, n in zip(features, lengths)])
        return self.evaluator.motion_embeddings(torch.from_numpy(batch).float(), lengths).numpy()

    def texts(self, captions) -> np.ndarray:
        inputs = [caption_inputs(c.tokens, self.vectors) for c in captions]
        lengths = [MAX_TEXT_TOKENS + 2 if self.settings.published_quirks else n for _, _, n in inputs]
        words = torch.from_numpy(np.stack([w for w, _, _ in inputs]))
        pos = torch.from_numpy(np.stack([p for _, p, _ in inputs]))
        return self.evaluator.text_embeddings(words, pos, lengths).numpy()

    def figures(self, motions: Sequence[np.ndarray], captions, truth: np.ndarray, negatives: np.ndarray) -> dict:
        motion, text = self.motions(motions), self.texts(captions)
        batch = self.settings.batch
        matched = t2m_metrics.matching_against_ground_truth(text, motion, negatives, batch)
        times = min(300, len(motion))
        return {
            "fid": t2m_metrics.fid(truth, motion),
            "matching_score": matched.score,
            **{f"r_precision_top{k + 1}": value for k, value in enumerate(matched.r_precision)},
            "diversity": t2m_metrics.diversity(motion, times, np.random.RandomState(self.settings.seed)),
        }


def _statistic(folder: Path, name: str) -> Path:
    """The evaluator's `mean.npy`/`std.npy` (its meta folder) or MDM's `t2m_mean.npy`/`t2m_std.npy`, below `folder`."""
    for pattern in (f"meta/{name}.npy", f"t2m_{name}.npy", f"{name}.npy"):
        found = sorted(Path(folder).rglob(pattern))
        if found:
            return found[0]
    raise InputError(folder, f"no evaluator {name} below this folder (meta/{name}.npy or t2m_{name}.npy)")


def report_markdown(report: dict) -> str:
    """The figures as a table laid out like the paper's Table 1."""
    methods = report["methods"]
    columns = [
        ("leader_contact", "leader contact ↑"),
        ("follower_rotation", "follower rotation ↑"),
        ("follower_location", "follower location ↑"),
        ("leader_trajectory_m", "leader trajectory m ↓"),
        ("fid", "FID ↓"),
        ("r_precision_top1", "R top1 ↑"),
        ("r_precision_top2", "R top2 ↑"),
        ("r_precision_top3", "R top3 ↑"),
        ("matching_score", "matching ↓"),
        ("diversity", "diversity →"),
    ]
    shown = [(key, title) for key, title in columns if any(key in row for row in methods.values())]
    lines = [
        f"# momo eval mtb — {Path(report['model']['source']).name}, {report['settings']['mode']} mode",
        "",
        f"{report['data']['scored']} of {report['data']['pairs']} pairs, {report['evaluation']} evaluation; "
        f"model `{report['model']['hash'][:12]}`, toolkit {report['toolkit_version']}.",
        "",
        "| method | " + " | ".join(title for _, title in shown) + " |",
        "|---|" + "---:|" * len(shown),
    ]
    for method, row in methods.items():
        cells = [f"{row[key]:.3f}" if key in row else "" for key, _ in shown]
        lines.append(f"| {method} | " + " | ".join(cells) + " |")
    if "pictures" in report:
        lines += pictures_markdown(report["pictures"])
    return "\n".join(lines) + "\n"
