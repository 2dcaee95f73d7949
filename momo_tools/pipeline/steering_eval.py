"""`momo eval steering`: what each of `momo transfer`'s dials does, in figures over a sweep of its values.

The pairs are [leader, follower, second follower]: the tuning pairs (`assets/eval/steering_tuning_pairs.json`,
Bandai-Namco dataset-2 and cmu-extra clips, which the dials were chosen on) or the held-out ones (`momo eval
foreign`'s pairs, the next pair's follower as the second; never tuned on). Every transfer runs through `momo
transfer`'s code with its defaults (path, feet planted, smoothed) and one dial set:

- `--strength S`: how far the output's root-relative joints lie from the leader's (cm), leader foot-contact
  similarity (of the labels, and of the feet's motion), follower rotation and location nearest-neighbour similarity
  and the rotations' pull (how much nearer the follower than the leader, where every frame is nearer),
  skating, jitter; the curves should show the output leaving the leader and nearing the follower as S grows.
- `--takes K --variation V`: how far the K takes lie apart (mean joint distance of every two, cm) and from the
  deterministic output, against the same fidelity figures averaged over the takes.
- `--follower-weight`: the first follower blended with the second at weight w (and 1 - w): the share of output frames
  nearer the first follower's than the second's (rotations), which should rise with w.
- `--parts P`: how far the joints outside the parts lie from the leader's (cm), the follower similarity of the parts'
  channels against the whole-body output's at the same strength (the parts' default, `PARTS_STRENGTH`), and the
  jitter at the seam joints against the leader's own; beside them the same whole-body output with the leader's
  channels outside the parts put in afterwards (the alternative to holding them while denoising), whose seam shows
  in its jitter and in its seam bones' lengths.
- `--mix B`: the fidelity figures of outputs that mix blocks beyond self-attention (their followers' cross-attention
  or feed-forward results routed to them), beside the default outputs' (self-attention alone): the paper's open
  question, whether other layers carry style.
- `--transfer-steps N`: the default outputs sampled on N DDIM steps (the members inverted at every step), beside
  the same at every step: whether the transfer's figures hold with fewer network passes.
- `--attention`: how near each output frame's pose lies to the follower frame it attends most (root-relative
  joints, cm), against its nearest follower frame and the mean over all follower frames (chance), and how often their
  foot contacts agree: whether the record says where a pose came from.

The report (`report.json`, `report.md`) and one PNG of curves per dial (`<dial>.png`) go into one folder, the outputs
under `outputs/`; a second run keeps the outputs whose sidecars still match.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from momo_tools import __version__
from momo_tools.errors import InputError, SettingError
from momo_tools.eval import metrics, usability
from momo_tools.io.atomic import save_text
from momo_tools.io.motion_files import MotionFile
from momo_tools.model.motion_model import ASSETS
from momo_tools.motion import body_parts
from momo_tools.motion.features import CONTACTS, POSITIONS, ROTATIONS
from momo_tools.motion.humanml3d import recover_from_ric
from momo_tools.motion.skeleton import humanml3d_skeleton
from momo_tools.pipeline.bandai import clip_file
from momo_tools.pipeline.foreign import PAIRS as FOREIGN_PAIRS
from momo_tools.pipeline.foreign import suite_motion
from momo_tools.pipeline.report_figures import curve_plot
from momo_tools.pipeline.runtime import Runtime
from momo_tools.pipeline.transfer.jobs import MemberSpec, TransferJob, with_takes
from momo_tools.pipeline.transfer.manifest import mix_of
from momo_tools.pipeline.transfer.run import run_missing
from momo_tools.pipeline.transfer.settings import ATTENTION_SUFFIX, OutputFiles, TransferMethod, TransferSettings
from momo_tools.pipeline.transfer.steering import PARTS_STRENGTH, Steering
from momo_tools.transfer.attention_record import AttentionRecord, read_attention

log = logging.getLogger(__name__)

TUNING_PAIRS = ASSETS / "eval" / "steering_tuning_pairs.json"
FIDELITY = (
    ("from_leader_cm", "root-relative joints from the leader's cm"),
    ("leader_contact", "leader foot-contact similarity"),
    ("leader_contact_motion", "leader contact (the feet's motion)"),
    ("follower_rotation_nn", "follower rotation NN"),
    ("follower_location_nn", "follower location NN"),
    ("follower_rotation_pull", "follower rotation pull (1: the follower's)"),
    ("skating", "foot skating ratio"),
    ("jitter_m_s3", "jitter m/s³"),
)
TAKES = (("takes_apart_cm", "takes apart cm"), ("from_deterministic_cm", "from the deterministic output cm"))
BLEND = (("first_follower_share", "frames nearer the first follower"),)
ATTENTION = (
    ("attended_pose_cm", "output pose to its most attended follower frame cm"),
    ("nearest_pose_cm", "to its nearest follower frame cm"),
    ("chance_pose_cm", "to any follower frame (mean) cm"),
    ("attended_contact_agreement", "foot contacts agree with the attended frame"),
    ("chance_contact_agreement", "with any follower frame (mean)"),
    ("attended_weight", "attention share of the most attended frame"),
)
PARTS = (
    ("outside_from_leader_cm", "joints outside the parts from the leader's cm"),
    ("part_rotation_nn", "parts' follower rotation NN"),
    ("whole_part_rotation_nn", "the same, whole-body transfer"),
    ("part_location_nn", "parts' follower location NN"),
    ("whole_part_location_nn", "the same, whole-body transfer"),
    ("part_rotation_pull", "parts' follower rotation pull"),
    ("whole_part_rotation_pull", "the same, whole-body transfer"),
    ("seam_jitter_m_s3", "seam joints' jitter m/s³"),
    ("leader_seam_jitter_m_s3", "the same, the leader's"),
    ("composed_seam_jitter_m_s3", "the same, composed afterwards"),
    ("seam_bone_cm", "seam bones' length error cm"),
    ("composed_seam_bone_cm", "the same, composed afterwards"),
)


@dataclass(frozen=True)
class SteeringSweep:
    """The dial values swept (an empty tuple leaves a dial out)."""

    strengths: tuple[float, ...] = (0.0, 0.25, 0.5, 0.75, 1.0)
    variations: tuple[float, ...] = (0.25, 0.5, 0.9)
    takes: int = 3
    weights: tuple[float, ...] = (0.0, 0.25, 0.5, 0.75, 1.0)  # the first follower's; the second gets 1 - w
    parts: tuple[str, ...] = ("arms", "legs", "upper", "left_arm")  # each a --parts value (names, comma-separated)
    mixes: tuple[str, ...] = ("cross-attention", "feed-forward", "cross-attention,feed-forward")  # --mix values
    transfer_steps: tuple[int, ...] = ()  # --transfer-steps values, beside the default outputs (every trained step)
    attention: bool = True  # the default outputs again with --attention, and how well the records explain them
    limit: int | None = None  # at most this many pairs (a quick look)

    def __post_init__(self) -> None:
        for value in self.strengths:
            Steering(strength=value)
        for value in self.variations:
            Steering(variation=value)
        if self.takes < 2:
            raise SettingError("takes", self.takes, "a sweep of variations needs at least 2 takes")
        for value in self.weights:
            if not 0 <= value <= 1:
                raise SettingError("weight", value, "must be from 0 to 1 (the first follower's share)")
        for value in self.parts:
            Steering(parts=tuple(value.split(",")))
        for value in self.mixes:
            Steering(mix=mix_of(value))
        for steps in self.transfer_steps:
            TransferMethod(transfer_steps=steps)


@dataclass(frozen=True)
class Trio:
    """A leader, its follower and the second follower a blend mixes in, by their names in the suite."""

    leader: str
    follower: str
    second: str


def tuning_trios(dataset_2: Path, cmu_extra: Path | None) -> tuple[list[Trio], dict[str, MotionFile]]:
    """The tuning pairs and their clips (the cmu-extra ones left out without `cmu_extra`)."""
    suite = json.loads(TUNING_PAIRS.read_text())
    roots = {"dataset-2": Path(dataset_2), "cmu-extra": cmu_extra}
    trios = [Trio(*names) for names in suite["pairs"] if all(roots[n.split("/")[0]] is not None for n in names)]
    return trios, _clips(trios, roots, suite["clips"])


def heldout_trios(foreign: Path, examples: Path | None) -> tuple[list[Trio], dict[str, MotionFile]]:
    """`momo eval foreign`'s pairs (without `examples`, those of the foreign clips alone), each blended with the next
    pair's follower (the next different one)."""
    suite = json.loads(FOREIGN_PAIRS.read_text())
    roots = {"foreign": Path(foreign), "examples": examples}
    pairs = [pair for pair in suite["pairs"] if all(roots[n.split("/")[0]] is not None for n in pair)]
    trios = []
    for index, (leader, follower) in enumerate(pairs):
        others = [p[1] for p in pairs[index + 1 :] + pairs[:index] if p[1] != follower]
        trios.append(Trio(leader, follower, others[0]))
    return trios, _clips(trios, roots, suite["clips"])


def _clips(trios: Sequence[Trio], roots: dict[str, Path | None], captions: dict[str, str]) -> dict[str, MotionFile]:
    names = sorted({name for trio in trios for name in (trio.leader, trio.follower, trio.second)})
    return {name: suite_motion(roots, name, captions.get(name)) for name in names}


def evaluate_steering(
    runtime: Runtime,
    trios: Sequence[Trio],
    motions: dict[str, MotionFile],
    which: str,
    out: Path,
    cache_dir: Path | None,
    sweep: SteeringSweep = SteeringSweep(),
) -> dict:
    """Every dial's figures over its sweep, written to `out/report.json`, `out/report.md` and a PNG per dial."""
    trios = list(trios)[: sweep.limit]
    if not trios:
        raise InputError(out, "no pair of the suite has its clips here")
    clips = {name: clip_file(out / "clips", motion) for name, motion in motions.items()}
    features = {name: motion.features for name, motion in motions.items()}
    settings = TransferSettings(cache_dir=cache_dir)
    rows = []
    for strength in sweep.strengths:
        paths = _outputs(
            runtime, trios, clips, out / "outputs" / f"strength-{strength:g}", Steering(strength), settings
        )
        for trio, path in zip(trios, paths):
            rows.append(
                {"dial": "strength", "value": strength, **_pair(trio), **fidelity(np.load(path), trio, features)}
            )
    # the default output of each pair: the takes' reference, and the row beside the mixed blocks and the fewer steps
    deterministic = (
        _outputs(runtime, trios, clips, out / "outputs" / "default", Steering(), settings)
        if sweep.variations or sweep.mixes or sweep.transfer_steps
        else []
    )
    default_rows = (
        [_pair(trio) | fidelity(np.load(path), trio, features) for trio, path in zip(trios, deterministic)]
        if sweep.mixes or sweep.transfer_steps
        else []
    )
    for variation in sweep.variations:
        folder = out / "outputs" / f"variation-{variation:g}"
        steering = Steering(variation=variation)
        takes = _takes(runtime, trios, clips, folder, steering, sweep.takes, settings)
        for trio, paths, alone in zip(trios, takes, deterministic):
            outputs = [np.load(path) for path in paths]
            each = [fidelity(output, trio, features) for output in outputs]
            rows.append(
                {
                    "dial": "variation",
                    "value": variation,
                    **_pair(trio),
                    **{key: float(np.mean([figures[key] for figures in each])) for key, _ in FIDELITY},
                    **take_spread(outputs, np.load(alone)),
                }
            )
    for weight in sweep.weights:
        folder = out / "outputs" / f"blend-{weight:g}"
        paths = _blends(runtime, trios, clips, folder, weight, settings)
        for trio, path in zip(trios, paths):
            output = np.load(path)
            share = metrics.follower_similarity(output, features[trio.second], features[trio.follower], ROTATIONS)
            rows.append({"dial": "blend", "value": weight, **_pair(trio), "first_follower_share": share})
    # the parts' reference: the whole-body output at the parts' strength
    same_strength = Steering(strength=PARTS_STRENGTH)
    wholes = (
        _outputs(runtime, trios, clips, out / "outputs" / f"strength-{PARTS_STRENGTH:g}", same_strength, settings)
        if sweep.parts
        else []
    )
    for parts in sweep.parts:
        steering = Steering(parts=tuple(parts.split(",")))
        folder = out / "outputs" / f"parts-{parts.replace(',', '+')}"
        paths = _outputs(runtime, trios, clips, folder, steering, settings)
        for trio, path, whole in zip(trios, paths, wholes):
            figures = part_figures(np.load(path), np.load(whole), trio, features, steering.parts)
            rows.append({"dial": "parts", "value": parts, **_pair(trio), **figures})
    if sweep.mixes:
        rows += [{"dial": "mix", "value": "self-attention", **row} for row in default_rows]
    for mix in sweep.mixes:
        steering = Steering(mix=mix_of(mix))
        paths = _outputs(runtime, trios, clips, out / "outputs" / f"mix-{'+'.join(steering.mix)}", steering, settings)
        for trio, path in zip(trios, paths):
            rows.append({"dial": "mix", "value": mix, **_pair(trio), **fidelity(np.load(path), trio, features)})
    if sweep.transfer_steps:
        rows += [{"dial": "steps", "value": "every", **row} for row in default_rows]
    for steps in sweep.transfer_steps:
        fewer = replace(settings, method=replace(settings.method, transfer_steps=steps))
        paths = _outputs(runtime, trios, clips, out / "outputs" / f"steps-{steps}", Steering(), fewer)
        for trio, path in zip(trios, paths):
            rows.append(
                {"dial": "steps", "value": str(steps), **_pair(trio), **fidelity(np.load(path), trio, features)}
            )
    if sweep.attention:
        folder = out / "outputs" / "attention"
        recording = replace(settings, files=OutputFiles(attention=True))
        paths = _outputs(runtime, trios, clips, folder, Steering(), recording)
        for trio, path in zip(trios, paths):
            output = np.load(path)
            record = read_attention(path.with_suffix(ATTENTION_SUFFIX), output)
            assert record is not None  # just written with the output
            figures = attention_figures(output, record, features[trio.follower])
            rows.append({"dial": "attention", "value": "default", **_pair(trio), **figures})
    report = {
        "suite": "steering",
        "pairs_from": which,
        "toolkit_version": __version__,
        "model": runtime.model_description,
        "clips": {
            name: {"caption": m.caption, "frames": len(m.features), "hash": m.content_hash}
            for name, m in motions.items()
        },
        "sweep": asdict(sweep),
        "summary": summary_of(rows),
        "pairs": rows,
    }
    out.mkdir(parents=True, exist_ok=True)
    report["plots"] = {
        dial: curve_plot(report["summary"][dial], figures, out / f"{dial}.png", _TITLES[dial]).name
        for dial, figures in _DIALS
        if report["summary"].get(dial)
    }
    save_text(out / "report.json", json.dumps(report, indent=2) + "\n")
    save_text(out / "report.md", report_markdown(report))
    return report


_TITLES = {
    "strength": "--strength S: the follower's style against the leader's contacts",
    "variation": "--takes 3 --variation V: how far takes differ, and what it costs",
    "blend": "--follower-weight w (first) and 1 - w (second)",
    "parts": "--parts P: the follower's style on P, the leader's motion elsewhere",
    "mix": "--mix B: mixing blocks beyond self-attention",
    "steps": "--transfer-steps N: the transfer sampled on fewer DDIM steps (inverted at every one)",
    "attention": "--attention: does the most attended follower frame explain the output's pose",
}
_DIALS = (
    ("strength", FIDELITY),
    ("variation", TAKES + FIDELITY),
    ("blend", BLEND),
    ("parts", PARTS),
    ("mix", FIDELITY),
    ("steps", FIDELITY),
    ("attention", ATTENTION),
)


def _pair(trio: Trio) -> dict:
    return {"leader": trio.leader, "follower": trio.follower, "second": trio.second}


def fidelity(output: np.ndarray, trio: Trio, features: dict[str, np.ndarray]) -> dict:
    """An output's figures against its leader and (first) follower."""
    leader, follower = features[trio.leader], features[trio.follower]
    feet, leader_feet = usability.motion_contacts(output), usability.motion_contacts(leader[: len(output)])
    return {
        "from_leader_cm": metrics.reconstruction_error_cm(output, leader[: len(output)])[0],
        "leader_contact": metrics.leader_contact_similarity(output, leader),
        "leader_contact_motion": float(np.mean((feet > 0.5) == (leader_feet > 0.5))),
        "follower_rotation_nn": metrics.follower_similarity(output, leader, follower, ROTATIONS),
        "follower_location_nn": metrics.follower_similarity(output, leader, follower, POSITIONS),
        "follower_rotation_pull": metrics.follower_pull(output, leader, follower, ROTATIONS),
        "skating": metrics.foot_skating_ratio(output),
        "jitter_m_s3": metrics.jitter(output),
    }


def part_figures(
    output: np.ndarray, whole: np.ndarray, trio: Trio, features: dict[str, np.ndarray], parts: tuple[str, ...]
) -> dict:
    """An output of `parts` against its leader and follower, beside the whole-body output of the same pair (and that
    output with the leader's channels outside the parts put in after sampling: the composition the parts avoid)."""
    leader, follower = features[trio.leader][: len(output)], features[trio.follower]
    outside = list(body_parts.outside_joints(parts))
    seam = list(body_parts.boundary_joints(parts))
    kept = body_parts.leader_channels(parts)
    composed = np.where(kept, leader[: len(whole)], whole)
    rotations = body_parts.part_channels(parts, ROTATIONS)
    locations = body_parts.part_channels(parts, POSITIONS)
    joints = {name: recover_from_ric(f.astype(np.float64)) for name, f in (("out", output), ("leader", leader))}
    joints["composed"] = recover_from_ric(composed.astype(np.float64))
    relative = {name: j - j[:, :1] for name, j in joints.items()}
    return {
        "outside_from_leader_cm": float(
            np.linalg.norm(relative["out"][:, outside] - relative["leader"][:, outside], axis=-1).mean() * 100
        ),
        "part_rotation_nn": metrics.follower_similarity(output, leader, follower, rotations),
        "whole_part_rotation_nn": metrics.follower_similarity(whole, leader, follower, rotations),
        "part_location_nn": metrics.follower_similarity(output, leader, follower, locations),
        "whole_part_location_nn": metrics.follower_similarity(whole, leader, follower, locations),
        "part_rotation_pull": metrics.follower_pull(output, leader, follower, rotations),
        "whole_part_rotation_pull": metrics.follower_pull(whole, leader, follower, rotations),
        "seam_jitter_m_s3": metrics.joints_jitter(joints["out"][:, seam]),
        "leader_seam_jitter_m_s3": metrics.joints_jitter(joints["leader"][:, seam]),
        "composed_seam_jitter_m_s3": metrics.joints_jitter(joints["composed"][:, seam]),
        "seam_bone_cm": seam_bone_error_cm(joints["out"], parts),
        "composed_seam_bone_cm": seam_bone_error_cm(joints["composed"], parts),
    }


def attention_figures(output: np.ndarray, record: AttentionRecord, follower: np.ndarray) -> dict:
    """How near each output frame's pose (root-relative joints) and foot contacts are to the follower frame it
    attends most, beside its nearest follower frame and every follower frame on average (chance)."""
    joints = [recover_from_ric(f.astype(np.float64)) for f in (output, follower)]
    out, theirs = (j - j[:, :1] for j in joints)
    distance = np.linalg.norm(out[:, None] - theirs[None], axis=-1).mean(axis=-1) * 100  # [T, F] cm
    attended = record.most_attended
    frames = np.arange(len(output))
    contacts = [f[:, CONTACTS] > 0.5 for f in (output, follower)]
    agree = (contacts[0][:, None] == contacts[1][None]).all(axis=-1)  # [T, F]
    return {
        "attended_pose_cm": float(distance[frames, attended].mean()),
        "nearest_pose_cm": float(distance.min(axis=1).mean()),
        "chance_pose_cm": float(distance.mean()),
        "attended_contact_agreement": float(agree[frames, attended].mean()),
        "chance_contact_agreement": float(agree.mean()),
        "attended_weight": float(record.weight.mean()),
    }


def seam_bone_error_cm(joints: np.ndarray, parts: tuple[str, ...]) -> float:
    """Mean difference (cm) between each seam bone's length in `joints` [T, 22, 3] and the skeleton's: a part joined
    on badly stretches or shrinks the bones that cross into it."""
    skeleton = humanml3d_skeleton()
    bones = list(body_parts.seam_bones(parts))
    lengths = np.linalg.norm(joints[:, bones] - joints[:, skeleton.parents[bones]], axis=-1)
    return float(np.abs(lengths - skeleton.bone_lengths[bones]).mean() * 100)


def take_spread(takes: Sequence[np.ndarray], deterministic: np.ndarray) -> dict:
    """Mean joint distance (cm) between every two takes, and between each take and the deterministic output."""
    joints = [recover_from_ric(take.astype(np.float64)) for take in takes]
    alone = recover_from_ric(deterministic.astype(np.float64))

    def apart(a: np.ndarray, b: np.ndarray) -> float:
        return float(np.linalg.norm(a - b, axis=-1).mean() * 100)

    pairs = [apart(joints[i], joints[k]) for i in range(len(joints)) for k in range(i + 1, len(joints))]
    return {
        "takes_apart_cm": float(np.mean(pairs)),
        "from_deterministic_cm": float(np.mean([apart(j, alone) for j in joints])),
    }


def _job(clips: dict[str, Path], leader: str, followers: Sequence[str], path: Path, steering: Steering) -> TransferJob:
    specs = tuple(MemberSpec(str(clips[name])) for name in followers)
    return TransferJob(MemberSpec(str(clips[leader])), specs, (path,), steering=steering)


def _run(runtime: Runtime, jobs: Sequence[TransferJob], settings: TransferSettings, what: str) -> None:
    expected = [(job, [{"source": spec.source} for spec in (job.leader, *job.followers)]) for job in jobs]
    run_missing(runtime, expected, settings, what)


def _outputs(
    runtime: Runtime,
    trios: Sequence[Trio],
    clips: dict[str, Path],
    folder: Path,
    steering: Steering,
    settings: TransferSettings,
) -> list[Path]:
    paths = [folder / f"pair{index:02d}.npy" for index in range(len(trios))]
    jobs = [_job(clips, trio.leader, [trio.follower], path, steering) for trio, path in zip(trios, paths)]
    _run(runtime, jobs, settings, f"{folder.name}: {len(jobs)} pairs")
    return paths


def _takes(
    runtime: Runtime,
    trios: Sequence[Trio],
    clips: dict[str, Path],
    folder: Path,
    steering: Steering,
    takes: int,
    settings: TransferSettings,
) -> list[list[Path]]:
    jobs = [
        with_takes(_job(clips, trio.leader, [trio.follower], folder / f"pair{index:02d}.npy", steering), takes, 0)
        for index, trio in enumerate(trios)
    ]
    _run(
        runtime, [job for pair in jobs for job in pair], settings, f"{folder.name}: {len(trios)} pairs x {takes} takes"
    )
    return [[job.outputs[0] for job in pair] for pair in jobs]


def _blends(
    runtime: Runtime,
    trios: Sequence[Trio],
    clips: dict[str, Path],
    folder: Path,
    weight: float,
    settings: TransferSettings,
) -> list[Path]:
    """A blend at weight w of the first follower; w = 0 or 1 is the plain transfer from the other or the first."""
    paths = [folder / f"pair{index:02d}.npy" for index in range(len(trios))]
    jobs = []
    for trio, path in zip(trios, paths):
        if weight in (0, 1):
            jobs.append(_job(clips, trio.leader, [trio.follower if weight else trio.second], path, Steering()))
        else:
            steering = Steering(weights=(weight, 1 - weight))
            jobs.append(_job(clips, trio.leader, [trio.follower, trio.second], path, steering))
    _run(runtime, jobs, settings, f"{folder.name}: {len(jobs)} pairs")
    return paths


def summary_of(rows: Sequence[dict]) -> dict:
    """Per dial and value, the means over the pairs of every figure its rows hold."""
    summary: dict = {}
    for row in rows:
        value = row["value"] if isinstance(row["value"], str) else f"{row['value']:g}"
        summary.setdefault(row["dial"], {}).setdefault(value, []).append(row)
    return {
        dial: {
            value: {"pairs": len(group)}
            | {
                key: float(np.mean([r[key] for r in group]))
                for key in group[0]
                if key not in ("dial", "value", "leader", "follower", "second")
            }
            for value, group in values.items()
        }
        for dial, values in summary.items()
    }


def report_markdown(report: dict) -> str:
    """The report's tables, as a person reads them."""
    model = report["model"]
    summary = report["summary"]
    lines = [
        f"# momo eval steering — {Path(model['source']).name}, {report['pairs_from']} pairs",
        "",
        f"Model `{model['hash'][:12]}` ({model['text_encoder']}), {len(report['clips'])} clips, toolkit "
        f"{report['toolkit_version']}. Means over the pairs; each output made with `momo transfer`'s defaults"
        " and one dial.",
    ]
    for dial, figures in _DIALS:
        if not summary.get(dial):
            continue
        lines += [
            "",
            f"## {_TITLES[dial]}",
            "",
            "| value | pairs | " + " | ".join(label for _, label in figures) + " |",
            "|---:|---:|" + "---:|" * len(figures),
        ]
        for value, row in summary[dial].items():
            lines.append(f"| {value} | {row['pairs']} | " + " | ".join(f"{row[key]:.3f}" for key, _ in figures) + " |")
        lines += ["", f"![{dial}]({report['plots'][dial]})"]
    return "\n".join(lines) + "\n"
