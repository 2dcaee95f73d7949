"""Many MoMo transfers, batched: jobs that share a leader or follower share its network passes.

A member (leader or follower) is a noise cache (`.h5`), a motion file (inverted through the cache directory), or
`prompt:TEXT` (generated from a seed). Identical members across jobs become one batch row. Each follower of a job
gives one output; its follower group holds the follower itself plus its bent copies (`rotations`, inverted members)
or its other seeds (`followers_per_prompt`, generated members).
"""

from __future__ import annotations

import json
import logging
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import torch

from momo_tools import __version__
from momo_tools.errors import InputError, SettingError
from momo_tools.io.atomic import save_npy, save_text
from momo_tools.io.motion_files import read_motion
from momo_tools.io.motion_in import LoadOptions, parse_trim
from momo_tools.io.outputs import (
    check_writable,
    refuse_duplicates,
    refuse_inputs_as_outputs,
)
from momo_tools.motion.features import CONTACTS, FPS
from momo_tools.motion.foot_lock import ankle_strides
from momo_tools.motion.humanml3d import recover_from_ric
from momo_tools.motion.planting import plant_feet
from momo_tools.motion.smoothing import smooth_body
from momo_tools.pipeline.export import foot_lock_record, leader_guide
from momo_tools.pipeline.inversion import InversionRequest, cached_inversions, prompt_of
from momo_tools.pipeline.runtime import Runtime
from momo_tools.progress import progress
from momo_tools.transfer.direction import apply_direction, direction_channels
from momo_tools.transfer.momo import Member, TransferBatch, sample
from momo_tools.transfer.sampling import Imposition
from momo_tools.transfer.window import TransferWindow

log = logging.getLogger(__name__)

PROMPT_PREFIX = "prompt:"
MEMBER_SUFFIXES = (".leader.npy", ".follower.npy")  # `write_members`: the leader's and first follower's files


@dataclass(frozen=True)
class MemberSpec:
    """Where a member comes from. `seed` and `copy` only matter for generated members."""

    source: str          # a path, or "prompt:TEXT"
    seed: int = 0
    length: int = 120    # frames of a generated member
    copy: int = 0
    prompt: str | None = None  # a motion file's prompt (default: its caption sidecar, else none)
    reading: LoadOptions | None = None  # how to read a motion file (default: the settings' reading options)

    @property
    def is_prompt(self) -> bool:
        return self.source.startswith(PROMPT_PREFIX)

    @property
    def is_motion_file(self) -> bool:
        """A motion file (inverted here), whose features lend `direction path` and the planting their leader's."""
        return not self.is_prompt and not self.source.endswith(".h5")


@dataclass(frozen=True)
class TransferJob:
    leader: MemberSpec
    followers: tuple[MemberSpec, ...]
    outputs: tuple[Path, ...]  # one per follower
    prompt: str | None = None  # the outputs' prompt (default: each follower's)
    hard_attention: bool = False  # the latent nearest-neighbour baseline (MixedAttention.hard), for evaluation


@dataclass(frozen=True)
class TransferSettings:
    guidance: float = 2.5
    window: TransferWindow | None = None
    direction: str = "path"          # none, copy or path: the leader's root channels onto the output (direction.py)
    rotations: tuple[float, ...] = ()
    followers_per_prompt: int = 1
    cache_dir: Path | None = None
    batch_rows: int = 64
    bvh: bool = False   # also write <out>.bvh (momo export)
    foot_lock: bool = True  # the BVH's feet held where planted
    lock_by: str = "leader"  # whose contacts the foot lock follows: the leader's or the output's own
    gif: bool = False   # also write <out>.gif: leader | follower | output (momo render)
    html: bool = False  # also write <out>.html: leader | follower | output in 3-D (momo view)
    reading: LoadOptions = LoadOptions()  # how motion files are read (momo convert's options)
    plant: bool = True  # feet planted in the output's x0 while denoising (motion/planting.py), by `lock_by`'s contacts
    write_members: bool = False  # also write <out>.leader.npy, <out>.follower.npy: the members as denoised here
    smooth: float = 0.75  # a Gaussian of this many frames over the output's body (motion/smoothing.py), feet replanted


@dataclass
class ResolvedMember:
    """A member read or drawn: its normalised noise, prompt, length, bent copies and description for the sidecar, and
    for a motion file its features (the root motion that `direction path` copies)."""

    noise: torch.Tensor
    prompt: str
    length: int
    inverted: bool
    description: dict
    bent: list[torch.Tensor] = field(default_factory=list)
    features: np.ndarray | None = None


@dataclass(frozen=True)
class JobResult:
    job: TransferJob
    written: tuple[Path, ...]
    error: InputError | None = None


def written_paths(path: Path, extras: Sequence[str] = ()) -> list[Path]:
    """Every file one output writes: the features, their JSON sidecar, and the extras asked for (".bvh", ".gif",
    ".html")."""
    return [path, path.with_suffix(".json")] + [path.with_suffix(suffix) for suffix in extras]


def planting_record(settings: TransferSettings, leader: MemberSpec) -> str | bool:
    """What `plant` did to an output, as its sidecar says (False: not planted): a resumed run redoes an output planted
    otherwise, e.g. before swings were retimed."""
    if not settings.plant:
        return False
    if settings.lock_by == "leader":
        whose = "the leader's" if leader.is_motion_file else "the denoised leader's"
        return f"stances held by {whose} contacts, swings at its pace"
    return "stances held by the output's own contacts"


def output_is_current(runtime: Runtime, job: TransferJob, settings: TransferSettings,
                      members: Sequence[dict]) -> bool:
    """Whether the job's first output, its sidecar (and with `write_members` its members' files) are there and the
    sidecar says this model made it with these settings from a leader and follower whose descriptions hold
    `members` (e.g. `{"source_hash": ...}` each): a resumed evaluation keeps such an output instead of redoing it."""
    path = job.outputs[0]
    try:
        sidecar = json.loads(path.with_suffix(".json").read_text())
        for written in [path] + ([path.with_suffix(s) for s in MEMBER_SUFFIXES] if settings.write_members else []):
            np.load(written, mmap_mode="r")  # whole and readable, without reading it
    except (OSError, ValueError):
        return False
    window = settings.window or TransferWindow.of_model(runtime.model)
    specs = (job.leader, job.followers[0])
    guidance = settings.guidance if all(spec.is_prompt for spec in specs) else None  # generated: the given scale
    return (runtime.made(sidecar.get("model", {}))
            and sidecar.get("direction") == settings.direction
            and sidecar.get("planted", False) == planting_record(settings, job.leader)
            and sidecar.get("rotations") == list(settings.rotations)
            and sidecar.get("smooth", 0.0) == settings.smooth
            and sidecar.get("attention", "mixed").startswith("hard") == job.hard_attention
            and sidecar.get("window") == {"layers": sorted(window.layers), "steps": sorted(window.steps)}
            and (guidance is None or sidecar.get("guidance") == guidance)
            and all(expect.items() <= sidecar.get(role, {}).items()
                    for expect, role in zip(members, ("leader", "follower"))))


def check_outputs(jobs: Sequence[TransferJob], *, extras: Sequence[str] = (),
                  extra_inputs: Sequence[Path] = (), within: Path | None = None) -> None:
    """Before any work: no output is an input (a member file, its cache, the manifest), no two outputs coincide,
    outputs stay inside `within` (a manifest's folder) when it is given, and every one can be written."""
    inputs = list(extra_inputs) + [Path(spec.source) for job in jobs for spec in (job.leader,) + job.followers
                                   if not spec.is_prompt]
    outputs = [written for job in jobs for path in job.outputs for written in written_paths(path, extras)]
    refuse_inputs_as_outputs(outputs, inputs)
    refuse_duplicates(outputs, "transfer output")
    for path in outputs:
        if within is not None and not path.resolve().is_relative_to(within.resolve()):
            raise InputError(path, f"lies outside the manifest's folder {within}", needs="outputs_anywhere")
        check_writable(path)


def share_of(jobs: Sequence[TransferJob], rank: int, world: int) -> list[TransferJob]:
    """Process `rank`'s share of a manifest run by `world` processes (torchrun's RANK, WORLD_SIZE).

    Jobs with the same leader stay together, so their shared passes are not repeated on several processes; each group
    goes to the process with the fewest jobs so far. Every process computes the same split.
    """
    groups: dict[MemberSpec, list[TransferJob]] = {}
    for job in jobs:
        groups.setdefault(job.leader, []).append(job)
    shares: list[list[TransferJob]] = [[] for _ in range(world)]
    for group in groups.values():
        min(shares, key=len).extend(group)
    return shares[rank]


def run_transfer_jobs(runtime: Runtime, jobs: Sequence[TransferJob], settings: TransferSettings) -> list[JobResult]:
    """Resolve every member once, then run the jobs in batches of at most `batch_rows` rows; failed jobs are skipped."""
    members, failures = _resolve_members(runtime, jobs, settings)
    results = [JobResult(job, (), failures[index]) for index, job in enumerate(jobs) if index in failures]
    runnable = [job for index, job in enumerate(jobs) if index not in failures]
    batches = _batches(runnable, settings, members)
    for number, batch in enumerate(batches, 1):
        written = _run_batch(runtime, batch, members, settings, f"batch {number}/{len(batches)}")
        for job in batch:
            results.append(JobResult(job, written[job]))
            log.info("wrote %s", ", ".join(map(str, written[job])))
    return results


def _group(spec: MemberSpec, settings: TransferSettings, members: dict) -> list[tuple[MemberSpec, int]]:
    """The rows an output follows for follower `spec`: (member, bent copy index or -1)."""
    if spec.is_prompt:
        return [(replace(spec, copy=k), -1) for k in range(settings.followers_per_prompt)]
    return [(spec, -1)] + [(spec, k) for k in range(len(members[spec].bent))]


def _resolve_members(runtime: Runtime, jobs: Sequence[TransferJob], settings: TransferSettings,
                     ) -> tuple[dict[MemberSpec, ResolvedMember], dict[int, InputError]]:
    members: dict[MemberSpec, ResolvedMember] = {}
    failures: dict[int, InputError] = {}
    motions: dict[MemberSpec, InversionRequest] = {}
    # A motion that follows in any job gets its bent copies, even where another job has it lead.
    following = {spec for job in jobs for spec in job.followers}
    for index, job in enumerate(jobs):
        for spec in (job.leader,) + job.followers:
            is_follower = spec in following
            group = [replace(spec, copy=k) for k in range(settings.followers_per_prompt)] \
                if spec.is_prompt and spec in job.followers else [spec]
            for one in group:
                if one in members or one in motions:
                    continue
                try:
                    if one.is_prompt:
                        members[one] = _generated(runtime, one)
                    elif not one.is_motion_file:
                        members[one] = _from_cache(runtime, one, settings.rotations if is_follower else ())
                    else:
                        motion = read_motion(one.source, one.reading or settings.reading)
                        motions[one] = InversionRequest(motion, prompt_of(one.source, one.prompt or motion.caption),
                                                        settings.rotations if is_follower else ())
                except InputError as error:
                    failures[index] = error
                    log.warning("skipped a job: %s", error)
    if motions:
        specs = list(motions)
        records = cached_inversions(runtime, [motions[s] for s in specs], settings.cache_dir)
        for spec, record in zip(specs, records):
            members[spec] = ResolvedMember(torch.from_numpy(record.noise), record.prompt, record.length, True,
                                   {"source": spec.source, "kind": "inverted", "prompt": record.prompt,
                                    "source_hash": record.source_hash},
                                   [torch.from_numpy(copy.noise) for copy in record.rotations],
                                   motions[spec].motion.features)
    return members, failures


def _generated(runtime: Runtime, spec: MemberSpec) -> ResolvedMember:
    prompt = spec.source[len(PROMPT_PREFIX):].strip()
    if not prompt:
        raise InputError(spec.source, "an empty prompt")
    generator = torch.Generator().manual_seed(spec.seed * 1000 + spec.copy)
    noise = torch.randn(spec.length, runtime.model.denoiser.config.n_features, generator=generator)
    return ResolvedMember(noise, prompt, spec.length, False,
                  {"source": spec.source, "kind": "generated", "prompt": prompt, "seed": spec.seed, "copy": spec.copy,
                   "frames": spec.length})


def _from_cache(runtime: Runtime, spec: MemberSpec, rotations: tuple[float, ...]) -> ResolvedMember:
    record = runtime.read_cache(spec.source)
    inverted = record.kind == "inverted"
    bent = [torch.from_numpy(c.noise) for c in record.rotations] if rotations else []
    if rotations and not record.rotations:
        raise InputError(spec.source, "has no bent copies", needs="rotations")
    return ResolvedMember(torch.from_numpy(record.noise), record.prompt, record.length, inverted,
                  {"source": spec.source, "kind": record.kind, "prompt": record.prompt, "source_hash": record.source_hash},
                  bent)


def _batches(jobs: Sequence[TransferJob], settings: TransferSettings, members: dict) -> list[list[TransferJob]]:
    """Greedy batches whose distinct member rows plus outputs fit `batch_rows`."""
    batches: list[list[TransferJob]] = []
    current: list[TransferJob] = []
    rows: set = set()
    outputs = 0
    for job in jobs:
        needed = {(job.leader, -1)} | {row for f in job.followers for row in _group(f, settings, members)}
        if current and len(rows | needed) + outputs + len(job.followers) > settings.batch_rows:
            batches.append(current)
            current, rows, outputs = [], set(), 0
        current.append(job)
        rows |= needed
        outputs += len(job.followers)
    if current:
        batches.append(current)
    return batches


def _run_batch(runtime: Runtime, jobs: list[TransferJob], members: dict, settings: TransferSettings, name: str,
               ) -> dict[TransferJob, tuple[Path, ...]]:
    batch, targets = _plan(jobs, members, settings)
    # The denoised members are kept for root copy, the GIF and the page (a cache or prompt member is shown as
    # denoised), their own files, and a foot lock by the contacts of a leader without a file.
    keep = settings.direction != "none" or settings.gif or settings.html or settings.write_members or (
        settings.lock_by == "leader" and any(members[job.leader].features is None for job in jobs))
    features = _sample(runtime, batch, settings, keep, name, _imposition(runtime, targets, members, settings))
    written: dict[TransferJob, list[Path]] = {job: [] for job in jobs}
    for target in targets:
        _write(runtime, batch, features, target, members, settings)
        written[target.job].append(target.path)
    return {job: tuple(paths) for job, paths in written.items()}


@dataclass(frozen=True)
class _Target:
    """Where output `output` of a batch goes: its job, the follower it was made for, the file."""

    job: TransferJob
    follower: MemberSpec
    path: Path
    output: int


def _plan(jobs: Sequence[TransferJob], members: dict, settings: TransferSettings) -> tuple[TransferBatch, list[_Target]]:
    """The batch of the jobs' members (each distinct member row once) and outputs, and where each output goes."""
    batch = TransferBatch(settings.guidance)
    row_of: dict[tuple[MemberSpec, int], int] = {}

    def row(spec: MemberSpec, bent: int) -> int:
        if (spec, bent) not in row_of:
            member = members[spec]
            noise = member.noise if bent < 0 else member.bent[bent]
            length = member.length if bent < 0 else len(noise)
            row_of[spec, bent] = batch.add_member(Member(member.prompt, length, noise, member.inverted))
        return row_of[spec, bent]

    targets = []
    for job in jobs:
        leader = row(job.leader, -1)
        groups = [[row(spec, bent) for spec, bent in _group(follower, settings, members)] for follower in job.followers]
        indices = batch.add_transfer(leader, groups, [job.prompt] * len(groups), job.hard_attention)
        targets += [_Target(job, follower, path, index) for follower, path, index in zip(job.followers, job.outputs,
                                                                                        indices)]
    return batch, targets


def _imposition(runtime: Runtime, targets: Sequence[_Target], members: dict, settings: TransferSettings,
                ) -> Imposition | None:
    """With `plant`: the root channels `direction` copies, set in each output's x0 while it is denoised (from the
    leader's file for `path`, else the denoised leader's, as the copy afterwards takes them), and its feet planted
    on that path by the contacts of `lock_by` (the leader's: its file's, else its x0 of the same step; or the
    output's own), the leader's swings setting the pace of the output's."""
    if not settings.plant:
        return None
    normaliser = runtime.model.normaliser
    leaders = {target.output: members[target.job.leader] for target in targets}
    values = {j: normaliser.normalise(torch.as_tensor(leader.features, dtype=torch.float32))
              for j, leader in leaders.items() if leader.features is not None and settings.direction == "path"}
    by_leader = settings.lock_by == "leader"
    steps = {j: _steps_of(leader.features) for j, leader in leaders.items()
             if by_leader and leader.features is not None}

    def plant(j: int, x0: torch.Tensor, leader_x0: torch.Tensor) -> torch.Tensor:
        length = leaders[j].length
        features = normaliser.denormalise(x0[:length]).cpu().numpy()
        if not by_leader:
            contacts, pace = features[:, CONTACTS], None
        elif j in steps:
            contacts, pace = steps[j]
        else:  # a leader without a file: as it is denoised
            contacts, pace = _steps_of(normaliser.denormalise(leader_x0[:length]).cpu().numpy())
        planted = x0.clone()
        planted[:length] = normaliser.normalise(torch.as_tensor(plant_feet(features, contacts, pace)).to(x0))
        return planted

    return Imposition(direction_channels(settings.direction), values, plant,
                      plant_by_leader_rows=by_leader and len(steps) < len(leaders))


def _steps_of(leader: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A leader's contact labels and its ankles' strides: the stances a planted output holds, and the pace of its
    swings between them."""
    return leader[:, CONTACTS], ankle_strides(recover_from_ric(leader.astype(np.float64)))


def _sample(runtime: Runtime, batch: TransferBatch, settings: TransferSettings, keep: bool, name: str,
            imposition: Imposition | None) -> np.ndarray:
    """Denoised features [M + O, T, 263] of the batch, members first (member rows are placeholders past the window
    unless `keep`)."""
    with progress(f"transferring {len(batch.outputs)} output(s), {name}", runtime.model.schedule.steps) as advance:
        result = sample(runtime.model, runtime.encoder, batch, settings.window, keep_members=keep,
                        on_step=lambda t, x, x0: advance(), dtype=runtime.dtype, device=runtime.device,
                        imposition=imposition)
    features = runtime.model.normaliser.denormalise(result.float()).cpu().numpy()
    if not keep:
        features = np.concatenate([np.zeros((len(batch.members),) + features.shape[1:], features.dtype), features])
    return features


def _write(runtime: Runtime, batch: TransferBatch, features: np.ndarray, target: _Target, members: dict,
           settings: TransferSettings) -> None:
    planned = batch.outputs[target.output]
    length = batch.members[planned.leader].length
    out = apply_direction(features[len(batch.members) + target.output, :length],
                          _root_source(features[planned.leader, :length], members[target.job.leader], settings)[0],
                          settings.direction)
    leader = _leader_motion(features[planned.leader, :length], members[target.job.leader])
    out = smooth_output(out, leader[:length], settings)
    path = target.path
    save_npy(path, out.astype(np.float32))
    guide = leader_guide(leader[:length]) if settings.lock_by == "leader" else None
    if settings.bvh:
        from momo_tools.pipeline.export import export_bvh

        export_bvh(path, path.with_suffix(".bvh"), foot_lock=settings.foot_lock, guide=guide)
    panels = [_panel(features[row, : batch.members[row].length], spec, members, label)
              for row, spec, label in ((planned.leader, target.job.leader, "leader"),
                                       (planned.followers[0], target.follower, "follower"))
              ] + [(out, "output", planned.prompt)] if settings.gif or settings.html else []
    if settings.gif:
        _render_panels(panels, path.with_suffix(".gif"))
    if settings.write_members:
        for row, suffix in zip((planned.leader, planned.followers[0]), MEMBER_SUFFIXES):
            save_npy(path.with_suffix(suffix), features[row, : batch.members[row].length].astype(np.float32))
    window = settings.window or TransferWindow.of_model(runtime.model)
    sidecar = _sidecar(runtime, target.job, target.follower, members, settings, planned.prompt, planned.guidance,
                       window) | {"foot_lock": foot_lock_record(settings.foot_lock, guide)}
    if settings.html:
        _write_view(panels, sidecar, path)
    save_text(path.with_suffix(".json"), json.dumps(sidecar, indent=2) + "\n")  # last: the output is complete


def smooth_output(out: np.ndarray, leader: np.ndarray, settings: TransferSettings) -> np.ndarray:
    """The output with `smooth` applied; a planted output has its feet planted again afterwards, as while it was
    denoised (by `lock_by`'s contacts, the leader's swings setting the pace), so the smoothing takes the jerk out of
    the body without loosening the feet."""
    if not settings.smooth:
        return out
    smoothed = smooth_body(out, settings.smooth)
    if not settings.plant:
        return smoothed
    contacts, pace = _steps_of(leader) if settings.lock_by == "leader" else (out[:, CONTACTS], None)
    return plant_feet(smoothed, contacts, pace).astype(out.dtype)


def _root_source(denoised: np.ndarray | None, leader: ResolvedMember, settings: TransferSettings,
                 ) -> tuple[np.ndarray | None, str | None]:
    """(features, what they are) whose root channels `direction` copies: `copy` takes the denoised leader's yaw rate,
    as the published code does; `path` takes the leader's own root motion, from its file when it is one (a long
    leader's re-denoising can drift by metres), else the denoised leader's."""
    if settings.direction == "none":
        return denoised, None
    if settings.direction == "path":
        return _leader_motion(denoised, leader), "leader motion" if leader.features is not None else "denoised leader"
    return denoised, "denoised leader"


def _leader_motion(denoised: np.ndarray | None, leader: ResolvedMember) -> np.ndarray | None:
    """The leader's own features when it is a motion file, else its denoising in the batch."""
    return denoised if leader.features is None else leader.features


def _panel(denoised: np.ndarray, spec: MemberSpec, members: dict, role: str) -> tuple[np.ndarray | Path, str, str]:
    """(what to show, role, prompt): a motion file as it is; a cache or a prompt as the model denoised it in this
    batch."""
    member = members.get(spec) or members[replace(spec, copy=0)]
    source = Path(spec.source)
    shown: np.ndarray | Path = source if spec.is_motion_file else denoised
    return shown, role, member.prompt


def _render_panels(panels: list[tuple[np.ndarray | Path, str, str]], out: Path) -> None:
    from momo_tools.motion.humanml3d import recover_with_next_frame
    from momo_tools.pipeline.render import Clip, read_clip, render

    clips = [read_clip(shown, f"{role}: {prompt}") if isinstance(shown, Path)
             else Clip(recover_with_next_frame(shown), f"{role}: {prompt}") for shown, role, prompt in panels]
    render(clips, out)


def _write_view(panels: list[tuple[np.ndarray | Path, str, str]], sidecar: dict, path: Path) -> None:
    from momo_tools.pipeline.view import features_figure, read_figure, transfer_settings, write_view

    figures = [read_figure(shown, role, role, prompt) if isinstance(shown, Path)
               else features_figure(shown, role, role, prompt) for shown, role, prompt in panels]
    write_view(figures, path.with_suffix(".html"), f"{path.name}: {sidecar['prompt']}", transfer_settings(sidecar))


def _sidecar(runtime: Runtime, job: TransferJob, follower: MemberSpec, members: dict, settings: TransferSettings,
             prompt: str, scale: float, window: TransferWindow) -> dict:
    return {
        "toolkit_version": __version__,
        "model": runtime.model_description,
        "leader": members[job.leader].description,
        "follower": members[follower if not follower.is_prompt else replace(follower, copy=0)].description,
        "prompt": prompt,
        "guidance": scale,
        "window": {"layers": sorted(window.layers), "steps": sorted(window.steps)},
        "direction": settings.direction,
        "planted": planting_record(settings, job.leader),
        "root_from": _root_source(None, members[job.leader], settings)[1],
        "rotations": list(settings.rotations),
        "smooth": settings.smooth,
        "followers_per_prompt": settings.followers_per_prompt,
        "attention": "hard (latent nearest neighbour)" if job.hard_attention else "mixed",
        "frames": members[job.leader].length,
        "fps": FPS,
    }


def single_job(leader: str, followers: Sequence[str], out: Path, seed: int = 0, frames: int = 120,
               leader_prompt: str | None = None, follower_prompts: Sequence[str] | None = None,
               prompt: str | None = None, leader_reading: LoadOptions | None = None,
               follower_reading: LoadOptions | None = None) -> TransferJob:
    """The job of one leader and its followers: one follower writes `out` (a .npy), several write
    `out/NN_<follower>.npy`. `follower_prompts` has one prompt for all followers or one each; the readings, where
    given, say how the leader's and the followers' files are read."""
    prompts = list(follower_prompts or [])
    if len(prompts) not in (0, 1, len(followers)):
        raise SettingError("follower_prompt", len(prompts), f"prompts for {len(followers)} followers: give one for "
                                                            "all or one per follower")
    prompts = prompts * len(followers) if len(prompts) == 1 else prompts or [None] * len(followers)
    specs = tuple(MemberSpec(f, seed, frames, prompt=p, reading=follower_reading) for f, p in zip(followers, prompts))
    if len(specs) == 1:
        if out.suffix != ".npy":
            raise SettingError("out", str(out), "one follower writes a .npy")
        outputs = (out,)
    else:
        outputs = tuple(out / f"{i:02d}_{_member_name(f)}.npy" for i, f in enumerate(followers))
    return TransferJob(MemberSpec(leader, seed, frames, prompt=leader_prompt, reading=leader_reading), specs, outputs,
                       prompt)


def _member_name(text: str) -> str:
    if text.startswith("prompt:"):
        return "prompt"
    return Path(text).name.split(".")[0]


def read_manifest(path: Path, frames: int, seed: int, reading: LoadOptions = LoadOptions()):
    """The jobs of a manifest (JSON lines); member and output paths are relative to the manifest's folder. A job may
    read its leader's or followers' files its own way (`leader_joint_map`, `follower_up`, ... as the command line's
    options), over `reading`."""
    jobs = []
    base = path.parent
    try:
        lines = path.read_text().splitlines()
    except (OSError, UnicodeDecodeError) as error:
        raise InputError(path, f"unreadable ({error})") from None

    def resolve(text: str) -> str:
        return text if text.startswith("prompt:") or Path(text).is_absolute() else str(base / text)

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
        if len(outs) != len(followers):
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
        jobs.append(TransferJob(
            MemberSpec(resolve(leader[0]), seed_value, frames, prompt=prompts["leader_prompt"],
                       reading=roles["leader"]),
            tuple(MemberSpec(resolve(f), seed_value, frames, prompt=prompts["follower_prompt"],
                             reading=roles["follower"]) for f in followers),
            tuple(Path(resolve(o)) for o in outs), prompts["prompt"]))
    if not jobs:
        raise InputError(path, "holds no job (one JSON object per line: {leader, follower, out})")
    return jobs


def _member_reading(entry: dict, role: str, reading: LoadOptions, path: Path, where: str, resolve,
                    ) -> LoadOptions | None:
    """A manifest job's reading options for one role's files (`leader_up`, ...), or None where it gives none."""
    given = {name: entry[f"{role}_{name}"] for name in ("joint_map", "up", "scale", "fps", "trim")
             if entry.get(f"{role}_{name}") is not None}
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


def _strings(value, path: Path, where: str, key: str) -> list[str]:
    values = value if isinstance(value, list) else [value]
    if not values or not all(isinstance(v, str) and v.strip() for v in values):
        raise InputError(path, f"{where}: {key} must be a path or prompt:TEXT (or a list of them), not {value!r}")
    return values
