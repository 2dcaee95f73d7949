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

The corrected evaluation scores every pair with each caption's own length. `published_quirks` reproduces what the
published code does instead: only the first 512 pairs (its default sample limit), every caption length 22, and the
similarities over all 196 frames, padding included.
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
from momo_tools.errors import InputError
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
from momo_tools.io.humanml3d_folder import Caption, Item, read_item, read_split
from momo_tools.io.motion_files import MotionFile
from momo_tools.io.noise_cache import content_hash
from momo_tools.io.word_vectors import load_word_vectors
from momo_tools.model.motion_model import ASSETS
from momo_tools.motion.features import POSITIONS, ROTATIONS
from momo_tools.pipeline.inversion import InversionRequest, cached_inversions
from momo_tools.pipeline.runtime import Runtime
from momo_tools.transfer.momo import Member, TransferBatch, sample
from momo_tools.transfer.window import TransferWindow

log = logging.getLogger(__name__)

MTB_PAIRS = ASSETS / "eval" / "mtb.json"
PUBLISHED_SAMPLE_LIMIT = 512
FIGURES = ("leader_contact", "follower_rotation", "follower_location", "leader_trajectory_m")


@dataclass(frozen=True)
class MtbSettings:
    mode: str = "inversion"             # or "gen"
    guidance: float = 2.5               # of generated members (gen mode)
    seed: int = 10                      # the published default
    limit: int | None = None            # at most this many pairs
    batch: int = t2m_metrics.R_PRECISION_BATCH  # R-precision batch
    published_quirks: bool = False
    pairs_per_pass: int = 8             # pairs denoised together

    def __post_init__(self) -> None:
        if self.mode not in ("inversion", "gen"):
            raise ValueError(f"mode must be inversion or gen, not {self.mode!r}")


@dataclass(frozen=True)
class Crop:
    """A benchmark motion as the loader draws it: the item, its first caption, a crop."""

    item: Item
    start: int
    length: int

    @property
    def features(self) -> np.ndarray:
        return self.item.features[self.start: self.start + self.length]

    @property
    def caption(self) -> Caption:
        return self.item.captions[0]


def evaluate_mtb(runtime: Runtime, humanml3d: Path, out: Path, cache_dir: Path | None, settings: MtbSettings,
                 window: TransferWindow | None = None, evaluator: Path | None = None, glove: Path | None = None,
                 pairs_file: Path = MTB_PAIRS) -> dict:
    """The benchmark's figures, written to `out/report.json` and `out/report.md`; returns the report."""
    if (evaluator is None) != (glove is None):
        raise ValueError("the T2M metrics need both the evaluator and the word vectors")
    pairs = _read_pairs(pairs_file)
    test = read_split(humanml3d, "test")
    items = {name: item for name in sorted(set(test) | {n for pair in pairs for n in pair})
             if (humanml3d / "new_joint_vecs" / f"{name}.npy").is_file() and (item := read_item(humanml3d, name))}
    usable = [pair for pair in pairs if pair[0] in items and pair[1] in items]
    if not usable:
        raise InputError(humanml3d, "holds none of the benchmark's pairs (new_joint_vecs/<id>.npy, texts/<id>.txt)")
    limit = PUBLISHED_SAMPLE_LIMIT if settings.published_quirks else None
    usable = usable[: min(x for x in (limit, settings.limit, len(usable)) if x is not None)]
    numpy_rng, python_rng = np.random.RandomState(settings.seed), random.Random(settings.seed)
    crops = [tuple(_crop(items[name], numpy_rng, python_rng) for name in pair) for pair in usable]
    log.info("%d of %d pairs (%s mode)", len(usable), len(pairs), settings.mode)
    window = window or TransferWindow.of_model(runtime.model)
    noise, references = _members(runtime, crops, settings, cache_dir)
    outputs = {"momo": _transfers(runtime, crops, noise, references, settings, window)}
    outputs["nearest neighbour"] = [metrics.nearest_neighbour_baseline(lead, follow) for lead, follow in references]
    outputs["softmax"] = [metrics.softmax_baseline(lead, follow) for lead, follow in references]
    outputs["latent nearest neighbour"] = _transfers(runtime, crops, noise, list(references), settings, window,
                                                     hard_attention=True)
    padding = runtime.model.normaliser.mean if settings.published_quirks else None
    report = {
        "suite": "mtb",
        "toolkit_version": __version__,
        "model": runtime.model_description,
        "data": {"humanml3d": str(humanml3d), "pairs_file": str(pairs_file), "pairs": len(pairs),
                 "scored": len(usable), "test_motions": len([n for n in test if n in items])},
        "settings": asdict(settings) | {"window": {"layers": sorted(window.layers), "steps": sorted(window.steps)}},
        "evaluation": "published (512 pairs, caption length 22, padding in the similarities)"
                      if settings.published_quirks else "corrected (every pair, true caption lengths, valid frames)",
        "methods": {method: _figures(motions, references, padding) for method, motions in outputs.items()},
    }
    if evaluator is not None:
        t2m = _T2M(evaluator, glove, settings)
        truth = t2m.motions([c for pair in crops for c in pair])
        negatives = t2m.motions([_crop(items[n], numpy_rng, python_rng) for n in test if n in items])
        negatives = negatives[np.random.RandomState(settings.seed).permutation(len(negatives))]
        captions = [follower.caption for _, follower in crops]
        for method, motions in outputs.items():
            report["methods"][method] |= t2m.figures(motions, captions, truth, negatives)
        report["methods"]["ground truth"] = t2m.figures([f.features for _, f in crops], captions, truth, negatives)
    out.mkdir(parents=True, exist_ok=True)
    save_text(out / "report.json", json.dumps(report, indent=2) + "\n")
    save_text(out / "report.md", report_markdown(report))
    return report


def _read_pairs(path: Path) -> list[tuple[str, str]]:
    try:
        pairs = json.loads(Path(path).read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise InputError(path, f"unreadable ({error})") from None
    if not isinstance(pairs, list) or not all(isinstance(p, list) and len(p) == 2 and all(isinstance(i, str) for i in p)
                                              for p in pairs):
        raise InputError(path, "not a JSON list of [leader_id, follower_id] pairs")
    return [tuple(pair) for pair in pairs]


def _crop(item: Item, numpy_rng: np.random.RandomState, python_rng: random.Random) -> Crop:
    _, start, length = draw_item([c.text for c in item.captions], len(item.features), numpy_rng, python_rng)
    return Crop(item, start, length)


def _transfers(runtime: Runtime, crops: Sequence[tuple[Crop, Crop]], noise: Sequence[tuple[torch.Tensor, torch.Tensor]],
               references: list[tuple[np.ndarray, np.ndarray]], settings: MtbSettings, window: TransferWindow,
               hard_attention: bool = False) -> list[np.ndarray]:
    """Each pair's output (features, the leader's length); in gen mode `references` become the generated leader and
    follower the output is judged against."""
    outputs: list[np.ndarray] = []
    for first in range(0, len(crops), settings.pairs_per_pass):
        chunk = range(first, min(first + settings.pairs_per_pass, len(crops)))
        batch = TransferBatch(settings.guidance)
        rows: dict[tuple, int] = {}  # a member's row: one per distinct crop (inversion), per pair and role (gen)
        for index in chunk:
            for role, (crop, key) in enumerate(zip(crops[index], _keys(crops[index], index, settings.mode))):
                if key not in rows:
                    rows[key] = batch.add_member(Member(crop.caption.text, crop.length, noise[index][role],
                                                        settings.mode == "inversion"))
            leader, follower = (rows[k] for k in _keys(crops[index], index, settings.mode))
            batch.add_transfer(leader, [[follower]])
        keep = settings.mode == "gen"
        result = runtime.model.normaliser.denormalise(
            sample(runtime.model, runtime.encoder, batch, window, keep_members=keep, dtype=runtime.dtype,
                   device=runtime.device, hard_attention=hard_attention).float()).cpu().numpy()
        members = len(batch.members) if keep else 0
        for slot, index in enumerate(chunk):
            outputs.append(result[members + slot, : crops[index][0].length])
            if keep:
                leader, follower = (rows[k] for k in _keys(crops[index], index, settings.mode))
                lead, follow = crops[index]
                references[index] = (result[leader, : lead.length], result[follower, : follow.length])
        log.info("transferred %d of %d pairs%s", chunk.stop, len(crops),
                 " (latent nearest neighbour)" if hard_attention else "")
    return outputs


def _keys(pair: tuple[Crop, Crop], index: int, mode: str) -> list[tuple]:
    keys = [(c.item.name, c.start, c.length, index, role) for role, c in enumerate(pair)]
    return [k[:3] for k in keys] if mode == "inversion" else keys


def _members(runtime: Runtime, crops: Sequence[tuple[Crop, Crop]], settings: MtbSettings, cache_dir: Path | None,
             ) -> tuple[list[tuple[torch.Tensor, torch.Tensor]], list[tuple[np.ndarray, np.ndarray]]]:
    """Each pair's leader and follower noise, and the motions the figures compare with (the dataset's crops; in gen
    mode replaced by the generated members once sampled)."""
    references = [(lead.features, follow.features) for lead, follow in crops]
    if settings.mode == "gen":
        width = runtime.model.denoiser.config.n_features
        draws = [tuple(torch.randn(c.length, width, generator=torch.Generator().manual_seed(
                           settings.seed * 100_003 + 2 * index + role)) for role, c in enumerate(pair))
                 for index, pair in enumerate(crops)]
        return draws, references
    unique = {}
    for pair in crops:
        for crop in pair:
            unique.setdefault((crop.item.name, crop.start, crop.length), crop)
    requests = [InversionRequest(MotionFile(Path(f"{name}[{start}:{start + length}]"), crop.features,
                                            crop.caption.text, content_hash(crop.features.tobytes())),
                                 crop.caption.text)
                for (name, start, length), crop in unique.items()]
    log.info("inverting %d distinct motions", len(requests))
    records = dict(zip(unique, cached_inversions(runtime, requests, cache_dir)))
    noise = [tuple(torch.from_numpy(records[(c.item.name, c.start, c.length)].noise) for c in pair) for pair in crops]
    return noise, references


def _figures(outputs: Sequence[np.ndarray], references: Sequence[tuple[np.ndarray, np.ndarray]],
             padding: np.ndarray | None) -> dict:
    """The similarities over the references' valid frames, or with them padded to 196 frames of `padding` (what
    the published code compares with: its padding is zero in normalised space, the mean once unnormalised)."""
    rows = []
    for out, (leader, follower) in zip(outputs, references):
        lead, follow = (leader, follower) if padding is None else (_padded(m, padding) for m in (leader, follower))
        rows.append((metrics.leader_contact_similarity(out, leader),
                     metrics.follower_similarity(out, lead, follow, ROTATIONS),
                     metrics.follower_similarity(out, lead, follow, POSITIONS),
                     metrics.leader_trajectory_distance(out, leader)))
    return {"pairs": len(rows), **dict(zip(FIGURES, np.mean(rows, axis=0).tolist()))}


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
        return {"fid": t2m_metrics.fid(truth, motion), "matching_score": matched.score,
                **{f"r_precision_top{k + 1}": value for k, value in enumerate(matched.r_precision)},
                "diversity": t2m_metrics.diversity(motion, times, np.random.RandomState(self.settings.seed))}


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
    columns = [("leader_contact", "leader contact ↑"), ("follower_rotation", "follower rotation ↑"),
               ("follower_location", "follower location ↑"), ("leader_trajectory_m", "leader trajectory m ↓"),
               ("fid", "FID ↓"), ("r_precision_top1", "R top1 ↑"), ("r_precision_top2", "R top2 ↑"),
               ("r_precision_top3", "R top3 ↑"), ("matching_score", "matching ↓"), ("diversity", "diversity →")]
    shown = [(key, title) for key, title in columns if any(key in row for row in methods.values())]
    lines = [f"# momo eval mtb — {Path(report['model']['source']).name}, {report['settings']['mode']} mode", "",
             f"{report['data']['scored']} of {report['data']['pairs']} pairs, {report['evaluation']} evaluation; "
             f"model `{report['model']['hash'][:12]}`, toolkit {report['toolkit_version']}.", "",
             "| method | " + " | ".join(title for _, title in shown) + " |",
             "|---|" + "---:|" * len(shown)]
    for method, row in methods.items():
        cells = [f"{row[key]:.3f}" if key in row else "" for key, _ in shown]
        lines.append(f"| {method} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"

