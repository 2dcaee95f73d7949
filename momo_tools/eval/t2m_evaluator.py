"""The T2M text/motion evaluator (Guo et al. 2022) that MoMo and MDM report FID, R-precision, matching score and
diversity with, re-implemented to load the published `finest.tar`.

Three networks: a movement encoder (two strided 1-D convolutions, 4 frames -> 1 step, then a linear), a motion
encoder (a bidirectional GRU over the first `length // 4` steps, from a learned initial state) and a text encoder
(word vector + a linear of the POS one-hot, a bidirectional GRU over the caption's tokens). Both GRU encoders end in
linear, LayerNorm, LeakyReLU(0.2), linear to a shared 512-d space. Sizes are read from the weights.

Inputs follow the published evaluation: captions as HumanML3D token lines (`word/POS`), padded to sos + at most 20
tokens + eos + unk; motions normalised with the evaluator's own mean/std (not HumanML3D's), cropped to a multiple of
4 frames and padded with zeros to 196 frames. The padding is fed to the convolutions (frames L .. L+2 change the
embedding), exactly as published.
"""

from __future__ import annotations

import random
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import Tensor, nn

from momo_tools.errors import InputError, MomoError
from momo_tools.io.word_vectors import WordVectors
from momo_tools.motion.features import POSE

UNIT_LENGTH = 4
MAX_MOTION_FRAMES = 196
MAX_TEXT_TOKENS = 20
POS = (
    "VERB",
    "NOUN",
    "DET",
    "ADP",
    "NUM",
    "AUX",
    "PRON",
    "ADJ",
    "ADV",
    "Loc_VIP",
    "Body_VIP",
    "Obj_VIP",
    "Act_VIP",
    "Desc_VIP",
    "OTHER",
)
# Words whose POS slot is their list's, whatever their tag; looked up in this order.
VIP_WORDS = {
    "Loc_VIP": (
        "left",
        "right",
        "clockwise",
        "counterclockwise",
        "anticlockwise",
        "forward",
        "back",
        "backward",
        "up",
        "down",
        "straight",
        "curve",
    ),
    "Body_VIP": (
        "arm",
        "chin",
        "foot",
        "feet",
        "face",
        "hand",
        "mouth",
        "leg",
        "waist",
        "eye",
        "knee",
        "shoulder",
        "thigh",
    ),
    "Obj_VIP": ("stair", "dumbbell", "chair", "window", "floor", "car", "ball", "handrail", "baseball", "basketball"),
    "Act_VIP": (
        "walk",
        "run",
        "swing",
        "pick",
        "bring",
        "kick",
        "put",
        "squat",
        "throw",
        "hop",
        "dance",
        "jump",
        "turn",
        "stumble",
        "stop",
        "sit",
        "lift",
        "lower",
        "raise",
        "wash",
        "stand",
        "kneel",
        "stroll",
        "rub",
        "bend",
        "balance",
        "flap",
        "jog",
        "shuffle",
        "lean",
        "rotate",
        "spin",
        "spread",
        "climb",
    ),
    "Desc_VIP": (
        "slowly",
        "carefully",
        "fast",
        "careful",
        "slow",
        "quickly",
        "happy",
        "angry",
        "sad",
        "happily",
        "angrily",
        "sadly",
    ),
}


class MovementEncoder(nn.Module):
    def __init__(self, features: int, hidden: int, latent: int) -> None:
        super().__init__()
        self.main = nn.Sequential(
            nn.Conv1d(features, hidden, 4, 2, 1),
            nn.Dropout(0.2),
            nn.LeakyReLU(0.2, inplace=True),
            nn.Conv1d(hidden, latent, 4, 2, 1),
            nn.Dropout(0.2),
            nn.LeakyReLU(0.2, inplace=True),
        )
        self.out_net = nn.Linear(latent, latent)

    def forward(self, motion: Tensor) -> Tensor:
        """[B, T, F] normalised features (the first F) -> [B, T / 4, latent]."""
        return self.out_net(self.main(motion.permute(0, 2, 1)).permute(0, 2, 1))


def _head(inputs: int, hidden: int, output: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Linear(inputs, hidden), nn.LayerNorm(hidden), nn.LeakyReLU(0.2, inplace=True), nn.Linear(hidden, output)
    )


class _BiGRUEncoder(nn.Module):
    """A bidirectional GRU from a learned initial state over each sequence's first `lengths` steps; its last forward
    and backward states go through the head."""

    def __init__(self, inputs: int, hidden: int, output: int, head_hidden: int) -> None:
        super().__init__()
        self.gru = nn.GRU(inputs, hidden, batch_first=True, bidirectional=True)
        self.hidden = nn.Parameter(torch.zeros(2, 1, hidden))
        self.output_net = _head(2 * hidden, head_hidden, output)

    def encode(self, sequence: Tensor, lengths: Tensor) -> Tensor:
        packed = nn.utils.rnn.pack_padded_sequence(sequence, lengths.cpu(), batch_first=True, enforce_sorted=False)
        _, last = self.gru(packed, self.hidden.repeat(1, sequence.shape[0], 1))
        return self.output_net(torch.cat([last[0], last[1]], dim=-1))


class TextEncoder(_BiGRUEncoder):
    def __init__(self, word: int, pos: int, hidden: int, output: int) -> None:
        super().__init__(hidden, hidden, output, output)
        self.pos_emb = nn.Linear(pos, word)
        self.input_emb = nn.Linear(word, hidden)

    def forward(self, words: Tensor, pos: Tensor, lengths: Tensor) -> Tensor:
        return self.encode(self.input_emb(words + self.pos_emb(pos)), lengths)


class MotionEncoder(_BiGRUEncoder):
    def __init__(self, movement: int, hidden: int, output: int) -> None:
        super().__init__(hidden, hidden, output, hidden)
        self.input_emb = nn.Linear(movement, hidden)

    def forward(self, movements: Tensor, steps: Tensor) -> Tensor:
        return self.encode(self.input_emb(movements), steps)


@dataclass
class T2MEvaluator:
    movement: MovementEncoder
    text: TextEncoder
    motion: MotionEncoder

    @torch.no_grad()
    def text_embeddings(self, words: Tensor, pos: Tensor, lengths: Sequence[int]) -> Tensor:
        """[B, 22, 300] word vectors, [B, 22, 15] POS one-hots, sentence lengths -> [B, 512], in input order."""
        return self.text(words.float(), pos.float(), torch.as_tensor(lengths))

    @torch.no_grad()
    def motion_embeddings(self, motions: Tensor, lengths: Sequence[int]) -> Tensor:
        """[B, 196, 263] evaluator-normalised, zero-padded motions and their lengths (multiples of 4) -> [B, 512]."""
        movements = self.movement(motions[..., POSE].float())  # all but the four foot contacts
        return self.motion(movements, torch.as_tensor(lengths) // UNIT_LENGTH)


def load_evaluator(path: str | Path) -> T2MEvaluator:
    """The evaluator of a published `finest.tar` (or a folder holding one), in eval mode, float32."""
    path = Path(path)
    if path.is_dir():
        found = sorted(path.rglob("finest.tar"))
        if not found:
            raise InputError(path, "no finest.tar below this folder (the T2M evaluator's text_mot_match/model/)")
        path = found[0]
    try:
        checkpoint = torch.load(path, map_location="cpu", weights_only=True)
        movement, text, motion = (checkpoint[k] for k in ("movement_encoder", "text_encoder", "motion_encoder"))
        shapes = {
            "features": movement["main.0.weight"].shape[1],
            "hidden": movement["main.0.weight"].shape[0],
            "latent": movement["out_net.weight"].shape[0],
            "word": text["pos_emb.weight"].shape[0],
            "pos": text["pos_emb.weight"].shape[1],
            "text_hidden": text["input_emb.weight"].shape[0],
            "output": text["output_net.3.weight"].shape[0],
            "motion_hidden": motion["input_emb.weight"].shape[0],
        }
        evaluator = T2MEvaluator(
            MovementEncoder(shapes["features"], shapes["hidden"], shapes["latent"]),
            TextEncoder(shapes["word"], shapes["pos"], shapes["text_hidden"], shapes["output"]),
            MotionEncoder(shapes["latent"], shapes["motion_hidden"], shapes["output"]),
        )
        for module, state in ((evaluator.movement, movement), (evaluator.text, text), (evaluator.motion, motion)):
            module.load_state_dict({k: v.float() for k, v in state.items()})
            module.eval()
    except InputError:
        raise
    except Exception as error:  # torch raises many kinds for a file that is not this checkpoint
        raise InputError(path, f"not a T2M evaluator checkpoint ({type(error).__name__}: {error})") from None
    return evaluator


def caption_inputs(tokens: Sequence[str], vectors: WordVectors) -> tuple[np.ndarray, np.ndarray, int]:
    """Word vectors [22, D] (float32), POS one-hots [22, 15] (float64) and the sentence length of a HumanML3D token
    line (`["a/DET", "person/NOUN", ...]`): sos + at most 20 tokens + eos, padded with unk."""
    kept = list(tokens[:MAX_TEXT_TOKENS])
    padded = ["sos/OTHER"] + kept + ["eos/OTHER"]
    length = len(padded)
    padded += ["unk/OTHER"] * (MAX_TEXT_TOKENS + 2 - length)
    words = np.zeros((len(padded), vectors.vectors.shape[1]), dtype=np.float32)
    pos = np.zeros((len(padded), len(POS)))
    for row, token in enumerate(padded):
        word, _, tag = token.partition("/")
        if word in vectors:
            words[row] = vectors[word]
            slot = next((name for name, listed in VIP_WORDS.items() if word in listed), tag)
            pos[row, POS.index(slot) if slot in POS else POS.index("OTHER")] = 1.0
        else:
            words[row] = vectors["unk"]
            pos[row, POS.index("OTHER")] = 1.0
    return words, pos, length


def draw_item(
    captions: Sequence[str],
    frames: int,
    numpy_rng: np.random.RandomState,
    python_rng: random.Random,
) -> tuple[str, int, int]:
    """(caption, crop start, crop length) of a test item as the published evaluation loader draws them: a caption
    (Python's generator), then "single" with probability 2/3 or "double" (numpy's legacy generator) for a crop of
    floor(n / 4) or floor(n / 4) - 1 units of 4 frames, then its start (Python's generator). Ground-truth metrics
    inherit this randomness."""
    caption = python_rng.choice(list(captions))
    coin = numpy_rng.choice(["single", "single", "double"])
    units = frames // UNIT_LENGTH - (1 if coin == "double" else 0)
    length = units * UNIT_LENGTH
    return caption, python_rng.randint(0, frames - length), length


def published_order(sentence_lengths: Sequence[int], motion_lengths: Sequence[int]) -> np.ndarray:
    """The order in which the published evaluation returns a batch's embeddings: sorted by sentence length (longest
    first, stable), then by motion length (longest first, numpy's argsort reversed, which is not stable). Embeddings
    do not depend on it, but the order of collected activations decides which rows diversity draws."""
    by_sentence = sorted(range(len(sentence_lengths)), key=lambda i: sentence_lengths[i], reverse=True)
    by_motion = np.argsort(np.asarray(motion_lengths)[by_sentence])[::-1]
    return np.asarray(by_sentence)[by_motion]


def motion_input(features: np.ndarray, mean: np.ndarray, std: np.ndarray) -> np.ndarray:
    """[196, 263] float64: the features normalised with the evaluator's statistics, then zero-padded to 196 frames
    (already cropped: at most 196 frames, a multiple of 4)."""
    if len(features) > MAX_MOTION_FRAMES or len(features) % UNIT_LENGTH:
        raise MomoError(
            f"a motion of {len(features)} frames: crop it to a multiple of {UNIT_LENGTH}, at most {MAX_MOTION_FRAMES}"
        )
    padded = np.zeros((MAX_MOTION_FRAMES, features.shape[1]))
    padded[: len(features)] = (features - mean) / std
    return padded
