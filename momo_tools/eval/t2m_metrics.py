"""Text-to-motion metrics on T2M evaluator embeddings, computed as the published evaluation computes them: FID,
R-precision (top 1-3 within batches of 32), matching score, diversity, multimodality, and the transfer benchmark's
negative-samples variant.

Conventions that change the digits: distances are sqrt(|a|^2 + |b|^2 - 2 a.b) in the embeddings' float32; means stay
float32 and covariances are unbiased float64; diversity and multimodality draw their pairs with the legacy numpy
generator (`rng.choice(n, k, replace=False)` twice); R-precision is only comparable at batch size 32.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import linalg

from momo_tools.errors import MomoError

R_PRECISION_BATCH = 32
TOP_K = 3


def distance_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Euclidean distances [len(a), len(b)] in the inputs' dtype, summed in the published order."""
    squared = -2 * (a @ b.T) + np.sum(np.square(a), axis=1, keepdims=True) + np.sum(np.square(b), axis=1)
    return np.sqrt(squared)


def _top_k_hits(distances: np.ndarray, k: int = TOP_K) -> np.ndarray:
    """[k] how many rows find their own column (the diagonal) among their k nearest."""
    order = np.argsort(distances, axis=1)
    own = order == np.arange(len(distances))[:, None]
    return np.array([own[:, : j + 1].any(axis=1).sum() for j in range(k)])


@dataclass(frozen=True)
class Matching:
    score: float  # mean distance of each text to its own motion
    r_precision: tuple[float, ...]  # top-1 .. top-k


def matching(text: np.ndarray, motion: np.ndarray, batch: int = R_PRECISION_BATCH) -> Matching:
    """Matching score and R-precision over consecutive batches of `batch` pairs (a last partial batch is dropped,
    as the evaluation loaders drop it)."""
    batches = len(text) // batch
    if batches == 0:
        raise MomoError(f"{len(text)} pairs: R-precision needs at least one batch of {batch}")
    trace, hits = np.float32(0), np.zeros(TOP_K, dtype=np.int64)
    for index in range(batches):
        rows = slice(index * batch, (index + 1) * batch)
        distances = distance_matrix(text[rows], motion[rows])
        trace += np.trace(distances)
        hits += _top_k_hits(distances)
    count = batches * batch
    return Matching(float(trace / count), tuple(float(h) / count for h in hits))


def matching_against_ground_truth(
    generated_text: np.ndarray, generated_motion: np.ndarray, truth_motion: np.ndarray, batch: int = R_PRECISION_BATCH
) -> Matching:
    """The transfer benchmark's variant: each generated text ranks its own generated motion among the batch's
    ground-truth motions (its own column replaced); ground-truth texts play no part."""
    batches = min(len(generated_text), len(truth_motion)) // batch
    if batches == 0:
        raise MomoError(
            f"{min(len(generated_text), len(truth_motion))} pairs: R-precision needs at least one batch of {batch}"
        )
    trace, hits = np.float32(0), np.zeros(TOP_K, dtype=np.int64)
    for index in range(batches):
        rows = slice(index * batch, (index + 1) * batch)
        distances = distance_matrix(generated_text[rows], truth_motion[rows])
        own = distance_matrix(generated_text[rows], generated_motion[rows])
        np.fill_diagonal(distances, np.diag(own))
        trace += np.trace(distances)
        hits += _top_k_hits(distances)
    count = batches * batch
    return Matching(float(trace / count), tuple(float(h) / count for h in hits))


def activation_statistics(activations: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(mean in the activations' dtype, unbiased covariance in float64)."""
    return np.mean(activations, axis=0), np.cov(activations, rowvar=False)


def frechet_distance(
    mu1: np.ndarray, sigma1: np.ndarray, mu2: np.ndarray, sigma2: np.ndarray, eps: float = 1e-6
) -> float:
    """|mu1 - mu2|^2 + tr(S1) + tr(S2) - 2 tr sqrt(S1 S2); the ground truth's statistics go first."""
    mu1, mu2 = np.atleast_1d(mu1), np.atleast_1d(mu2)
    sigma1, sigma2 = np.atleast_2d(sigma1), np.atleast_2d(sigma2)
    difference = mu1 - mu2
    root = linalg.sqrtm(sigma1.dot(sigma2))
    if not np.isfinite(root).all():
        offset = np.eye(sigma1.shape[0]) * eps
        root = linalg.sqrtm((sigma1 + offset).dot(sigma2 + offset))
    if np.iscomplexobj(root):
        if not np.allclose(np.diagonal(root).imag, 0, atol=1e-3):
            raise ValueError(
                f"the covariances' product has a square root with imaginary part {np.max(np.abs(root.imag)):g}"
            )
        root = root.real
    return float(difference.dot(difference) + np.trace(sigma1) + np.trace(sigma2) - 2 * np.trace(root))


def fid(truth: np.ndarray, generated: np.ndarray) -> float:
    return frechet_distance(*activation_statistics(truth), *activation_statistics(generated))


def diversity(activations: np.ndarray, times: int, rng: np.random.RandomState) -> float:
    """Mean distance between `times` pairs of rows, each side drawn without repeats (a row may meet itself)."""
    if len(activations) < times:
        raise MomoError(f"{len(activations)} samples: diversity needs at least {times}")
    first = rng.choice(len(activations), times, replace=False)
    second = rng.choice(len(activations), times, replace=False)
    return float(np.linalg.norm(activations[first] - activations[second], axis=1).mean())


def multimodality(activations: np.ndarray, times: int, rng: np.random.RandomState) -> float:
    """[texts, repeats, D]: mean distance between `times` pairs of repeats of the same text."""
    repeats = activations.shape[1]
    if repeats < times:
        raise MomoError(f"{repeats} repeats per text: multimodality needs at least {times}")
    first = rng.choice(repeats, times, replace=False)
    second = rng.choice(repeats, times, replace=False)
    return float(np.linalg.norm(activations[:, first] - activations[:, second], axis=2).mean())
