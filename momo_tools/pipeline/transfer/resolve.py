"""Stage 1, resolve: every distinct member of the jobs read, drawn or inverted once.

A noise cache is read; a prompt's noise is drawn from its seed; motion files are inverted together, through the
cache directory. A job whose member cannot be used fails alone, with its error."""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np
import torch

from momo_tools.errors import InputError
from momo_tools.io.motion_files import read_motion
from momo_tools.pipeline.inversion import InversionRequest, cached_inversions, prompt_of
from momo_tools.pipeline.runtime import Runtime
from momo_tools.pipeline.transfer.jobs import PROMPT_PREFIX, MemberSpec, TransferJob
from momo_tools.pipeline.transfer.settings import TransferSettings
from momo_tools.transfer.momo import Member

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ResolvedMember:
    """A member ready to denoise (its prompt, length, normalised noise), with what the pipeline adds: its
    description for the sidecar, its bent copies' noise, and for a motion file its features (the root motion that
    `direction path` copies and the stances planting holds)."""

    member: Member
    description: dict
    bent: list[torch.Tensor] = field(default_factory=list)
    features: np.ndarray | None = None


Members = dict[MemberSpec, ResolvedMember]


def resolve_members(
    runtime: Runtime,
    jobs: Sequence[TransferJob],
    settings: TransferSettings,
) -> tuple[Members, dict[int, InputError]]:
    """Every member of the jobs, and the errors of the jobs (by index) whose members cannot be used."""
    method = settings.method
    members: Members = {}
    failures: dict[int, InputError] = {}
    motions: dict[MemberSpec, InversionRequest] = {}
    # A motion that follows in any job gets its bent copies, even where another job has it lead.
    following = {spec for job in jobs for spec in job.followers}
    for index, job in enumerate(jobs):
        for spec in (job.leader,) + job.followers:
            rates = method.bend_rates if spec in following else ()
            group = (
                [replace(spec, draw=k) for k in range(method.followers_per_prompt)]
                if spec.is_prompt and spec in job.followers
                else [spec]
            )
            for one in group:
                if one in members or one in motions:
                    continue
                try:
                    if one.is_prompt:
                        members[one] = _generated(runtime, one)
                    elif not one.is_motion_file:
                        members[one] = _from_cache(runtime, one, rates)
                    else:
                        motion = read_motion(one.source, one.reading or settings.reading)
                        motions[one] = InversionRequest(
                            motion, prompt_of(one.source, one.prompt or motion.caption), rates
                        )
                except InputError as error:
                    failures[index] = error
                    log.warning("skipped a job: %s", error)
    if motions:
        specs = list(motions)
        records = cached_inversions(runtime, [motions[s] for s in specs], settings.cache_dir)
        for spec, record in zip(specs, records):
            members[spec] = ResolvedMember(
                Member(record.prompt, record.length, torch.from_numpy(record.noise), True),
                {"source": spec.source, "kind": "inverted", "prompt": record.prompt, "source_hash": record.source_hash},
                [torch.from_numpy(copy.noise) for copy in record.bent_copies],
                motions[spec].motion.features,
            )
    return members, failures


def _generated(runtime: Runtime, spec: MemberSpec) -> ResolvedMember:
    prompt = spec.source[len(PROMPT_PREFIX) :].strip()
    if not prompt:
        raise InputError(spec.source, "an empty prompt")
    generator = torch.Generator().manual_seed(spec.seed * 1000 + spec.draw)
    noise = torch.randn(spec.length, runtime.model.denoiser.config.n_features, generator=generator)
    return ResolvedMember(
        Member(prompt, spec.length, noise, False),
        {
            "source": spec.source,
            "kind": "generated",
            "prompt": prompt,
            "seed": spec.seed,
            "copy": spec.draw,
            "frames": spec.length,
        },
    )


def _from_cache(runtime: Runtime, spec: MemberSpec, bend_rates: tuple[float, ...]) -> ResolvedMember:
    record = runtime.read_cache(spec.source)
    if bend_rates and not record.bent_copies:
        raise InputError(spec.source, "has no bent copies", needs="rotations")
    bent = [torch.from_numpy(c.noise) for c in record.bent_copies] if bend_rates else []
    return ResolvedMember(
        Member(record.prompt, record.length, torch.from_numpy(record.noise), record.kind == "inverted"),
        {"source": spec.source, "kind": record.kind, "prompt": record.prompt, "source_hash": record.source_hash},
        bent,
    )
