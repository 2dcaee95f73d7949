"""Stage 1, resolve: every distinct member of the jobs read, drawn or inverted once.

`read_members` reads them all and describes each as its outputs' sidecars will (so a kept output can be recognised
before any network pass): a noise cache is read, a prompt's noise drawn from its seed, a motion file read and
converted. `invert_members` then inverts the motion files that the jobs left to do need, through the cache
directory. A job whose member cannot be used fails alone, with its error."""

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
from momo_tools.pipeline.transfer.settings import TransferMethod, TransferSettings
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


@dataclass(frozen=True)
class PendingInversion:
    """A motion file read and described, its inversion not yet looked up or computed."""

    request: InversionRequest
    description: dict


ReadMembers = dict[MemberSpec, ResolvedMember | PendingInversion]


def read_members(
    runtime: Runtime,
    jobs: Sequence[TransferJob],
    settings: TransferSettings,
) -> tuple[ReadMembers, dict[int, InputError]]:
    """Every member of the jobs read and described, and the errors of the jobs (by index) whose members cannot be
    used."""
    members: ReadMembers = {}
    failures: dict[int, InputError] = {}
    # A motion that follows in any job gets its bent copies, even where another job has it lead.
    following = {spec for job in jobs for spec in job.followers}
    for index, job in enumerate(jobs):
        for one in specs_of(job, settings.method):
            if one in members:
                continue
            rates = settings.method.bend_rates if replace(one, draw=0) in following else ()
            try:
                if one.is_prompt:
                    members[one] = _generated(runtime, one)
                elif not one.is_motion_file:
                    members[one] = _from_cache(runtime, one, rates)
                else:
                    motion = read_motion(one.source, one.reading or settings.reading)
                    prompt = prompt_of(one.source, one.prompt or motion.caption)
                    members[one] = PendingInversion(
                        InversionRequest(motion, prompt, rates),
                        {
                            "source": one.source,
                            "kind": "inverted",
                            "prompt": prompt,
                            "source_hash": motion.content_hash,
                        },
                    )
            except InputError as error:
                failures[index] = error
                log.warning("skipped a job: %s", error)
    return members, failures


def specs_of(job: TransferJob, method: TransferMethod) -> list[MemberSpec]:
    """The members a job denoises: its leader and followers, a generated follower as its `followers_per_prompt`
    draws."""
    specs = [job.leader]
    for spec in job.followers:
        specs += [replace(spec, draw=k) for k in range(method.followers_per_prompt)] if spec.is_prompt else [spec]
    return specs


def invert_members(
    runtime: Runtime, members: ReadMembers, jobs: Sequence[TransferJob], settings: TransferSettings
) -> Members:
    """The members of `jobs` ready to denoise: their motion files inverted (or their inversions read from the
    cache)."""
    ready: Members = {}
    pending: list[tuple[MemberSpec, PendingInversion]] = []
    for spec in dict.fromkeys(spec for job in jobs for spec in specs_of(job, settings.method)):
        member = members[spec]
        if isinstance(member, PendingInversion):
            pending.append((spec, member))
        else:
            ready[spec] = member
    records = cached_inversions(runtime, [read.request for _, read in pending], settings.cache_dir)
    for (spec, read), record in zip(pending, records):
        ready[spec] = ResolvedMember(
            Member(record.prompt, record.length, torch.from_numpy(record.noise), True),
            read.description,
            [torch.from_numpy(copy.noise) for copy in record.bent_copies],
            read.request.motion.features,
        )
    return ready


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
