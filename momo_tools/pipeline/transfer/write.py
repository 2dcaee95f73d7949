"""Stage 4, write: each output of a sampled batch finished (the leader's root channels, smoothing) and written
with the extras asked for (BVH, GIF, page, member files), its sidecar last."""

from __future__ import annotations

from dataclasses import asdict, replace
from pathlib import Path

import numpy as np

from momo_tools.io.atomic import save_npy
from momo_tools.motion.features import CONTACTS
from momo_tools.motion.planting import plant_feet
from momo_tools.motion.smoothing import smooth_body
from momo_tools.pipeline.export import foot_lock_record, leader_guide
from momo_tools.pipeline.runtime import Runtime
from momo_tools.pipeline.transfer.jobs import MEMBER_SUFFIXES, MemberSpec
from momo_tools.pipeline.transfer.plan import OutputTarget, PlannedBatch
from momo_tools.pipeline.transfer.record import transfer_record
from momo_tools.pipeline.transfer.resolve import Members, ResolvedMember
from momo_tools.pipeline.transfer.sample import stances_of
from momo_tools.pipeline.transfer.settings import ATTENTION_SUFFIX, TransferMethod, TransferSettings
from momo_tools.transfer.attention_record import AttentionRecord, save_attention
from momo_tools.transfer.direction import apply_direction

Panel = tuple[np.ndarray | Path, str, str]  # what to show (features, or a motion file as it is), role, prompt


def write_output(
    runtime: Runtime,
    planned: PlannedBatch,
    features: np.ndarray,
    target: OutputTarget,
    members: Members,
    settings: TransferSettings,
    attention: AttentionRecord | None = None,
) -> None:
    """Write one output's files, its sidecar last; the caller holds its claim (`outputs.claimed`). `attention` (with
    `files.attention`) goes to `<out>.attention.npz`, with the hash of the features it explains."""
    method, files = settings.method, settings.files
    batch = planned.batch
    rows = batch.outputs[target.output].rows
    leader_member = members[target.job.leader]
    length = batch.members[rows.leader].length
    denoised_leader = features[rows.leader, :length]
    leader = leader_motion(denoised_leader, leader_member)
    out = apply_direction(
        features[len(batch.members) + target.output, :length],
        denoised_leader if method.direction == "copy" else leader,
        method.direction,
    )
    out = smooth_output(out, leader[:length], method)
    path = target.path
    path.with_suffix(".json").unlink(missing_ok=True)  # first: a sidecar that is there speaks for complete files
    save_npy(path, out.astype(np.float32))
    guide = leader_guide(leader[:length]) if method.lock_by == "leader" else None
    if files.bvh:
        from momo_tools.pipeline.export import export_bvh

        export_bvh(path, path.with_suffix(".bvh"), foot_lock=files.foot_lock, guide=guide)
    prompt = batch.outputs[target.output].prompt
    panels = (
        [
            _panel(features[row, : batch.members[row].length], spec, members, label)
            for row, spec, label in (
                (rows.leader, target.job.leader, "leader"),
                (rows.followers[0], target.follower, "follower"),
            )
        ]
        + [(out, "output", prompt)]
        if files.gif or files.html
        else []
    )
    if files.gif:
        _render_panels(panels, path.with_suffix(".gif"))
    if files.attention and attention is not None:
        save_attention(path.with_suffix(ATTENTION_SUFFIX), attention, out.astype(np.float32))
    if files.members:
        for row, suffix in zip((rows.leader, rows.followers[0]), MEMBER_SUFFIXES):
            save_npy(path.with_suffix(suffix), features[row, : batch.members[row].length].astype(np.float32))
    record = transfer_record(
        runtime,
        target.job,
        leader_member.description,
        [members[spec if not spec.is_prompt else replace(spec, draw=0)].description for spec in target.followers],
        method,
        prompt,
        batch.outputs[target.output].guidance,
        leader_member.features is not None,
        leader_member.member.length,
        foot_lock_record(files.foot_lock, guide),
    )
    if files.html:
        _write_view(panels, asdict(record), path)
    record.write(path)  # last: the output is complete


def smooth_output(out: np.ndarray, leader: np.ndarray, method: TransferMethod) -> np.ndarray:
    """The output with `smooth` applied; a planted output has its feet planted again afterwards, as while it was
    denoised (by `lock_by`'s contacts, the leader's swings setting the pace), so the smoothing takes the jerk out of
    the body without loosening the feet."""
    if not method.smooth:
        return out
    smoothed = smooth_body(out, method.smooth)
    if not method.plant:
        return smoothed
    contacts, pace = stances_of(leader) if method.lock_by == "leader" else (out[:, CONTACTS], None)
    return plant_feet(smoothed, contacts, pace).astype(out.dtype)


def leader_motion(denoised: np.ndarray, leader: ResolvedMember) -> np.ndarray:
    """The leader's own features when it is a motion file, else its denoising in the batch."""
    return denoised if leader.features is None else leader.features


def _panel(denoised: np.ndarray, spec: MemberSpec, members: Members, role: str) -> Panel:
    """A motion file as it is; a cache or a prompt as the model denoised it in this batch."""
    member = members.get(spec) or members[replace(spec, draw=0)]
    shown: np.ndarray | Path = Path(spec.source) if spec.is_motion_file else denoised
    return shown, role, member.member.prompt


def _render_panels(panels: list[Panel], out: Path) -> None:
    from momo_tools.motion.humanml3d import recover_with_next_frame
    from momo_tools.pipeline.render import Clip, read_clip, render

    clips = [
        read_clip(shown, f"{role}: {prompt}")
        if isinstance(shown, Path)
        else Clip(recover_with_next_frame(shown), f"{role}: {prompt}")
        for shown, role, prompt in panels
    ]
    render(clips, out)


def _write_view(panels: list[Panel], sidecar: dict, path: Path) -> None:
    from momo_tools.pipeline.view import features_figure, read_figure, transfer_settings, write_view

    figures = [
        read_figure(shown, role, role, prompt)
        if isinstance(shown, Path)
        else features_figure(shown, role, role, prompt)
        for shown, role, prompt in panels
    ]
    write_view(figures, path.with_suffix(".html"), f"{path.name}: {sidecar['prompt']}", transfer_settings(sidecar))
